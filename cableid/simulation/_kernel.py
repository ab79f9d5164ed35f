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

Both layouts are defined once, by :func:`state_offsets` and :func:`alg_offsets` (compiled
inline, so the offsets fold to constants); Python code reads them through :class:`Layout`.

Parameters are passed as plain float arrays (layout in the ``C_*``, ``E_*`` constants) so
that numba compiles one kernel for every configuration; with ``numba`` missing the same code
runs as (slow) Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from cableid.simulation.trajectories import (
    TR_EXCITATION,
    TR_MULTISINE,
    TR_SETPOINT,
    TR_SPIRAL,
)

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
# trajectory kinds: TR_* of cableid.simulation.trajectories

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


def _runtime_switch() -> dict[str, bool]:
    """``{"_nrt": False}`` when numba accepts it (its switch to compile a function without the
    runtime; not public API, so without it the kernel still works, only slower)."""
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:  # pragma: no cover - no numba, or a reorganised one
        return {}
    return {"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}


def needs_compiling(dispatcher: Any, args: tuple[Any, ...]) -> bool:
    """Whether ``dispatcher(*args)`` will compile: not in memory and not in numba's cache.

    Reads numba's cache index (``__pycache__/*.nbi``) as its own loader does, through numba
    internals (``_cache``, ``_index_key``): cheap, and False when they are not there (no
    numba, or a numba that moved them) rather than a guess.
    """
    try:
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        if sig in dispatcher.overloads:
            return False
        cache = dispatcher._cache
        index = cache._cache_file._load_index()
        return cache._index_key(sig, dispatcher.targetctx.codegen()) not in index
    except Exception:  # noqa: BLE001 - private numba API; no notice rather than a crash
        return False


# compiled without numba's runtime (no allocation, no reference counting; see "how the hot path
# is kept cheap" below)
_HOT: dict[str, Any] = {"cache": True, "error_model": "numpy", **_runtime_switch()}
_INLINE: dict[str, Any] = {"cache": True, "error_model": "numpy", "inline": "always"}


@njit(**_INLINE)
def state_offsets(n, d):
    """Offsets of the blocks of the augmented state ``X`` (the one definition of its layout).

    Returns ``(p, v, e_int, anchors, anchor_cov, friction_state, friction_theta,
    friction_cov, size)``: position (d), velocity (d), integral of the error (d), anchor
    estimates (n*d, cable-major), anchor covariance (n*n), dynamic-friction states (n),
    friction estimates (n*5), friction covariances (n*25), and the length of ``X``.
    """
    ia = 3 * d
    iP = ia + n * d
    iz = iP + n * n
    iF = iz + n
    iPF = iF + 5 * n
    return 0, d, 2 * d, ia, iP, iz, iF, iPF, iPF + 25 * n


@njit(**_INLINE)
def alg_offsets(n, d):
    """Offsets of the algebraic-signal vector ``alg`` (the one definition of its layout).

    Returns ``(command, tension, friction, length, length_rate, acceleration, slack,
    saturated, p_des, size)``: blocks of n (cables) and d (axes), two counts, and the length.
    """
    return (0, n, 2 * n, 3 * n, 4 * n, 5 * n, 5 * n + d, 5 * n + d + 1, 5 * n + d + 2,
            5 * n + 2 * d + 2)


def _python(f: Any) -> Any:
    """The Python function behind a numba dispatcher (itself without numba)."""
    return getattr(f, "py_func", f)


@dataclass(frozen=True)
class Layout:
    """Where every signal lives in the augmented state ``X`` and in ``alg``, for ``n`` cables in
    ``d`` dimensions (slices into a row of the history; from :func:`state_offsets` and
    :func:`alg_offsets`).

    ``size`` is the length of ``X``, ``active`` that of the prefix that evolves without the
    friction estimator, ``alg_size`` the length of ``alg``.
    """

    n: int
    d: int
    p: slice
    v: slice
    e_int: slice
    anchors: slice
    anchor_cov: slice
    friction_state: slice
    friction_theta: slice
    friction_cov: slice
    size: int
    active: int
    command: slice
    tension: slice
    friction: slice
    length: slice
    length_rate: slice
    acceleration: slice
    slack: int
    saturated: int
    p_des: slice
    alg_size: int

    @classmethod
    def of(cls, n: int, d: int) -> Layout:
        """The layout of an ``n``-cable robot in ``d`` dimensions."""
        ip, iv, ie, ia, iP, iz, iF, iPF, nx = _python(state_offsets)(n, d)
        ac, at, af, al, ar, aa, asl, asa, apd, na = _python(alg_offsets)(n, d)
        return cls(n=n, d=d, p=slice(ip, iv), v=slice(iv, ie), e_int=slice(ie, ia),
                   anchors=slice(ia, iP), anchor_cov=slice(iP, iz),
                   friction_state=slice(iz, iF), friction_theta=slice(iF, iPF),
                   friction_cov=slice(iPF, nx), size=nx, active=iF, command=slice(ac, at),
                   tension=slice(at, af), friction=slice(af, al), length=slice(al, ar),
                   length_rate=slice(ar, aa), acceleration=slice(aa, asl), slack=asl,
                   saturated=asa, p_des=slice(apd, na), alg_size=na)


@njit(cache=True, error_model="numpy")
def active_size(nx, n, d, est):
    """Length of the state prefix that evolves (friction-estimator states only when used)."""
    if est[E_FEST] > 0.5:
        return nx
    return state_offsets(n, d)[6]


# ---- how the hot path is kept cheap ----------------------------------------------------------
# (measured on the thesis' 3-cable PDA + RLS run, 40 s at 1 ms: 0.14 s of CPU before, see
# docs/simulation.md "Speed")
# - No reference counting: numba increments and decrements the reference count of every array
#   argument and of every view (slice, reshape) it creates, an atomic operation each; with ~20
#   array arguments and ~25 views per right-hand-side call that was ~40 % of the time. The
#   functions on the hot path therefore never allocate and are compiled without the runtime
#   (``_HOT``); their intermediate vectors live in one flat work array ``W`` addressed by
#   offsets, never through views.
# - Constant sizes: the right-hand side is inlined into the RK4 loop once for the thesis' planar
#   robots (3 and 4 cables) with ``n`` and ``d`` constant, so the compiler unrolls the small
#   loops (about twice as fast as loops over run-time sizes), and once for any other robot.
# - No calls per stage: the four RK4 stages share one inlined copy of the right-hand side
#   (a call with ~20 array arguments costs ~75 ns, i.e. as much as a stage's arithmetic).


@njit(**_INLINE)
def _ws_offsets(n, d):
    """Offsets of the blocks of the work array (see :func:`deriv`)."""
    o_traj = 0            # desired p, v, a (3 d)
    o_pm = 3 * d          # measured position (d)
    o_vm = 4 * d          # measured velocity (d)
    o_e = 5 * d           # position error (d)
    o_ed = 6 * d          # velocity error (d)
    o_f = 7 * d           # controller wrench (d)
    o_y = 8 * d           # (A A^T)^-1 F (d)
    o_acc = 9 * d         # platform acceleration (d)
    o_m = 10 * d          # A A^T (d * d)
    o_ut = o_m + d * d    # plant unit vectors (n * d)
    o_r = o_ut + n * d    # model vectors a^_i - p (n * d)
    o_u = o_r + n * d     # model columns (a^_i - p) / l_i (n * d)
    o_lt = o_u + n * d    # plant lengths (n)
    return o_traj, o_pm, o_vm, o_e, o_ed, o_f, o_y, o_acc, o_m, o_ut, o_r, o_u, o_lt


@njit(cache=True, error_model="numpy")
def ws_size(n, d):
    """Length of the scratch work array of :func:`deriv`."""
    # 10 d-blocks, A A^T, 3 (n, d) blocks, 10 n-blocks, 2 five-vectors, closed-form tau0
    # scratch (n + 2 d + d^2)
    return 12 * d + 2 * d * d + 3 * n * d + 11 * n + 16


@njit(**_INLINE)
def _traj(t, kind, tp, wp, d, out, o):
    """Desired position, velocity and acceleration at time ``t`` (thesis 3.38 and others).

    Written to ``out[o:o+d]``, ``out[o+d:o+2d]`` and ``out[o+2d:o+3d]``.
    """
    if kind == TR_SETPOINT:
        for j in range(d):
            out[o + j] = tp[j]
            out[o + d + j] = 0.0
            out[o + 2 * d + j] = 0.0
    else:
        _traj_moving(t, kind, tp, wp, d, out, o)


@njit(**_HOT)
def _traj_moving(t, kind, tp, wp, d, out, o):
    """:func:`_traj` for the moving references (excitation, spiral, multi-sine, stop-and-go).

    The maths of :mod:`cableid.simulation.trajectories` (``evaluate``), compiled.
    """
    op = o
    ov = o + d
    oa = o + 2 * d
    for j in range(d):
        out[op + j] = 0.0
        out[ov + j] = 0.0
        out[oa + j] = 0.0
    if kind == TR_EXCITATION:
        # p = Omega + d w0 t (cos w1 t, sin w1 t)  (eq. 3.38); tp = [O1, O2, dw0, w1, (O3)]
        c = tp[2]
        w = tp[3]
        cw = math.cos(w * t)
        sw = math.sin(w * t)
        out[op] = tp[0] + c * t * cw
        out[op + 1] = tp[1] + c * t * sw
        out[ov] = c * cw - c * t * w * sw
        out[ov + 1] = c * sw + c * t * w * cw
        out[oa] = -2.0 * c * w * sw - c * t * w * w * cw
        out[oa + 1] = 2.0 * c * w * cw - c * t * w * w * sw
        if d == 3:
            out[op + 2] = tp[4]
    elif kind == TR_SPIRAL:
        # tp = [R, w, ws, h, wz, centre(d)]: r = R (0.15 + 0.85 (1 - cos ws t) / 2)
        R = tp[0]
        w = tp[1]
        ws = tp[2]
        cs = math.cos(ws * t)
        ss = math.sin(ws * t)
        r = R * (0.15 + 0.85 * 0.5 * (1.0 - cs))
        dr = R * (0.85 * 0.5 * ws * ss)
        ddr = R * (0.85 * 0.5 * ws * ws * cs)
        c = math.cos(w * t)
        sn = math.sin(w * t)
        out[op] = tp[5] + r * c
        out[op + 1] = tp[6] + r * sn
        out[ov] = dr * c - r * w * sn
        out[ov + 1] = dr * sn + r * w * c
        out[oa] = ddr * c - 2.0 * dr * w * sn - r * w * w * c
        out[oa + 1] = ddr * sn + 2.0 * dr * w * c - r * w * w * sn
        if d == 3:
            h = tp[3]
            wz = tp[4]
            out[op + 2] = tp[7] + h * math.sin(wz * t)
            out[ov + 2] = h * wz * math.cos(wz * t)
            out[oa + 2] = -h * wz * wz * math.sin(wz * t)
    elif kind == TR_MULTISINE:
        # tp = [ramp, K, centre(d), then K rows of (omega, amp(d), phase(d))]; ramp 0: no
        # fade-in and the sines unshifted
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
                sh = math.sin(ph) if ramp > 0.0 else 0.0
                s0 += amp * (sv - sh)
                s1 += amp * om * cv
                s2 += -amp * om * om * sv
            out[op + j] = tp[2 + j] + m0 * s0
            out[ov + j] = m1 * s0 + m0 * s1
            out[oa + j] = m2 * s0 + 2.0 * m1 * s1 + m0 * s2
    else:  # TR_STOPGO: tp = [move, dwell]; wp (K, d) waypoints, p holds wp[0] at t=0
        move = tp[0]
        dwell = tp[1]
        nw = wp.shape[0]
        period = move + dwell
        seg = int(t // period)
        if seg >= nw - 1:
            for j in range(d):
                out[op + j] = wp[nw - 1, j]
        else:
            tau = t - seg * period
            if tau >= move:
                for j in range(d):
                    out[op + j] = wp[seg + 1, j]
            else:
                x = tau / move
                s0 = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
                s1 = 30.0 * x * x * (1.0 - x) * (1.0 - x) / move
                s2 = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (move * move)
                for j in range(d):
                    dp = wp[seg + 1, j] - wp[seg, j]
                    out[op + j] = wp[seg, j] + s0 * dp
                    out[ov + j] = s1 * dp
                    out[oa + j] = s2 * dp


@njit(**_INLINE)
def _solve_sym(W, om, ob, ox, d):
    """Solve the small system ``M x = b`` (d = 2 or 3) by Cramer's rule, in the work array.

    ``M`` (d, d) row-major at ``W[om:]``, ``b`` at ``W[ob:]``, ``x`` written to ``W[ox:]``.
    Returns False (``x`` untouched) when ``M`` is (numerically) singular.
    """
    if d == 2:
        m00 = W[om]
        m01 = W[om + 1]
        m10 = W[om + 2]
        m11 = W[om + 3]
        det = m00 * m11 - m01 * m10
        if abs(det) < 1e-12:
            return False
        b0 = W[ob]
        b1 = W[ob + 1]
        W[ox] = (b0 * m11 - m01 * b1) / det
        W[ox + 1] = (m00 * b1 - b0 * m10) / det
        return True
    m00 = W[om]
    m01 = W[om + 1]
    m02 = W[om + 2]
    m10 = W[om + 3]
    m11 = W[om + 4]
    m12 = W[om + 5]
    m20 = W[om + 6]
    m21 = W[om + 7]
    m22 = W[om + 8]
    c00 = m11 * m22 - m12 * m21
    c01 = m12 * m20 - m10 * m22
    c02 = m10 * m21 - m11 * m20
    det = m00 * c00 + m01 * c01 + m02 * c02
    if abs(det) < 1e-12:
        return False
    c10 = m02 * m21 - m01 * m22
    c11 = m00 * m22 - m02 * m20
    c12 = m01 * m20 - m00 * m21
    c20 = m01 * m12 - m02 * m11
    c21 = m02 * m10 - m00 * m12
    c22 = m00 * m11 - m01 * m10
    b0 = W[ob]
    b1 = W[ob + 1]
    b2 = W[ob + 2]
    W[ox] = (c00 * b0 + c10 * b1 + c20 * b2) / det
    W[ox + 1] = (c01 * b0 + c11 * b1 + c21 * b2) / det
    W[ox + 2] = (c02 * b0 + c12 * b1 + c22 * b2) / det
    return True


@njit(**_INLINE)
def _tau0(mode, W, o_u, o_r, o_l, n, d, ctl, tmin, tmax, o_out, o_scr):
    """Internal (homogeneous) tensions: thesis eq. 3.5 / 3.9, or the closed-form midpoint.

    In the work array: ``U`` (n, d) unit vectors of the model at ``W[o_u:]``, ``R`` (n, d)
    vectors a_i - p at ``W[o_r:]``, ``L`` (n,) their lengths at ``W[o_l:]``; the result goes
    to ``W[o_out:o_out+n]``; the closed form uses ``n + 2 d + d^2`` scratch at ``W[o_scr:]``.
    The thesis formulas use ``L = |a_i - p|`` so that ``A tau0 = 0`` exactly.
    """
    if mode == TAU0_THESIS3:
        al = ctl[C_ALPHA]
        r0x, r0y = W[o_r], W[o_r + 1]
        r1x, r1y = W[o_r + 2], W[o_r + 3]
        r2x, r2y = W[o_r + 4], W[o_r + 5]
        c1 = r1x * r2y - r1y * r2x
        c2 = r2x * r0y - r2y * r0x
        c3 = r0x * r1y - r0y * r1x
        sg = 1.0 if c1 + c2 + c3 >= 0.0 else -1.0
        W[o_out] = sg * al * W[o_l] * c1
        W[o_out + 1] = sg * al * W[o_l + 1] * c2
        W[o_out + 2] = sg * al * W[o_l + 2] * c3
    elif mode == TAU0_THESIS4:
        a1 = ctl[C_ALPHA1]
        a2 = ctl[C_ALPHA2]
        r0x, r0y = W[o_r], W[o_r + 1]
        r1x, r1y = W[o_r + 2], W[o_r + 3]
        r2x, r2y = W[o_r + 4], W[o_r + 5]
        r3x, r3y = W[o_r + 6], W[o_r + 7]
        l0, l1, l2, l3 = W[o_l], W[o_l + 1], W[o_l + 2], W[o_l + 3]
        c34 = r2x * r3y - r2y * r3x
        c14 = r0x * r3y - r0y * r3x
        c24 = r1x * r3y - r1y * r3x
        c13 = r0x * r2y - r0y * r2x
        c23 = r1x * r2y - r1y * r2x
        W[o_out] = a1 * l0 * l1 * c34
        W[o_out + 1] = a2 * l0 * l1 * c34
        W[o_out + 2] = -a1 * l1 * l2 * c14 - a2 * l0 * l2 * c24
        W[o_out + 3] = a1 * l1 * l3 * c13 + a2 * l0 * l3 * c23
    else:
        _tau0_closed_form(W, o_u, n, d, tmin, tmax, o_out, o_scr)


@njit(**_HOT)
def _tau0_closed_form(W, o_u, n, d, tmin, tmax, o_out, o_scr):
    """Closed-form internal tensions (Pott): ``tau0 = (I - A+ A) tau_m``, ``tau_m`` the middle
    of the bounds (layout as :func:`_tau0`)."""
    o_tm = o_scr
    o_w = o_tm + n
    o_mm = o_w + d
    o_y = o_mm + d * d
    for i in range(n):
        tm = 0.5 * (tmin[i] + tmax[i])
        if not math.isfinite(tm):
            tm = 2.0 * tmin[i] + 1.0
        W[o_tm + i] = tm
    for j in range(d):
        s = 0.0
        for i in range(n):
            s += W[o_u + i * d + j] * W[o_tm + i]
        W[o_w + j] = s
    for j in range(d):
        for k in range(d):
            s = 0.0
            for i in range(n):
                s += W[o_u + i * d + j] * W[o_u + i * d + k]
            W[o_mm + j * d + k] = s
    ok = _solve_sym(W, o_mm, o_w, o_y, d)
    for i in range(n):
        v = W[o_tm + i]
        if ok:
            for j in range(d):
                v -= W[o_u + i * d + j] * W[o_y + j]
        W[o_out + i] = v


@njit(**_HOT)
def _stribeck_phi(v, vs1, vs2, psi, phi, o):
    """Regressor of the contract's stribeck model (thesis 5.23) into ``phi[o:o+5]``.

    Returns its validity (False inside the deadband ``|v| < psi``, regressor zero).
    """
    for k in range(5):
        phi[o + k] = 0.0
    av = abs(v)
    if av < psi:
        return False
    e1 = math.exp(-av / vs1)
    e2 = 1.0 - math.exp(-av / vs2)
    if v >= psi:
        phi[o + 2] = e1
        phi[o + 3] = e2
    else:
        phi[o] = e1
        phi[o + 1] = e2
    phi[o + 4] = v
    return True


@njit(**_HOT)
def _static_friction_row(code, fprm, i, v):
    """Static friction force [N] of cable ``i`` (parameters ``fprm[i]``) at length rate ``v``."""
    if code == FR_COULOMB_VISCOUS:
        # fp = [coulomb_pos, coulomb_neg, viscous, v_reg]; eq. 5.7, sign regularised on v_reg
        vr = fprm[i, 3]
        if v >= vr:
            return fprm[i, 0] + fprm[i, 2] * v
        if v <= -vr:
            return fprm[i, 1] + fprm[i, 2] * v
        if v >= 0.0:
            return (fprm[i, 0] + fprm[i, 2] * vr) * v / vr
        return (fprm[i, 1] - fprm[i, 2] * vr) * (-v) / vr
    # FR_STRIBECK, fp = [s_neg, c_neg, s_pos, c_pos, visc, vs1, vs2, psi]; eq. 5.10
    psi = fprm[i, 7]
    vv = v
    scale = 1.0
    if abs(v) < psi:  # inside the deadband: linear through zero to the boundary value
        if psi <= 0.0:
            return 0.0
        vv = psi if v >= 0.0 else -psi
        scale = abs(v) / psi
    av = abs(vv)
    e1 = math.exp(-av / fprm[i, 5])
    e2 = 1.0 - math.exp(-av / fprm[i, 6])
    if vv > 0.0:
        f = fprm[i, 2] * e1 + fprm[i, 3] * e2 + fprm[i, 4] * vv
    else:
        f = fprm[i, 0] * e1 + fprm[i, 1] * e2 + fprm[i, 4] * vv
    return f * scale


@njit(**_HOT)
def _dyn_friction_row(code, fprm, i, v, z):
    """Dynamic friction of cable ``i``: (force [N], dz/dt), Dahl (5.11) or LuGre (5.12-5.15).

    Dahl, ``fp = [sigma, coulomb, exponent]``, state z = friction force F:
    ``dF/dt = sigma |1 - F/Fc sgn v|^i sgn(1 - F/Fc sgn v) v``.
    LuGre, ``fp = [sigma0, sigma1, sigma2, coulomb, static, v_s]``, state z = bristle
    deflection: ``dz/dt = v - |v| sigma0 z / (Fc + (Fs - Fc) exp(-(v/vs)^2))``,
    ``F = sigma0 z + sigma1 dz/dt + sigma2 v``.
    """
    if code == FR_DAHL:
        sg = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        x = 1.0 - z / fprm[i, 1] * sg
        sx = 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
        dz = fprm[i, 0] * abs(x) ** fprm[i, 2] * sx * v
        return z, dz
    g = fprm[i, 3] + (fprm[i, 4] - fprm[i, 3]) * math.exp(-((v / fprm[i, 5]) ** 2))
    dz = v - abs(v) * fprm[i, 0] * z / g
    return fprm[i, 0] * z + fprm[i, 1] * dz + fprm[i, 2] * v, dz


@njit(cache=True, error_model="numpy")
def _static_friction(code, fp, v):
    """Static friction force of the plant [N] at length rate ``v`` (codes 1, 2; ``fp`` (N_FRP,))."""
    return _static_friction_row(code, fp.reshape((1, fp.shape[0])), 0, v)


@njit(cache=True, error_model="numpy")
def _dyn_friction(code, fp, v, z):
    """(force [N], dz/dt) of the dynamic friction models (codes 3, 4; ``fp`` (N_FRP,))."""
    return _dyn_friction_row(code, fp.reshape((1, fp.shape[0])), 0, v, z)


@njit(**_HOT)
def deriv(t, X, dX, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
          fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t,
          dt_noise, W):
    """Right-hand side of the augmented closed loop (see module docstring).

    Writes ``dX/dt`` into ``dX`` (the entries of unused states are left as they are) and the
    algebraic signals into ``alg``. ``W`` is scratch of length :func:`ws_size`.
    """
    _deriv(t, X, dX, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
           fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t,
           dt_noise, W)


@njit(**_INLINE)
def _deriv(t, X, dX, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
           fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t,
           dt_noise, W):
    """Body of :func:`deriv`, inlined there and into the RK4 loop.

    Intermediate vectors live in ``W`` at the offsets of :func:`_ws_offsets` (no views).
    """
    ip, iv, ie, ia, iP, iz, iF, iPF, _ = state_offsets(n, d)
    (o_traj, o_pm, o_vm, o_e, o_ed, o_f, o_y, o_acc, o_m, o_ut, o_r, o_u,
     o_lt) = _ws_offsets(n, d)
    o_ld = o_lt + n       # plant length rates
    o_l = o_ld + n        # measured lengths (encoder + model offset)
    o_tau = o_l + n       # controller tensions
    o_cmd = o_tau + n     # commands after friction compensation
    o_ta = o_cmd + n      # actual tensions
    o_fr = o_ta + n       # friction
    o_w = o_fr + n        # estimator regressor
    o_pw = o_w + n        # P w
    o_phi = o_pw + n      # friction regressor (5)
    o_pp = o_phi + 5      # P phi (5)
    o_scr = o_pp + 5      # closed-form tau0 scratch
    o_pd = o_traj
    o_vd = o_traj + d
    o_ad = o_traj + 2 * d
    mass = geo[G_MASS]
    kind = int(ctl[C_KIND])
    mmass = ctl[C_MASS]

    _traj(t, tkind, tprm, twp, d, W, o_traj)

    k = int(t / dt_noise + 1e-9)
    if k >= noise_p.shape[0]:
        k = noise_p.shape[0] - 1
    for j in range(d):
        pmj = X[ip + j] + noise_p[k, j]
        vmj = X[iv + j] + noise_v[k, j]
        W[o_pm + j] = pmj
        W[o_vm + j] = vmj
        W[o_e + j] = pmj - W[o_pd + j]
        W[o_ed + j] = vmj - W[o_vd + j]

    # ---- plant geometry ------------------------------------------------------------------
    for i in range(n):
        s = 0.0
        for j in range(d):
            r = anchors[i, j] - X[ip + j]
            W[o_ut + i * d + j] = r
            s += r * r
        li = math.sqrt(s)
        W[o_lt + i] = li
        dot = 0.0
        for j in range(d):
            uij = W[o_ut + i * d + j] / li
            W[o_ut + i * d + j] = uij
            dot += uij * X[iv + j]
        W[o_ld + i] = -dot

    # ---- controller (model anchors = current estimates) ---------------------------------
    # A^ = f(a^, p, l) (eq. 2.29): columns (a^_i - p) / l_i with the *measured* lengths l_i
    # (encoder + model offset), as the thesis' tau_0 (3.5, 3.9). Then A^ tau_0 = 0 exactly and
    # at any rest point of the anchor estimator the controller's force balance is the
    # measured one, so the regulation error vanishes even if the anchors are not exact.
    for i in range(n):
        li = W[o_lt + i] - off_true[i] + off_model[i]
        W[o_l + i] = li
        for j in range(d):
            r = X[ia + i * d + j] - W[o_pm + j]
            W[o_r + i * d + j] = r
            W[o_u + i * d + j] = r / li
    for j in range(d):
        ej = W[o_e + j]
        edj = W[o_ed + j]
        ff = -mmass * ctl[C_G + j] + mmass * W[o_ad + j]
        if kind == PID:
            ff += -ctl[C_KP] * ej - ctl[C_KV] * edj - ctl[C_KI] * X[ie + j]
        elif kind == PDA:
            ff += -ctl[C_KP] * ej - ctl[C_KV] * edj
        elif kind == SMSATA:
            lam = ctl[C_LAM]
            sj = edj + lam * ej
            x = sj / ctl[C_EPS]
            sat = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
            ff += mmass * (-lam * edj - ctl[C_K1] * sat)
        else:  # BA: (-K^2 e1 - 2K e2) M (+ M pdd_d, already in ff)
            kb = ctl[C_KB]
            ff += mmass * (-kb * kb * ej - 2.0 * kb * edj)
        W[o_f + j] = ff
    for j in range(d):
        for jj in range(d):
            acc = 0.0
            for i in range(n):
                acc += W[o_u + i * d + j] * W[o_u + i * d + jj]
            W[o_m + j * d + jj] = acc
    for j in range(d):
        W[o_y + j] = 0.0
    ok = _solve_sym(W, o_m, o_f, o_y, d)
    _tau0(int(ctl[C_TAU0]), W, o_u, o_r, o_l, n, d, ctl, tmin, tmax, o_tau, o_scr)
    nsat = 0
    for i in range(n):
        ti = W[o_tau + i]
        if ok:
            for j in range(d):
                ti += W[o_u + i * d + j] * W[o_y + j]
        if ti < tmin[i]:
            ti = tmin[i]
            nsat += 1
        elif ti > tmax[i]:
            ti = tmax[i]
            nsat += 1
        W[o_tau + i] = ti

    # ---- friction compensation: u = tau - f_hat(l_dot) ---------------------------------
    comp = ctl[C_COMP] > 0.5
    for i in range(n):
        ui = W[o_tau + i]
        if comp:
            # the controller sees the measured length rate (encoder rate)
            if _stribeck_phi(W[o_ld + i], fconst[i, 0], fconst[i, 1], fconst[i, 2], W, o_phi):
                fh = 0.0
                for q in range(5):
                    fh += W[o_phi + q] * X[iF + 5 * i + q]
                ui = W[o_tau + i] - fh
        if ui < 0.0:
            ui = 0.0
        W[o_cmd + i] = ui

    # ---- plant friction and tensions -----------------------------------------------------
    nslack = 0
    for i in range(n):
        code = fcode[i]
        ldi = W[o_ld + i]
        ui = W[o_cmd + i]
        f = 0.0
        dX[iz + i] = 0.0
        if code == FR_COULOMB_VISCOUS or code == FR_STRIBECK:
            f = _static_friction_row(code, fprm, i, ldi)
        elif code == FR_DAHL or code == FR_LUGRE:
            f, dzz = _dyn_friction_row(code, fprm, i, ldi, X[iz + i])
            dX[iz + i] = dzz
        tw = ui + f
        if capstan[i] != 0.0:  # pulley (5.6): tension grows by e^{mu beta} against the motion
            vr = 1e-3
            sg = ldi / vr
            if sg > 1.0:
                sg = 1.0
            elif sg < -1.0:
                sg = -1.0
            tw = tw * math.exp(capstan[i] * sg)
        if tw <= 0.0:
            tw = 0.0
            nslack += 1
        W[o_ta + i] = tw
        W[o_fr + i] = tw - ui
    for j in range(d):
        s = 0.0
        for i in range(n):
            s += W[o_ta + i] * W[o_ut + i * d + j]
        accj = s / mass + geo[G_G + j]
        W[o_acc + j] = accj
        dX[ip + j] = X[iv + j]
        dX[iv + j] = accj
        dX[ie + j] = W[o_e + j]

    # ---- anchor estimator (force balance: sum w_i a_i = p + m (a - g) / s) --------------
    for q in range(n * d + n * n):
        dX[ia + q] = 0.0
    ekind = int(est[E_KIND])
    if ekind != EST_NONE:
        ssum = 0.0
        for i in range(n):
            tm_ = W[o_ta + i] + noise_t[k, i]
            wi = tm_ / W[o_l + i]
            W[o_w + i] = wi
            ssum += wi
        if ssum > 1e-9:
            nrm = 0.0
            for i in range(n):
                wi = W[o_w + i] / ssum
                W[o_w + i] = wi
                nrm += wi * wi
            ms2 = 1.0 + est[E_NORM] * nrm
            for i in range(n):
                W[o_pw + i] = 0.0
            if ekind != EST_GRADIENT:
                for i in range(n):
                    pwi = 0.0
                    for jj in range(n):
                        pwi += X[iP + i * n + jj] * W[o_w + jj]
                    W[o_pw + i] = pwi
            for j in range(d):
                z = W[o_pm + j]
                if est[E_DYNAMIC] > 0.5:
                    z += mmass * (W[o_acc + j] - ctl[C_G + j]) / ssum
                zh = 0.0
                for i in range(n):
                    zh += X[ia + i * d + j] * W[o_w + i]
                err = z - zh
                for i in range(n):
                    if ekind == EST_RLS:
                        dX[ia + i * d + j] = W[o_pw + i] * err / ms2
                    elif ekind == EST_GRADIENT:
                        dX[ia + i * d + j] = est[E_GAMMA] * W[o_w + i] * err / ms2
                    else:
                        dX[ia + i * d + j] = W[o_pw + i] * err / est[E_R]
            if ekind == EST_RLS:
                tr = 0.0
                for i in range(n):
                    tr += X[iP + i * n + i]
                beta = est[E_BETA] if tr < est[E_PMAX] else 0.0
                for i in range(n):
                    for jj in range(n):
                        dX[iP + i * n + jj] = (beta * X[iP + i * n + jj]
                                               - W[o_pw + i] * W[o_pw + jj] / ms2)
            elif ekind == EST_KALMAN:
                for i in range(n):
                    for jj in range(n):
                        qq = est[E_Q] if i == jj else 0.0
                        dX[iP + i * n + jj] = qq - W[o_pw + i] * W[o_pw + jj] / est[E_R]

    # ---- friction estimator (RLS per cable on the stribeck regressor, 5.20-5.28) --------
    if est[E_FEST] > 0.5:
        for q in range(30 * n):
            dX[iF + q] = 0.0
        for i in range(n):
            if not _stribeck_phi(W[o_ld + i], fconst[i, 0], fconst[i, 1], fconst[i, 2], W,
                                 o_phi):
                continue
            zf = W[o_ta + i] + noise_t[k, i] - W[o_cmd + i]  # measured tension minus command
            nrm = 0.0
            zh = 0.0
            for q in range(5):
                nrm += W[o_phi + q] * W[o_phi + q]
                zh += X[iF + 5 * i + q] * W[o_phi + q]
            ms2 = 1.0 + est[E_FNORM] * nrm
            err = zf - zh
            base = iPF + 25 * i
            tr = 0.0
            for q in range(5):
                tr += X[base + 6 * q]
                pp = 0.0
                for r_ in range(5):
                    pp += X[base + 5 * q + r_] * W[o_phi + r_]
                W[o_pp + q] = pp
            for q in range(5):
                dX[iF + 5 * i + q] = W[o_pp + q] * err / ms2
            beta = est[E_FBETA] if tr < est[E_FPMAX] else 0.0
            for q in range(5):
                for r_ in range(5):
                    dX[base + 5 * q + r_] = (beta * X[base + 5 * q + r_]
                                             - W[o_pp + q] * W[o_pp + r_] / ms2)

    # ---- algebraic record ----------------------------------------------------------------
    a_cmd, a_ten, a_fr, a_len, a_rate, a_acc, a_slack, a_sat, a_pd, _ = alg_offsets(n, d)
    for i in range(n):
        alg[a_cmd + i] = W[o_cmd + i]
        alg[a_ten + i] = W[o_ta + i]
        alg[a_fr + i] = W[o_fr + i]
        alg[a_len + i] = W[o_lt + i]
        alg[a_rate + i] = W[o_ld + i]
    for j in range(d):
        alg[a_acc + j] = W[o_acc + j]
        alg[a_pd + j] = W[o_pd + j]
    alg[a_slack] = nslack
    alg[a_sat] = nsat


def _make_rk4_loop(n_const: int, d_const: int):
    """The RK4 loop, compiled for ``n_const`` cables in ``d_const`` dimensions (0: any).

    A factory rather than one function so that each shape gets its own compiled copy with
    ``n``, ``d`` constant (numba freezes closure variables; the cache tells the copies apart
    by them). A specialised loop inlines the right-hand side; the generic one calls
    :func:`deriv` (slower by the calls, but one copy of the right-hand side less to compile).
    """
    # closure variables must pickle the same in every process (numba's cache key includes
    # them): plain ints and a bool, not the dispatchers; the branch below is pruned at compile
    # time on the frozen ``specialised``
    specialised = n_const > 0

    @njit(**_HOT)
    def rk4_loop(X, nsteps, dt, n_arg, d_arg, anchors, off_true, off_model, geo, ctl, tmin,
                 tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v,
                 noise_t, S, W, Xs, As, out):
        """Classical RK4 with a fixed step from the state ``X`` (advanced in place).

        One inlined copy of the right-hand side serves the four stages. ``S`` (4, len(X)) is
        scratch: the stage state, the right-hand side, the running ``k1 + 2 k2 + 2 k3`` and
        the algebraic signals (only the first ``nx`` states evolve). When ``Xs`` has a row per
        step the state and the algebraic signals at the start of every step go to ``Xs``,
        ``As`` (after a divergence the last ones are repeated). The contract metrics are always
        accumulated into ``out`` (see :func:`run_rk4_metrics`).
        """
        n = n_const if n_const > 0 else n_arg
        d = d_const if d_const > 0 else d_arg
        store = Xs.shape[0] == nsteps + 1
        nx = active_size(X.shape[0], n, d, est)
        Xt = S[0]
        k = S[1]
        acc = S[2]
        alg = S[3]
        _, a_ten, _, _, a_rate, _, a_slack, _, ipd, na = alg_offsets(n, d)
        nfull = X.shape[0]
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
        done = False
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
                if specialised:
                    _deriv(ts, Xt, k, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin,
                           tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p,
                           noise_v, noise_t, dt, W)
                else:
                    deriv(ts, Xt, k, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin,
                          tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p,
                          noise_v, noise_t, dt, W)
                if stage == 0:
                    # signals at the start of the step: history and metrics
                    if store:
                        for q in range(nfull):
                            Xs[s, q] = X[q]
                        for q in range(na):
                            As[s, q] = alg[q]
                    e2 = 0.0
                    for j in range(d):
                        ee = X[j] - alg[ipd + j]
                        e2 += ee * ee
                    pw = 0.0
                    for i in range(n):
                        tv = alg[a_ten + i]
                        pw += abs(tv * alg[a_rate + i])
                        if tv < tmn:
                            tmn = tv
                        if tv > tmx:
                            tmx = tv
                    if alg[a_slack] > 0.5:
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
                        done = True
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
            if done:
                break
            if not math.isfinite(X[0]):
                l2 = math.inf
                if store:
                    for r in range(s + 1, nsteps + 1):
                        for q in range(nfull):
                            Xs[r, q] = X[q]
                        for q in range(na):
                            As[r, q] = As[s, q]
                break
        fa = 0.0
        ia = state_offsets(n, d)[3]
        for i in range(n):
            s2 = 0.0
            for j in range(d):
                dd = X[ia + i * d + j] - anchors[i, j]
                s2 += dd * dd
            if math.sqrt(s2) > fa:
                fa = math.sqrt(s2)
        out[0] = math.sqrt(l2)
        out[1] = first
        out[2] = last
        out[3] = work
        out[4] = tmn
        out[5] = tmx
        out[6] = fa
        out[7] = nslack

    return rk4_loop


_rk4_loop_3x2 = _make_rk4_loop(3, 2)  # the thesis' planar 3-cable robot
_rk4_loop_any = _make_rk4_loop(0, 0)


@njit(cache=True, error_model="numpy")
def _rk4(X0, nsteps, dt, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est, fcode,
         fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t, Xs, As):
    """Run the RK4 loop compiled for this shape (:func:`_make_rk4_loop`) from ``X0``.

    ``Xs`` (nsteps + 1, len(X0)), ``As`` (nsteps + 1, nalg) receive the history, or have one
    row for a metrics-only run. Returns the metrics (8,).
    """
    X = X0.copy()
    S = np.zeros((4, X0.shape[0]))  # stage state, k, running sum, algebraic signals
    S[0] = X0
    W = np.empty(ws_size(n, d))
    out = np.empty(8)
    if d == 2 and n == 3:
        _rk4_loop_3x2(X, nsteps, dt, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax,
                      est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v,
                      noise_t, S, W, Xs, As, out)
    else:
        _rk4_loop_any(X, nsteps, dt, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax,
                      est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v,
                      noise_t, S, W, Xs, As, out)
    return out


@njit(cache=True, error_model="numpy")
def run_rk4(X0, nsteps, dt, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
            fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t):
    """Integrate the closed loop by classical RK4 with a fixed step ``dt`` [s].

    Returns ``(Xs (nsteps+1, nx), algs (nsteps+1, nalg))``: the state at every step and the
    algebraic signals evaluated at the start of every step (and at the final state).
    """
    Xs = np.empty((nsteps + 1, X0.shape[0]))
    As = np.empty((nsteps + 1, alg_offsets(n, d)[9]))
    _rk4(X0, nsteps, dt, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est, fcode,
         fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t, Xs, As)
    return Xs, As


@njit(cache=True, error_model="numpy")
def run_rk4_metrics(X0, nsteps, dt, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax,
                    est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v,
                    noise_t):
    """RK4 run that keeps no history, only the contract metrics (for Monte Carlo).

    Returns ``[l2, max |e| first 5 s, max |e| last 5 s, actuator work, tension min, tension max,
    final anchor error, slack samples]``, the same numbers :func:`_metrics_from` gives.
    """
    Xs = np.empty((1, X0.shape[0]))
    As = np.empty((1, alg_offsets(n, d)[9]))
    return _rk4(X0, nsteps, dt, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
                fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t, Xs,
                As)


@njit(cache=True, error_model="numpy")
def eval_alg(T, Xs, dt_noise, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
             fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t):
    """Algebraic signals at given times and states (after a Dormand-Prince run)."""
    N = T.shape[0]
    nx = Xs.shape[1]
    As = np.empty((N, alg_offsets(n, d)[9]))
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
    alg = np.empty(alg_offsets(n, d)[9])
    W = np.empty(ws_size(n, d))
    deriv(t, X, dX, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est, fcode,
          fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t, dt_noise, W)
    return dX


# Dormand-Prince 5(4) exactly as scipy's RK45 (tableau, error weights, dense output matrix)
_DP_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
_DP_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]])
_DP_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
_DP_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
_DP_P = np.array([
    [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933,
     87487479700 / 32700410799],
    [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408,
     701980252875 / 199316789632],
    [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])


@njit(cache=True, error_model="numpy")
def run_dopri(X0, T, rtol, atol, dt_noise, n, d, anchors, off_true, off_model, geo, ctl, tmin,
              tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v,
              noise_t):
    """Dormand-Prince 5(4) with scipy's RK45 step control, compiled around :func:`deriv`.

    The same algorithm as ``scipy.integrate.solve_ivp(method="RK45", t_eval=T, rtol, atol)``
    (initial step, error norm, step factors, quartic dense output at ``T``), without a
    Python call per evaluation. ``T`` ascending from the start time. Returns
    ``(Xs (len(T), len(X0)), status)``: 0 on success, -1 when the step became too small (the
    rows not reached are left as they are).
    """
    N = X0.shape[0]
    NT = T.shape[0]
    na = alg_offsets(n, d)[9]
    Xs = np.zeros((NT, N))
    Kst = np.zeros((7, N))  # stages; entries of states that do not evolve stay zero
    y = X0.copy()
    ynew = X0.copy()
    yt = X0.copy()
    f1 = np.zeros(N)
    fcur = np.zeros(N)  # f(t, y)
    alg = np.empty(na)
    W = np.empty(ws_size(n, d))
    t = T[0]
    tb = T[NT - 1]
    deriv(t, y, fcur, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
          fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t,
          dt_noise, W)
    interval = abs(tb - t)
    if interval == 0.0:
        for r in range(NT):
            Xs[r] = y
        return Xs, 0
    # initial step (scipy's select_initial_step, order 4)
    d0 = 0.0
    d1 = 0.0
    for q in range(N):
        sc = atol + abs(y[q]) * rtol
        d0 += (y[q] / sc) ** 2
        d1 += (fcur[q] / sc) ** 2
    d0 = math.sqrt(d0 / N)
    d1 = math.sqrt(d1 / N)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    for q in range(N):
        yt[q] = y[q] + h0 * fcur[q]
    deriv(t + h0, yt, f1, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin, tmax, est,
          fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v, noise_t,
          dt_noise, W)
    d2 = 0.0
    for q in range(N):
        sc = atol + abs(y[q]) * rtol
        d2 += ((f1[q] - fcur[q]) / sc) ** 2
    d2 = math.sqrt(d2 / N) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    h_abs = min(100.0 * h0, h1, interval)
    ie = 0
    while True:
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted = False
        rejected = False
        h = 0.0
        t_new = t
        while not accepted:
            if h_abs < min_step:
                return Xs, -1
            t_new = t + h_abs
            if t_new > tb:
                t_new = tb
            h = t_new - t
            h_abs = abs(h)
            for q in range(N):
                Kst[0, q] = fcur[q]
            for s in range(1, 6):
                for q in range(N):
                    acc = 0.0
                    for j in range(s):
                        acc += Kst[j, q] * _DP_A[s, j]
                    yt[q] = y[q] + acc * h
                deriv(t + _DP_C[s] * h, yt, Kst[s], alg, n, d, anchors, off_true, off_model,
                      geo, ctl, tmin, tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp,
                      noise_p, noise_v, noise_t, dt_noise, W)
            for q in range(N):
                acc = 0.0
                for j in range(6):
                    acc += h * Kst[j, q] * _DP_B[j]
                ynew[q] = y[q] + acc
            deriv(t + h, ynew, f1, alg, n, d, anchors, off_true, off_model, geo, ctl, tmin,
                  tmax, est, fcode, fprm, capstan, fconst, tkind, tprm, twp, noise_p, noise_v,
                  noise_t, dt_noise, W)
            en = 0.0
            for q in range(N):
                Kst[6, q] = f1[q]
                err = 0.0
                for j in range(7):
                    err += Kst[j, q] * _DP_E[j]
                sc = atol + max(abs(y[q]), abs(ynew[q])) * rtol
                en += (err * h / sc) ** 2
            en = math.sqrt(en / N)
            if en < 1.0:
                factor = 10.0 if en == 0.0 else min(10.0, 0.9 * en ** -0.2)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(0.2, 0.9 * en ** -0.2)
                rejected = True
        # dense output (scipy's RkDenseOutput) at the requested times in (t, t_new]
        while ie < NT and T[ie] <= t_new:
            x = (T[ie] - t) / h
            x2 = x * x
            x3 = x2 * x
            x4 = x3 * x
            for q in range(N):
                acc = 0.0
                for j in range(7):
                    acc += Kst[j, q] * (_DP_P[j, 0] * x + _DP_P[j, 1] * x2 + _DP_P[j, 2] * x3
                                        + _DP_P[j, 3] * x4)
                Xs[ie, q] = y[q] + h * acc
            ie += 1
        t = t_new
        for q in range(N):
            y[q] = ynew[q]
            fcur[q] = f1[q]
        if t >= tb:
            break
    return Xs, 0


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
    buf = np.empty(3 * d)
    for s in range(N):
        _traj(T[s], kind, tp, wp, d, buf, 0)
        for j in range(d):
            P[s, j] = buf[j]
            V[s, j] = buf[d + j]
            A[s, j] = buf[2 * d + j]
    return P, V, A
