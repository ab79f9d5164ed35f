"""The step registry: which function a step name of a pipeline file runs.

:data:`STEPS` is the table of built-in steps (:mod:`cableid.pipeline.steps`); any other step is
named ``"package.module:function"`` and imported on first use. A step is a function
``step(ctx, **params) -> None`` taking a :class:`~cableid.pipeline.context.RunContext`. Steps
run inside worker processes (possibly on other machines under Dask), so they must be
importable, not defined in ``__main__``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from types import MappingProxyType

from cableid.errors import PipelineError
from cableid.pipeline.steps import identify_step, simulate_step, validate_step

StepFunction = Callable[..., None]
"""``step(ctx: RunContext, **params) -> None``."""

STEPS: Mapping[str, StepFunction] = MappingProxyType({
    "simulate": simulate_step,
    "identify": identify_step,
    "validate": validate_step,
})
"""Built-in steps by name (read-only)."""

SCIENCE_MODULES = ("cableid.io", "cableid.identification", "cableid.simulation",
                   "cableid.simulation.synthetic", "cableid.simulation.validate",
                   "cableid.model.workspace")
"""What the built-in steps import when they first run."""


def resolve_step(name: str) -> StepFunction:
    """The function of a step name (built-in or ``"package.module:function"``).

    Raises
    ------
    PipelineError
        If the name is unknown or the function cannot be imported.
    """
    if name in STEPS:
        return STEPS[name]
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            fn = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as err:
            raise PipelineError(f"step {name!r} cannot be imported ({err})") from None
        if not callable(fn):
            raise PipelineError(f"step {name!r} is not a function")
        return fn
    raise PipelineError(
        f"unknown step {name!r} (expected one of {sorted(STEPS)} or 'module:function')"
    )


def worker_modules(steps: Sequence[str], plots: bool) -> tuple[str, ...]:
    """Modules a worker imports when it starts, before its first run of these steps.

    The built-in steps need the log reader, identification, simulator and workspace modules,
    plots need matplotlib, and a ``"package.module:function"`` step its module.
    """
    mods = ["cableid.pipeline.worker"]
    if any(s in STEPS for s in steps):
        mods += SCIENCE_MODULES
    mods += [s.partition(":")[0] for s in steps if ":" in s]
    if plots:
        mods.append("matplotlib.pyplot")
    return tuple(dict.fromkeys(mods))


__all__ = ["SCIENCE_MODULES", "STEPS", "StepFunction", "resolve_step", "worker_modules"]
