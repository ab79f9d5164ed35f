"""Shared fixtures: thesis robots and a runner for the real CLI as a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cableid.model.robot import Cable, Robot

REPO = Path(__file__).resolve().parents[1]

THESIS_3_ACTUAL = [[-15.0, -14.0], [17.0, -13.0], [0.5, 14.0]]
THESIS_3_INITIAL = [[-14.25, -13.75], [16.5, -12.75], [0.75, 14.25]]
THESIS_4_ACTUAL = [[-15.0, -14.0], [17.0, -13.0], [12.0, 14.0], [-13.0, 16.0]]
THESIS_4_INITIAL = [[-15.25, -13.25], [16.5, -13.75], [12.5, 14.25], [-13.5, 15.75]]


def make_robot(
    anchors, *, mass=50.0, gravity=None, tmin=200.0, tmax=2000.0, offsets=None, name="test"
) -> Robot:
    """A robot with the given anchors (n, d), cables c1..cn."""
    anchors = np.asarray(anchors, dtype=float)
    n, d = anchors.shape
    g = np.zeros(d) if gravity is None else np.asarray(gravity, dtype=float)
    off = np.zeros(n) if offsets is None else np.asarray(offsets, dtype=float)
    cables = tuple(
        Cable(name=f"c{i + 1}", anchor=anchors[i], length_offset=float(off[i]),
              tension_min=tmin, tension_max=tmax)
        for i in range(n)
    )
    return Robot(name=name, dimension=d, mass=mass, gravity=g, cables=cables)


@pytest.fixture
def robot3() -> Robot:
    """Thesis 3-cable robot, actual anchors (Table 3.2 / 4.1)."""
    return make_robot(THESIS_3_ACTUAL, name="thesis-3cable")


@pytest.fixture
def robot4() -> Robot:
    """Thesis 4-cable robot, actual anchors (Table 3.3 / 4.3), bounds 50-2000 N."""
    return make_robot(THESIS_4_ACTUAL, tmin=50.0, name="thesis-4cable")


def run_cli(*args: str | os.PathLike[str], cwd: Path | None = None, timeout: float = 300):
    """Run ``python -m cableid ARGS`` as a subprocess; returns CompletedProcess (text)."""
    env = dict(os.environ)
    env.pop("CABLEID_DEBUG", None)
    return subprocess.run(
        [sys.executable, "-m", "cableid", *map(str, args)],
        capture_output=True, text=True, cwd=cwd or REPO, env=env, timeout=timeout,
    )


def assert_clean_error(proc, *needles: str) -> None:
    """A bad-input exit: non-zero status, one line on stderr, no traceback, naming the problem."""
    assert proc.returncode != 0, proc
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle.lower() in lines[0].lower(), (needle, lines[0])


@pytest.fixture
def cli():
    return run_cli


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist, give each worker one BLAS thread and compile the numba kernels once
    in the controller before the workers start (``tests/numba_warmup.py``, two groups side by
    side): on a fresh clone the workers and the CLI subprocesses they start would otherwise
    each compile the same kernels (a minute of CPU each) at the same time. With numba's cache
    warm this costs a cache load (~2 s)."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    import time

    # one BLAS thread per worker (and per CLI subprocess): two workers on two cores, each with
    # OpenBLAS's default of a thread per core, spend much of their CPU spinning against each
    # other (measured: the suite took 3.3-4.0 min with the cache warm, 2.2 min with this)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")

    t0 = time.perf_counter()
    script = Path(__file__).with_name("numba_warmup.py")
    sys.stderr.write("tests: compiling the numba kernels once for the workers "
                     "(first run after a clone: about a minute; later a cache load)...\n")
    sys.stderr.flush()
    procs = [subprocess.Popen([sys.executable, str(script), group], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True, cwd=REPO)
             for group in ("loops", "many")]
    for group, proc in zip(("loops", "many"), procs, strict=True):
        _, err = proc.communicate()
        if proc.returncode != 0:  # the tests then compile what they need themselves
            sys.stderr.write(f"tests: warm-up {group} failed:\n{err}\n")
    sys.stderr.write(f"tests: kernels ready in {time.perf_counter() - t0:.0f} s\n")
    sys.stderr.flush()
