"""Writes the held-out maneuvers of this directory: JSBSim's 737 flown offline by the feedback
laws of the Python client's JSBSim bridge (``motion_client.jsbsim_bridge``: ``takeoff``,
``turn``, ``landing``), which none of the bundled maneuvers (``client/maneuvers/*.csv``) were made
with, at 200 Hz, in the bundled maneuvers' columns, time from 0.

    pip install "./client/python[jsbsim]"
    python3 client/maneuvers/held-out/make_held_out.py client/maneuvers/held-out

They are for judging a tuned washout on motion it was not tuned on (docs/src/tuning.md)."""
import os
import sys
import tempfile

from motion_client.jsbsim_bridge import MANEUVERS, Aircraft
from motion_client.states import MANEUVER_COLUMNS, maneuver_row

RATE_HZ = 200.0
SECONDS = {"takeoff": 40.0, "turn": 30.0, "landing": 30.0}


def fly(name: str, out_dir: str) -> str:
    with tempfile.TemporaryDirectory() as workdir:
        plane = Aircraft("737", RATE_HZ, workdir)
        control = MANEUVERS[name](plane)
        path = os.path.join(out_dir, f"jsbsim_737_{name}.csv")
        with open(path, "w") as out:
            out.write(",".join(MANEUVER_COLUMNS) + "\n")
            t0 = None
            for seq in range(round(SECONDS[name] * RATE_HZ)):
                control(plane["simulation/sim-time-sec"])
                state = plane.state(seq)
                t0 = state.time_s if t0 is None else t0
                state.time_s -= t0
                out.write(maneuver_row(state))
                plane.step()
    return path


if __name__ == "__main__":
    out_dir = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))
    for name in SECONDS:
        print(fly(name, out_dir))
