"""The tread on the road's pieces under a deck (issue 28; docs/model.md §3, `vehicle_fmu.tread`).

A road piece (lo, hi, wa, g) is a fully supporting line at rest: Delta = d + wa + g (xi - lo) - h(xi),
a line minus the circle cap, the closed form of `vehicle_fmu.tread_lines.line_load` with p = 0 and the
loaded set Delta > emin (one interval).  Delta is concave on a piece, so a piece loaded at both ends is
loaded all along.  What does not depend on the compression is computed once per contact (`ramp_prep`):
each piece's length, elevation integral, w - h at its ends and its largest w - h, and the square roots
of its ends.  All pieces' loads are one closed form (`road_load`): the loaded length, the elevation's
integral over it and the integral of sqrt(r0^2 - xi^2) over the loaded intervals, each interval running
on across the pieces that meet (an interval ends at a crossing, `piece_part`, or where the next piece is
not loaded from its start), one asin per interval (`S_diff`).
``vehicle_fmu/c/tread_road.c`` is the same in C, operation for operation.
"""
from __future__ import annotations

import math

from cosim_common.pmath import asin  # the C model's own (pm_asin): the same bits

from .chord import S_of, line_span

_INF = float("inf")


def inner_max(r0, wa, g, lo, hi, ul, ur):
    """`line_cap_max(r0, wa, g, lo, lo, hi)` of a piece whose top lies inside it, with
    sqrt(r0^2 - xs^2) = r0 / sqrt(1 + g^2) at the top xs = g r0 / sqrt(1 + g^2) (one square root, not
    two); at an xs clipped to an end (round-off), that end's ul or ur (line_cap_max's bits there)."""
    t = math.sqrt(1.0 + g * g)
    xs = g * r0 / t
    if xs < lo:
        return ul
    if xs > hi:
        return ur
    return wa + g * (xs - lo) - (r0 - r0 / t)


def S_diff(r2, r0, xa, sa, xb, sb):
    """S(xb) - S(xa), the integral of sqrt(r0^2 - xi^2) from xa to xb given sa, sb, its values there:
    one asin by asin(u) - asin(v) = asin(u sqrt(1 - v^2) - v sqrt(1 - u^2)) (u = xb / r0, v = xa / r0)
    where u^2 + v^2 <= 1/2 (the difference at most pi/3 if of opposite signs, pi/4 if not: far from
    asin's edge), else `S_of` at each end."""
    if xa * xa + xb * xb <= 0.5 * r2:
        return 0.5 * ((xb * sb - xa * sa) + r2 * asin((xb * sa - xa * sb) / r2))
    return S_of(r2, r0, xb, sb) - S_of(r2, r0, xa, sa)


def ramp_prep(r0, ramps):
    """What the tread force needs of the road pieces that does not depend on the compression, once per
    contact (`vehicle_fmu.tire.FlexibleRollerTire.contact`), not per belt iteration: (M, top, rows)
    with rows per piece (L, W, ul, ur, m, sl, sr): its length, the integral of its elevation, w - h at
    its ends (the piece is loaded all along where both exceed emin - d), the largest w - h on it (at an
    end, or inside where h'(lo) < g < h'(hi): loaded somewhere where m > emin - d), and
    sqrt(r0^2 - xi^2) at its ends; M the largest m, top the highest end of a piece (the belt bracket's)."""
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
        m = ul if ul > ur else ur
        if g * sl > lo and g * sr < hi:  # the slope of the cap h' = xi / sqrt(r0^2 - xi^2) passes g
            top_in = inner_max(r0, wa, g, lo, hi, ul, ur)
            if top_in > m:
                m = top_in
        rows.append((L, 0.5 * L * (wa + wb), ul, ur, m, sl, sr))
        if m > M:
            M = m
        if wa > top:  # a piece's highest point is one of its ends
            top = wa
        if wb > top:
            top = wb
    return M, top, rows


def line_root(r0, A, g, up):
    """`line_span`'s upper (up) or lower end where that end is a root on the cap, the same bits, or None
    where line_span's other branches would decide (D <= 0, the root off the cap)."""
    m = r0 - A
    D = g * g * r0 * r0 + A * (2.0 * r0 - A)
    if D <= 0.0:
        return None
    sD = math.sqrt(D)
    mg = m * g
    if mg >= 0.0:
        q = mg + sD
        x = q / (1.0 + g * g) if up else -A * (2.0 * r0 - A) / q
    else:
        q = mg - sD
        x = -A * (2.0 * r0 - A) / q if up else q / (1.0 + g * g)
    if not m - g * x >= 0.0:
        return None
    return x


def piece_part(r0, CT, A, g, e0, lo, hi, emin, side):
    """The part of a road piece loaded in part: `line_span`'s interval of Delta > emin on [lo, hi]
    (A = d + wa - g lo; side 1: lo is loaded and hi not, so the interval ends at the upper root, 2: it
    starts at the lower root, 0: either, line_span), as ``(ends, (alpha, beta, sa, sb, dqe))`` with ends = ia + 2 ib (an end at a
    crossing), or None (nothing loaded).  At a crossing Delta = emin, so sqrt(r0^2 - xi^2) =
    (r0 - (A - emin)) - g xi there (no square root); dqe: the derivative's part of the ends that move
    with d (e0 > 0).  `vehicle_fmu.tread_lines.line_load`'s road case, rearranged."""
    alpha, beta = lo, hi
    ia = ib = False
    x = line_root(r0, A - emin, g, side == 1) if side else None
    if x is not None:  # one root: the concave Delta crosses once
        if side == 1:
            ib = x < hi
            if ib:
                beta = x
        else:
            ia = x > lo
            if ia:
                alpha = x
    else:
        span = line_span(r0, A - emin, g)  # Delta > emin
        if span is None:
            return None
        ia = span[0] > alpha
        ib = span[1] < beta
        if ia:
            alpha = span[0]
        if ib:
            beta = span[1]
    if beta <= alpha:
        return None
    m = r0 - (A - emin)
    sa = m - g * alpha if ia else 0.0
    sb = m - g * beta if ib else 0.0
    dqe = 0.0
    if e0 > 0.0:  # an end where Delta = emin moves with d, and the integrand jumps there by C e0
        if ib and beta < r0:
            db = -sb / (g * sb - beta)  # -1 / (g - beta / sb): one division
            if db != 0.0:
                dqe += CT * e0 * db
        if ia and -r0 < alpha:
            da = -sa / (g * sa - alpha)
            if da != 0.0:
                dqe -= CT * e0 * da
    return int(ia) + 2 * int(ib), (alpha, beta, sa, sb, dqe)


def road_load(tire, d, e0, emin, ramps, prep, Q, dQ):
    """Q and dQ/dd (per unit 1/(2a)) with the road pieces' load added, d = c - f_b, the deck at rest
    (dDelta/dt = e0, loaded where Delta > emin), one closed form for all pieces:
    Ktr ((d - r0) L + W + S) + C e0 L with L the loaded length, W the integral of the elevation over it
    and S the sum of the integrals of sqrt(r0^2 - xi^2) over the loaded intervals (`S_diff`).  A piece loaded at both ends is loaded all along (Delta is concave on it); one loaded in part
    takes `piece_part`'s interval; the others add nothing.  Where a loaded interval ends at a piece's end
    and the next piece's starts there (the pieces meet: not so across the joint), the interval goes on."""
    r0 = tire.r0
    r2 = r0 * r0
    Ktr = tire.K_tr
    CT = tire.C_T
    rows = prep[2]
    thr = emin - d  # loaded where w - h > emin - d
    L_sum = W_sum = S_sum = dqe = xa = sa = 0.0
    pend = False  # the interval open at xa (sa its root) reached the previous piece's hi
    found = False
    pt = None
    for k, (lo, hi, wa, g) in enumerate(ramps):
        L, W, ul, ur, m, sl, _ = rows[k]
        left, right = ul > thr, ur > thr
        if left and right:  # loaded at both ends
            ends = 0
        elif left or right or m > thr:  # loaded somewhere
            r = piece_part(r0, CT, d + wa - g * lo, g, e0, lo, hi, emin, 1 if left else (2 if right else 0))
            if r is None:
                ends = -1
            else:
                ends, pt = r
                L = pt[1] - pt[0]
                W = L * (wa + g * (0.5 * (pt[0] + pt[1]) - lo))
                dqe += pt[4]
        else:
            ends = -1
        if ends < 0:
            if pend:
                S_sum += S_diff(r2, r0, xa, sa, ramps[k - 1][1], rows[k - 1][6])
                pend = False
            continue
        if not (pend and not ends & 1 and lo == ramps[k - 1][1]):  # else the open interval goes on
            if pend:
                S_sum += S_diff(r2, r0, xa, sa, ramps[k - 1][1], rows[k - 1][6])
            xa = pt[0] if ends & 1 else lo
            sa = pt[2] if ends & 1 else sl
        if ends & 2:
            S_sum += S_diff(r2, r0, xa, sa, pt[1], pt[3])
            pend = False
        else:
            pend = True
        L_sum += L
        W_sum += W
        found = True
    if pend:
        S_sum += S_diff(r2, r0, xa, sa, ramps[-1][1], rows[-1][6])
    if found:
        q = Ktr * ((d - r0) * L_sum + W_sum + S_sum) + CT * e0 * L_sum
        Q += q if q > 0.0 else 0.0  # q < 0: round-off only
        dQ += Ktr * L_sum + dqe
    return Q, dQ
