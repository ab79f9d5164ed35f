"""The main job: ``python -m cableid.demo PIPELINE --out out`` (what ``make demo`` runs).

``make demo`` passes ``pipelines/default.toml`` of the repository: calibration of the bundled
logs in ``data/logs/`` and closed-loop validation of each calibration. The demo runs it, prints
a summary table and where the report is (``out/demo/report.md``, ``report.html``,
``batch.json``, plots under ``out/demo/``).

The exit status is 0 when the report was written, even if a gate failed (the report and the
console say which); it is non-zero only when the demo could not run at all. Use
``cableid batch`` for a run that must fail on a gate.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cableid.pipeline.results import BatchResult

SUMMARY = (
    ("anchor err nominal [m]", "anchor_error_nominal"),
    ("calibrated [m]", "anchor_error_calibrated"),
    ("anchor std [m]", "anchor_std_max"),
    ("e_l nominal [m]", "nominal.max_error_last_5s"),
    ("e_l calibrated [m]", "calibrated.max_error_last_5s"),
)
"""Columns of the console summary: (title, metric)."""


def summary_table(batch: BatchResult) -> str:
    """A short aligned text table of the batch (one line per run) for the console."""
    runs = batch.runs
    failed = {g.run for g in batch.failures}
    header = ["run", *[t for t, _ in SUMMARY], "gates"]
    rows = [[r.name, *[f"{r.metrics[m]:.3g}" if m in r.metrics else "-" for _, m in SUMMARY],
             ("FAIL" if r.name in failed else "pass") if r.ok else "ERROR"] for r in runs]
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows, strict=True)]
    lines = ["  ".join(str(c).rjust(w) if k else str(c).ljust(w)
                       for k, (c, w) in enumerate(zip(row, widths, strict=True)))
             for row in [header, *rows]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the demo pipeline; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m cableid.demo",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("pipeline", type=Path,
                        help="pipeline file (make demo: pipelines/default.toml)")
    parser.add_argument("--out", type=Path, default=Path("out"),
                        help="output directory (the report goes to OUT/demo/)")
    parser.add_argument("--executor", default="process", help="process, dask or serial")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    from cableid.errors import CableidError
    from cableid.pipeline import load_pipeline, run_batch

    out = args.out / "demo"
    try:
        spec = load_pipeline(args.pipeline)
        batch = run_batch(spec, out, executor=args.executor, workers=args.workers,
                          progress=not args.quiet)
    except CableidError as err:
        sys.stderr.write(f"cableid.demo: error: {err}\n")
        return 2
    print(summary_table(batch))
    n_ok = sum(1 for r in batch.runs if r.ok)
    print(f"{len(batch.runs)} runs ({n_ok} completed), "
          f"{'all gates passed' if batch.passed else f'{len(batch.failures)} gate failures'}, "
          f"{batch.elapsed:.1f} s")
    for g in batch.failures:
        print(f"  gate failed: {g.message}")
    print(f"report: {batch.reports['markdown']}")
    if "html" in batch.reports:
        print(f"        {batch.reports['html']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
