"""Compiled closed-loop kernel: plant + friction + controller + online estimators.

Private module. Everything here assumes valid, already-checked input (the public
:func:`cableid.simulation.simulate` checks it). The closed loop is written as one augmented
ODE ``dX/dt = f(t, X)`` so that the same right-hand side is integrated by fixed-step RK4
(thesis ch. 4) or by scipy's Dormand-Prince (thesis ch. 5). The controller and the adaptive
laws are continuous-time (thesis eq. 3.22-3.28, 4.35-4.39, 5.25-5.26).

Augmented state ``X`` (``n`` cables, ``d`` dimensions)::

    p (d) | v (d) | integral of e (d) | anchor estimates (n*d, cable-major) |
    anchor covariance P (n*n) | dynamic-friction states (n) | friction estimates (n*5) |
    friction covariances (n*25)

Per evaluation the kernel also writes the algebraic signals into ``alg``::

    command u (n) | actual tension (n) | friction (n) | length (n) | length rate (n) |
    acceleration (d) | slack count, saturation count (2) | desired p (d)

Parameters are passed as plain float arrays (layout in the ``C_*``, ``E_*`` constants) so
that numba compiles one kernel for every configuration; with ``numba`` missing the same code
runs as (slow) Python.
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is a dependency; fall back to plain Python if it is unavailable
    from numba import njit, prange
except ImportError:  # pragma: no cover - exercised only without numba
    prange = range  # type: ignore[misc]

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

# controller kinds
PID, PDA, SMSATA, BA = 0, 1, 2, 3
# estimator kinds
EST_NONE, EST_RLS, EST_GRADIENT, EST_KALMAN = 0, 1, 2, 3
# internal-tension methods
TAU0_THESIS3, TAU0_THESIS4, TAU0_CLOSED_FORM = 0, 1, 2
# plant friction models
FR_NONE, FR_COULOMB_VISCOUS, FR_STRIBECK, FR_DAHL, FR_LUGRE = 0, 1, 2, 3, 4
# trajectory kinds
TR_SETPOINT, TR_EXCITATION, TR_MULTISINE, TR_STOPGO = 0, 1, 2, 3

# layout of the controller array ``ctl``
C_KIND, C_KP, C_KV, C_KI, C_LAM, C_K1, C_EPS, C_KB, C_TAU0, C_ALPHA, C_ALPHA1, C_ALPHA2 = range(12)
C_COMP, C_MASS, C_G = 12, 13, 14  # C_G: 3 slots (model gravity)
N_CTL = 17
# layout of the estimator array ``est``
(E_KIND, E_BETA, E_NORM, E_GAMMA, E_Q, E_R, E_PMAX, E_DYNAMIC,
 E_FEST, E_FBETA, E_FNORM, E_FPMAX, E_FQ) = range(13)
N_EST = 13
# layout of the plant array ``geo``: mass, gravity (3 slots)
G_MASS, G_G = 0, 1
N_GEO = 4
N_FRP = 10  # parameters per cable of the plant friction model
N_ALG_FIXED = 2


def state_size(n: int, d: int) -> int:
    """Length of the augmented state for ``n`` cables in ``d`` dimensions."""
    return 3 * d + n * d + n * n + n + 5 * n + 25 * n


@njit(cache=True, error_model="numpy")
def active_size(nx, n, d, est):
    """Length of the state prefix that evolves (friction-estimator states only when used)."""
    if est[E_FEST] > 0.5:
        return nx
    return 3 * d + n * d + n * n + n


@njit(cache=True, error_model="numpy")
def ws_size(n, d):
    """Length of the scratch work array of :func:`deriv`."""
    return 16 * (n + d) + 4 * n * d + d * d + 64


def alg_size(n: int, d: int) -> int:
    """Length of the algebraic-signal vector."""
    return 5 * n + 2 * d + N_ALG_FIXED


@njit(cache=True, error_model="numpy", inline="always")
def _traj(t, kind, tp, wp, d, pd, vd, ad):
    """Desired position, velocity and acceleration at time ``t`` (thesis 3.38 and others)."""
    for j in range(d):
        pd[j] = 0.0
        vd[j] = 0.0
        ad[j] = 0.0
    if kind == TR_SETPOINT:
        for j in range(d):
            pd[j] = tp[j]
    elif kind == TR_EXCITATION:
        # p = Omega + d w0 t (cos w1 t, sin w1 t)  (eq. 3.38); tp = [O1, O2, dw0, w1, (O3)]
        c = tp[2]
        w = tp[3]
        cw = math.cos(w * t)
        sw = math.sin(w * t)
        pd[0] = tp[0] + c * t * cw
        pd[1] = tp[1] + c * t * sw
        vd[0] = c * cw - c * t * w * sw
        vd[1] = c * sw + c * t * w * cw
        ad[0] = -2.0 * c * w * sw - c * t * w * w * cw
        ad[1] = 2.0 * c * w * cw - c * t * w * w * sw
        if d == 3:
            pd[2] = tp[4]
    elif kind == TR_MULTISINE:
        # tp = [ramp, K, centre(d), then K rows of (omega, amp(d), phase(d))]
        ramp = tp[0]
        nk = int(tp[1])
        m0 = 0.0
        m1 = 0.0
        m2 = 0.0
        if t < ramp:
            x = t / ramp
            m0 = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
            m1 = 30.0 * x * x * (1.0 - x) * (1.0 - x) / ramp
            m2 = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (ramp * ramp)
        else:
            m0 = 1.0
        for j in range(d):
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            for k in range(nk):
                base = 2 + d + k * (1 + 2 * d)
                om = tp[base]
                amp = tp[base + 1 + j]
                ph = tp[base + 1 + d + j]
                sv = math.sin(om * t + ph)
                cv = math.cos(om * t + ph)
                s0 += amp * (sv - math.sin(ph))
                s1 += amp * om * cv
                s2 += -amp * om * om * sv
            pd[j] = tp[2 + j] + m0 * s0
            vd[j] = m1 * s0 + m0 * s1
            ad[j] = m2 * s0 + 2.0 * m1 * s1 + m0 * s2
    else:  # TR_STOPGO: tp = [move, dwell]; wp (K, d) waypoints, p holds wp[0] at t=0
        move = tp[0]
        dwell = tp[1]
        nw = wp.shape[0]
        period = move + dwell
        seg = int(t // period)
        if seg >= nw - 1:
            for j in range(d):
                pd[j] = wp[nw - 1, j]
        else:
            tau = t - seg * period
            if tau >= move:
                for j in range(d):
                    pd[j] = wp[seg + 1, j]
            else:
                x = tau / move
                s0 = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
                s1 = 30.0 * x * x * (1.0 - x) * (1.0 - x) / move
                s2 = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (move * move)
                for j in range(d):
                    dp = wp[seg + 1, j] - wp[seg, j]
                    pd[j] = wp[seg, j] + s0 * dp
                    vd[j] = s1 * dp
                    ad[j] = s2 * dp


@njit(cache=True, error_model="numpy", inline="always")
def _solve_sym(M, b, d, x):
    """Solve the small symmetric system ``M x = b`` (d = 2 or 3) by Cramer's rule.

    Returns False when ``M`` is (numerically) singular.
    """
    if d == 2:
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        if abs(det) < 1e-12:
            return False
        x[0] = (b[0] * M[1, 1] - M[0, 1] * b[1]) / det
        x[1] = (M[0, 0] * b[1] - b[0] * M[1, 0]) / det
        return True
    c00 = M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]
    c01 = M[1, 2] * M[2, 0] - M[1, 0] * M[2, 2]
    c02 = M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]
    det = M[0, 0] * c00 + M[0, 1] * c01 + M[0, 2] * c02
    if abs(det) < 1e-12:
        return False
    c10 = M[0, 2] * M[2, 1] - M[0, 1] * M[2, 2]
    c11 = M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]
    c12 = M[0, 1] * M[2, 0] - M[0, 0] * M[2, 1]
    c20 = M[0, 1] * M[1, 2] - M[0, 2] * M[1, 1]
    c21 = M[0, 2] * M[1, 0] - M[0, 0] * M[1, 2]
    c22 = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    x[0] = (c00 * b[0] + c10 * b[1] + c20 * b[2]) / det
    x[1] = (c01 * b[0] + c11 * b[1] + c21 * b[2]) / det
    x[2] = (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _cross2(ax, ay, bx, by):
    return ax * by - ay * bx


@njit(cache=True, error_model="numpy", inline="always")
def _tau0(mode, U, R, L, n, d, ctl, tmin, tmax, out):
    """Internal (homogeneous) tensions: thesis eq. 3.5 / 3.9, or the closed-form midpoint.

    ``U`` (n, d) unit vectors of the model, ``R`` (n, d) vectors a_i - p, ``L`` (n,) their
    lengths. The thesis formulas use ``L = |a_i - p|`` so that ``A tau0 = 0`` exactly.
    """
    if mode == TAU0_THESIS3:
        al = ctl[C_ALPHA]
        c1 = _cross2(R[1, 0], R[1, 1], R[2, 0], R[2, 1])
        c2 = _cross2(R[2, 0], R[2, 1], R[0, 0], R[0, 1])
        c3 = _cross2(R[0, 0], R[0, 1], R[1, 0], R[1, 1])
        sg = 1.0 if c1 + c2 + c3 >= 0.0 else -1.0
        out[0] = sg * al * L[0] * c1
        out[1] = sg * al * L[1] * c2
        out[2] = sg * al * L[2] * c3
    elif mode == TAU0_THESIS4:
        a1 = ctl[C_ALPHA1]
        a2 = ctl[C_ALPHA2]
        c34 = _cross2(R[2, 0], R[2, 1], R[3, 0], R[3, 1])
        c14 = _cross2(R[0, 0], R[0, 1], R[3, 0], R[3, 1])
        c24 = _cross2(R[1, 0], R[1, 1], R[3, 0], R[3, 1])
        c13 = _cross2(R[0, 0], R[0, 1], R[2, 0], R[2, 1])
        c23 = _cross2(R[1, 0], R[1, 1], R[2, 0], R[2, 1])
        out[0] = a1 * L[0] * L[1] * c34
        out[1] = a2 * L[0] * L[1] * c34
        out[2] = -a1 * L[1] * L[2] * c14 - a2 * L[0] * L[2] * c24
        out[3] = a1 * L[1] * L[3] * c13 + a2 * L[0] * L[3] * c23
    else:
        # closed form (Pott): tau0 = (I - A+ A) tau_m, tau_m the middle of the bounds
        tm = np.empty(n)
        for i in range(n):
            tm[i] = 0.5 * (tmin[i] + tmax[i])
            if not math.isfinite(tm[i]):
                tm[i] = 2.0 * tmin[i] + 1.0
        w = np.zeros(d)
        for j in range(d):
            for i in range(n):
                w[j] += U[i, j] * tm[i]
        M = np.zeros((d, d))
        for j in range(d):
            for k in range(d):
                for i in range(n):
                    M[j, k] += U[i, j] * U[i, k]
        y = np.zeros(d)
        ok = _solve_sym(M, w, d, y)
        for i in range(n):
            out[i] = tm[i]
            if ok:
                for j in range(d):
                    out[i] -= U[i, j] * y[j]


@njit(cache=True, error_model="numpy", inline="always")
def _stribeck_phi(v, vs1, vs2, psi, phi):
    """Regressor of the contract's stribeck model (thesis 5.23); returns validity."""
    for k in range(5):
        phi[k] = 0.0
    av = abs(v)
    if av < psi:
        return False
    e1 = math.exp(-av / vs1)
    e2 = 1.0 - math.exp(-av / vs2)
    if v >= psi:
        phi[2] = e1
        phi[3] = e2
    else:
        phi[0] = e1
        phi[1] = e2
    phi[4] = v
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _static_friction(code, fp, v):
    """Static friction force of the plant [N] at length rate ``v`` (codes 1, 2)."""
    if code == FR_COULOMB_VISCOUS:
        # fp = [coulomb_pos, coulomb_neg, viscous, v_reg]; eq. 5.7, sign regularised on v_reg
        vr = fp[3]
        if v >= vr:
            return fp[0] + fp[2] * v
        if v <= -vr:
            return fp[1] + fp[2] * v
        if v >= 0.0:
            return (fp[0] + fp[2] * vr) * v / vr
        return (fp[1] - fp[2] * vr) * (-v) / vr
    # FR_STRIBECK, fp = [s_neg, c_neg, s_pos, c_pos, visc, vs1, vs2, psi]; eq. 5.10
    psi = fp[7]
    vv = v
    scale = 1.0
    if abs(v) < psi:  # inside the deadband: linear through zero to the boundary value
        if psi <= 0.0:
            return 0.0
        vv = psi if v >= 0.0 else -psi
        scale = abs(v) / psi
    av = abs(vv)
    e1 = math.exp(-av / fp[5])
    e2 = 1.0 - math.exp(-av / fp[6])
    if vv > 0.0:
        f = fp[2] * e1 + fp[3] * e2 + fp[4] * vv
    else:
        f = fp[0] * e1 + fp[1] * e2 + fp[4] * vv
    return f * scale


@njit(cache=True, error_model="numpy", inline="always")
def _dyn_friction(code, fp, v, z):
    """Dynamic friction: returns (force [N], dz/dt) for Dahl (5.11) and LuGre (5.12-5.15).

    Dahl, ``fp = [sigma, coulomb, exponent]``, state z = friction force F:
    ``dF/dt = sigma |1 - F/Fc sgn v|^i sgn(1 - F/Fc sgn v) v``.
    LuGre, ``fp = [sigma0, sigma1, sigma2, coulomb, static, v_s]``, state z = bristle
    deflection: ``dz/dt = v - |v| sigma0 z / (Fc + (Fs - Fc) exp(-(v/vs)^2))``,
    ``F = sigma0 z + sigma1 dz/dt + sigma2 v``.
    """
    if code == FR_DAHL:
        sg = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        x = 1.0 - z / fp[1] * sg
        sx = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
        dz = fp[0] * abs(x) ** fp[2] * sx * v
        return z, dz
    g = fp[3] + (fp[4] - fp[3]) * math.exp(-((v / fp[5]) ** 2))
    dz = v - abs(v) * fp[0] * z / g
    return fp[0] * z + fp[1] * dz + fp[2] * v, dz


@njit(cache=True, error_model="numpy")
def deriv(t, X, dX, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
          fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t,
          dt_noise, W):
    """Right-hand side of the augmented closed loop (see module docstring)."""
    o = 0  # offset into the work array W (no allocation per call)
    ip = 0
    iv = d
    ie = 2 * d
    ia = 3 * d
    iP = ia + n * d
    iz = iP + n * n
    iF = iz + n
    iPF = iF + 5 * n
    mass = geo[G_MASS]
    kind = int(ctl[C_KIND])
    mmass = ctl[C_MASS]

    pd = W[o:o + d]
    o += d
    vd = W[o:o + d]
    o += d
    ad = W[o:o + d]
    o += d
    _traj(t, tkind, tprm, twp, d, pd, vd, ad)

    k = int(t / dt_noise + 1e-9)
    if k >= noise_p.shape[0]:
        k = noise_p.shape[0] - 1
    pm = W[o:o + d]
    o += d
    vm = W[o:o + d]
    o += d
    e = W[o:o + d]
    o += d
    ed = W[o:o + d]
    o += d
    for j in range(d):
        pm[j] = X[ip + j] + noise_p[k, j]
        vm[j] = X[iv + j] + noise_v[k, j]
        e[j] = pm[j] - pd[j]
        ed[j] = vm[j] - vd[j]

    # ---- plant geometry ------------------------------------------------------------------
    Ut = W[o:o + n * d].reshape((n, d))
    o += n * d
    Lt = W[o:o + n]
    o += n
    ld = W[o:o + n]
    o += n
    for i in range(n):
        s = 0.0
        for j in range(d):
            r = anchors[i, j] - X[ip + j]
            Ut[i, j] = r
            s += r * r
        Lt[i] = math.sqrt(s)
        dot = 0.0
        for j in range(d):
            Ut[i, j] /= Lt[i]
            dot += Ut[i, j] * X[iv + j]
        ld[i] = -dot

    # ---- controller (model anchors = current estimates) ---------------------------------
    # A^ = f(a^, p, l) (eq. 2.29): columns (a^_i - p) / l_i with the *measured* lengths l_i
    # (encoder + model offset), as the thesis' tau_0 (3.5, 3.9). Then A^ tau_0 = 0 exactly and
    # at any rest point of the anchor estimator the controller's force balance is the
    # measured one, so the regulation error vanishes even if the anchors are not exact.
    R = W[o:o + n * d].reshape((n, d))
    o += n * d
    U = W[o:o + n * d].reshape((n, d))
    o += n * d
    L = W[o:o + n]
    o += n
    for i in range(n):
        L[i] = Lt[i] - off_true[i] + off_model[i]
        for j in range(d):
            R[i, j] = X[ia + i * d + j] - pm[j]
            U[i, j] = R[i, j] / L[i]
    F = W[o:o + d]
    o += d
    for j in range(d):
        ff = -mmass * ctl[C_G + j] + mmass * ad[j]
        if kind == PID:
            ff += -ctl[C_KP] * e[j] - ctl[C_KV] * ed[j] - ctl[C_KI] * X[ie + j]
        elif kind == PDA:
            ff += -ctl[C_KP] * e[j] - ctl[C_KV] * ed[j]
        elif kind == SMSATA:
            lam = ctl[C_LAM]
            sj = ed[j] + lam * e[j]
            x = sj / ctl[C_EPS]
            sat = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
            ff += mmass * (-lam * ed[j] - ctl[C_K1] * sat)
        else:  # BA: (-K^2 e1 - 2K e2) M (+ M pdd_d, already in ff)
            kb = ctl[C_KB]
            ff += mmass * (-kb * kb * e[j] - 2.0 * kb * ed[j])
        F[j] = ff
    M = W[o:o + d * d].reshape((d, d))
    o += d * d
    M[:] = 0.0
    for j in range(d):
        for jj in range(d):
            acc = 0.0
            for i in range(n):
                acc += U[i, j] * U[i, jj]
            M[j, jj] = acc
    y = W[o:o + d]
    o += d
    y[:] = 0.0
    ok = _solve_sym(M, F, d, y)
    tau = W[o:o + n]
    o += n
    _tau0(int(ctl[C_TAU0]), U, R, L, n, d, ctl, tmin, tmax, tau)
    nsat = 0
    for i in range(n):
        if ok:
            for j in range(d):
                tau[i] += U[i, j] * y[j]
        if tau[i] < tmin[i]:
            tau[i] = tmin[i]
            nsat += 1
        elif tau[i] > tmax[i]:
            tau[i] = tmax[i]
            nsat += 1

    # ---- friction compensation: u = tau - f_hat(l_dot) ---------------------------------
    comp = ctl[C_COMP] > 0.5
    phi = W[o:o + 5]
    o += 5
    u = W[o:o + n]
    o += n
    for i in range(n):
        u[i] = tau[i]
        if comp:
            # the controller sees the measured length rate (encoder rate)
            if _stribeck_phi(ld[i], fconst[i, 0], fconst[i, 1], fconst[i, 2], phi):
                fh = 0.0
                for q in range(5):
                    fh += phi[q] * X[iF + 5 * i + q]
                u[i] = tau[i] - fh
        if u[i] < 0.0:
            u[i] = 0.0

    # ---- plant friction and tensions -----------------------------------------------------
    ta = W[o:o + n]
    o += n
    fr = W[o:o + n]
    o += n
    nslack = 0
    for i in range(n):
        code = fcode[i]
        f = 0.0
        dX[iz + i] = 0.0
        if code == FR_COULOMB_VISCOUS or code == FR_STRIBECK:
            f = _static_friction(code, fprm[i], ld[i])
        elif code == FR_DAHL or code == FR_LUGRE:
            f, dzz = _dyn_friction(code, fprm[i], ld[i], X[iz + i])
            dX[iz + i] = dzz
        tw = u[i] + f
        if capstan[i] != 0.0:  # pulley (5.6): tension grows by e^{mu beta} against the motion
            vr = 1e-3
            sg = ld[i] / vr
            if sg > 1.0:
                sg = 1.0
            elif sg < -1.0:
                sg = -1.0
            tw = tw * math.exp(capstan[i] * sg)
        if tw <= 0.0:
            tw = 0.0
            nslack += 1
        ta[i] = tw
        fr[i] = tw - u[i]
    acc = W[o:o + d]
    o += d
    for j in range(d):
        s = 0.0
        for i in range(n):
            s += ta[i] * Ut[i, j]
        acc[j] = s / mass + geo[G_G + j]
        dX[ip + j] = X[iv + j]
        dX[iv + j] = acc[j]
        dX[ie + j] = e[j]

    # ---- anchor estimator (force balance: sum w_i a_i = p + m (a - g) / s) --------------
    for q in range(n * d + n * n):
        dX[ia + q] = 0.0
    ekind = int(est[E_KIND])
    if ekind != EST_NONE:
        w = W[o:o + n]
        o += n
        ssum = 0.0
        for i in range(n):
            tm_ = ta[i] + noise_t[k, i]
            w[i] = tm_ / L[i]
            ssum += w[i]
        if ssum > 1e-9:
            nrm = 0.0
            for i in range(n):
                w[i] /= ssum
                nrm += w[i] * w[i]
            ms2 = 1.0 + est[E_NORM] * nrm
            Pw = W[o:o + n]
            o += n
            Pw[:] = 0.0
            if ekind != EST_GRADIENT:
                for i in range(n):
                    for jj in range(n):
                        Pw[i] += X[iP + i * n + jj] * w[jj]
            for j in range(d):
                z = pm[j]
                if est[E_DYNAMIC] > 0.5:
                    z += mmass * (acc[j] - ctl[C_G + j]) / ssum
                zh = 0.0
                for i in range(n):
                    zh += X[ia + i * d + j] * w[i]
                err = z - zh
                for i in range(n):
                    if ekind == EST_RLS:
                        dX[ia + i * d + j] = Pw[i] * err / ms2
                    elif ekind == EST_GRADIENT:
                        dX[ia + i * d + j] = est[E_GAMMA] * w[i] * err / ms2
                    else:
                        dX[ia + i * d + j] = Pw[i] * err / est[E_R]
            if ekind == EST_RLS:
                tr = 0.0
                for i in range(n):
                    tr += X[iP + i * n + i]
                beta = est[E_BETA] if tr < est[E_PMAX] else 0.0
                for i in range(n):
                    for jj in range(n):
                        dX[iP + i * n + jj] = beta * X[iP + i * n + jj] - Pw[i] * Pw[jj] / ms2
            elif ekind == EST_KALMAN:
                for i in range(n):
                    for jj in range(n):
                        qq = est[E_Q] if i == jj else 0.0
                        dX[iP + i * n + jj] = qq - Pw[i] * Pw[jj] / est[E_R]

    # ---- friction estimator (RLS per cable on the stribeck regressor, 5.20-5.28) --------
    if est[E_FEST] > 0.5:
        for q in range(30 * n):
            dX[iF + q] = 0.0
        for i in range(n):
            if not _stribeck_phi(ld[i], fconst[i, 0], fconst[i, 1], fconst[i, 2], phi):
                continue
            zf = ta[i] + noise_t[k, i] - u[i]  # measured tension minus command
            nrm = 0.0
            zh = 0.0
            for q in range(5):
                nrm += phi[q] * phi[q]
                zh += X[iF + 5 * i + q] * phi[q]
            ms2 = 1.0 + est[E_FNORM] * nrm
            err = zf - zh
            base = iPF + 25 * i
            Pp = W[o:o + 5]
            o += 5
            Pp[:] = 0.0
            tr = 0.0
            for q in range(5):
                tr += X[base + 6 * q]
                for r_ in range(5):
                    Pp[q] += X[base + 5 * q + r_] * phi[r_]
            for q in range(5):
                dX[iF + 5 * i + q] = Pp[q] * err / ms2
            beta = est[E_FBETA] if tr < est[E_FPMAX] else 0.0
            for q in range(5):
                for r_ in range(5):
                    dX[base + 5 * q + r_] = beta * X[base + 5 * q + r_] - Pp[q] * Pp[r_] / ms2

    # ---- algebraic record ----------------------------------------------------------------
    for i in range(n):
        alg[i] = u[i]
        alg[n + i] = ta[i]
        alg[2 * n + i] = fr[i]
        alg[3 * n + i] = Lt[i]
        alg[4 * n + i] = ld[i]
    for j in range(d):
        alg[5 * n + j] = acc[j]
        alg[5 * n + d + N_ALG_FIXED + j] = pd[j]
    alg[5 * n + d] = nslack
    alg[5 * n + d + 1] = nsat


@njit(cache=True, error_model="numpy")
def _rk4_rest(t, X, Xt, k1, k2, k3, k4, scratch, nx, n, d, anchors, off_true, off_model, geo,
              ctl, tmin, tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p,
              noise_v, noise_t, dt, W):
    """Stages 2-4 of one RK4 step from ``k1`` = f(t, X); advances ``X`` in place."""
    for q in range(nx):
        Xt[q] = X[q] + 0.5 * dt * k1[q]
    deriv(t + 0.5 * dt, Xt, k2, scratch, n, d, anchors, off_true, off_model, geo, ctl,
          tmin, tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p,
          noise_v, noise_t, dt, W)
    for q in range(nx):
        Xt[q] = X[q] + 0.5 * dt * k2[q]
    deriv(t + 0.5 * dt, Xt, k3, scratch, n, d, anchors, off_true, off_model, geo, ctl,
          tmin, tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p,
          noise_v, noise_t, dt, W)
    for q in range(nx):
        Xt[q] = X[q] + dt * k3[q]
    deriv(t + dt, Xt, k4, scratch, n, d, anchors, off_true, off_model, geo, ctl, tmin,
          tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v,
          noise_t, dt, W)
    for q in range(nx):
        X[q] = X[q] + dt / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])


@njit(cache=True, error_model="numpy")
def run_rk4(X0, nsteps, dt, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
            fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t):
    """Integrate the closed loop by classical RK4 with a fixed step ``dt`` [s].

    Returns ``(Xs (nsteps+1, nx), algs (nsteps+1, nalg))``: the state at every step and the
    algebraic signals evaluated at the start of every step (and at the final state).
    """
    nx = active_size(X0.shape[0], n, d, est)
    na = 5 * n + 2 * d + N_ALG_FIXED
    Xs = np.empty((nsteps + 1, X0.shape[0]))
    As = np.empty((nsteps + 1, na))
    X = X0.copy()
    k1 = np.zeros(X0.shape[0])
    k2 = np.zeros(X0.shape[0])
    k3 = np.zeros(X0.shape[0])
    k4 = np.zeros(X0.shape[0])
    Xt = X0.copy()
    scratch = np.empty(na)
    W = np.empty(ws_size(n, d))
    for s in range(nsteps + 1):
        t = s * dt
        Xs[s] = X
        deriv(t, X, k1, As[s], n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
              fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t, dt, W)
        if s == nsteps:
            break
        _rk4_rest(t, X, Xt, k1, k2, k3, k4, scratch, nx, n, d, anchors, off_true, off_model,
                  geo, ctl, tmin, tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp,
                  noise_p, noise_v, noise_t, dt, W)
        if not math.isfinite(X[0]):
            for r in range(s + 1, nsteps + 1):
                Xs[r] = X
                As[r] = As[s]
            break
    return Xs, As


@njit(cache=True, error_model="numpy")
def eval_alg(T, Xs, dt_noise, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
             fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t):
    """Algebraic signals at given times and states (after a Dormand-Prince run)."""
    N = T.shape[0]
    nx = Xs.shape[1]
    As = np.empty((N, 5 * n + 2 * d + N_ALG_FIXED))
    dX = np.zeros(nx)
    W = np.empty(ws_size(n, d))
    for s in range(N):
        deriv(T[s], Xs[s], dX, As[s], n, d, anchors, off_true, off_model, geo, ctl, tmin,
              tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v,
              noise_t, dt_noise, W)
    return As


@njit(cache=True, error_model="numpy")
def deriv_only(t, X, dt_noise, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
               fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t):
    """``dX/dt`` as a new array (the callback scipy's Dormand-Prince integrates)."""
    dX = np.zeros(X.shape[0])  # states that do not evolve (unused estimators) stay put
    alg = np.empty(5 * n + 2 * d + N_ALG_FIXED)
    W = np.empty(ws_size(n, d))
    deriv(t, X, dX, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est, fcode,
          fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t, dt_noise, W)
    return dX


@njit(cache=True, error_model="numpy")
def run_rk4_metrics(X0, nsteps, dt, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax,
                    est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v,
                    noise_t):
    """RK4 run that keeps no history, only the contract metrics (for Monte Carlo).

    Returns ``[l2, max |e| first 5 s, max |e| last 5 s, actuator work, tension min, tension max,
    final anchor error, slack samples]``, the same numbers :func:`_metrics_from` gives.
    """
    nx = active_size(X0.shape[0], n, d, est)
    na = 5 * n + 2 * d + N_ALG_FIXED
    X = X0.copy()
    k1 = np.zeros(X0.shape[0])
    k2 = np.zeros(X0.shape[0])
    k3 = np.zeros(X0.shape[0])
    k4 = np.zeros(X0.shape[0])
    Xt = X0.copy()
    alg = np.empty(na)
    scratch = np.empty(na)
    W = np.empty(ws_size(n, d))
    ipd = 5 * n + d + N_ALG_FIXED
    T = nsteps * dt
    l2 = 0.0
    first = 0.0
    last = 0.0
    work = 0.0
    tmn = 1e300
    tmx = -1e300
    prev_e2 = 0.0
    prev_w = 0.0
    nslack = 0
    for s in range(nsteps + 1):
        t = s * dt
        deriv(t, X, k1, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
              fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t, dt, W)
        e2 = 0.0
        for j in range(d):
            ee = X[j] - alg[ipd + j]
            e2 += ee * ee
        pw = 0.0
        for i in range(n):
            tv = alg[n + i]
            pw += abs(tv * alg[4 * n + i])
            if tv < tmn:
                tmn = tv
            if tv > tmx:
                tmx = tv
        if alg[5 * n + d] > 0.5:
            nslack += 1
        if s > 0:
            l2 += 0.5 * (e2 + prev_e2) * dt
            work += 0.5 * (pw + prev_w) * dt
        prev_e2 = e2
        prev_w = pw
        en = math.sqrt(e2)
        if t <= 5.0 + 1e-9 and en > first:
            first = en
        if t >= T - 5.0 - 1e-9 and en > last:
            last = en
        if s == nsteps:
            break
        _rk4_rest(t, X, Xt, k1, k2, k3, k4, scratch, nx, n, d, anchors, off_true, off_model,
                  geo, ctl, tmin, tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp,
                  noise_p, noise_v, noise_t, dt, W)
        if not math.isfinite(X[0]):
            l2 = math.inf
            break
    fa = 0.0
    ia = 3 * d
    for i in range(n):
        s2 = 0.0
        for j in range(d):
            dd = X[ia + i * d + j] - anchors[i, j]
            s2 += dd * dd
        if math.sqrt(s2) > fa:
            fa = math.sqrt(s2)
    out = np.empty(8)
    out[0] = math.sqrt(l2)
    out[1] = first
    out[2] = last
    out[3] = work
    out[4] = tmn
    out[5] = tmx
    out[6] = fa
    out[7] = nslack
    return out


@njit(cache=True, parallel=True, error_model="numpy")
def run_many(X0s, nsteps, dt, n, d, anchors_s, off_true, off_model, geo, ctl, tmin, tmax, est,
             fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t):
    """Monte Carlo: ``R`` RK4 runs (one per row of ``X0s``/``anchors_s``), in parallel.

    ``anchors_s`` (R, n, d) are the plants' true anchors; ``X0s`` (R, nx) the initial states
    (holding each run's initial anchor estimates). Returns metrics (R, 8), see
    :func:`run_rk4_metrics`.
    """
    R = X0s.shape[0]
    out = np.empty((R, 8))
    for r in prange(R):
        m = run_rk4_metrics(X0s[r], nsteps, dt, n, d, anchors_s[r], off_true, off_model, geo,
                            ctl, tmin, tmax, est, fcode, fprm, capstan, fconst, tkind, tprm,
                            twp, noise_p, noise_v, noise_t)
        for q in range(8):
            out[r, q] = m[q]
    return out


@njit(cache=True, error_model="numpy")
def traj_many(T, kind, tp, wp, d):
    """Desired (p, v, a), each (N, d), at times ``T`` (N,)."""
    N = T.shape[0]
    P = np.empty((N, d))
    V = np.empty((N, d))
    A = np.empty((N, d))
    for s in range(N):
        _traj(T[s], kind, tp, wp, d, P[s], V[s], A[s])
    return P, V, A
