"""How long ``make test`` takes on a fresh clone (issue 10: under 5 minutes on an idle 2-core
machine, the numba cache cold).

Each run clones the repository's ``HEAD`` into a temporary directory (so numba's cache, which
lives beside the sources, is empty), times ``make venv`` (environment and install) and then
``make test`` (the warm-up compile in the xdist controller, then the suite on two workers), and
optionally ``make test`` a second time (cache warm). The load average before and after is
printed with each run: a busy machine stretches the wall time, so quote figures from an idle one.

Run: ``python benchmarks/suite_time.py [--runs N] [--warm] [--write]``; ``--write`` puts the
table into ``docs/DESIGN.md`` between the markers. Not part of ``make bench`` (it runs the whole
suite itself, for ten minutes or more).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "DESIGN.md"
START, END = "<!-- suite:start -->", "<!-- suite:end -->"


def _timed(cmd: list[str], cwd: Path) -> tuple[float, int, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    # pytest's summary line ("1100 passed, 2 skipped in ...") or the last line of the output
    lines = (proc.stdout + "\n" + proc.stderr).strip().splitlines()
    summary = [ln for ln in lines if " passed" in ln or " failed" in ln] or lines[-1:] or [""]
    return time.perf_counter() - t0, proc.returncode, summary[-1]


def _cpu() -> str:
    flags = ""
    try:
        text = Path("/proc/cpuinfo").read_text()
        model = next((ln.split(":", 1)[1].strip() for ln in text.splitlines()
                      if ln.startswith("model name")), platform.processor())
        flags = " (AVX-512)" if " avx512f" in text else " (no AVX-512)"
    except OSError:
        model = platform.processor() or platform.machine()
    return f"{model}{flags}, {os.cpu_count()} cores"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1, help="fresh clones to time (default 1)")
    ap.add_argument("--warm", action="store_true", help="also time a second make test")
    ap.add_argument("--write", action="store_true", help="write the table into docs/DESIGN.md")
    args = ap.parse_args()
    rows = []
    ok = True
    for k in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            clone = Path(tmp) / "cableid"
            subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
            load0 = os.getloadavg()[0]
            t_venv, rc, _ = _timed(["make", "venv"], clone)
            if rc:
                print(f"run {k + 1}: make venv failed")
                return 1
            t_cold, rc_cold, tail_cold = _timed(["make", "test"], clone)
            t_warm = _timed(["make", "test"], clone) if args.warm else None
            load1 = os.getloadavg()[0]
        ok &= rc_cold == 0 and (t_warm is None or t_warm[1] == 0)
        row = (f"| {k + 1} | {t_venv:.0f} s | {t_cold / 60:.2f} min | "
               + (f"{t_warm[0] / 60:.2f} min" if t_warm else "-")
               + f" | {t_venv / 60 + t_cold / 60:.2f} min | {load0:.2f} / {load1:.2f} | "
               + f"{tail_cold.strip('= ')} |")
        print(row, flush=True)
        rows.append(row)
    table = "\n".join([
        f"Measured by `python benchmarks/suite_time.py --runs {args.runs}"
        + (" --warm" if args.warm else "") + f"` on {_cpu()}, Python "
        + f"{platform.python_version()}:",
        "",
        "| run | make venv | make test, cache cold | make test, cache warm | venv + cold test "
        "| load average before / after | pytest |",
        "|---|---|---|---|---|---|---|",
        *rows,
    ])
    print(table)
    if args.write:
        text = DOC.read_text()
        if START not in text or END not in text:
            print(f"markers {START} {END} not in {DOC}", file=sys.stderr)
            return 1
        head, rest = text.split(START, 1)
        DOC.write_text(f"{head}{START}\n{table}\n{END}{rest.split(END, 1)[1]}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
