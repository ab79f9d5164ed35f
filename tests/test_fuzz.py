"""A brief seeded fuzzing run (tests/fuzzing.py) inside the test suite: over logs in both
encodings and four layouts, robot files, topic maps and special paths, only cableid's own
errors escape, within bounded time and memory (the long campaign: benchmarks/fuzz.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_brief_fuzz_run_only_cableid_errors_escape(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(REPO / "tests" / "fuzzing.py"), str(tmp_path), "--seed", "0",
         "--count", "60", "--small", "--timeout", "10", "--memory", "3",
         "--bomb-mib", "64"],
        cwd=REPO, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["mutants"] == 60, s  # a fixed count, not a time budget: the same on any load
    assert (s["crashes"], s["hangs"], s["blowups"]) == (0, 0, 0), s["findings"]
    assert s["ok"] > 0 and s["clean_errors"] > 0  # both outcomes were reached
    assert not list(tmp_path.rglob("*.part"))  # nothing half-written left
