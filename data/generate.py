"""Write the bundled logs ``data/logs/*.mcap`` from the simulator (run: ``make data``).

Each log is a simulated logging run (:func:`cableid.simulation.synthetic.synthetic_run`) of one
of the "actual" robots in ``data/robots/`` — the truth — with sensor noise and camera outliers,
so a calibration from the matching nominal/initial robot file can be checked against known
values:

- ``thesis3_excitation.mcap``: truth ``thesis3_actual``, nominal ``thesis3_initial``; ros2;
  60 s; pose 100 Hz, cables 100 Hz.
- ``thesis4_excitation.mcap``: truth ``thesis4_actual``, nominal ``thesis4_initial``; json;
  40 s; pose 50 Hz, cables 100 Hz.
- ``lab4_vertical_multisine.mcap``: truth ``lab4_vertical_actual``, nominal
  ``lab4_vertical_nominal``; ros2; 60 s; pose 100 Hz, cables 100 Hz.
- ``lab4_vertical_stopgo.mcap``: same robots; json; 40 s; pose 50 Hz, cables 100 Hz.

The lab robot hangs in a vertical plane (gravity) and has stribeck friction on every winch, so
its logs carry load-cell tensions *and* commands (friction is identifiable). Seeds are fixed:
rerunning the script reproduces the same streams, stamps and metadata, and the same values up
to floating-point rounding, which differs between CPUs (BLAS kernels, numpy's SIMD functions),
so the bytes may differ (``tests/test_pipeline_real.py`` checks exactly that). ``--out DIR``
writes elsewhere; ``--check`` only verifies that the committed logs read back with the
expected streams.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROBOTS = HERE / "robots"


@dataclass(frozen=True)
class LogSpec:
    """One bundled log: its truth robot, trajectory, encoding, rates and seed."""

    name: str
    truth: str
    nominal: str
    trajectory: str
    encoding: str
    duration: float = 60.0
    pose_rate: float = 100.0
    cable_rate: float = 200.0
    seed: int = 0


LOGS = (
    LogSpec("thesis3_excitation", "thesis3_actual", "thesis3_initial", "excitation", "ros2",
            duration=60.0, cable_rate=100.0, seed=31),
    LogSpec("thesis4_excitation", "thesis4_actual", "thesis4_initial", "excitation", "json",
            duration=40.0, pose_rate=50.0, cable_rate=100.0, seed=41),
    LogSpec("lab4_vertical_multisine", "lab4_vertical_actual", "lab4_vertical_nominal",
            "multisine", "ros2", duration=60.0, cable_rate=100.0, seed=51),
    LogSpec("lab4_vertical_stopgo", "lab4_vertical_actual", "lab4_vertical_nominal",
            "stopgo", "json", duration=40.0, pose_rate=50.0, cable_rate=100.0, seed=52),
)
"""The bundled logs."""


def generate(out: Path, specs: tuple[LogSpec, ...] = LOGS) -> list[Path]:
    """Simulate and write every log of ``specs`` into ``out``; returns the paths."""
    from cableid.io import write_run
    from cableid.io.robotfile import load_robot
    from cableid.simulation.synthetic import synthetic_run

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for s in specs:
        truth = load_robot(ROBOTS / f"{s.truth}.toml")
        run = synthetic_run(truth, trajectory=s.trajectory, duration=s.duration,  # type: ignore[arg-type]
                            pose_rate=s.pose_rate, cable_rate=s.cable_rate, seed=s.seed)
        path = write_run(out / f"{s.name}.mcap", run, truth, encoding=s.encoding,
                         metadata={"truth": f"data/robots/{s.truth}.toml",
                                   "nominal": f"data/robots/{s.nominal}.toml",
                                   "trajectory": s.trajectory, "seed": s.seed,
                                   "generator": "data/generate.py"})
        paths.append(path)
        print(f"{path.relative_to(out.parent) if out.parent in path.parents else path}: "
              f"{path.stat().st_size / 1e6:.2f} MB, {s.encoding}, {s.duration:g} s")
    return paths


def check(out: Path, specs: tuple[LogSpec, ...] = LOGS) -> int:
    """Read every log back; returns the number of problems found (printed)."""
    from cableid.io import read_run
    from cableid.io.robotfile import load_robot

    problems = 0
    for s in specs:
        path = out / f"{s.name}.mcap"
        try:
            run = read_run(path, load_robot(ROBOTS / f"{s.nominal}.toml"))
        except Exception as err:  # noqa: BLE001 - report every log
            print(f"{path}: {err}")
            problems += 1
            continue
        print(f"{path.name}: {len(run.pose_t)} poses, {len(run.cable_t)} cable samples, "
              f"tension {'yes' if run.tension is not None else 'no'}, "
              f"command {'yes' if run.command is not None else 'no'}")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE / "logs")
    parser.add_argument("--check", action="store_true", help="only read the logs back")
    args = parser.parse_args(argv)
    if args.check:
        return 1 if check(args.out) else 0
    generate(args.out)
    return 1 if check(args.out) else 0


if __name__ == "__main__":
    sys.exit(main())
