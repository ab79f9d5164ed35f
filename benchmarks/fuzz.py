"""The long fuzzing campaign of issue 15 (``make fuzz``).

In-process: ``--mutants`` seeded mutants (tests/fuzzing.py) over the bundled logs and small
logs in both encodings and four layouts, robot files, topic maps and special paths, in worker
processes under an address-space limit (``--memory`` GiB) with a per-mutant alarm
(``--timeout`` s). Counted: crashes (an exception other than cableid's own), hangs (the alarm,
or a worker that had to be killed), memory blow-ups (MemoryError under the limit).

Through the CLI: ``--cli`` of the mutants run as ``cableid identify`` (or ``cableid log info``)
subprocesses, under the same limits. Counted: ``internal error`` exits (status 3), other
abnormal exits (a signal), hangs (the timeout), error exits that print more than one line,
and error exits that left an output file or a temporary behind.

    python benchmarks/fuzz.py [--mutants 3200] [--cli 120] [--seed 0] [--jobs 2]

Prints a summary and writes it as JSON to ``--json`` (default out/fuzz.json).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

import fuzzing  # noqa: E402


def _limits(memory_gib: float):
    def pre() -> None:
        cap = int(memory_gib * (1 << 30))
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    return pre


def in_process(args, work: Path) -> dict:
    """Slices of mutants, each in a worker under the memory limit."""
    slices = [(s, min(args.slice, args.seed + args.mutants - s))
              for s in range(args.seed, args.seed + args.mutants, args.slice)]

    def one(sl: tuple[int, int]) -> dict:
        start, count = sl
        d = work / f"slice{start}"
        cmd = [sys.executable, str(REPO / "tests" / "fuzzing.py"), str(d), "--seed", str(start),
               "--count", str(count), "--timeout", str(args.timeout), "--memory",
               str(args.memory)]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO,
                                  timeout=args.timeout * count + 600)
        except subprocess.TimeoutExpired:
            return {"mutants": count, "hangs": 1, "worker_died": f"slice {start}: killed"}
        if proc.returncode != 0 or not proc.stdout.strip():
            return {"mutants": count, "worker_died": f"slice {start}: exit {proc.returncode}: "
                    f"{proc.stderr[-500:]}"}
        return json.loads(proc.stdout.strip().splitlines()[-1])

    with ThreadPoolExecutor(args.jobs) as pool:
        parts = list(pool.map(one, slices))
    total: dict = {"mutants": 0, "ok": 0, "clean_errors": 0, "crashes": 0, "hangs": 0,
                   "blowups": 0, "seconds": 0.0, "by_mutator": Counter(), "errors": Counter(),
                   "findings": [], "workers_died": []}
    for p in parts:
        for k in ("mutants", "ok", "clean_errors", "crashes", "hangs", "blowups", "seconds"):
            total[k] += p.get(k, 0)
        total["by_mutator"].update(p.get("by_mutator", {}))
        total["errors"].update(p.get("errors", {}))
        total["findings"] += p.get("findings", [])
        if "worker_died" in p:
            total["workers_died"].append(p["worker_died"])
    total["by_mutator"] = dict(total["by_mutator"])
    total["errors"] = dict(total["errors"])
    return total


def _cli_case(corpus, seed: int, work: Path) -> tuple[list[str], Path, fuzzing.Mutant]:
    m = fuzzing.make_mutant(corpus, seed, work)
    out = work / f"cal{seed}" / "out.toml"
    out.parent.mkdir(parents=True, exist_ok=True)
    log, robot, topics = corpus.logs[m.base], m.robot, None
    if m.kind == "log":
        log = m.path
    elif m.kind == "robot":
        robot = m.path
    elif m.kind == "topics":
        topics = m.path
    else:
        log, robot, topics = {"log": (m.path, robot, None), "robot": (log, m.path, None),
                              "topics": (log, robot, m.path)}[m.role]
    if seed % 4 == 0:
        cmd = ["log", "info", str(log), "--robot", str(robot)]
    else:
        cmd = ["identify", str(log), "--robot", str(robot), "--output", str(out), "-q"]
    if topics is not None:
        cmd += ["--topics", str(topics)]
    return cmd, out, m


def through_cli(args, work: Path, corpus) -> dict:
    seeds = list(range(args.seed + 10**6, args.seed + 10**6 + args.cli))
    work.mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k != "CABLEID_DEBUG"}

    def one(seed: int) -> dict:
        cmd, out, m = _cli_case(corpus, seed, work)
        t = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, "-m", "cableid", *cmd], capture_output=True,
                                  text=True, cwd=REPO, env=env, timeout=args.cli_timeout,
                                  preexec_fn=_limits(args.memory))
        except subprocess.TimeoutExpired:
            return {"seed": seed, "outcome": "hang", "mutator": m.mutator, "cmd": cmd[0]}
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        r = {"seed": seed, "mutator": m.mutator, "kind": m.kind, "cmd": cmd[0],
             "rc": proc.returncode, "seconds": round(time.perf_counter() - t, 1)}
        left = [str(p) for p in out.parent.glob(".*.part")]
        if proc.returncode == 0:
            r["outcome"] = "ok"
        elif proc.returncode == 3 or "internal error" in proc.stderr:
            r["outcome"], r["stderr"] = "internal_error", proc.stderr[-400:]
        elif proc.returncode < 0 or proc.returncode not in (1, 2):
            r["outcome"], r["stderr"] = "crash", proc.stderr[-400:]
        elif not lines or not lines[-1].startswith("cableid: error:") or "Traceback" in \
                proc.stderr:
            r["outcome"], r["stderr"] = "unclean_error", proc.stderr[-400:]
        else:
            r["outcome"] = "clean_error"
            if len(lines) > 1:
                r["noisy"] = len(lines)
            if out.exists() or left:
                r["outcome"], r["left"] = "wrote_on_failure", left + [str(out)]
        return r

    with ThreadPoolExecutor(args.jobs) as pool:
        runs = list(pool.map(one, seeds))
    counts = Counter(r["outcome"] for r in runs)
    return {"runs": len(runs), "outcomes": dict(counts),
            "noisy_errors": sum(1 for r in runs if r.get("noisy")),
            "bad": [r for r in runs if r["outcome"] not in ("ok", "clean_error")][:30]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mutants", type=int, default=3200)
    ap.add_argument("--cli", type=int, default=120)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--slice", type=int, default=400)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--cli-timeout", type=float, default=300.0)
    ap.add_argument("--memory", type=float, default=3.0)
    ap.add_argument("--json", type=Path, default=REPO / "out" / "fuzz.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="cableid-fuzz-") as d:
        work = Path(d)
        res: dict = {"seed": args.seed, "command": " ".join(sys.argv)}
        if args.mutants:
            res["in_process"] = in_process(args, work)
        if args.cli:
            corpus = fuzzing.Corpus.build(work / "cli_corpus")
            res["cli"] = through_cli(args, work / "cli", corpus)
    res["seconds"] = round(time.perf_counter() - t0, 1)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(res, indent=1, default=str) + "\n")
    ip = res.get("in_process", {})
    cli = res.get("cli", {})
    print(f"in-process: {ip.get('mutants', 0)} mutants: {ip.get('ok', 0)} read, "
          f"{ip.get('clean_errors', 0)} clean errors, {ip.get('crashes', 0)} crashes, "
          f"{ip.get('hangs', 0)} hangs, {ip.get('blowups', 0)} blow-ups, "
          f"{len(ip.get('workers_died', []))} workers died")
    if cli:
        print(f"CLI: {cli['runs']} runs: {cli['outcomes']}; noisy error exits "
              f"{cli['noisy_errors']}")
    for f in ip.get("findings", [])[:20]:
        print("  ", f)
    for r in cli.get("bad", [])[:20]:
        print("  ", r)
    print(f"({res['seconds']} s; details in {args.json})")
    bad = (ip.get("crashes", 0) + ip.get("hangs", 0) + ip.get("blowups", 0)
           + len(ip.get("workers_died", []))
           + sum(v for k, v in cli.get("outcomes", {}).items()
                 if k not in ("ok", "clean_error")))
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
