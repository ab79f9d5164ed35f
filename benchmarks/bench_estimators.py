"""Throughput of the recursive estimators' batch paths (samples/s), 1 million samples.

Regressor p = 3 (a 3-cable robot's anchor weights), two output columns (x, y anchors).
Prints one line per estimator and configuration; figures go in docs/estimators.md.
"""

from __future__ import annotations

import time

import numpy as np

from cableid.estimators import RLS, ContinuousRLS, KalmanRW, NormalisedGradient


def rate(est, Phi, Z, **kw) -> float:
    est.reset(np.zeros((Phi.shape[1], Z.shape[1])))
    t = time.perf_counter()
    est.fit(Phi, Z, **kw)
    return Phi.shape[0] / (time.perf_counter() - t)


def main() -> None:
    rng = np.random.default_rng(0)
    N = 1_000_000
    Phi = rng.random(size=(N, 3))
    Z = rng.normal(size=(N, 2))
    cases = [
        ("RLS(forgetting=0.999)", RLS(forgetting=0.999), {}),
        ("RLS(forgetting=0.999), history every 10", RLS(forgetting=0.999), {"every": 10}),
        ("ContinuousRLS(beta=1)", ContinuousRLS(beta=1.0, dt=1e-3), {}),
        ("NormalisedGradient(gamma=6)", NormalisedGradient(gamma=6.0, dt=1e-3), {}),
        ("NormalisedGradient, history every 10", NormalisedGradient(gamma=6.0, dt=1e-3),
         {"every": 10}),
        ("KalmanRW(block=100)", KalmanRW(q=1e-9, r=1.0, block=100), {}),
    ]
    for name, est, kw in cases:
        print(f"{name:45s} {rate(est, Phi, Z, **kw) / 1e6:6.2f} M samples/s")
    n_loop = 20_000
    for name, est in (("RLS.update loop", RLS()), ("KalmanRW.update loop (filterpy)", KalmanRW())):
        est.reset(np.zeros((3, 2)))
        t = time.perf_counter()
        for k in range(n_loop):
            est.update(Phi[k], Z[k])
        dt = (time.perf_counter() - t) / n_loop
        print(f"{name:45s} {dt * 1e6:6.1f} us/sample")


if __name__ == "__main__":
    main()
