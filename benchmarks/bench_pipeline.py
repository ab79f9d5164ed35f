"""Batch throughput: 20 one-minute logs, identify + validate, on each executor.

Prints the wall time of the same batch with the process pool at 1 worker and at all cores,
and with a Dask ``LocalCluster`` of the same size, the speed-ups, and whether the results are
identical (``--json FILE`` also writes the figures). Targets (issue 6):
process pool >= 1.7x one worker on 2 cores; Dask within 20 % of the process pool.

Usage: ``python benchmarks/bench_pipeline.py [--quick] [--logs 20] [--duration 60]
[--configs process-1,process-N,dask-N] [--keep DIR] [--json FILE]``

Each configuration also prints where its wall time went, measured directly (meaningful on a
loaded machine, when the wall times are not): the main process's phases, every worker-second
split into tasks, waiting for the first task (start-up, imports), gaps between tasks, the
idle tail at the end and shut-down, and the CPU the workers spent before their first task.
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
    from cableid.io import write_run
    from cableid.io.robotfile import load_robot
    from cableid.simulation.synthetic import synthetic_run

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

    n = 10_000_000
    best = 0.0
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        pool.map(_spin, [1000] * workers)   # start the workers first
        for _ in range(2):                  # the better of two: load comes and goes
            one = _spin(n)
            t = time.perf_counter()
            pool.map(_spin, [n] * workers)
            best = max(best, workers * one / (time.perf_counter() - t))
    return best


def load_text() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min)"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=None, help="number of logs (default 20)")
    parser.add_argument("--duration", type=float, default=None,
                        help="log length [s] (default 60)")
    parser.add_argument("--validate-duration", type=float, default=None,
                        help="closed-loop validation length [s] (default 40)")
    parser.add_argument("--quick", action="store_true",
                        help="8 logs of 20 s, 10 s validation: for iterating on the executors "
                             "(the overhead breakdown is the useful part)")
    parser.add_argument("--configs", default=None,
                        help="comma-separated subset of process-1,process-N,dask-N,serial-1")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--keep", type=Path, default=None,
                        help="keep the logs/outputs here (logs are reused when present)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    quick = (8, 20.0, 10.0) if args.quick else (20, 60.0, 40.0)
    n_logs = args.logs or quick[0]
    duration = args.duration or quick[1]
    vdur = args.validate_duration or quick[2]

    from cableid.pipeline import run_batch
    from cableid.pipeline.executors import default_workers
    from cableid.pipeline.timing import format_timings

    cores = default_workers()
    print(load_text())
    with tempfile.TemporaryDirectory(prefix="cableid-bench-") as tmp:
        root = args.keep or Path(tmp)
        logs = root / f"logs-{n_logs}x{duration:g}s"
        logs.mkdir(parents=True, exist_ok=True)
        t = time.perf_counter()
        if len(list(logs.glob("*.mcap"))) != n_logs:
            make_logs(logs, n_logs, duration)
        print(f"{n_logs} logs of {duration:g} s in {time.perf_counter() - t:.1f} s "
              f"({sum(p.stat().st_size for p in logs.glob('*.mcap')) / 1e6:.1f} MB)")
        pipe = write_pipeline(root, logs, vdur, not args.no_plots)
        free = machine_parallelism(cores)
        print(f"machine: {cores} cores, busy-loop speed-up with {cores} processes "
              f"{free:.2f}x (other load on the machine lowers it); {load_text()}", flush=True)
        configs = [("process", 1), ("process", cores), ("dask", cores)]
        if args.configs:
            wanted = [c.strip().replace("-N", f"-{cores}") for c in args.configs.split(",")]
            configs = [(c.rsplit("-", 1)[0], int(c.rsplit("-", 1)[1])) for c in wanted]
        times: dict[str, float] = {}
        metrics: dict[str, list] = {}
        timings: dict[str, dict[str, float]] = {}
        task_cpu: dict[str, dict[int, float]] = {}
        prints = [code_fingerprint()]
        for ex, n in configs:
            key = f"{ex}-{n}"
            t = time.perf_counter()
            batch = run_batch(pipe, root / f"out-{key}", executor=ex, workers=n)
            times[key] = time.perf_counter() - t
            metrics[key] = [dict(r.metrics) for r in batch.runs]
            timings[key] = dict(batch.timings)
            task_cpu[key] = {r.index: r.timing.cpu for r in batch.runs if r.timing is not None}
            failed = [r.name for r in batch.runs if not r.ok]
            print(f"{key:>10}: {times[key]:7.1f} s, {len(batch.runs)} runs, "
                  f"{len(batch.runs) / times[key] * 60:.1f} runs/min, failed runs: {failed}; "
                  f"{load_text()}", flush=True)
            print(format_timings(batch.timings, key), flush=True)
            prints.append(code_fingerprint())
    ref_key = next(iter(metrics))
    identical = all(m == metrics[ref_key] for m in metrics.values())
    stable = len(set(prints)) == 1
    if not stable:
        print("warning: the cableid sources changed during the benchmark; the identity "
              "check compares different code")
    for key, runs in metrics.items():
        for k, (a, b) in enumerate(zip(metrics[ref_key], runs, strict=True)):
            diff = {m: (a[m], b.get(m)) for m in a if a[m] != b.get(m)}
            if diff:
                print(f"  {key} run {k} differs from {ref_key}: {list(diff.items())[:3]}")
    # the same tasks' wall time on each configuration: runs side by side on the cores slow
    # each other down (shared cache, memory bandwidth, clock), which caps any speed-up
    for key in timings:
        if key != ref_key and timings[key].get("executor.task_wall"):
            a, b = timings[ref_key]["executor.task_wall"], timings[key]["executor.task_wall"]
            print(f"  task wall on {key} vs {ref_key}: {b / a - 1:+.1%} per run"
                  + (f" (ceiling for the speed-up with {int(key.rsplit('-', 1)[1])} "
                     f"workers: {int(key.rsplit('-', 1)[1]) * a / b:.2f}x)"
                     if ref_key.endswith("-1") else ""))
    # the same task's CPU on each configuration: a per-task overhead (Dask's worker threads,
    # BLAS threads, cache contention) shows here, load or not
    for key, cpu in task_cpu.items():
        if key == ref_key:
            continue
        common = sorted(set(cpu) & set(task_cpu[ref_key]))
        if common:
            extra = sum(cpu[i] - task_cpu[ref_key][i] for i in common) / len(common)
            print(f"  task CPU on {key} vs {ref_key}: {extra:+.3f} s per run "
                  f"({extra / (sum(task_cpu[ref_key][i] for i in common) / len(common)):+.1%})")
    result = {
        "cores": cores, "logs": n_logs, "log_duration_s": duration,
        "validate_duration_s": vdur, "plots": not args.no_plots,
        "busy_loop_speedup": free, "load_average_end": os.getloadavg()[0], "wall_s": times,
        "identical_results": identical, "code_unchanged": stable, "timings": timings,
    }
    ok = identical or not stable
    one, pool, dask = (times.get("process-1"), times.get(f"process-{cores}"),
                       times.get(f"dask-{cores}"))
    if one and pool:
        result["speedup_pool_vs_one_worker"] = one / pool
        print(f"process pool speed-up vs one worker: {one / pool:.2f}x "
              f"(target >= 1.7x on 2 cores; aim 1.8x)")
        ok = ok and (cores < 2 or one / pool >= 1.7)
    if pool and dask:
        result["dask_vs_pool"] = dask / pool
        print(f"dask / process pool wall time: {dask / pool:.2f} (target <= 1.2; aim 1.1)")
        ok = ok and dask / pool <= 1.2
    print(f"identical metrics on every executor: {identical}")
    print(f"busy-loop speed-up {free:.2f}x, {load_text()}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    sys.exit(main())
