"""Sessions over gRPC and over Zenoh, against a live server: lock step, the end, the summary,
a refused state, the watchdog, and the same commands on both transports."""
import math
import time
import unittest

from motion_client import Client, MotionError, ZenohClient, is_parking, vehicle_state

from live import GRPC, WATCHDOG_MS, ZENOH


def push(k: int, rate: float = 200.0):
    """Level flight with a surge push from the 20th state on."""
    return vehicle_state(k / rate, (1.0 if k >= 20 else 0.0, 0.0, -9.81), seq=k)


class Transports:
    """The same tests on each transport (``client()`` makes one)."""

    def client(self):
        raise NotImplementedError

    def test_a_session_in_lock_step_answers_every_state_then_parks_and_closes(self):
        client = self.client()
        session = client.open(rate_hz=200, watchdog_ms=WATCHDOG_MS, pilot="python-package")
        commands = [session.step(push(k)) for k in range(200)]
        self.assertEqual([c.seq for c in commands], list(range(200)))
        self.assertFalse(any(is_parking(c) for c in commands))
        self.assertGreater(max(c.pose.x for c in commands), 0.0, "the push moved the platform")
        parking = session.end()
        self.assertTrue(parking and all(is_parking(c) for c in parking))
        info = session.close()
        self.assertEqual(info.sample_count, 200)
        self.assertEqual(info.end_reason, "the client ended its stream")
        self.assertEqual(client.session(session.id).sample_count, 200)

    def test_a_bad_state_is_refused_and_counted_never_fed_to_the_filters(self):
        with self.client().open(rate_hz=200, watchdog_ms=WATCHDOG_MS) as session:
            session.step(push(0))
            bad = push(1)
            bad.specific_force.x = math.nan
            command = session.step(bad)
            self.assertTrue(command.rejected)
            self.assertIn("specific_force.x", command.reject_reason)
            self.assertFalse(session.step(push(2)).rejected)
        self.assertEqual(self.client().session(session.id).rejected_count, 1)

    def test_a_quiet_simulator_is_parked_by_the_watchdog(self):
        session = self.client().open(rate_hz=200, watchdog_ms=200)
        session.step(push(0))
        time.sleep(0.6)
        with self.assertRaises(MotionError) as ended:
            session.step(push(1))
        self.assertEqual(ended.exception.code, "DEADLINE_EXCEEDED", ended.exception)
        self.assertIn("watchdog: no valid state for 200 ms", ended.exception.message)
        self.assertTrue(all(is_parking(c) for c in ended.exception.parking))
        self.assertIn("watchdog", session.close().end_reason)

    def test_an_unknown_preset_is_refused_with_its_name(self):
        with self.assertRaises(MotionError) as refused:
            self.client().open(cueing="no-such-washout")
        self.assertEqual(refused.exception.code, "INVALID_ARGUMENT")
        self.assertIn("no-such-washout", refused.exception.message)


class Grpc(Transports, unittest.TestCase):
    def client(self):
        return Client(GRPC)


class Zenoh(Transports, unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.zenoh = ZenohClient(ZENOH)

    @classmethod
    def tearDownClass(cls):
        cls.zenoh.close()

    def client(self):
        return self.zenoh


def fly(client) -> list[bytes]:
    """The commands (serialized) that answer 200 states of the push in lock step."""
    with client.open(rate_hz=200, watchdog_ms=WATCHDOG_MS) as session:
        return [session.step(push(k)).SerializeToString() for k in range(200)]


class BothTransports(unittest.TestCase):
    def test_the_same_states_give_the_same_commands_on_both_transports(self):
        zenoh = ZenohClient(ZENOH)
        try:
            self.assertEqual(fly(Client(GRPC)), fly(zenoh))
        finally:
            zenoh.close()


if __name__ == "__main__":
    unittest.main()
