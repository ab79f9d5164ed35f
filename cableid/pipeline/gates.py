"""Gates: thresholds that every run of a batch must meet.

A gate names a metric a step produces (``anchor_std_max``, ``residual_rms``,
``ratio.max_error_last_5s``, ``calibrated.tension_violation`` ...) and a ``min`` and/or ``max``.
Every run also has an implicit gate ``completed``: a run whose step raised fails it. A gate whose
metric a run does not produce is *not applicable* to that run (e.g. a friction gate on a robot
without friction) unless no completed run produces it at all, which is then a failure (almost
always a typo in the metric name).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from cableid.pipeline.results import GateOutcome, RunResult
from cableid.pipeline.spec import GateSpec

COMPLETED = "completed"
"""Name of the implicit gate every run must pass (all its steps ran)."""


def check_value(value: float, lo: float | None, hi: float | None) -> bool:
    """True when ``lo <= value <= hi`` (missing bounds ignored); NaN never passes."""
    if math.isnan(value):
        return False
    if lo is not None and value < lo:
        return False
    return not (hi is not None and value > hi)


def evaluate_gates(
    runs: Sequence[RunResult], gates: Sequence[GateSpec]
) -> tuple[GateOutcome, ...]:
    """Check every gate on every run it applies to.

    Parameters
    ----------
    runs : sequence of RunResult
        The batch, in order.
    gates : sequence of GateSpec

    Returns
    -------
    tuple of GateOutcome
        Per run: the ``completed`` outcome, then one per applicable gate, in gate order.
    """
    produced: dict[str, bool] = {}
    for g in gates:
        produced[g.name] = any(
            g.metric in r.metrics for r in runs if r.ok and g.applies_to(r.input)
        )
    out: list[GateOutcome] = []
    for r in runs:
        if r.ok:
            out.append(GateOutcome(r.name, COMPLETED, "all steps ran", "pass", None,
                                   f"run {r.name}: completed"))
        else:
            out.append(GateOutcome(
                r.name, COMPLETED, "all steps ran", "fail", None,
                f"run {r.name}: failed in step {r.failed_step!r}: {r.error}",
            ))
            continue
        for g in gates:
            if not g.applies_to(r.input):
                continue
            out.append(_check(r.name, r.metrics, g, produced[g.name]))
    return tuple(out)


def _check(run: str, metrics: Mapping[str, float], g: GateSpec, produced: bool) -> GateOutcome:
    cond = g.describe()
    if g.metric not in metrics:
        if produced:
            return GateOutcome(run, g.name, cond, "n/a", None,
                               f"run {run}: gate {g.name!r} not applicable "
                               f"(no metric {g.metric!r})", g.metric)
        return GateOutcome(run, g.name, cond, "fail", None,
                           f"run {run}: gate {g.name!r} failed: no run produces metric "
                           f"{g.metric!r}", g.metric)
    value = float(metrics[g.metric])
    ok = check_value(value, g.min, g.max)
    verdict = "passed" if ok else "failed"
    return GateOutcome(run, g.name, cond, "pass" if ok else "fail", value,
                       f"run {run}: gate {g.name!r} {verdict}: {g.metric} = {value:.6g} "
                       f"(required {cond})", g.metric)


__all__ = ["COMPLETED", "check_value", "evaluate_gates"]
