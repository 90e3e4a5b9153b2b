"""Time kept without drift over steps of any length (runtime: shipped in both FMUs).

A clock is an integer count of internal steps of dt plus the sum of the steps of other
lengths (the shorter last steps of communication steps that are not a multiple of dt).  That
sum is kept as a Neumaier-compensated pair ``(s, c)``: ``s + c`` equals the exact sum of the
added floats to within about one unit in the last place of the total, however many are added
(a plain running sum drifts by up to one rounding per addition).
"""
from __future__ import annotations

ZERO = (0.0, 0.0)  # an empty sum


def add(part, h):
    """``part`` (s, c) plus the float ``h``: the new compensated pair."""
    s, c = part
    t = s + h
    if abs(s) >= abs(h):
        c += (s - t) + h
    else:
        c += (h - t) + s
    return t, c


def total(part):
    """The value of a compensated pair."""
    return part[0] + part[1]
