"""The server the live tests run against: started by the Rust harness
(`tests/python_package.rs`, run by `cargo test`), which names its endpoints in the environment."""
import os

try:
    GRPC = os.environ["MOTION_TEST_GRPC"]
    ZENOH = os.environ["MOTION_TEST_ZENOH"]
    REST = os.environ["MOTION_TEST_REST"]
except KeyError as missing:
    raise RuntimeError(f"{missing} is not set: these tests run against the server that "
                       "`cargo test --test python_package` starts") from None

# The watchdog the tests open their sessions with: far above what a loaded CI machine can stall
# a lock-step test for (the server's default is 100 ms); only the watchdog test sets a short one.
WATCHDOG_MS = 5000
