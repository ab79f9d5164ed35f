"""Model-layer benchmark: rigid-platform kinematics, pulleys, spools over 1 million poses.

Prints the figures and writes them into ``docs/model.md`` between the markers
``<!-- bench:start -->`` and ``<!-- bench:end -->``. Run: ``python benchmarks/bench_model.py
[--poses N] [--no-doc]`` (``make bench`` runs it with the default 1 000 000).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cableid.io.robotfile import load_robot  # noqa: E402
from cableid.model.cable_model import cable_geometry, encoder_to_length  # noqa: E402
from cableid.model.kinematics import rigid_wrench_matrix, structure_matrix  # noqa: E402
from cableid.model.rotation import (  # noqa: E402
    quat_from_rotvec,
    quat_to_matrix,
    so3_log,
    yaw_to_matrix,
)

DOC = REPO / "docs" / "model.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"
ROBOTS = REPO / "data" / "robots"


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=1_000_000)
    ap.add_argument("--no-doc", action="store_true", help="print only, do not edit the docs")
    args = ap.parse_args()
    N = args.poses
    rng = np.random.default_rng(0)
    rows: list[tuple[str, str, float]] = []

    def add(case: str, op: str, fn) -> None:
        t = best_of(fn)
        rows.append((case, op, t))
        print(f"{case:34s} {op:44s} {t:.3f} s", flush=True)

    point = load_robot(ROBOTS / "spatial8_actual.toml")
    P = rng.uniform(-1.0, 1.0, (N, 3)) + [0.0, 0.0, 1.5]
    add("spatial 8-cable point mass", "structure matrix (reference)",
        lambda: structure_matrix(point.anchors, P))

    rigid = load_robot(ROBOTS / "spatial8_rigid_actual.toml")
    P = rng.uniform(-0.5, 0.5, (N, 3))
    q = quat_from_rotvec(rng.uniform(-0.4, 0.4, (N, 3)))
    add("rotations", "quaternion -> matrix", lambda: quat_to_matrix(q))
    R = quat_to_matrix(q)
    add("rotations", "so3_log (matrix -> rotation vector)", lambda: so3_log(R))
    add("spatial 8-cable rigid", "wrench matrix (6 x 8)",
        lambda: rigid_wrench_matrix(rigid.anchors, rigid.attachments, P, R))
    add("spatial 8-cable rigid", "cable_geometry: lengths + wrench matrix",
        lambda: cable_geometry(rigid, P, R).wrench_matrix)

    planar = load_robot(ROBOTS / "planar4_rigid_actual.toml")
    P2 = rng.uniform(-0.5, 0.5, (N, 2))
    R2 = yaw_to_matrix(rng.uniform(-0.35, 0.35, N))
    add("planar 4-cable rigid", "wrench matrix (3 x 4)",
        lambda: rigid_wrench_matrix(planar.anchors, planar.attachments, P2, R2))

    mast = load_robot(ROBOTS / "spatial4_pulleys_elastic_actual.toml")
    P3 = rng.uniform(-3.0, 3.0, (N, 3)) + [0.0, 0.0, 3.0]
    add("4 cables over pulleys", "cable_geometry (lengths, tangent points)",
        lambda: cable_geometry(mast, P3))
    pos = rng.uniform(8.0, 11.0, (N, 4))
    T = rng.uniform(100.0, 2000.0, (N, 4))
    add("4 elastic cables", "encoder_to_length with tensions",
        lambda: encoder_to_length(mast, pos, T))

    hang = load_robot(ROBOTS / "hangprinter4_actual.toml")
    counts = rng.uniform(-2e5, 2e5, (N, 4))
    add("Hangprinter-like, 4 spools", "encoder_to_length (counts, buildup)",
        lambda: encoder_to_length(hang, counts))

    cpu = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    cpu += f", load average {load:.1f} at the end (other work on the box inflates the times)"
    lines = [
        f"Measured by `benchmarks/bench_model.py` ({N:,} poses per case, best of 3; {cpu}; "
        f"Python {platform.python_version()}, numpy {np.__version__}).",
        "",
        "| case | operation | time |",
        "|---|---|---|",
        *[f"| {a} | {b} | {t:.3f} s ({t / N * 1e9:.0f} ns/pose) |" for a, b, t in rows],
    ]
    table = "\n".join(lines)
    print(table)
    if not args.no_doc and DOC.exists():
        text = DOC.read_text()
        if START in text and END in text:
            head, rest = text.split(START, 1)
            _, tail = rest.split(END, 1)
            DOC.write_text(f"{head}{START}\n{table}\n{END}{tail}")
            print(f"updated {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
