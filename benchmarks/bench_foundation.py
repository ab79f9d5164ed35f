"""Foundation benchmark: structure matrix and tension distribution over 1 million poses.

Prints the figures and writes them into ``docs/foundation.md`` between the markers
``<!-- bench:start -->`` and ``<!-- bench:end -->``. Run: ``python benchmarks/bench_foundation.py
[--poses N]`` (``make bench`` runs it with the default 1 000 000).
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

from cableid.cli.robot_cmds import workspace_command  # noqa: E402
from cableid.io.robotfile import load_robot  # noqa: E402
from cableid.model.kinematics import structure_matrix  # noqa: E402
from cableid.model.tension import distribute, homogeneous_4cable  # noqa: E402

DOC = REPO / "docs" / "foundation.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def per_call(fn, calls: int) -> float:
    t = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t) / calls


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=1_000_000)
    ap.add_argument("--no-doc", action="store_true", help="print only, do not edit the docs")
    args = ap.parse_args()
    N = args.poses
    rng = np.random.default_rng(0)
    rows: list[tuple[str, str, str]] = []

    cases = [
        ("thesis 4-cable, 0 g, 50-2000 N", load_robot(REPO / "data/robots/thesis4_actual.toml")),
        ("lab 4-cable vertical, 5-300 N",
         load_robot(REPO / "data/robots/lab4_vertical_actual.toml")),
        ("spatial 8-cable, 10-500 N", load_robot(REPO / "data/robots/spatial8_actual.toml")),
    ]
    for label, robot in cases:
        a = robot.anchors
        lo, hi = a.min(axis=0), a.max(axis=0)
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        P = centre + rng.uniform(-0.8, 0.8, (N, robot.dimension)) * half
        t_A = best_of(lambda P=P, a=a: structure_matrix(a, P))
        A = structure_matrix(a, P)
        w = np.broadcast_to(-robot.mass * robot.gravity, (N, robot.dimension))
        if not np.any(w):  # zero gravity: hold a 200 N load in a random direction
            d = rng.normal(size=(N, robot.dimension))
            w = 200.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
        rows.append((label, "structure matrix", f"{t_A:.3f} s ({t_A / N * 1e9:.0f} ns/pose)"))
        for method in ("closed_form", "improved", "qp", "min_norm"):
            t0 = time.perf_counter()
            r = distribute(A, w, robot.tension_min, robot.tension_max, method=method)
            dt = time.perf_counter() - t0
            rows.append((label, f"distribute {method}",
                         f"{dt:.2f} s ({dt / N * 1e6:.2f} us/pose), feasible "
                         f"{100 * r.feasible.mean():.2f} %, max residual of feasible "
                         f"{r.residual[r.feasible].max() if r.feasible.any() else 0:.1e} N, "
                         f"iterations {r.iterations}"))
        # one pose per call, as a 1 kHz controller does
        k = int(np.argmax(r.feasible))
        A1, w1 = np.ascontiguousarray(A[k]), np.ascontiguousarray(w[k])
        tmin, tmax = robot.tension_min, robot.tension_max
        for method in ("closed_form", "improved", "qp"):
            us = per_call(lambda A1=A1, w1=w1, lo=tmin, hi=tmax, m=method: distribute(
                A1, w1, lo, hi, method=m), 3000) * 1e6
            rows.append((label, f"single pose {method}", f"{us:.1f} us/call"))

    robot4 = load_robot(REPO / "data/robots/thesis4_actual.toml")
    P = rng.uniform(-10, 10, (N, 2))
    t_h = best_of(lambda: homogeneous_4cable(robot4.anchors, P, 0.006, 0.006))
    rows.append(("thesis 4-cable", "homogeneous_4cable (eq. 3.9)",
                 f"{t_h:.3f} s ({t_h / N * 1e9:.0f} ns/pose)"))
    for name in ("thesis3_actual", "thesis4_actual"):
        t0 = time.perf_counter()
        text = workspace_command(REPO / f"data/robots/{name}.toml", margin=0.25, resolution=0.25)
        dt = time.perf_counter() - t0
        areas = "; ".join(" ".join(ln.split()[:3]) for ln in text.splitlines()[2:])
        rows.append((name, "workspace 0.25 m grid, +-0.25 m", f"{dt:.1f} s; {areas}"))

    cpu = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    cpu += f", load average {load:.1f} at the end (other work on the box inflates the times)"
    lines = [
        f"Measured by `benchmarks/bench_foundation.py` ({N:,} poses per case; {cpu}; "
        f"Python {platform.python_version()}, numpy {np.__version__}).",
        "",
        "| case | operation | time and result |",
        "|---|---|---|",
        *[f"| {a} | {b} | {c} |" for a, b, c in rows],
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
