"""Friction models of thesis ch. 5 against their equations, and the plant kernel against them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cableid.model.friction import (
    Capstan,
    CoulombViscous,
    Dahl,
    FrictionModelError,
    LuGre,
    coulomb_viscous_force,
    stribeck_force,
    stribeck_plant_force,
)
from cableid.model.robot import StribeckFriction
from cableid.simulation import _kernel as K

STRIBECK = StribeckFriction(static_neg=-3.0, coulomb_neg=-5.0, static_pos=3.0, coulomb_pos=5.0,
                            viscous=20.0, stribeck_velocity_1=0.01, stribeck_velocity_2=0.05,
                            deadband=0.002)


def test_coulomb_viscous_is_eq_5_7_outside_regularisation():
    m = CoulombViscous(coulomb_pos=4.0, coulomb_neg=-6.0, viscous=10.0, v_reg=1e-3)
    v = np.array([-0.5, -0.01, 0.01, 0.5])
    np.testing.assert_allclose(m.force(v), [-6 - 5, -6 - 0.1, 4 + 0.1, 4 + 5])
    # continuous through zero, odd-looking inside the regularisation band
    assert m.force(np.array([0.0]))[0] == 0.0
    np.testing.assert_allclose(m.force(np.array([5e-4])), 0.5 * (4 + 0.01))
    np.testing.assert_allclose(m.force(np.array([-5e-4])), 0.5 * (-6 - 0.01))


def test_coulomb_viscous_signs_are_checked():
    with pytest.raises(FrictionModelError, match="coulomb_neg"):
        CoulombViscous(coulomb_pos=4.0, coulomb_neg=6.0, viscous=1.0)


def test_stribeck_plant_force_equals_contract_model_outside_deadband():
    v = np.linspace(-0.3, 0.3, 601)
    out = np.abs(v) >= STRIBECK.deadband
    np.testing.assert_allclose(stribeck_plant_force(STRIBECK, v)[out],
                               stribeck_force(STRIBECK, v)[out])
    # at 2 psi: static * e^{-0.2} + coulomb (1 - e^{-0.04}) + viscous * v (eq. 5.10)
    f = stribeck_plant_force(STRIBECK, np.array([0.004]))[0]
    assert f == pytest.approx(3 * math.exp(-0.4) + 5 * (1 - math.exp(-0.08)) + 20 * 0.004)
    # inside the deadband: linear through zero, continuous at the edges
    edge = stribeck_force(STRIBECK, np.array([0.002]))[0]
    assert stribeck_plant_force(STRIBECK, np.array([0.001]))[0] == pytest.approx(edge / 2)
    assert stribeck_plant_force(STRIBECK, np.array([0.0]))[0] == 0.0


def test_dahl_with_exponent_one_follows_the_closed_form():
    # i = 1, v > 0 constant: dF/dx = sigma (1 - F/Fc)  ->  F = Fc (1 - exp(-sigma x / Fc))
    m = Dahl(sigma=2000.0, coulomb=5.0, exponent=1.0)
    v, dt = 0.01, 1e-4
    F = 0.0
    for _ in range(2000):  # RK4 over 0.2 s (x = 2 mm)
        k1 = m.rate(F, v)
        k2 = m.rate(F + 0.5 * dt * k1, v)
        k3 = m.rate(F + 0.5 * dt * k2, v)
        k4 = m.rate(F + dt * k3, v)
        F += dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert F == pytest.approx(5.0 * (1 - math.exp(-2000.0 * 0.002 / 5.0)), rel=1e-6)


def test_lugre_steady_state_is_the_stribeck_curve():
    m = LuGre(sigma0=1e4, sigma1=50.0, sigma2=20.0, coulomb=5.0, static=8.0,
              stribeck_velocity=0.01)
    for v in (-0.05, 0.003, 0.02, 0.2):
        g = 5.0 + 3.0 * math.exp(-((v / 0.01) ** 2))
        z_ss = np.sign(v) * g / 1e4          # dz/dt = 0
        dz, F = m.rate_and_force(np.array(z_ss), np.array(v))
        assert abs(float(dz)) < 1e-12
        assert float(F) == pytest.approx(float(m.steady_force(np.array(v))))
        assert float(F) == pytest.approx(np.sign(v) * g + 20.0 * v)


def test_capstan_ratio_is_eq_5_6():
    c = Capstan(mu=0.1, wrap=math.pi / 2)
    np.testing.assert_allclose(c.factor(np.array([0.1, -0.1, 0.0])),
                               [math.exp(0.1 * math.pi / 2), math.exp(-0.1 * math.pi / 2), 1.0])


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.5, 0.5, allow_nan=False))
def test_kernel_static_friction_agrees_with_numpy(v):
    cv = CoulombViscous(coulomb_pos=4.0, coulomb_neg=-6.0, viscous=10.0, v_reg=1e-3)
    fp = np.array([4.0, -6.0, 10.0, 1e-3, 0, 0, 0, 0, 0, 0])
    assert K._static_friction(K.FR_COULOMB_VISCOUS, fp, v) == pytest.approx(
        float(coulomb_viscous_force(np.array(v), 4.0, -6.0, 10.0, 1e-3)), abs=1e-12)
    assert float(cv.force(np.array(v))) == pytest.approx(
        K._static_friction(K.FR_COULOMB_VISCOUS, fp, v), abs=1e-12)
    sp = np.array([*STRIBECK.theta, 0.01, 0.05, 0.002, 0, 0])
    assert K._static_friction(K.FR_STRIBECK, sp, v) == pytest.approx(
        float(stribeck_plant_force(STRIBECK, np.array(v))), abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.3, 0.3, allow_nan=False), st.floats(-1e-3, 1e-3, allow_nan=False))
def test_kernel_dynamic_friction_agrees_with_numpy(v, z):
    lg = LuGre(sigma0=1e4, sigma1=50.0, sigma2=20.0, coulomb=5.0, static=8.0,
               stribeck_velocity=0.01)
    f, dz = K._dyn_friction(K.FR_LUGRE, np.array([1e4, 50.0, 20.0, 5.0, 8.0, 0.01]), v, z)
    dz_np, f_np = lg.rate_and_force(np.array(z), np.array(v))
    assert dz == pytest.approx(float(dz_np), abs=1e-9)
    assert f == pytest.approx(float(f_np), abs=1e-6)
    dahl = Dahl(sigma=2000.0, coulomb=5.0, exponent=1.5)
    F = 5.0 * z * 1e3  # within +-5 N
    f, dF = K._dyn_friction(K.FR_DAHL, np.array([2000.0, 5.0, 1.5]), v, F)
    assert f == F
    assert dF == pytest.approx(float(dahl.rate(np.array(F), np.array(v))), abs=1e-9)
