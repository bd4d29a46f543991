//! The workspace's programs run as a user runs them, for every package's tests: a program's
//! output, scratch directories, the bundled maneuvers, free loopback ports.
//!
//! One file, included with `#[path]` by the tests of the root package (`tests/common`), the
//! client (`client/tests`) and the server (`server/tests`): each package names its own binaries
//! (`env!("CARGO_BIN_EXE_…")` exists only there), everything else is shared.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `program` with `args` and waits for it, as a shell would.
pub fn run(program: &str, args: &[&str]) -> Output {
    Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("running {program}: {e}"))
}

/// What a run printed on stdout.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// What a run printed on stderr.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The repository's root (the directory that holds `client/maneuvers`), from any package.
pub fn repository() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest
        .ancestors()
        .find(|dir| dir.join("client/maneuvers").is_dir())
        .unwrap_or(manifest)
        .to_owned()
}

/// Runs this repository's Python script `tests/python/{script}` on `recording` and parses what
/// it prints as JSON; a script that fails fails the test with its stderr.
pub fn python_on_recording(script: &str, recording: &Path) -> serde_json::Value {
    let output = Command::new("python3")
        .arg(repository().join("tests/python").join(script))
        .arg(recording)
        .output()
        .expect("runs python3");
    assert!(output.status.success(), "{script}: {}", stderr(&output));
    serde_json::from_slice(&output.stdout).expect("JSON")
}

/// The bundled maneuver `name`, as a command-line argument.
pub fn maneuver(name: &str) -> String {
    repository()
        .join("client/maneuvers")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

/// A fresh directory under the target dir, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// A new, empty directory named after `name` and this process.
    pub fn new(name: &str) -> Self {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        Self(dir)
    }

    /// `file` in the directory, as a command-line argument.
    pub fn path(&self, file: &str) -> String {
        self.0.join(file).to_string_lossy().into_owned()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A loopback port that was free a moment ago.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// `command` without the caller's `MOTION_*` variables: a developer's `MOTION_ZENOH_CONNECT`,
/// token or configuration file must not join a test's server to a real lab, nor change what a
/// test runs.
pub fn isolated(command: &mut Command) -> &mut Command {
    for (name, _) in std::env::vars_os() {
        if name.to_string_lossy().starts_with("MOTION_") {
            command.env_remove(name);
        }
    }
    command
}

/// `command` (a `motion-server`) told to `serve` with gRPC and REST on loopback ports of the
/// system's choosing: the addresses it took are in the line its log says it serves with
/// ([`until_serving`]).
pub fn serve_on_loopback(command: &mut Command) -> &mut Command {
    command.args([
        "serve",
        "--grpc-addr",
        "127.0.0.1:0",
        "--http-addr",
        "127.0.0.1:0",
    ])
}

/// Reads `server`'s log (its piped stderr, at info) up to the line that says it serves: that
/// line, or `None` if the server exited first. The rest of the log is read on a thread of its
/// own until the server exits, so the server never writes to a closed or full pipe.
pub fn until_serving(server: &mut std::process::Child) -> Option<String> {
    let mut log = std::io::BufReader::new(server.stderr.take().expect("stderr"));
    let line = serving_in(&mut log)?;
    std::thread::spawn(move || std::io::copy(&mut log, &mut std::io::sink()));
    Some(line)
}

/// Reads `log` up to the line that says the server serves: that line, or `None` at its end.
pub fn serving_in(log: &mut impl std::io::BufRead) -> Option<String> {
    let mut line = String::new();
    loop {
        line.clear();
        if log.read_line(&mut line).expect("reads") == 0 {
            return None;
        }
        if line.contains("serving grpc=127.0.0.1:") {
            return Some(line);
        }
    }
}

/// The gRPC URL of the server that logged `serving` (its [`serving_in`] line).
pub fn grpc_url(serving: &str) -> String {
    let address = serving
        .split("serving grpc=")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .expect("the gRPC address");
    format!("http://{address}")
}

/// A child process killed (and reaped) on drop, so a failing test leaves no server behind.
pub struct KillOnDrop(pub std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
