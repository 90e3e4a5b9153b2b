"""The tread on the road's pieces under a deck (issue 28; docs/model.md §3, `vehicle_fmu.tread`).

A road piece (lo, hi, wa, g) is a fully supporting line at rest: Delta = d + wa + g (xi - lo) - h(xi),
a line minus the circle cap, the closed form of `vehicle_fmu.tread_lines.line_load` with p = 0 and the
loaded set Delta > emin (one interval).  Delta is concave on a piece, so a piece loaded at both ends is
loaded all along, and a run of such pieces integrates in one closed form.  What does not depend on the
compression is computed once per contact (`ramp_prep`): each piece's length, elevation integral, w - h
at its ends and its largest w - h, the square roots of its ends, and, as the tread force asks for them,
the integrals S of sqrt(r0^2 - xi^2) at its ends (shared by consecutive pieces; the same bits as
`vehicle_fmu.chord.S_int`).  A piece loaded in part (`piece_load`) is `line_load`'s road case, operation
for operation, with S at its fixed end from there and the derivative only of an end that moves.
``vehicle_fmu/c/tread_road.c`` is the same in C, operation for operation.
"""
from __future__ import annotations

import math

from .chord import S_of, line_cap_max, line_span

_INF = float("inf")


def ramp_prep(r0, ramps):
    """What the tread force needs of the road pieces that does not depend on the compression, once per
    contact (`vehicle_fmu.tire.FlexibleRollerTire.contact`), not per belt iteration: (M, top, rows, S)
    with rows per piece (L, W, ul, ur, m, inner, sl, sr): its length, the integral of its elevation,
    w - h at its ends, the largest w - h on it and whether that lies inside (h'(lo) < g < h'(hi)), and
    sqrt(r0^2 - xi^2) at its ends; M the largest m, top the highest end of a piece (the belt bracket's);
    S the integral `S_int` at each piece's ends (lo, hi), None until `piece_S` computes it."""
    rows = []
    M = top = -_INF
    r2 = r0 * r0
    prev = sr = None
    for lo, hi, wa, g in ramps:
        L = hi - lo
        wb = wa + g * L
        sl = sr if lo == prev else math.sqrt(r2 - lo * lo)  # consecutive pieces share their end
        sr = math.sqrt(r2 - hi * hi)
        prev = hi
        ul = wa - (r0 - sl)
        ur = wb - (r0 - sr)
        inner = g * sl > lo and g * sr < hi  # the slope of the cap h' = xi / sqrt(r0^2 - xi^2) passes g
        m = line_cap_max(r0, wa, g, lo, lo, hi) if inner else (ul if ul > ur else ur)
        rows.append((L, 0.5 * L * (wa + wb), ul, ur, m, inner, sl, sr))
        if m > M:
            M = m
        if wa > top:  # a piece's highest point is one of its ends
            top = wa
        if wb > top:
            top = wb
    return M, top, rows, [None] * (2 * len(ramps))


def piece_S(r2, r0, ramps, prep, k, e):
    """`S_int` at end e (0: lo, 1: hi) of piece k, computed once per contact (`ramp_prep`'s S) and
    shared with the neighbouring piece that starts (ends) there."""
    S = prep[3]
    v = S[2 * k + e]
    if v is None:
        x = ramps[k][e]
        v = S_of(r2, r0, x, prep[2][k][6 + e])
        S[2 * k + e] = v
        if e:
            if k + 1 < len(ramps) and ramps[k + 1][0] == x:
                S[2 * k + 2] = v
        elif k > 0 and ramps[k - 1][1] == x:
            S[2 * k - 1] = v
    return v


def piece_load(tire, A, g, e0, lo, hi, emin, ramps, prep, k):
    """`vehicle_fmu.tread_lines.line_load(tire, A, g, e0, 0.0, lo, hi, False, emin)` of road piece k,
    operation for operation: (q, dq/dd) or None.  S at an end of the piece is `piece_S`; the square
    root at a crossing serves its S and its derivative; an end's derivative is computed only where
    line_load uses it (a crossing, e0 > 0)."""
    r0 = tire.r0
    r2 = r0 * r0
    Ktr = tire.K_tr
    CT = tire.C_T
    span = line_span(r0, A - emin, g)  # Delta > emin
    if span is None:
        return None
    alpha, beta = lo, hi
    ia = span[0] > alpha
    ib = span[1] < beta
    if ia:
        alpha = span[0]
    if ib:
        beta = span[1]
    if beta <= alpha:
        return None
    L = beta - alpha
    X1 = 0.5 * L * (alpha + beta)
    if ib:
        sb = math.sqrt(r2 - beta * beta)
        Sb = S_of(r2, r0, beta, sb)
    else:
        Sb = piece_S(r2, r0, ramps, prep, k, 1)
    if ia:
        sa = math.sqrt(r2 - alpha * alpha)
        Sa = S_of(r2, r0, alpha, sa)
    else:
        Sa = piece_S(r2, r0, ramps, prep, k, 0)
    q = Ktr * ((A - r0) * L + g * X1 + (Sb - Sa)) + CT * (e0 * L + 0.0 * X1)
    dq = Ktr * L
    if e0 > 0.0:  # an end where Delta = 0 moves with d, and the integrand jumps there by C e0
        if ib and beta < r0:
            db = -1.0 / (g - beta / sb)
            if db != 0.0:
                dq += CT * (e0 + 0.0 * beta) * db
        if ia and -r0 < alpha:
            da = -1.0 / (g - alpha / sa)
            if da != 0.0:
                dq -= CT * (e0 + 0.0 * alpha) * da
    if q < 0.0:  # round-off only
        q = 0.0
    return q, dq


def road_load(tire, d, e0, emin, ramps, prep, Q, dQ):
    """Q and dQ/dd (per unit 1/(2a)) with the road pieces' loads added, d = c - f_b, the deck at rest
    (dDelta/dt = e0, loaded where Delta > emin): runs of consecutive pieces loaded all along in one
    closed form (a run ends where the next piece does not start at its end: the decks on either side
    of the joint), pieces loaded in part by `piece_load`, the others skipped."""
    r0 = tire.r0
    r2 = r0 * r0
    Ktr = tire.K_tr
    CT = tire.C_T
    rows = prep[2]
    run = False
    k0 = k1 = 0
    run_L = run_W = 0.0
    for k, (lo, hi, wa, g) in enumerate(ramps):
        L, W, ul, ur, m, inner, _, _ = rows[k]
        if run and lo != ramps[k - 1][1]:  # not where the run ends (the other deck): the run ends there
            run = False
            q = Ktr * ((d - r0) * run_L + run_W + piece_S(r2, r0, ramps, prep, k1, 1)
                       - piece_S(r2, r0, ramps, prep, k0, 0)) + CT * e0 * run_L
            Q += q if q > 0.0 else 0.0
            dQ += Ktr * run_L
        if d + ul > emin and d + ur > emin:
            if not run:
                run, k0, run_L, run_W = True, k, 0.0, 0.0
            run_L += L
            run_W += W
            k1 = k
            continue
        if run:
            run = False
            q = Ktr * ((d - r0) * run_L + run_W + piece_S(r2, r0, ramps, prep, k1, 1)
                       - piece_S(r2, r0, ramps, prep, k0, 0)) + CT * e0 * run_L
            Q += q if q > 0.0 else 0.0
            dQ += Ktr * run_L
        if d + ul > emin or d + ur > emin or (inner and d + m > emin):
            r = piece_load(tire, d + wa - g * lo, g, e0, lo, hi, emin, ramps, prep, k)
            if r is not None:
                Q += r[0]
                dQ += r[1]
    if run:
        q = Ktr * ((d - r0) * run_L + run_W + piece_S(r2, r0, ramps, prep, k1, 1)
                   - piece_S(r2, r0, ramps, prep, k0, 0)) + CT * e0 * run_L
        Q += q if q > 0.0 else 0.0
        dQ += Ktr * run_L
    return Q, dQ
