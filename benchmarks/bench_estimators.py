"""Throughput of the recursive estimators' batch paths (samples/s), 1 million samples.

Three regressor sizes: p = 3 with two output columns (a 3-cable robot's anchor weights, x and y
anchors), p = 5 with one output (the squared kinematic model of one cable in 3-D), p = 12 with
two outputs (force balance of a 12-cable planar robot). Full history unless noted. Best of
``--repeat`` (default 3) runs, with the 1-minute load average printed alongside, since wall
times on a shared machine vary; samples per CPU second of the fitting thread are printed too
(steadier under load). Figures go in docs/estimators.md.

``--numpy`` times the numpy fallback paths (used when numba is unavailable) instead of the
compiled ones.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from cableid.estimators import RLS, ContinuousRLS, KalmanRW, NormalisedGradient, set_engine


def rate(est, Phi, Z, repeat: int, **kw) -> tuple[float, float]:
    """Best samples/s of ``repeat`` fits from a fresh ``reset``: by wall time, by CPU time."""
    wall = cpu = float("inf")
    for _ in range(repeat):
        est.reset(np.zeros((Phi.shape[1], Z.shape[1])))
        t, c = time.perf_counter(), time.thread_time()
        est.fit(Phi, Z, **kw)
        wall = min(wall, time.perf_counter() - t)
        cpu = min(cpu, time.thread_time() - c)
        est.history_ = None  # free the history before the next run
    return Phi.shape[0] / wall, Phi.shape[0] / cpu


def cases(numpy: bool):
    out = [
        ("RLS(forgetting=0.999)", lambda: RLS(forgetting=0.999), {}),
        ("RLS(forgetting=0.999), history every 10", lambda: RLS(forgetting=0.999),
         {"every": 10}),
        ("RLS(normalise=1)", lambda: RLS(normalise=1.0), {}),
        ("ContinuousRLS(beta=1)", lambda: ContinuousRLS(beta=1.0, dt=1e-3), {}),
        ("NormalisedGradient(gamma=6)", lambda: NormalisedGradient(gamma=6.0, dt=1e-3), {}),
        ("NormalisedGradient, history every 10",
         lambda: NormalisedGradient(gamma=6.0, dt=1e-3), {"every": 10}),
        ("KalmanRW(block=100)", lambda: KalmanRW(q=1e-9, r=1.0, block=100), {}),
    ]
    if not numpy:  # block = 1 without numba loops filterpy per sample (see the loop figures)
        out.insert(-1, ("KalmanRW(block=1)", lambda: KalmanRW(q=1e-9, r=1.0), {}))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--numpy", action="store_true", help="time the numpy fallback paths")
    args = ap.parse_args()
    set_engine("numpy" if args.numpy else "compiled")
    rng = np.random.default_rng(0)
    N = args.samples
    print(f"{'numpy fallback' if args.numpy else 'compiled'} paths, {N} samples, "
          f"best of {args.repeat}; load average {os.getloadavg()[0]:.2f} at start")
    t = time.perf_counter()
    for _, make, kw in cases(args.numpy):  # compile (or load the numba cache) first
        make().reset(np.zeros((3, 2))).fit(np.ones((20, 3)), np.ones((20, 2)), **kw)
    print(f"{'first calls (imports, numba compile or cache)':45s} {time.perf_counter() - t:6.2f} s")
    for p, m in ((3, 2), (5, 1), (12, 2)):
        Phi = rng.random(size=(N, p))
        Z = rng.normal(size=(N, m))
        print(f"-- p = {p}, m = {m}")
        for name, make, kw in cases(args.numpy):
            wall, cpu = rate(make(), Phi, Z, args.repeat, **kw)
            print(f"{name:45s} {wall / 1e6:6.2f} M samples/s  (per CPU second {cpu / 1e6:6.2f} M; "
                  f"load {os.getloadavg()[0]:.2f})", flush=True)
    n_loop = 20_000
    Phi = rng.random(size=(n_loop, 3))
    Z = rng.normal(size=(n_loop, 2))
    for name, est in (("RLS.update loop", RLS()), ("KalmanRW.update loop (filterpy)", KalmanRW())):
        est.reset(np.zeros((3, 2)))
        t = time.perf_counter()
        for k in range(n_loop):
            est.update(Phi[k], Z[k])
        dt = (time.perf_counter() - t) / n_loop
        print(f"{name:45s} {dt * 1e6:6.1f} us/sample (p = 3)")
    print(f"load average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
