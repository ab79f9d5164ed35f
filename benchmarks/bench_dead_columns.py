"""One cable's dead column (issue 15: "a NaN in one column drops that value, not the stream").

The 3-cable thesis robot with friction, a 12-s run simulated with numpy and written by the
``mcap`` / ``mcap_ros2`` writers (``tests/acceptance_helpers.py``, as ``tests/
test_robust_columns.py``), identified intact and with c2's column dead: its effort NaN
throughout (a dead load cell), its velocity NaN throughout, its command NaN after 2 s; and,
without load cells, its velocity NaN with friction from the dynamics. Printed per case: the
largest anchor error [mm], each cable's largest friction error in units of its std (``kept``:
nominal values kept), c2's viscous std, the samples per block, and the notes.

    python benchmarks/bench_dead_columns.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from acceptance_helpers import (  # noqa: E402
    COMMAND,
    STATE,
    joint_msgs,
    pose_msgs,
    robot_toml,
    simulate_run,
    write_mcap,
)
from test_robust_columns import ANCHORS, NOMINAL, TRUTH, _friction_err  # noqa: E402

from cableid.identification import identify  # noqa: E402


def main() -> int:
    t_all = time.perf_counter()
    sim = simulate_run(TRUTH, duration=12.0, center=[0.8, -3.0], amp=[3.5, 3.0],
                       freq=[0.11, 0.083], seed=4, cable_rate=500.0)
    names = TRUTH.names
    dead_t = replace(sim, tension=sim.tension.copy())
    dead_t.tension[:, 1] = np.nan
    dead_v = replace(sim, velocity=sim.velocity.copy())
    dead_v.velocity[:, 1] = np.nan
    dead_c = replace(sim, command=sim.command.copy())
    dead_c.command[sim.cable_t > 2.0, 1] = np.nan
    cases = [("intact", sim, True, "auto"), ("c2 effort dead", dead_t, True, "auto"),
             ("c2 effort dead", dead_t, True, "joint"),
             ("c2 velocity dead", dead_v, True, "auto"),
             ("c2 command 2 s of 12", dead_c, True, "auto"),
             ("no load cells, intact", sim, False, "dynamics"),
             ("no load cells, c2 velocity dead", dead_v, False, "dynamics")]
    with tempfile.TemporaryDirectory() as d:
        robot = Path(d) / "nominal.toml"
        robot.write_text(robot_toml(NOMINAL))
        for k, (label, run, cells, method) in enumerate(cases):
            log = write_mcap(Path(d) / f"{k}.mcap", pose_msgs(run, "cdr")
                             + joint_msgs(run, names, STATE, "cdr", seed=2, with_velocity=True,
                                          with_effort=cells)
                             + joint_msgs(run, names, COMMAND, "cdr", seed=3))
            res = identify(log, robot, method=method)
            t = res.robot.identification
            err = float(np.abs(res.robot.anchors - ANCHORS).max()) * 1000
            fr = []
            for i in range(3):
                z, fitted = _friction_err(res, i)
                fr.append(f"{z:.2f}" if fitted else "kept")
            vstd = res.robot.cables[1].friction.viscous_std
            print(f"{label:32s} {method:8s} anchors {err:5.2f} mm  friction z {' '.join(fr):16s}"
                  f" c2 viscous std {vstd if vstd is None else round(vstd, 4)}  "
                  f"samples {t['samples']}")
            if t.get("note"):
                print(f"    note: {t['note']}")
    print(f"({time.perf_counter() - t_all:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
