"""Recursive identification runs (``fit_recursive``) on the compiled and numpy batch paths."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import THESIS_4_ACTUAL, THESIS_4_INITIAL, make_robot

from cableid.estimators import use_engine
from cableid.identification.data import align
from cableid.identification.plan import plan_for
from cableid.identification.recursive import fit_recursive
from cableid.simulation.synthetic import synthetic_run


@pytest.fixture(scope="module")
def robot4_module():
    """The thesis 4-cable robot (as ``conftest.robot4``), once for the module."""
    return make_robot(THESIS_4_ACTUAL, tmin=50.0, name="thesis-4cable")


@pytest.fixture(scope="module")
def aligned(robot4_module):
    truth = robot4_module.with_length_offsets(np.array([0.3, -0.2, 0.5, 0.1]))
    return align(synthetic_run(truth, duration=20.0, seed=5, cable_rate=200.0))


@pytest.mark.parametrize("model", ["lengths", "forces"])
@pytest.mark.parametrize("method", ["rls", "gradient", "kalman"])
def test_fit_recursive_same_on_compiled_and_numpy_paths(aligned, robot4_module, method, model):
    data = aligned if model == "lengths" else dataclasses.replace(aligned, encoder=None)
    nominal = robot4_module.with_anchors(np.array(THESIS_4_INITIAL))
    fits = {}
    for engine in ("compiled", "numpy"):
        with use_engine(engine):
            fits[engine] = fit_recursive(plan_for(method, data, nominal), data, nominal)
    a, b = fits["compiled"], fits["numpy"]
    assert a.layout == b.layout
    # metres: the first stretches (little motion, P0 = 1e6) are ill-conditioned (offsets vs
    # anchors) and the later rows are linearised at their estimates, so the two paths'
    # different arithmetic agrees to ~1e-6 m (a thousandth of the std) rather than to rounding
    np.testing.assert_allclose(a.theta, b.theta, rtol=1e-7, atol=5e-6)
    np.testing.assert_allclose(a.cov, b.cov, rtol=1e-4, atol=1e-15)  # includes the GN step
    # the estimates of the first 5 s (little motion yet, P0 = 1e6, short stretches) are
    # ill-conditioned: 1e-4 m against stds of mm
    np.testing.assert_allclose(a.history.theta[50:], b.history.theta[50:], rtol=1e-6, atol=3e-4)
    if model == "lengths" and method != "gradient":  # the gradient law converges slowly
        truth = robot4_module.anchors.ravel()
        assert np.abs(a.theta[: truth.size] - truth).max() < 0.02
