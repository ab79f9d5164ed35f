"""Compiled closed-loop kernel of a rigid platform: Newton-Euler plant, PID on SO(3).

Private module (the point-mass kernel is :mod:`cableid.simulation._kernel`; its friction and
trajectory functions are reused here). Everything assumes valid, already-checked input (the
public :func:`cableid.simulation.simulate` checks it). A separate module so that the
point-mass kernel's numba cache stays valid when this one changes.

The plant is always integrated in 3-D: a planar rigid platform (x, y, yaw) is a spatial one
whose anchors, attachments, pulley axes and gravity lie in the plane z = 0, with inertia
``diag(1, 1, I_zz)`` and a rotation about z only; its forces then have no z component and its
moments no x, y component, so the motion stays planar exactly (the controller distributes the
planar wrench rows ``F_x, F_y, M_z`` only).

Augmented state ``X`` (``n`` cables), defined once by :func:`rigid_state_offsets`::

    p (3) | v (3) | q (4, [x, y, z, w], platform -> world) | omega (3, world frame) |
    integral of the position error (3) | integral of the orientation error (3) |
    dynamic-friction states (n) | anchor estimates (3 n, cable-major) | anchor covariance (n n)

The quaternion is integrated as ``q_dot = 1/2 [omega; 0] (x) q`` and renormalised after every
RK4 step (it stays on SO(3) to round-off). Algebraic signals ``alg``, :func:`rigid_alg_offsets`::

    command (n) | tension (n) | friction (n) | length (n) | length rate (n) |
    acceleration (3) | angular acceleration (3) | slack, saturated (2) | desired p (3) |
    orientation error (3)

Dynamics (world frame, the platform origin is the centre of mass)::

    m p_dd = sum_i T_i u_i + m g
    I_w omega_dot + omega x (I_w omega) = sum_i (R b_i) x (T_i u_i),   I_w = R I_b R^T

Cables: straight from the anchor, or over a swivelling pulley (the formulas of
:func:`cableid.model.pulley.pulley_cables`, the one cable model; a test checks both agree).
Controller (PID, thesis eq. 4.111 extended to the orientation)::

    F   = m^ (p_dd_d - g^) - Kp e - Kv e_dot - Ki int e
    tau = -Kr e_R - Kw omega - Kri int e_R + omega x (I^_w omega),  e_R = log(R R_d^T)

and the wrench ``[F; tau]`` is distributed by the improved closed form over the model's wrench
matrix (mid-bound reference, violating cables fixed at their bounds one by one, at most
``n - dof`` times), then clipped to the bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cableid.simulation._kernel import (
    _HOT,
    _INLINE,
    FR_COULOMB_VISCOUS,
    FR_DAHL,
    FR_LUGRE,
    FR_STRIBECK,
    _dyn_friction_row,
    _python,
    _static_friction_row,
    _traj,
    njit,
)

# layout of the controller array ``ctl``
(RC_KP, RC_KV, RC_KI, RC_KR, RC_KW, RC_KRI, RC_MASS, RC_G) = range(8)  # RC_G: 3 slots
RC_I = 11   # model body inertia, 9 slots (row-major)
RC_QD = 20  # desired orientation quaternion, 4 slots
RC_PLANAR = 24
RC_KIND, RC_EST, RC_BETA, RC_NORM, RC_GAMMA, RC_PMAX, RC_DYN = 25, 26, 27, 28, 29, 30, 31
N_RCTL = 32
# controller kinds and estimators of the rigid loop
R_PID, R_PDA = 0, 1
R_EST_NONE, R_EST_RLS, R_EST_GRADIENT = 0, 1, 2
# layout of the plant array ``geo``
RG_MASS, RG_G, RG_I, RG_IINV = 0, 1, 4, 13  # mass, gravity (3), body inertia (9), inverse (9)
N_RGEO = 22


@njit(**_INLINE)
def rigid_state_offsets(n):
    """Offsets ``(p, v, q, omega, e_int, r_int, friction_state, anchors, anchor_cov, size)`` of
    the state ``X``."""
    return 0, 3, 6, 10, 13, 16, 19, 19 + n, 19 + 4 * n, 19 + 4 * n + n * n


@njit(**_INLINE)
def rigid_alg_offsets(n):
    """Offsets ``(command, tension, friction, length, length_rate, acceleration,
    angular_acceleration, slack, saturated, p_des, orientation_error, size)`` of ``alg``."""
    return (0, n, 2 * n, 3 * n, 4 * n, 5 * n, 5 * n + 3, 5 * n + 6, 5 * n + 7, 5 * n + 8,
            5 * n + 11, 5 * n + 14)


@dataclass(frozen=True)
class RigidLayout:
    """Where every signal lives in the rigid kernel's state ``X`` and ``alg`` (slices into a
    row of the history), for ``n`` cables; from :func:`rigid_state_offsets` and
    :func:`rigid_alg_offsets`. ``d`` is the robot's dimension (positions are the first ``d``
    components of the 3-D ones)."""

    n: int
    d: int
    p: slice
    v: slice
    q: slice
    omega: slice
    e_int: slice
    r_int: slice
    friction_state: slice
    anchors: slice
    anchor_cov: slice
    size: int
    command: slice
    tension: slice
    friction: slice
    length: slice
    length_rate: slice
    acceleration: slice
    angular_acceleration: slice
    slack: int
    saturated: int
    p_des: slice
    orientation_error: slice
    alg_size: int

    @classmethod
    def of(cls, n: int, d: int) -> RigidLayout:
        """The layout of an ``n``-cable rigid robot in ``d`` dimensions."""
        ip, iv, iq, iw, ie, ir, iz, ia, iP, nx = _python(rigid_state_offsets)(n)
        ac, at, af, al, ar, aa, aw, asl, asa, apd, aer, na = _python(rigid_alg_offsets)(n)
        return cls(n=n, d=d, p=slice(ip, ip + d), v=slice(iv, iv + d), q=slice(iq, iw),
                   omega=slice(iw, ie), e_int=slice(ie, ir), r_int=slice(ir, iz),
                   friction_state=slice(iz, ia), anchors=slice(ia, iP),
                   anchor_cov=slice(iP, nx), size=nx, command=slice(ac, at),
                   tension=slice(at, af), friction=slice(af, al), length=slice(al, ar),
                   length_rate=slice(ar, aa), acceleration=slice(aa, aa + d),
                   angular_acceleration=slice(aw, asl), slack=asl, saturated=asa,
                   p_des=slice(apd, apd + d), orientation_error=slice(aer, na), alg_size=na)


@njit(**_INLINE)
def _quat_matrix(X, o, R):
    """Rotation matrix (3, 3) of the (normalised) quaternion ``X[o:o+4]`` = [x, y, z, w]."""
    x = X[o]
    y = X[o + 1]
    z = X[o + 2]
    w = X[o + 3]
    s = 1.0 / math.sqrt(x * x + y * y + z * z + w * w)
    x *= s
    y *= s
    z *= s
    w *= s
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - z * w)
    R[0, 2] = 2.0 * (x * z + y * w)
    R[1, 0] = 2.0 * (x * y + z * w)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - x * w)
    R[2, 0] = 2.0 * (x * z - y * w)
    R[2, 1] = 2.0 * (y * z + x * w)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@njit(**_INLINE)
def _cables(P, o, R, anc, att, axis, rad, n, U, ARM, L):
    """Unit force directions ``U`` (n, 3), moment arms ``ARM = R b_i`` and geometric lengths
    ``L`` (n) at the pose ``(p, R)``, ``p = P[o:o+3]``: straight cables, or over a pulley
    where ``rad > 0`` (:func:`cableid.model.pulley.pulley_cables`)."""
    for i in range(n):
        for j in range(3):
            ARM[i, j] = R[j, 0] * att[i, 0] + R[j, 1] * att[i, 1] + R[j, 2] * att[i, 2]
        if rad[i] <= 0.0:
            s2 = 0.0
            for j in range(3):
                r = anc[i, j] - P[o + j] - ARM[i, j]
                U[i, j] = r
                s2 += r * r
            li = math.sqrt(s2)
            L[i] = li
            for j in range(3):
                U[i, j] /= li
        else:
            # s = B - A, split along the swivel axis e and the plane direction w
            be = 0.0
            for j in range(3):
                be += (P[o + j] + ARM[i, j] - anc[i, j]) * axis[i, j]
            bw2 = 0.0
            for j in range(3):
                wj = P[o + j] + ARM[i, j] - anc[i, j] - be * axis[i, j]
                U[i, j] = wj  # w (unnormalised) kept in U for now
                bw2 += wj * wj
            bw = math.sqrt(bw2)
            rr = rad[i]
            rb = bw - rr
            dd = math.sqrt(be * be + rb * rb)
            straight = math.sqrt(max((dd - rr) * (dd + rr), 0.0))
            delta = math.atan2(be, -rb)
            if delta < 0.0:
                delta += 2.0 * math.pi
            ratio = rr / dd
            gamma = math.acos(ratio if ratio < 1.0 else 1.0)
            beta = delta - gamma
            cb = math.cos(beta)
            sb = math.sin(beta)
            inv = 1.0 / bw if bw > 0.0 else 0.0
            for j in range(3):
                U[i, j] = -(cb * axis[i, j] + sb * U[i, j] * inv)
            L[i] = rr * beta + straight


@njit(**_INLINE)
def _chol_solve(H, b, x, m):
    """Solve ``H x = b`` for a small symmetric positive (semi)definite ``H`` (m, m) in place
    (Cholesky of ``H + ridge I``; ``H`` is overwritten by its factor)."""
    tr = 0.0
    for i in range(m):
        tr += H[i, i]
    ridge = 1e-12 * (tr if tr > 1.0 else 1.0)
    for i in range(m):
        H[i, i] += ridge
    for j in range(m):
        s = H[j, j]
        for k in range(j):
            s -= H[j, k] * H[j, k]
        if s <= 0.0:
            s = ridge
        djj = math.sqrt(s)
        H[j, j] = djj
        for i in range(j + 1, m):
            s = H[i, j]
            for k in range(j):
                s -= H[i, k] * H[j, k]
            H[i, j] = s / djj
    for i in range(m):
        s = b[i]
        for k in range(i):
            s -= H[i, k] * x[k]
        x[i] = s / H[i, i]
    for i in range(m - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, m):
            s -= H[k, i] * x[k]
        x[i] = s / H[i, i]


@njit(**_INLINE)
def _distribute(Wm, rows, m, n, wrench, tmin, tmax, tau, free, H, rhs, lam):
    """Improved closed form: ``tau = ref + W_F^T (W_F W_F^T)^-1 (w - W tau_fixed)``.

    ``Wm`` (6, n) the model's wrench matrix; ``rows`` the ``m`` rows used (dof); ``wrench``
    (6,). Cables whose tension leaves its bounds are fixed at the bound one by one (at most
    ``n - m`` times). Returns the number of tensions clipped at the end.
    """
    for i in range(n):
        free[i] = 1.0
        hi = tmax[i]
        tau[i] = 0.5 * (tmin[i] + hi) if hi < 1e300 else 2.0 * tmin[i] + 1.0
    for sweep in range(n - m + 1):
        for a in range(m):
            ra = rows[a]
            s = wrench[ra]
            for i in range(n):
                s -= Wm[ra, i] * tau[i]
            rhs[a] = s
            for b in range(m):
                rb = rows[b]
                h = 0.0
                for i in range(n):
                    h += Wm[ra, i] * Wm[rb, i] * free[i]
                H[a, b] = h
        _chol_solve(H, rhs, lam, m)
        for i in range(n):
            if free[i] > 0.5:
                s = 0.0
                for a in range(m):
                    s += Wm[rows[a], i] * lam[a]
                tau[i] += s
        if sweep == n - m:
            break
        worst = 1e-9
        kw = -1
        for i in range(n):
            if free[i] > 0.5:
                v = tmin[i] - tau[i]
                if tau[i] - tmax[i] > v:
                    v = tau[i] - tmax[i]
                if v > worst:
                    worst = v
                    kw = i
        if kw < 0:
            break
        bound = tmin[kw] if tau[kw] < tmin[kw] else tmax[kw]
        for i in range(n):
            if free[i] > 0.5:
                hi = tmax[i]
                tau[i] = 0.5 * (tmin[i] + hi) if hi < 1e300 else 2.0 * tmin[i] + 1.0
        tau[kw] = bound
        free[kw] = 0.0
    nsat = 0
    for i in range(n):
        if tau[i] < tmin[i] - 1e-9:
            tau[i] = tmin[i]
            nsat += 1
        elif tau[i] > tmax[i] + 1e-9:
            tau[i] = tmax[i]
            nsat += 1
    return nsat


@njit(**_HOT)
def _rigid_deriv(t, X, dX, alg, n, d, p_anc, p_att, p_axis, p_rad, geo, m_anc, m_att, m_axis,
                 m_rad, ctl, tmin, tmax, rows, m, fcode, fprm, capstan, tkind, tprm, twp,
                 noise_p, noise_v, dt_noise, R, Rd, U, ARM, L, Um, ARMm, Lm, Wm, tau, free, H,
                 rhs, lam, v6, traj, off_true, off_model, wv, pw):
    """Right-hand side of the closed loop (plant, controller, friction, anchor estimator); see
    the module. The controller's anchors are the estimates in ``X`` (constant without an
    estimator); ``m_anc`` is unused (kept for the layout of the arguments)."""
    ip, iv, iq, iw, ie, ir, iz, ia, iP, _ = rigid_state_offsets(n)
    for i in range(n):
        for j in range(3):
            m_anc[i, j] = X[ia + 3 * i + j]  # scratch: the current anchor estimates
    a_cmd, a_ten, a_fr, a_len, a_rate, a_acc, a_alp, a_slack, a_sat, a_pd, a_er, _ = \
        rigid_alg_offsets(n)
    _quat_matrix(X, iq, R)
    # plant cables at the true pose
    _cables(X, ip, R, p_anc, p_att, p_axis, p_rad, n, U, ARM, L)
    wx = X[iw]
    wy = X[iw + 1]
    wz = X[iw + 2]
    for i in range(n):
        # attachment velocity v + omega x r_i; l_dot = -u . v_B
        vb0 = X[iv] + wy * ARM[i, 2] - wz * ARM[i, 1]
        vb1 = X[iv + 1] + wz * ARM[i, 0] - wx * ARM[i, 2]
        vb2 = X[iv + 2] + wx * ARM[i, 1] - wy * ARM[i, 0]
        alg[a_rate + i] = -(U[i, 0] * vb0 + U[i, 1] * vb1 + U[i, 2] * vb2)
        alg[a_len + i] = L[i]

    # ---- reference and errors -------------------------------------------------------------
    for q in range(9):
        traj[q] = 0.0
    _traj(t, tkind, tprm, twp, d, v6, 0)
    for j in range(d):
        traj[j] = v6[j]
        traj[3 + j] = v6[d + j]
        traj[6 + j] = v6[2 * d + j]
    k = int(t / dt_noise + 1e-9)
    if k >= noise_p.shape[0]:
        k = noise_p.shape[0] - 1
    # measured pose (feedback noise on the position and velocity)
    for j in range(3):
        nz = noise_p[k, j] if j < d else 0.0
        nv = noise_v[k, j] if j < d else 0.0
        v6[j] = X[ip + j] + nz  # measured position
        rhs[j] = X[iv + j] + nv  # measured velocity (rhs is free until the distribution)
    # orientation error e_R = log(R R_d^T) via q_e = q (x) q_d^-1
    qx = X[iq]
    qy = X[iq + 1]
    qz = X[iq + 2]
    qw = X[iq + 3]
    qn = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    qx *= qn
    qy *= qn
    qz *= qn
    qw *= qn
    dx = -ctl[RC_QD]
    dy = -ctl[RC_QD + 1]
    dz = -ctl[RC_QD + 2]
    dw = ctl[RC_QD + 3]
    ex = qw * dx + dw * qx + (qy * dz - qz * dy)
    ey = qw * dy + dw * qy + (qz * dx - qx * dz)
    ez = qw * dz + dw * qz + (qx * dy - qy * dx)
    ew = qw * dw - (qx * dx + qy * dy + qz * dz)
    if ew < 0.0:
        ex = -ex
        ey = -ey
        ez = -ez
        ew = -ew
    sn = math.sqrt(ex * ex + ey * ey + ez * ez)
    scale = 2.0 * math.atan2(sn, ew) / sn if sn > 1e-12 else 2.0
    er0 = scale * ex
    er1 = scale * ey
    er2 = scale * ez
    alg[a_er] = er0
    alg[a_er + 1] = er1
    alg[a_er + 2] = er2

    # ---- controller: the wrench [F; tau] -------------------------------------------------
    mm = ctl[RC_MASS]
    kin = 0.0 if ctl[RC_KIND] > 0.5 else 1.0  # PDA: no integral action
    for j in range(3):
        e = v6[j] - traj[j]
        ed = rhs[j] - traj[3 + j]
        lam[j] = (mm * (traj[6 + j] - ctl[RC_G + j]) - ctl[RC_KP] * e - ctl[RC_KV] * ed
                  - kin * ctl[RC_KI] * X[ie + j])
        dX[ie + j] = e if j < d else 0.0
        alg[a_pd + j] = traj[j]
    # model inertia in the world frame, I_w omega, omega x I_w omega
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += R[a, c] * ctl[RC_I + 3 * c + b]
            H[a, b] = s  # R I_b
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += H[a, c] * R[b, c]
            H[3 + a, b] = s  # I_w = R I_b R^T (rows 3..5)
    iw0 = H[3, 0] * wx + H[3, 1] * wy + H[3, 2] * wz
    iw1 = H[4, 0] * wx + H[4, 1] * wy + H[4, 2] * wz
    iw2 = H[5, 0] * wx + H[5, 1] * wy + H[5, 2] * wz
    gyr0 = wy * iw2 - wz * iw1
    gyr1 = wz * iw0 - wx * iw2
    gyr2 = wx * iw1 - wy * iw0
    kri = kin * ctl[RC_KRI]
    lam[3] = -ctl[RC_KR] * er0 - ctl[RC_KW] * wx - kri * X[ir] + gyr0
    lam[4] = -ctl[RC_KR] * er1 - ctl[RC_KW] * wy - kri * X[ir + 1] + gyr1
    lam[5] = -ctl[RC_KR] * er2 - ctl[RC_KW] * wz - kri * X[ir + 2] + gyr2
    dX[ir] = er0
    dX[ir + 1] = er1
    dX[ir + 2] = er2
    if ctl[RC_PLANAR] > 0.5:
        dX[ir] = 0.0
        dX[ir + 1] = 0.0
    for j in range(6):
        v6[j] = lam[j]  # the wrench
    # model wrench matrix at the measured pose (its anchors, attachments and pulleys)
    for j in range(3):
        traj[j] = X[ip + j] + (noise_p[k, j] if j < d else 0.0)  # measured position
    _cables(traj, 0, R, m_anc, m_att, m_axis, m_rad, n, Um, ARMm, Lm)
    for i in range(n):
        Wm[0, i] = Um[i, 0]
        Wm[1, i] = Um[i, 1]
        Wm[2, i] = Um[i, 2]
        Wm[3, i] = ARMm[i, 1] * Um[i, 2] - ARMm[i, 2] * Um[i, 1]
        Wm[4, i] = ARMm[i, 2] * Um[i, 0] - ARMm[i, 0] * Um[i, 2]
        Wm[5, i] = ARMm[i, 0] * Um[i, 1] - ARMm[i, 1] * Um[i, 0]
    nsat = _distribute(Wm, rows, m, n, v6, tmin, tmax, tau, free, H, rhs, lam)

    # ---- plant friction and tensions ------------------------------------------------------
    nslack = 0
    for i in range(n):
        code = fcode[i]
        ldi = alg[a_rate + i]
        ui = tau[i] if tau[i] > 0.0 else 0.0
        f = 0.0
        dX[iz + i] = 0.0
        if code == FR_COULOMB_VISCOUS or code == FR_STRIBECK:
            f = _static_friction_row(code, fprm, i, ldi)
        elif code == FR_DAHL or code == FR_LUGRE:
            f, dzz = _dyn_friction_row(code, fprm, i, ldi, X[iz + i])
            dX[iz + i] = dzz
        tw = ui + f
        if capstan[i] != 0.0:
            sg = ldi / 1e-3
            if sg > 1.0:
                sg = 1.0
            elif sg < -1.0:
                sg = -1.0
            tw = tw * math.exp(capstan[i] * sg)
        if tw <= 0.0:
            tw = 0.0
            nslack += 1
        alg[a_cmd + i] = ui
        alg[a_ten + i] = tw
        alg[a_fr + i] = tw - ui
        tau[i] = tw

    # ---- Newton-Euler -----------------------------------------------------------------------
    mass = geo[RG_MASS]
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    for i in range(n):
        t0 = tau[i] * U[i, 0]
        t1 = tau[i] * U[i, 1]
        t2 = tau[i] * U[i, 2]
        f0 += t0
        f1 += t1
        f2 += t2
        m0 += ARM[i, 1] * t2 - ARM[i, 2] * t1
        m1 += ARM[i, 2] * t0 - ARM[i, 0] * t2
        m2 += ARM[i, 0] * t1 - ARM[i, 1] * t0
    rhs[0] = f0 / mass + geo[RG_G]
    rhs[1] = f1 / mass + geo[RG_G + 1]
    rhs[2] = f2 / mass + geo[RG_G + 2]
    for j in range(3):
        dX[ip + j] = X[iv + j]
        dX[iv + j] = rhs[j]
        alg[a_acc + j] = rhs[j]
    # plant inertia in the world frame: I_w omega, then omega_dot = R I_b^-1 R^T (M - w x I_w w)
    for a in range(3):
        v6[a] = R[0, a] * wx + R[1, a] * wy + R[2, a] * wz  # body-frame omega
    for a in range(3):
        s = 0.0
        for c in range(3):
            s += geo[RG_I + 3 * a + c] * v6[c]
        rhs[a] = s  # I_b omega_b
    for a in range(3):
        lam[a] = R[a, 0] * rhs[0] + R[a, 1] * rhs[1] + R[a, 2] * rhs[2]  # I_w omega
    n0 = m0 - (wy * lam[2] - wz * lam[1])
    n1 = m1 - (wz * lam[0] - wx * lam[2])
    n2 = m2 - (wx * lam[1] - wy * lam[0])
    for a in range(3):
        v6[a] = R[0, a] * n0 + R[1, a] * n1 + R[2, a] * n2  # to the body frame
    for a in range(3):
        s = 0.0
        for c in range(3):
            s += geo[RG_IINV + 3 * a + c] * v6[c]
        rhs[a] = s
    for a in range(3):
        al = R[a, 0] * rhs[0] + R[a, 1] * rhs[1] + R[a, 2] * rhs[2]
        dX[iw + a] = al
        alg[a_alp + a] = al
    # ---- anchor estimator: force balance with the attachments (thesis 3.10-3.14 carried over)
    #   sum_i w_i a_i = sum_i w_i (p + R b_i) + m (p_dd - g) / s,  w_i = (T_i / l_i) / s
    # with the measured tensions, lengths (encoder + model offset), pose and acceleration
    for q in range(3 * n + n * n):
        dX[ia + q] = 0.0
    ekind = int(ctl[RC_EST])
    if ekind != R_EST_NONE:
        ssum = 0.0
        for i in range(n):
            li = L[i] - off_true[i] + off_model[i]
            wi = tau[i] / li
            wv[i] = wi
            ssum += wi
        if ssum > 1e-9:
            nrm = 0.0
            for i in range(n):
                wv[i] /= ssum
                nrm += wv[i] * wv[i]
            ms2 = 1.0 + ctl[RC_NORM] * nrm
            for i in range(n):
                s_ = 0.0
                if ekind == R_EST_RLS:
                    for jj in range(n):
                        s_ += X[iP + i * n + jj] * wv[jj]
                pw[i] = s_
            for j in range(d if ctl[RC_PLANAR] > 0.5 else 3):
                z = 0.0
                for i in range(n):
                    # the model's attachment point at the measured pose
                    z += wv[i] * (traj[j] + ARMm[i, j])
                if ctl[RC_DYN] > 0.5:
                    z += mm * (alg[a_acc + j] - ctl[RC_G + j]) / ssum
                zh = 0.0
                for i in range(n):
                    zh += X[ia + 3 * i + j] * wv[i]
                err = z - zh
                for i in range(n):
                    if ekind == R_EST_RLS:
                        dX[ia + 3 * i + j] = pw[i] * err / ms2
                    else:
                        dX[ia + 3 * i + j] = ctl[RC_GAMMA] * wv[i] * err / ms2
            if ekind == R_EST_RLS:
                tr = 0.0
                for i in range(n):
                    tr += X[iP + i * n + i]
                beta = ctl[RC_BETA] if tr < ctl[RC_PMAX] else 0.0
                for i in range(n):
                    for jj in range(n):
                        dX[iP + i * n + jj] = beta * X[iP + i * n + jj] - pw[i] * pw[jj] / ms2
    # q_dot = 1/2 [omega; 0] (x) q
    dX[iq] = 0.5 * (qw * wx + (wy * qz - wz * qy))
    dX[iq + 1] = 0.5 * (qw * wy + (wz * qx - wx * qz))
    dX[iq + 2] = 0.5 * (qw * wz + (wx * qy - wy * qx))
    dX[iq + 3] = -0.5 * (wx * qx + wy * qy + wz * qz)
    alg[a_slack] = nslack
    alg[a_sat] = nsat


@njit(**_HOT)
def _rigid_loop(X, nsteps, dt, n, d, p_anc, p_att, p_axis, p_rad, geo, m_anc, m_att, m_axis,
                m_rad, ctl, tmin, tmax, rows, m, fcode, fprm, capstan, tkind, tprm, twp,
                noise_p, noise_v, S, R, Rd, U, ARM, L, Um, ARMm, Lm, Wm, tau, free, H, rhs,
                lam, v6, traj, off_true, off_model, wv, pw, Xs, As):
    """Classical RK4 with a fixed step, the quaternion renormalised after every step; the
    state and the algebraic signals at the start of every step go to ``Xs``, ``As``."""
    nx = X.shape[0]
    Xt = S[0]
    k = S[1]
    acc = S[2]
    alg = S[3]
    na = As.shape[1]
    iq = rigid_state_offsets(n)[2]
    for s in range(nsteps + 1):
        t = s * dt
        for q in range(nx):
            Xt[q] = X[q]
        for stage in range(4):
            if stage == 0:
                ts = t
            elif stage == 3:
                ts = t + dt
            else:
                ts = t + 0.5 * dt
            _rigid_deriv(ts, Xt, k, alg, n, d, p_anc, p_att, p_axis, p_rad, geo, m_anc, m_att,
                         m_axis, m_rad, ctl, tmin, tmax, rows, m, fcode, fprm, capstan, tkind,
                         tprm, twp, noise_p, noise_v, dt, R, Rd, U, ARM, L, Um, ARMm, Lm, Wm,
                         tau, free, H, rhs, lam, v6, traj, off_true, off_model, wv, pw)
            if stage == 0:
                for q in range(nx):
                    Xs[s, q] = X[q]
                for q in range(na):
                    As[s, q] = alg[q]
                if s == nsteps:
                    break
                for q in range(nx):
                    acc[q] = k[q]
                    Xt[q] = X[q] + 0.5 * dt * k[q]
            elif stage == 1:
                for q in range(nx):
                    acc[q] += 2.0 * k[q]
                    Xt[q] = X[q] + 0.5 * dt * k[q]
            elif stage == 2:
                for q in range(nx):
                    acc[q] += 2.0 * k[q]
                    Xt[q] = X[q] + dt * k[q]
            else:
                for q in range(nx):
                    X[q] = X[q] + dt / 6.0 * (acc[q] + k[q])
                qn = 0.0
                for q in range(4):
                    qn += X[iq + q] * X[iq + q]
                qn = math.sqrt(qn)
                for q in range(4):
                    X[iq + q] /= qn
        if not math.isfinite(X[0]):
            for r in range(s + 1, nsteps + 1):
                for q in range(nx):
                    Xs[r, q] = X[q]
                for q in range(na):
                    As[r, q] = As[s, q]
            break


@njit(cache=True, error_model="numpy")
def run_rigid_rk4(X0, nsteps, dt, n, d, p_anc, p_att, p_axis, p_rad, geo, m_anc, m_att,
                  m_axis, m_rad, ctl, tmin, tmax, rows, fcode, fprm, capstan, tkind, tprm,
                  twp, noise_p, noise_v, off_true, off_model):
    """Integrate the rigid closed loop by RK4 with step ``dt`` [s].

    Returns ``(Xs (nsteps+1, nx), algs (nsteps+1, nalg))`` (layout: :class:`RigidLayout`).
    """
    X = X0.copy()
    nx = X0.shape[0]
    S = np.zeros((4, max(nx, rigid_alg_offsets(n)[11])))
    Xs = np.empty((nsteps + 1, nx))
    As = np.empty((nsteps + 1, rigid_alg_offsets(n)[11]))
    R = np.empty((3, 3))
    Rd = np.empty((3, 3))
    U = np.empty((n, 3))
    ARM = np.empty((n, 3))
    L = np.empty(n)
    Um = np.empty((n, 3))
    ARMm = np.empty((n, 3))
    Lm = np.empty(n)
    Wm = np.empty((6, n))
    tau = np.empty(n)
    free = np.empty(n)
    H = np.empty((6, 6))
    rhs = np.empty(6)
    lam = np.empty(6)
    v6 = np.empty(9)
    traj = np.empty(9)
    wv = np.empty(n)
    pw = np.empty(n)
    anc = m_anc.copy()  # scratch for the current estimates
    _rigid_loop(X, nsteps, dt, n, d, p_anc, p_att, p_axis, p_rad, geo, anc, m_att, m_axis,
                m_rad, ctl, tmin, tmax, rows, rows.shape[0], fcode, fprm, capstan, tkind, tprm,
                twp, noise_p, noise_v, S, R, Rd, U, ARM, L, Um, ARMm, Lm, Wm, tau, free, H,
                rhs, lam, v6, traj, off_true, off_model, wv, pw, Xs, As)
    return Xs, As


def compile_args_example() -> tuple[Any, ...]:
    """A one-step set-up of :func:`run_rigid_rk4` (the warm-up and the compile estimate)."""
    n = 6
    ang = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    anc = np.stack([2.0 * np.cos(ang), 2.0 * np.sin(ang), np.where(ang < np.pi, 1.0, -1.0)],
                   axis=1)
    att = 0.1 * np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], axis=1)
    offs = _python(rigid_state_offsets)(n)
    X0 = np.zeros(offs[9])
    X0[9] = 1.0
    X0[offs[7]:offs[8]] = anc.ravel()
    geo = np.zeros(N_RGEO)
    geo[RG_MASS] = 1.0
    geo[RG_I:RG_I + 9] = np.eye(3).ravel()
    geo[RG_IINV:RG_IINV + 9] = np.eye(3).ravel()
    ctl = np.zeros(N_RCTL)
    ctl[RC_MASS] = 1.0
    ctl[RC_I:RC_I + 9] = np.eye(3).ravel()
    ctl[RC_QD + 3] = 1.0
    return (X0, 1, 1e-3, n, 3, anc, att, np.full((n, 3), np.nan), np.zeros(n), geo, anc, att,
            np.full((n, 3), np.nan), np.zeros(n), ctl, np.ones(n), np.full(n, 100.0),
            np.arange(6, dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros((n, 10)),
            np.zeros(n), 0, np.zeros(3), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)),
            np.zeros(n), np.zeros(n))


__all__ = ["N_RCTL", "N_RGEO", "RigidLayout", "run_rigid_rk4"]
