"""Batch throughput: 20 one-minute logs, identify + validate, on each executor.

Prints the wall time of the same batch with the process pool at 1 worker and at all cores,
and with a Dask ``LocalCluster`` of the same size, the speed-ups, and whether the results are
identical (``--json FILE`` also writes the figures). Targets (issue 6):
process pool >= 1.7x one worker on 2 cores; Dask within 20 % of the process pool.

Usage: ``python benchmarks/bench_pipeline.py [--logs 20] [--duration 60] [--keep DIR]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

ROBOTS = (("thesis3_actual", "thesis3_initial", "excitation"),
          ("thesis4_actual", "thesis4_initial", "multisine"),
          ("lab4_vertical_actual", "lab4_vertical_nominal", "multisine"))

PIPELINE = """
name = "bench"
seed = 11
{inputs}
[[steps]]
step = "identify"
[[steps]]
step = "validate"
controller = "pid"
estimator = "none"
duration = {vdur}
[outputs]
plots = {plots}
html = false
robots = true
"""

INPUT = """
[[inputs]]
name = "{name}"
robot = "{repo}/data/robots/{nominal}.toml"
truth = "{repo}/data/robots/{truth}.toml"
logs = ["{logs}/{name}_*.mcap"]
{extra}
"""

LAB_EXTRA = """[inputs.steps.validate]
target = [0.5, -0.4]
gains = { kp = 20.0, kv = 30.0, ki = 1.0 }
compensation = true
friction_estimation = false"""


def make_logs(folder: Path, n_logs: int, duration: float) -> None:
    """Write ``n_logs`` simulated logs, cycling over the three robots and both encodings."""
    from cableid.logs import write_run
    from cableid.robot import load_robot
    from cableid.synthetic import synthetic_run

    for k in range(n_logs):
        truth_name, _, traj = ROBOTS[k % len(ROBOTS)]
        truth = load_robot(REPO / "data" / "robots" / f"{truth_name}.toml")
        run = synthetic_run(truth, trajectory=traj, duration=duration, pose_rate=100.0,
                            cable_rate=200.0, seed=1000 + k)
        short = truth_name.split("_")[0]
        write_run(folder / f"{short}_{k:02d}.mcap", run, truth,
                  encoding="ros2" if k % 2 == 0 else "json")


def write_pipeline(folder: Path, logs: Path, vdur: float, plots: bool) -> Path:
    inputs = "".join(
        INPUT.format(name=truth.split("_")[0], repo=REPO, nominal=nominal, truth=truth,
                     logs=logs, extra=LAB_EXTRA if truth.startswith("lab") else "")
        for truth, nominal, _ in ROBOTS
    )
    path = folder / "bench.toml"
    path.write_text(PIPELINE.format(inputs=inputs, vdur=vdur, plots=str(plots).lower()))
    return path


def code_fingerprint() -> str:
    """Hash of the package sources: the identity check means nothing if the code changed
    between configurations (workers import it afresh)."""
    import hashlib

    h = hashlib.sha256()
    for p in sorted((REPO / "cableid").rglob("*.py")):
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def _spin(n: int) -> float:
    t = time.perf_counter()
    s = 0
    for i in range(n):
        s += i * i
    return time.perf_counter() - t


def machine_parallelism(workers: int) -> float:
    """Speed-up of ``workers`` pure-Python busy loops over one (the cores really free now)."""
    import multiprocessing

    n = 5_000_000
    one = _spin(n)
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        pool.map(_spin, [1000] * workers)   # start the workers first
        t = time.perf_counter()
        pool.map(_spin, [n] * workers)
        many = time.perf_counter() - t
    return workers * one / many


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=20)
    parser.add_argument("--duration", type=float, default=60.0, help="log length [s]")
    parser.add_argument("--validate-duration", type=float, default=40.0)
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--keep", type=Path, default=None, help="keep the logs/outputs here")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()

    from cableid.pipeline import run_pipeline
    from cableid.pipeline.executors import default_workers

    cores = default_workers()
    with tempfile.TemporaryDirectory(prefix="cableid-bench-") as tmp:
        root = args.keep or Path(tmp)
        logs = root / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        t = time.perf_counter()
        make_logs(logs, args.logs, args.duration)
        print(f"generated {args.logs} logs of {args.duration:g} s in "
              f"{time.perf_counter() - t:.1f} s "
              f"({sum(p.stat().st_size for p in logs.glob('*.mcap')) / 1e6:.1f} MB)")
        pipe = write_pipeline(root, logs, args.validate_duration, not args.no_plots)
        free = machine_parallelism(cores)
        print(f"machine: {cores} cores, busy-loop speed-up with {cores} processes "
              f"{free:.2f}x (other load on the machine lowers it)", flush=True)
        configs = [("process", 1), ("process", cores), ("dask", cores)]
        times: dict[str, float] = {}
        metrics: dict[str, list] = {}
        prints = [code_fingerprint()]
        for ex, n in configs:
            key = f"{ex}-{n}"
            t = time.perf_counter()
            batch = run_pipeline(pipe, root / f"out-{key}", executor=ex, workers=n,
                                 progress=False)
            times[key] = time.perf_counter() - t
            metrics[key] = [dict(r.metrics) for r in batch.runs]
            failed = [r.name for r in batch.runs if not r.ok]
            print(f"{key:>10}: {times[key]:7.1f} s, {len(batch.runs)} runs, "
                  f"{len(batch.runs) / times[key] * 60:.1f} runs/min, failed runs: {failed}",
                  flush=True)
            prints.append(code_fingerprint())
    one, pool, dask = times["process-1"], times[f"process-{cores}"], times[f"dask-{cores}"]
    identical = all(m == metrics["process-1"] for m in metrics.values())
    stable = len(set(prints)) == 1
    if not stable:
        print("warning: the cableid sources changed during the benchmark; the identity "
              "check compares different code")
    for key, runs in metrics.items():
        for k, (a, b) in enumerate(zip(metrics["process-1"], runs, strict=True)):
            diff = {m: (a[m], b.get(m)) for m in a if a[m] != b.get(m)}
            if diff:
                print(f"  {key} run {k} differs from process-1: {list(diff.items())[:3]}")
    result = {
        "cores": cores, "logs": args.logs, "log_duration_s": args.duration,
        "validate_duration_s": args.validate_duration, "plots": not args.no_plots,
        "busy_loop_speedup": free, "wall_s": times, "speedup_pool_vs_one_worker": one / pool,
        "dask_vs_pool": dask / pool, "identical_results": identical,
        "code_unchanged": stable,
    }
    print(f"process pool speed-up vs one worker: {one / pool:.2f}x (target >= 1.7x on 2 cores)")
    print(f"dask / process pool wall time: {dask / pool:.2f} (target <= 1.2)")
    print(f"identical metrics on every executor: {identical}")
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    ok = (identical or not stable) and (cores < 2 or one / pool >= 1.7) and dask / pool <= 1.2
    return 0 if ok else 1


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    sys.exit(main())
