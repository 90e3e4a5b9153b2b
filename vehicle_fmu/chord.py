"""Circle geometry of the flexible-roller tread (docs/model.md §3): the cap h(xi) = r0 - sqrt(r0^2 - xi^2)
of a tire of free radius r0, where a straight line lies above it, and the elementary integrals over
it that the closed-form contact (`vehicle_fmu.tread`) is made of.  ``vehicle_fmu/c/chord.c`` is the
same in C, operation for operation.
"""
from __future__ import annotations

import math

from cosim_common.pmath import asin  # the C model's own (pm_asin): the same bits


def half_chord(r0, e):
    """Half-length [m] of the chord at depth e [m] below the top of a circle of radius r0 [m]."""
    if e <= 0.0:
        return 0.0
    if e >= r0:
        return r0
    return math.sqrt(e * (2.0 * r0 - e))


def line_span(r0, A, g):
    """Where the line A + g xi lies above the tread's circle cap h(xi) = r0 - sqrt(r0^2 - xi^2), |xi| <= r0.

    ``Delta(xi) = A + g xi - h(xi)`` is concave, so the set is one interval: ``(lo, hi)``, or None.
    """
    m = r0 - A
    D = g * g * r0 * r0 + A * (2.0 * r0 - A)  # quarter discriminant, written without cancellation
    if D <= 0.0:
        return (-r0, r0) if A >= r0 else None
    sD = math.sqrt(D)
    mg = m * g
    den = 1.0 + g * g
    prod = -A * (2.0 * r0 - A)  # (m^2 - r0^2): product of the roots times (1 + g^2)
    if mg >= 0.0:
        q = mg + sD
        x_hi = q / den
        x_lo = prod / q
    else:
        q = mg - sD
        x_lo = q / den
        x_hi = prod / q
    # a root is a crossing of the cap (lower arc) where the line lies below the axle height r0
    lo_cap = m - g * x_lo >= 0.0
    hi_cap = m - g * x_hi >= 0.0
    if lo_cap and hi_cap:
        lo, hi = x_lo, x_hi
    elif hi_cap or lo_cap:
        x = x_hi if hi_cap else x_lo
        slope = g - x / math.sqrt(max(r0 * r0 - x * x, 0.0))
        lo, hi = (-r0, x) if slope < 0.0 else (x, r0)
    else:
        return (-r0, r0)
    lo = max(lo, -r0)
    hi = min(hi, r0)
    if hi <= lo:
        return None
    return lo, hi


def line_interval(r0, A, g):
    """`line_span` with the derivatives of its ends with respect to A: ``(lo, hi, dlo, dhi)``
    (0 where an end is the rim xi = +-r0 rather than a crossing of the cap), or None.
    """
    span = line_span(r0, A, g)
    if span is None:
        return None
    lo, hi = span
    dlo = dhi = 0.0
    if -r0 < lo:  # dxi/dA = -1 / Delta'(xi) at a crossing
        sq = math.sqrt(r0 * r0 - lo * lo)
        dlo = -1.0 / (g - lo / sq)
    if hi < r0:
        sq = math.sqrt(r0 * r0 - hi * hi)
        dhi = -1.0 / (g - hi / sq)
    return lo, hi, dlo, dhi


def line_cap_max(r0, base, g, origin, lo, hi):
    """Largest value on [lo, hi] of the line base + g (xi - origin) minus the circle cap h(xi).

    The line minus the cap is concave with its top where h'(xi) = g, xi = g r0 / sqrt(1 + g^2); the
    maximum on the interval is there or at the nearer end.  Used for the virtual surfaces of bridged
    gaps and for the sloped road pieces on the decks (`vehicle_fmu.tread`)."""
    xs = g * r0 / math.sqrt(1.0 + g * g)
    xs = lo if xs < lo else (hi if xs > hi else xs)
    return base + g * (xs - origin) - (r0 - math.sqrt(r0 * r0 - xs * xs))


def line_contact(r0, A, g, lo, hi):
    """Length [m] of {xi in [lo, hi]: A + g xi > h(xi)} and its derivative with respect to A [-]
    (ends at lo, hi fixed), or None if it is empty."""
    I1 = line_interval(r0, A, g)
    if I1 is None:
        return None
    alpha, beta = I1[0], I1[1]
    dalpha, dbeta = I1[2], I1[3]
    if lo >= alpha:
        alpha, dalpha = lo, 0.0
    if hi <= beta:
        beta, dbeta = hi, 0.0
    if beta > alpha:
        return beta - alpha, dbeta - dalpha
    return None


def S_int(r2, r0, x):
    """Integral of sqrt(r0^2 - xi^2) from 0 to x."""
    return 0.5 * (x * math.sqrt(r2 - x * x) + r2 * asin(x / r0))


def S_of(r2, r0, x, sq):
    """`S_int` with sq = sqrt(r2 - x^2) known (the same bits)."""
    return 0.5 * (x * sq + r2 * asin(x / r0))


def T_int(r2, x):
    """Integral of xi sqrt(r0^2 - xi^2) from 0 to x, minus its value at 0: -(r0^2 - x^2)^(3/2) / 3."""
    u = r2 - x * x
    return -u * math.sqrt(u) / 3.0



def flat_tread(r0, f):
    """Flat-ground tread force per unit K_tr for the variable patch, F(f) / K_tr [m], and its
    derivative dF/df / K_tr [-]."""
    a = half_chord(r0, f)
    if a <= 0.0:
        return 0.0, 0.0
    # integral of Delta over |xi| < a:  G = a (f - r0) + r0^2 asin(a / r0)
    G = a * (f - r0) + r0 * r0 * asin(a / r0)
    F = G / (2.0 * a)
    dF = 1.0 - F * (r0 - f) / (a * a)
    return F, dF

