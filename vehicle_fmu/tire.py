"""The flexible-roller tire (docs/model.md §3): its calibration and its contact with the belt in
quasi-static equilibrium.

The contact force for a given belt displacement is `vehicle_fmu.tread` (the integral over the
supporting segments and bridged gaps), the circle geometry `vehicle_fmu.chord`; this module solves the
belt root F_T(f_b) = k_b f_b (a safeguarded Newton iteration) and calibrates the constants.
``vehicle_fmu/c/tire.c`` is the same in C, operation for operation (its brentq is scipy's, ported).

Calibration (a deliberate departure from docs/model.md's closed forms, see README): docs/model.md's
K_tr = 1.5 F_Ts / f_s and k_b = F_Ts / (F_Ts/K_T - f_s) hold for a *parabolic* tread; with the
exact circle used in the contact integral they miss the flat-ground stiffness K_T by 0.15 %
(belt on) to 1.2 % (belt off).  We therefore calibrate on the exact circle: K_tr so that the
discrete static tread force at the static deflection f_s equals F_Ts, and k_b so that the
small-perturbation stiffness of tread and belt in series equals K_T.  With the belt off, K_tr
is chosen so that the tread alone has tangent stiffness K_T at its own static deflection.
"""
from __future__ import annotations

import math

from cosim_common.parameters import require

from .chord import flat_tread, half_chord
from .tread import clear, ramp_prep, tread_force

_INF = float("inf")
_ACCEPT = 1e-8  # belt Newton step [m] below which the updated root is accepted without re-evaluation


class FlexibleRollerTire:
    """One tire (a front wheel or a rear twin) with its calibrated constants.

    Parameters
    ----------
    F_static : float
        Static tire load F_Ts [N].
    K_T : float
        Lumped radial stiffness [N/m] that small perturbations on flat ground must show.
    C_T : float
        Lumped tread damping [N s/m].
    r0 : float
        Free radius [m].
    a_s : float
        Static footprint half-length [m] (used with the belt on).
    belt : bool
        Belt rigid displacement on.
    patch_variable : bool
        Distributed stiffness follows the current patch (True) or is frozen at static (False).
    bridging : float
        Fraction beta in [0, 1] of support the tread keeps over a gap (virtual surfaces).
    patch_supported : bool
        Spread K_tr and C_T over the supported part of the patch instead of the geometric 2a.

    The calibration (static state on flat ground) does not depend on the last two.
    """

    def __init__(self, F_static, K_T, C_T, r0, a_s, belt=True, patch_variable=True, bridging=0.0,
                 patch_supported=False):
        self.F_static = float(F_static)  # static load [N]
        self.K_T = float(K_T)            # lumped radial stiffness [N/m]
        self.C_T = float(C_T)            # lumped damping [N s/m]
        self.r0 = float(r0)              # free radius [m]
        self.belt = bool(belt)
        self.patch_variable = bool(patch_variable)
        self.bridging = float(bridging)  # support kept over a gap [-]
        self._df_dd = 1.0  # df / d(c - f_b) and da / d(c - f_b) of the last _tread_force (belt Newton)
        self._da_dd = 0.0
        self.patch_supported = False  # the calibration is that of the geometric patch (identical on flat ground)
        if not 0.0 <= self.bridging <= 1.0:
            raise ValueError(f"parameter bridging = {bridging!r} is out of range: it must be in [0, 1]")
        from scipy.optimize import brentq  # here, not at import: scipy.optimize costs ~0.3 s (the C model has its own)

        if belt:
            f_s = r0 - math.sqrt(r0 * r0 - a_s * a_s)  # static tread deflection [m]
            Fh, dFh = flat_tread(r0, f_s)
            self.K_tr = F_static / Fh                 # lumped tread stiffness [N/m]
            K_tread = self.K_tr * dFh                  # tangent tread stiffness at static [N/m]
            require(K_tread > K_T, "a_s", a_s,
                    f"such that the tread alone is stiffer than K_T (tread {K_tread:.4g} N/m <= K_T "
                    f"{K_T:.4g} N/m); lower a_s or K_T")
            self.k_b = 1.0 / (1.0 / K_T - 1.0 / K_tread)  # belt stiffness [N/m]
            self.f_b_static = F_static / self.k_b          # static belt displacement [m]
        else:
            # tread alone: F(f0) = F_static and K_tr F'(f0) = K_T
            def ratio(f):
                Fh, dFh = flat_tread(r0, f)
                return Fh / dFh - F_static / K_T

            f_s = brentq(ratio, 1e-9 * r0, 0.5 * r0, xtol=1e-16, rtol=8.9e-16, maxiter=200)
            Fh, dFh = flat_tread(r0, f_s)
            self.K_tr = K_T / dFh
            self.k_b = _INF
            self.f_b_static = 0.0
        # static deflection solved on the contact law itself, so that F(f_s) = F_Ts to round-off
        flat = [(-_INF, _INF, 0.0, 0.0, 0)]
        self.a_static = half_chord(r0, f_s)  # used by the frozen patch [m]
        self.f_static = brentq(
            lambda f: self._tread_force(f, 0.0, flat, None)[0] - F_static,
            0.5 * f_s, 1.5 * f_s, xtol=1e-17, rtol=8.9e-16, maxiter=200,
        )
        self.a_static = half_chord(r0, self.f_static)
        self.y_Ts = self.f_static + self.f_b_static  # total static compression [m]
        self.patch_supported = bool(patch_supported)

    @classmethod
    def from_constants(cls, **constants):
        """A tire with these calibrated constants (the attributes of `vehicle_fmu.layout.TIRE_FIELDS`),
        as another calibration found them (the C model's, `vehicle_fmu.compiled`): nothing is solved."""
        tire = cls.__new__(cls)
        for name, value in constants.items():
            setattr(tire, name, bool(value) if name in ("belt", "patch_variable", "patch_supported") else float(value))
        tire._df_dd = 1.0
        tire._da_dd = 0.0
        return tire

    _tread_force = tread_force  # the tread force at a given c - f_b (vehicle_fmu.tread)

    def contact(self, y_w, ydot_w, segs, f_b_guess, out=None, gaps=None, gout=None, ramps=None):
        """Contact force with the belt in quasi-static equilibrium, F_T(f_b) = k_b f_b.

        Parameters
        ----------
        y_w, ydot_w : float
            Wheel displacement from static [m] and velocity [m/s] (up +).
        segs : list of (lo, hi, w, wdot, tag)
            Supporting segments in patch coordinates (see `_tread_force`).
        f_b_guess : float
            Start value of the belt displacement [m] (the previous step's root).
        out : list or None
            Receives the force on each segment [N].
        gaps : list or None
            The gaps reaching into the patch (see `_tread_force`).
        gout : list of [P_a, P_b] or None
            Receives the force of each bridged gap passed to the support before and after it [N].
        ramps : list of (lo, hi, wa, g) or None
            Sloped road pieces on the decks (see `_tread_force`).

        Returns
        -------
        F : float
            Total contact force [N].
        f_b : float
            Belt displacement [m].
        a : float
            Patch half-length [m] (0 without contact).
        """
        c = self.y_Ts - y_w
        prep = ramp_prep(self.r0, ramps) if ramps else None
        if not self.belt:
            F, _, f, a = self._tread_force(c, ydot_w, segs, out, None, gaps, gout, None, ramps, prep)
            return F, 0.0, (a if F > 0.0 else 0.0)
        kb = self.k_b
        # bracket: R(0) = F(0) >= 0; R(f_hi) < 0 where no segment is in contact any more (a
        # virtual surface lies between the elevations of its two edges)
        lo = 0.0
        top = max((s[2] for s in segs), default=-math.inf)  # no segment under the tire: the gap edges only
        if gaps:
            for gap in gaps:
                top = max(top, gap[4], gap[6])
        if ramps:
            top = max(top, prep[1])  # the pieces' highest end (`ramp_prep`)
        hi = c + top
        if hi <= 0.0:
            clear(out, None, gout, None)
            return 0.0, 0.0, 0.0
        x = f_b_guess if 0.0 < f_b_guess < hi else 0.5 * hi
        dout = None if out is None else [0.0] * len(out)
        dgout = None if gout is None else [[0.0, 0.0] for _ in gout]
        for _ in range(100):
            F, dF, f, a = self._tread_force(c - x, ydot_w, segs, out, dout, gaps, gout, dgout, ramps, prep)
            R = F - kb * x
            if R > 0.0:
                lo = x
            else:
                hi = x
            dR = -dF - kb
            step = -R / dR
            x_new = x + step
            if not lo < x_new < hi:  # Newton left the bracket: bisect
                x_new = 0.5 * (lo + hi)
                step = x_new - x
                if abs(step) <= 1e-14 + 1e-12 * x:  # the bracket is closed
                    return F, x, (a if F > 0.0 else 0.0)
            elif abs(step) <= _ACCEPT:
                # accept the Newton update without another evaluation: forces, patch and belt
                # moved to first order (each segment by its own derivative), so the remaining
                # error is ~ F'' step^2 < 1e-12 relative and F = k_b f_b holds to that order
                if F <= 0.0:
                    return 0.0, x_new, 0.0
                if out is not None:
                    for k in range(len(out)):
                        out[k] -= dout[k] * step  # d = c - f_b falls by the step
                if gout is not None:
                    for k in range(len(gout)):
                        gout[k][0] -= dgout[k][0] * step
                        gout[k][1] -= dgout[k][1] * step
                if self.patch_supported:
                    a_new = a - self._da_dd * step
                elif self.patch_variable:
                    f_new = f - self._df_dd * step
                    a_new = math.sqrt(f_new * (2.0 * self.r0 - f_new))
                else:
                    a_new = a
                return F - dF * step, x_new, a_new
            x = x_new
        raise FloatingPointError(f"belt displacement did not converge (bracket {lo!r}..{hi!r})")


