"""Brute-force grid quadratures of the tire contact: independent references the tests compare the
closed forms of `vehicle_fmu.tread` against (moved out of the vehicle package: only tests use them)."""
from __future__ import annotations

import math


def grid_contact(tire, y_w, ydot_w, segs, f_b, dxi=1e-3):
    """Contact force on a grid of cells of length <= dxi, each weighted by the exact fraction of
    its length on a supporting segment (docs/model.md §3, literally), at a *given* belt displacement.

    An independent check of `FlexibleRollerTire._tread_force`; returns the force on each segment [N]
    and the tread deflection f [m] taken as the largest cell value.
    """
    import numpy as np

    r0 = tire.r0
    n = int(math.ceil(2 * r0 / dxi))
    edges = np.linspace(-r0, r0, n + 1)
    mid = 0.5 * (edges[1:] + edges[:-1])
    h = r0 - np.sqrt(r0 * r0 - mid * mid)
    c = tire.y_Ts - y_w - f_b
    forces = []
    deltas = []
    frac = []
    for lo, hi, w, wdot, tag in segs:
        fr = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None)
        delta = c + w - h
        frac.append(fr)
        deltas.append((delta, wdot - ydot_w))
    f = max(float(np.max(np.where(fr > 0, d, -np.inf))) for fr, (d, _) in zip(frac, deltas))
    if f <= 0:
        return [0.0] * len(segs), 0.0
    a = math.sqrt(f * (2 * r0 - f)) if tire.patch_variable else tire.a_static
    kT, cT = tire.K_tr / (2 * a), tire.C_T / (2 * a)
    for fr, (delta, dd) in zip(frac, deltas):
        integrand = np.where(delta > 0, np.maximum(0.0, kT * delta + cT * dd), 0.0)
        forces.append(float(np.sum(integrand * fr)))
    return forces, f


def grid_contact_gaps(tire, y_w, ydot_w, segs, gaps, f_b, dxi=1e-4):
    """Brute-force counterpart of `FlexibleRollerTire._tread_force` with bridged gaps and the
    supported patch length, at a *given* belt displacement: a grid of cells of length <= dxi,
    each weighted by the exact fraction of its length on each segment and in each gap.

    Independent of the closed forms (nothing but the definitions in the module docstring): on a
    gap the virtual surface and its velocity are interpolated linearly between the gap edges at
    the cell midpoint, the cell's force is beta max(0, k_T Delta + c_T dDelta/dt) for Delta > 0,
    and it goes to the two supports by the lever rule at the midpoint.  Returns

    * ``seg`` : force on each segment [N] (list, order of ``segs``),
    * ``shares`` : the lever-rule shares [P_a, P_b] of each gap [N],
    * ``f`` : the patch-setting tread deflection [m] (largest real cell value, moved towards
      the largest virtual one by beta),
    * ``L`` : the length [m] K_tr and C_T are spread over (2a, or the supported length).

    The error is first order in dxi (partial cells at the edges); the integrands have kinks at
    the loaded-set ends, so the midpoint rule does not reach second order.
    """
    import numpy as np

    r0 = tire.r0
    bw = tire.bridging
    n = int(math.ceil(2 * r0 / dxi))
    edges = np.linspace(-r0, r0, n + 1)
    mid = 0.5 * (edges[1:] + edges[:-1])
    h = r0 - np.sqrt(r0 * r0 - mid * mid)
    c = tire.y_Ts - y_w - f_b

    def frac(lo, hi):
        return np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None)

    real = []
    for lo, hi, w, wdot, tag in segs:
        real.append((frac(lo, hi), c + w - h, wdot - ydot_w))
    virt = []
    for lo, hi, za, zb, wa, va, wb, vb in gaps:
        t = (mid - za) / (zb - za)
        virt.append((frac(lo, hi), c + wa + (wb - wa) * t - h, va + (vb - va) * t - ydot_w, t))
    f = max([float(np.max(np.where(fr > 0, d, -np.inf))) for fr, d, _ in real] + [0.0])
    if bw > 0 and virt:
        fv = max(float(np.max(np.where(fr > 0, d, -np.inf))) for fr, d, _, _ in virt)
        if fv > f:
            f = f + bw * (fv - f)
    if f <= 0:
        return [0.0] * len(segs), [[0.0, 0.0] for _ in gaps], 0.0, 0.0
    a = math.sqrt(f * (2 * r0 - f)) if tire.patch_variable else tire.a_static
    if not tire.patch_supported:
        L = 2 * a
    elif tire.patch_variable:
        L = sum(float(np.sum(fr * (d > 0))) for fr, d, _ in real)
        L += bw * sum(float(np.sum(fr * (d > 0))) for fr, d, _, _ in virt)
    else:
        inside = frac(-a, a)
        L = 2 * a - (1 - bw) * sum(float(np.sum(np.minimum(fr, inside))) for fr, _, _, _ in virt)
    kT, cT = tire.K_tr / L, tire.C_T / L
    seg = [float(np.sum(np.where(d > 0, np.maximum(0.0, kT * d + cT * dd), 0.0) * fr)) for fr, d, dd in real]
    shares = []
    for fr, d, dd, t in virt:
        q = bw * np.where(d > 0, np.maximum(0.0, kT * d + cT * dd), 0.0) * fr
        shares.append([float(np.sum(q * (1 - t))), float(np.sum(q * t))])
    return seg, shares, f, L
