"""The tread force of a flexible-roller tire on a piecewise-flat joint surface (docs/model.md §3).

A tire of free radius r0 at wheel position z_k meets a surface made of flat supporting
*segments* (the decks and the centre-beam tops), each at its own elevation w_s, separated by
gaps that carry nothing.  In patch coordinates xi = z - z_k the tread deflection is

    Delta(xi) = d_s - h(xi),   h(xi) = r0 - sqrt(r0^2 - xi^2),   d_s = c - f_b + w_s,

with c = y_Ts - y_w (static compression minus wheel rise) and f_b the belt displacement.  The
contact force of a segment is the integral over its part of the patch of
H(Delta) max(0, k_T Delta + c_T dDelta/dt), with dDelta/dt = -dy_w/dt + dw_s/dt constant on a
segment.

Because every segment is flat, this integral has a closed form: the loaded part of segment s is
the interval where h(xi) < d_s - delta_min, delta_min = max(0, -(c_T/k_T) dDelta/dt), clipped
to the segment, and the integral of sqrt(r0^2 - xi^2) is elementary.  This is the exact limit of
the 1 mm grid with exact cell fractions that docs/model.md describes (no staircase at all, F_T
continuous in z); ``tests/grid_reference.py`` implements that grid independently and the tests compare the
two.

Distributed stiffness (simplified formula): k_T = K_tr / (2 a), c_T = C_T / (2 a) with
a = sqrt(2 r0 f - f^2) and f = max Delta; with the patch frozen, a is the static half-length.

Joint-surface mechanisms (issue 9; docs/model.md §3, "Joint-surface mechanisms"); the defaults
(bridging 0, geometric patch) take the code path above unchanged, bit for bit:

* Bridging beta in [0, 1].  Over a gap [z_a, z_b] the tread rests on a *virtual surface*, the
  line through the two gap edges: elevation w(xi) = w_a + g (xi - z_a), g = (w_b - w_a)/(z_b - z_a),
  velocity v(xi) = v_a + p (xi - z_a) likewise (the supports' own elevation and velocity at their
  edges; the convective rate v_drive dw/dz of the sloped line is left out, as Delta_dot is the
  surface rate at fixed z everywhere in docs/model.md §3).  With d = c - f_b,

      Delta(xi) = A + g xi - h(xi),   dDelta/dt = e0 + p xi,   A = d + w_a - g z_a,
      e0 = v_a - dy_w/dt - p z_a,

  a line minus the circle cap, concave, so {Delta > 0} is one interval (the line's crossings of
  the cap, `vehicle_fmu.chord.line_interval`), and so is {k_T Delta + c_T dDelta/dt > 0} (the line
  A + (C_T/K_tr) e0 + (g + (C_T/K_tr) p) xi against the cap).  On their intersection with the gap,
  [alpha, beta], the force and its first moment are elementary:

      q = beta_b / (2a) [K_tr ((A - r0) L + g X1 + S) + C_T (e0 L + p X1)]
      m = beta_b / (2a) [K_tr ((A - r0) X1 + g X2 + T) + C_T (e0 X1 + p X2)]

  with L, X1, X2 the integrals of 1, xi, xi^2, S of sqrt(r0^2 - xi^2) and T of xi sqrt(r0^2 - xi^2)
  over [alpha, beta] (beta_b the bridging).  The lever rule gives the support before the gap
  P_a = (z_b q - m)/(z_b - z_a) and the one after P_b = (m - z_a q)/(z_b - z_a).
  Derivatives with respect to d: K_tr L (K_tr X1 for m) plus, at an end set by Delta = 0 (not by
  the damper or the gap edge), the jump C_T dDelta/dt of the integrand times the end's motion
  -1/Delta'(xi).
* The patch with bridging: f is the largest real deflection f_r (over the supports), moved
  towards the largest virtual one f_v by beta: f = f_r + beta max(0, f_v - f_r).  beta = 0 is
  today's rule; beta = 1 makes a fully bridged tire on a flat joint flat ground exactly (same
  integrand, same patch); and f cannot reach 0 while a virtual surface still carries load, which
  would make k_T = K_tr/(2a) unbounded (f_r alone does that at a lift-off over a gap).
  df/dd = 1 (beta if no real support touches).
* Supported patch length (``patch_supported``): K_tr and C_T are spread over the supported
  length L_s instead of 2a.  Variable patch: L_s = |{xi on a support: Delta > 0}| +
  beta |{xi in a gap: Delta_virtual > 0}|, the contact length with a bridged gap counting beta of
  its contact; on flat ground L_s = 2 sqrt(2 r0 d - d^2) = 2a.  dL_s/dd sums (r0 - d_s)/rho at
  each end of a real contact interval and -1/Delta'(xi) (times beta) at each end of a virtual one
  that lies inside its gap.  Frozen patch: L_s = 2 a_s - (1 - beta) |gaps inside [-a_s, a_s]|, a
  function of the wheel position only (dL_s/dd = 0).  (Not [-a, a] minus the gaps: that length
  reaches 0 while the tire still touches both gap edges, a < B/2 over a gap, and k_T with it
  would be unbounded.)  With it, F = Q / L_s and dF/dd = dQ/dd / L_s - F dL_s/dd / L_s.

The functions take the tire (`vehicle_fmu.tire.FlexibleRollerTire`, whose methods they are) for its
constants: r0, K_tr, C_T, bridging, patch_variable, patch_supported, a_static.
``vehicle_fmu/c/tread.c`` is the same in C, operation for operation.
"""
from __future__ import annotations

import math

from cosim_common.pmath import asin  # the C model's own (pm_asin): the same bits

from .chord import line_cap_max
from .tread_lines import bridge, line_load, supported_length  # noqa: F401  (bridge, line_load: the public API too)
from .tread_road import ramp_prep, road_load  # noqa: F401  (ramp_prep: tire.py's)

_INF = float("inf")


def clear(out, dout, gout, dgout):
    """Zero the per-segment and per-gap output lists that are given."""
    if out is not None:
        for k in range(len(out)):
            out[k] = 0.0
            if dout is not None:
                dout[k] = 0.0
    if gout is not None:
        for k in range(len(gout)):
            gout[k][0] = gout[k][1] = 0.0
            if dgout is not None:
                dgout[k][0] = dgout[k][1] = 0.0


def tread_force(tire, c_minus_fb, ydot_w, segs, out, dout=None, gaps=None, gout=None, dgout=None, ramps=None,
                prep=None):
    """Tread force for a given c - f_b [m].

    Parameters
    ----------
    tire : FlexibleRollerTire
        The tire (its constants; the derivatives df/d(c - f_b), da/d(c - f_b) are left in its
        ``_df_dd``, ``_da_dd`` for the belt Newton).
    c_minus_fb : float
        y_Ts - y_w - f_b [m].
    ydot_w : float
        Wheel velocity [m/s] (up +).
    segs : list of (lo, hi, w, wdot, tag)
        Supporting segments in patch coordinates [m], their elevation [m] and velocity [m/s].
    out : list or None
        If a list, the force on each segment [N] is written into it (same order as segs).
    dout : list or None
        If a list (with ``out``), the derivative of each segment's force with respect to
        c - f_b [N/m] is written into it; with ``dgout`` they add up to ``dF_dd``.
    gaps : list of (lo, hi, za, zb, wa, va, wb, vb) or None
        The gaps that reach into the patch: integration range [lo, hi] (the gap clipped to
        |xi| <= r0), true edges za < zb in patch coordinates [m], elevation [m] and velocity
        [m/s] of the support ending at za and of the one starting at zb.  Needed when
        ``bridging > 0`` (virtual surfaces) or ``patch_supported`` (gap lengths); ignored
        otherwise.
    gout, dgout : list of [P_a, P_b] or None
        Receive the force [N] a bridged gap passes to the support before (P_a) and after
        (P_b) it by the lever rule, and their derivatives [N/m] with respect to c - f_b.
    ramps : list of (lo, hi, wa, g) or None
        Sloped road pieces on the decks (`vehicle_fmu.python_backend.PythonBackend.surface_of`):
        fully supporting, fixed (dw/dt = 0), elevation wa + g (xi - lo) on [lo, hi] [m, m, m, -].
        Their force loads the rigid deck (it is in F, not in ``out``).
    prep : tuple or None
        `ramp_prep` of ``ramps`` (computed here if None).

    Returns
    -------
    F : float
        Total tread force [N] (real supports and bridged gaps).
    dF_dd : float
        Derivative of F with respect to c - f_b [N/m] (exact for the stiffness part,
        including the moving patch edges of the damping part).
    f : float
        Tread deflection [m] that sets the geometric patch (see the module docstring).
    a : float
        Patch half-length used for the distributed stiffness [m] (half the supported
        length with ``patch_supported``).
    """
    r0 = tire.r0
    # tread deflection f = max over segments of (d_s - min h on the segment)
    f = 0.0
    for lo, hi, w, wdot, tag in segs:
        xi = 0.0 if lo <= 0.0 <= hi else (lo if lo > 0.0 else hi)
        df = c_minus_fb + w - (r0 - math.sqrt(r0 * r0 - xi * xi))
        if df > f:
            f = df
    if ramps:
        if prep is None:
            prep = ramp_prep(r0, ramps)
        df = c_minus_fb + prep[0]  # the largest deflection on the road pieces
        if df > f:
            f = df
    bw = tire.bridging
    use_gaps = bool(gaps) and (bw > 0.0 or tire.patch_supported)
    dfdd = 1.0  # df / d(c - f_b)
    if use_gaps and bw > 0.0:
        # virtual surfaces: f moves from the real maximum towards the virtual one by beta
        fv = -_INF
        for lo, hi, za, zb, wa, va, wb, vb in gaps:
            g = (wb - wa) / (zb - za)
            dv = line_cap_max(r0, c_minus_fb + wa, g, za, lo, hi)
            if dv > fv:
                fv = dv
        if fv > f:
            dfdd = 1.0 if f > 0.0 else bw
            f = f + bw * (fv - f)
    clear(out, dout, gout, dgout)
    if f <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if tire.patch_variable:
        a = math.sqrt(f * (2.0 * r0 - f))
    else:
        a = tire.a_static
    Ktr = tire.K_tr
    CT = tire.C_T
    ratio = CT / Ktr
    r2 = r0 * r0
    Q = 0.0
    dQ = 0.0
    for k, (lo, hi, w, wdot, tag) in enumerate(segs):
        d = c_minus_fb + w
        dd = wdot - ydot_w  # dDelta/dt on this segment [m/s]
        dmin = -ratio * dd if dd < 0.0 else 0.0
        e = d - dmin
        if e <= 0.0:
            continue
        rho = math.sqrt(e * (2.0 * r0 - e)) if e < r0 else r0
        alpha = lo if lo > -rho else -rho
        beta = hi if hi < rho else rho
        if beta <= alpha:
            continue
        L = beta - alpha
        Sb = 0.5 * (beta * math.sqrt(r2 - beta * beta) + r2 * asin(beta / r0))
        Sa = 0.5 * (alpha * math.sqrt(r2 - alpha * alpha) + r2 * asin(alpha / r0))
        q = Ktr * ((d - r0) * L + Sb - Sa) + CT * dd * L
        if q < 0.0:  # round-off only: the integrand is >= 0 on the loaded interval
            q = 0.0
        Q += q
        dq = Ktr * L
        if dd > 0.0 and rho < r0:
            edge = CT * dd * (r0 - e) / rho  # jump of the integrand at a moving edge
            if beta == rho:
                dq += edge
            if alpha == -rho:
                dq += edge
        dQ += dq
        if out is not None:
            out[k] = q
            if dout is not None:
                dout[k] = dq
    if ramps:
        # sloped road pieces, the deck at rest (dDelta/dt = e0): loaded where Delta > emin (as on a flat
        # segment).  Delta is concave on a piece: a piece loaded at both ends is loaded all along, and
        # consecutive ones (a run) integrate to K ((d - r0) L + int w + S(end) - S(start)) + C e0 L; a
        # piece loaded in part is the line minus the cap of `line_load` (`tread_road`); one loaded nowhere is skipped
        e0 = -ydot_w
        emin = -ratio * e0 if e0 < 0.0 else 0.0
        Q, dQ = road_load(tire, c_minus_fb, e0, emin, ramps, prep, Q, dQ)
    if use_gaps and bw > 0.0:
        for k, gap in enumerate(gaps):
            q, dq, Pa, Pb, dPa, dPb = bridge(tire, c_minus_fb, ydot_w, gap)
            Q += q
            dQ += dq
            if gout is not None:
                gout[k][0], gout[k][1] = Pa, Pb
                if dgout is not None:
                    dgout[k][0], dgout[k][1] = dPa, dPb
    tire._df_dd = dfdd
    if tire.patch_supported:
        L, dL = supported_length(tire, c_minus_fb, segs, gaps if use_gaps else (), a, ramps)
        if not L > 0.0:  # nothing touches a support (the loaded set lies inside the contact set)
            clear(out, dout, gout, dgout)
            return 0.0, 0.0, 0.0, 0.0
        a = 0.5 * L
        tire._da_dd = 0.5 * dL
        inv2a = 1.0 / L
        shrink = dL / L
    else:
        inv2a = 0.5 / a
        # with the variable patch a follows f = max Delta, which moves one to one with c - f_b
        shrink = (r0 - f) / (a * a) if tire.patch_variable else 0.0
        if dfdd != 1.0:
            shrink *= dfdd
    F = Q * inv2a
    dF = dQ * inv2a - F * shrink
    if out is not None:
        for k in range(len(out)):
            out[k] *= inv2a
            if dout is not None:
                dout[k] = dout[k] * inv2a - out[k] * shrink
    if gout is not None and use_gaps and bw > 0.0:
        for k in range(len(gout)):
            gk = gout[k]
            gk[0] *= inv2a
            gk[1] *= inv2a
            if dgout is not None:
                dk = dgout[k]
                dk[0] = dk[0] * inv2a - gk[0] * shrink
                dk[1] = dk[1] * inv2a - gk[1] * shrink
    return F, dF, f, a
