"""The tread on a sloped line (docs/model.md §3, `vehicle_fmu.tread`): a line minus the circle cap,
Delta(xi) = A + g xi - h(xi), concave, so its loaded part is one interval with elementary force and
moment integrals.  The bridged gaps' virtual surfaces (`bridge`) and the road's pieces under the decks
(issue 28, `vehicle_fmu.tread_road.road_load`, rearranged) both take this closed form (`line_load`);
`supported_length` is the supported patch of the "supported" patch-length reading.
``vehicle_fmu/c/tread.c`` is the same in C.
"""
from __future__ import annotations

import math

from .chord import S_int, T_int, line_contact, line_interval

_INF = float("inf")


def bridge(tire, c_minus_fb, ydot_w, gap):
    """Integral of the tread force over one bridged gap, per unit 1/(2a) (as Q in _tread_force).

    The virtual surface is the line through the two gap edges; with d = c - f_b,
    Delta(xi) = A + g xi - h(xi) and dDelta/dt = e0 + p xi are linear-minus-cap and linear.  The
    loaded set (Delta > 0 and K Delta + C dDelta/dt > 0) is the intersection of two
    line-above-cap intervals and the gap.  Returns (q, dq/dd, P_a, P_b, dP_a/dd, dP_b/dd):
    the force, its lever-rule shares to the supports before and after the gap, and their
    derivatives (all times beta).
    """
    lo, hi, za, zb, wa, va, wb, vb = gap
    Lg = zb - za
    g = (wb - wa) / Lg
    p = (vb - va) / Lg
    A = c_minus_fb + wa - g * za
    e0 = (va - ydot_w) - p * za
    r = line_load(tire, A, g, e0, p, lo, hi, True)
    if r is None:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    q, dq, mom, dm = r
    bw = tire.bridging
    Pa = bw * (zb * q - mom) / Lg
    Pb = bw * (mom - za * q) / Lg
    dPa = bw * (zb * dq - dm) / Lg
    dPb = bw * (dm - za * dq) / Lg
    return bw * q, bw * dq, Pa, Pb, dPa, dPb


def line_load(tire, A, g, e0, p, lo, hi, moment):
    """Tread load over [lo, hi] on a sloped surface, per unit 1/(2a): Delta(xi) = A + g xi - h(xi),
    dDelta/dt = e0 + p xi, a line minus the circle cap and a line (a bridged gap's virtual surface,
    `bridge`).  The loaded set (Delta > 0 and K Delta + C dDelta/dt > 0) is the intersection of two
    line-above-cap intervals and [lo, hi].  Returns None if it is empty, else (q, dq/dd, m, dm/dd):
    the force, its first moment about xi = 0 and their derivatives with respect to A (m and dm/dd
    are 0.0 unless ``moment``).  A road piece, a surface at rest (p = 0), is loaded where
    Delta > emin, one interval: `vehicle_fmu.tread_road.road_load`, this closed form rearranged."""
    r0 = tire.r0
    r2 = r0 * r0
    Ktr = tire.K_tr
    CT = tire.C_T
    alpha, beta = lo, hi
    da = db = 0.0  # moving ends set by Delta = 0 (the integrand jumps there by C dDelta/dt)
    ratio = CT / Ktr
    I1 = line_interval(r0, A, g)                           # Delta > 0
    if I1 is None:
        return None
    I2 = line_interval(r0, A + ratio * e0, g + ratio * p)  # K Delta + C dDelta/dt > 0
    if I2 is None:
        return None
    if I2[0] > alpha:
        alpha = I2[0]
    if I1[0] > alpha:
        alpha, da = I1[0], I1[2]
    if I2[1] < beta:
        beta = I2[1]
    if I1[1] < beta:
        beta, db = I1[1], I1[3]
    if beta <= alpha:
        return None
    L = beta - alpha
    X1 = 0.5 * L * (alpha + beta)                                 # int xi
    S = S_int(r2, r0, beta) - S_int(r2, r0, alpha)                # int sqrt(r0^2 - xi^2)
    q = Ktr * ((A - r0) * L + g * X1 + S) + CT * (e0 * L + p * X1)
    dq = Ktr * L
    mom = dm = 0.0
    if moment:
        X2 = L * (alpha * alpha + alpha * beta + beta * beta) / 3.0   # int xi^2
        T = T_int(r2, beta) - T_int(r2, alpha)                        # int xi sqrt(r0^2 - xi^2)
        mom = Ktr * ((A - r0) * X1 + g * X2 + T) + CT * (e0 * X1 + p * X2)
        dm = Ktr * X1
    if db != 0.0:
        jb = CT * (e0 + p * beta)  # integrand at the end, where Delta = 0
        dq += jb * db
        if moment:
            dm += jb * beta * db
    if da != 0.0:
        ja = CT * (e0 + p * alpha)
        dq -= ja * da
        if moment:
            dm -= ja * alpha * da
    if q < 0.0:  # round-off only
        q = 0.0
    return q, dq, mom, dm


def supported_length(tire, c_minus_fb, segs, gaps, a, ramps=None):
    """Supported length of the patch [m] and its derivative with respect to c - f_b [-].

    Variable patch: the contact length on the real supports (where Delta > 0) plus beta times
    that on the virtual surfaces; on flat ground this is 2a.  Frozen patch: 2 a_static minus
    (1 - beta) times the length of the gaps inside [-a_static, a_static] (depends on the wheel
    position only).
    """
    r0 = tire.r0
    bw = tire.bridging
    if not tire.patch_variable:
        L = 2.0 * a
        for lo, hi, za, zb, wa, va, wb, vb in gaps:
            x0 = lo if lo > -a else -a
            x1 = hi if hi < a else a
            if x1 > x0:
                L -= (1.0 - bw) * (x1 - x0)
        return L, 0.0
    L = 0.0
    dL = 0.0
    for lo, hi, w, wdot, tag in segs:
        d = c_minus_fb + w
        if d <= 0.0:
            continue
        rho = math.sqrt(d * (2.0 * r0 - d)) if d < r0 else r0
        alpha = lo if lo > -rho else -rho
        beta = hi if hi < rho else rho
        if beta <= alpha:
            continue
        L += beta - alpha
        if rho < r0:
            slope = (r0 - d) / rho  # d rho / d(c - f_b)
            if beta == rho:
                dL += slope
            if alpha == -rho:
                dL += slope
    if ramps:
        for lo, hi, wa, g in ramps:  # sloped road pieces: real supports
            lc = line_contact(r0, c_minus_fb + wa - g * lo, g, lo, hi)
            if lc is not None:
                L += lc[0]
                dL += lc[1]
    if bw > 0.0:
        for lo, hi, za, zb, wa, va, wb, vb in gaps:
            g = (wb - wa) / (zb - za)
            lc = line_contact(r0, c_minus_fb + wa - g * za, g, lo, hi)
            if lc is not None:
                L += bw * lc[0]
                dL += bw * lc[1]
    return L, dL

