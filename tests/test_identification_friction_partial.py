"""A cable that moves one way only determines that side's friction terms, not the other's."""

from __future__ import annotations

import numpy as np

from cableid.identification.friction import fit_linear_friction
from cableid.model.friction import stribeck_regressor
from cableid.model.robot import StribeckFriction


def test_one_directional_cable_fits_its_side_and_keeps_the_other():
    rng = np.random.default_rng(0)
    N = 4000
    v = np.stack([rng.uniform(-0.3, 0.3, N), rng.uniform(0.003, 0.3, N)], axis=1)  # c2 pays out
    truth = np.array([[-3.0, -5.0, 3.0, 5.0, 20.0], [-2.0, -4.0, 2.5, 6.0, 30.0]])
    phi, valid = stribeck_regressor(v, 0.01, 0.05, 0.002)
    z = np.einsum("nik,ik->ni", phi, truth) + 0.5 * rng.normal(size=(N, 2))
    theta0 = np.tile([-1.0, -1.0, 1.0, 1.0, 5.0], (2, 1))
    fit = fit_linear_friction(z, phi, valid, theta0)
    assert fit.fitted.all()
    np.testing.assert_allclose(fit.theta[0], truth[0], atol=0.6)
    # paying-out side and viscous determined; reeling-in side kept at theta0 with NaN std
    np.testing.assert_allclose(fit.theta[1, 2:], truth[1, 2:], atol=0.6)
    np.testing.assert_array_equal(fit.theta[1, :2], theta0[1, :2])
    assert np.isnan(fit.std[1, :2]).all() and np.isfinite(fit.std[1, 2:]).all()
    nominal = StribeckFriction(-1.0, -1.0, 1.0, 1.0, 5.0, 0.01, 0.05, 0.002)
    fr = nominal.with_theta(fit.theta[1], fit.std[1])
    assert fr.static_neg == -1.0 and fr.static_neg_std is None
    assert fr.viscous == fit.theta[1, 4] and fr.viscous_std == fit.std[1, 4]
