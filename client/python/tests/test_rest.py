"""The REST API and recordings, against a live server: a session streamed over gRPC is listed,
shown, its samples given, and its recording read back into pandas with the states sent."""
import os
import tempfile
import unittest
import uuid

from motion_client import Client, MotionError, Rest, read_recording, vehicle_state

from live import GRPC, REST, WATCHDOG_MS


class RestAndRecordings(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.pilot = f"rest-{uuid.uuid4()}"
        with Client(GRPC) as client:
            with client.open(rate_hz=100, watchdog_ms=WATCHDOG_MS, pilot=cls.pilot,
                             task="hover") as session:
                cls.states = [vehicle_state(k / 100, (0.01 * k, 0.0, -9.81), seq=k)
                              for k in range(150)]
                cls.commands = [session.step(s) for s in cls.states]
            cls.session_id = session.id
        cls.rest = Rest(REST)

    def test_the_session_is_listed_and_shown(self):
        listed = self.rest.sessions(pilot=self.pilot, limit=1)  # pages of one: the cursor
        self.assertEqual(len(self.rest.sessions(limit=1)), len(self.rest.sessions()))
        self.assertEqual([s["id"] for s in listed], [self.session_id])
        shown = self.rest.session(self.session_id)
        self.assertEqual(shown["sample_count"], 150)
        self.assertEqual(shown["labels"]["task"], "hover")
        samples = self.rest.samples(self.session_id)
        answered = [s for s in samples if s["phase"] not in ("PARKING", "PARKED")]
        self.assertEqual([s["seq"] for s in answered], list(range(150)))
        self.assertEqual([s["vehicle"]["specific_force_mps2"][0] for s in answered],
                         [s.specific_force.x for s in self.states])
        # A window of it: the samples from 0.5 s to 1 s.
        window = self.rest.samples(self.session_id, **{"from": 0.5, "to": 1.0})
        self.assertEqual([s["seq"] for s in window], list(range(50, 101)))
        self.assertTrue(self.rest.health()["storage"]["ok"])
        self.assertIn("moog-mb-e", [p["name"] for p in self.rest.presets()])

    def test_an_unknown_session_is_a_problem_that_names_it(self):
        with self.assertRaises(MotionError) as refused:
            self.rest.session("no-such-session")
        self.assertIn("no-such-session", refused.exception.message)

    def test_the_recording_reads_back_as_tables_of_what_was_sent(self):
        with tempfile.TemporaryDirectory() as tmp:
            path = self.rest.download_recording(self.session_id, os.path.join(tmp, "s.mcap"))
            recording = read_recording(path)
        self.assertEqual(len(recording.states), 150)
        self.assertEqual(recording.states["fx"].tolist(),
                         [s.specific_force.x for s in self.states])
        self.assertEqual(recording.states["seq"].tolist(), list(range(150)))
        answered = recording.commands[recording.commands["seq"] < 150]
        self.assertEqual(answered["x"].tolist()[:150], [c.pose.x for c in self.commands])
        self.assertEqual(recording.states[["fx", "fy", "fz"]].to_numpy().shape, (150, 3))
        self.assertTrue(recording.metadata, "the configurations and labels are recorded")


if __name__ == "__main__":
    unittest.main()
