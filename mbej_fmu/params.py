"""Parameters of the modular bridge expansion joint (MBEJ) model (SI units).

Defaults are the estimates of MODEL.md §7 (they are replaceable); the mesh and modal cut-off
defaults were chosen by the convergence studies reported in ``mbej_fmu/README.md``.
The dataclass is frozen; ``validate()`` raises ``ValueError`` naming the parameter and its
allowed range.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

N_CB = 5  # number of centre beams of the joint [-]

_POSITIVE = ("E", "I_Z", "rhoA_Z", "I_H", "rhoA_H", "L_Z", "s_xb", "BZ", "HZ", "B",
             "k1", "k2", "f_cut")
_NON_NEGATIVE = ("x_xb1", "c_box", "c1", "c2")
_INTEGERS = {"n_xb": 2, "n_el_cb": 1, "n_el_xb": 1}  # name -> smallest allowed value


def _fail(name, value, rule):
    raise ValueError(f"parameter {name} = {value!r} is out of range: it must be {rule}")


@dataclass(frozen=True)
class MBEJParams:
    """Centre beams, crossbeams and bearings of the MBEJ (MODEL.md §1, §4, §7).

    Centre beam (CB) i = 1..5 runs along x over [0, L_Z]; crossbeam (XB) j = 1..n_xb runs
    along z at ``x_j = x_xb1 + (j - 1) s_xb`` over [-c_box, W + c_box].
    """

    E: float = 2.06e11       # steel Young's modulus, CB and XB [Pa]
    I_Z: float = 5.0e-6      # CB second moment of area [m^4]
    rhoA_Z: float = 40.0     # CB mass per unit length [kg/m]
    I_H: float = 3.0e-6      # XB second moment of area [m^4]
    rhoA_H: float = 30.0     # XB mass per unit length [kg/m]
    L_Z: float = 12.0        # CB length (free ends at x = 0 and x = L_Z) [m]
    n_xb: int = 10           # number of crossbeams [-]
    x_xb1: float = 0.6       # lateral position of XB 1 [m]
    s_xb: float = 1.2        # XB spacing [m]
    BZ: float = 0.080        # CB top width [m]
    HZ: float = 0.120        # CB height (depth of the gaps) [m]
    B: float = 0.060         # gap width [m]
    c_box: float = 0.20      # distance of the XB box bearings outside the joint edges [m]
    k1: float = 6.0e7        # CB-XB sliding bearing stiffness [N/m]
    c1: float = 1.0e4        # CB-XB sliding bearing damping [N s/m]
    k2: float = 1.0e8        # XB box bearing stiffness [N/m]
    c2: float = 2.0e4        # XB box bearing damping [N s/m]
    zeta_s: float = 0.0      # modal damping ratio of the steel (all modes) [-]
    n_el_cb: int = 8         # Hermite elements per XB spacing along a CB [-]
    n_el_xb: int = 2         # Hermite elements per interval between nodes of an XB [-]
    f_cut: float = 4000.0    # modal cut-off frequency of the reduced stepper [Hz]

    def validate(self):
        """Check every value; return ``self`` or raise ``ValueError`` naming the parameter."""
        for name in _POSITIVE:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                _fail(name, value, "> 0")
        for name in _NON_NEGATIVE:
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                _fail(name, value, ">= 0")
        for name, lowest in _INTEGERS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < lowest:
                _fail(name, value, f"an integer >= {lowest}")
        if not (0.0 <= self.zeta_s < 1.0):
            _fail("zeta_s", self.zeta_s, "in [0, 1)")
        x_last = self.x_xb1 + (self.n_xb - 1) * self.s_xb
        if not x_last <= self.L_Z * (1 + 1e-12):
            raise ValueError(
                f"parameters x_xb1 = {self.x_xb1!r}, s_xb = {self.s_xb!r}, n_xb = {self.n_xb!r} are "
                f"out of range: crossbeams must lie within [0, L_Z = {self.L_Z!r}] m, but XB "
                f"{self.n_xb} would be at x = {x_last!r} m (need x_xb1 + (n_xb - 1) s_xb <= L_Z)")
        return self

    @property
    def W(self):
        """Joint width 6 B + 5 BZ [m]."""
        return (N_CB + 1) * self.B + N_CB * self.BZ

    def z_axes(self):
        """Axis positions ``z_i = i B + (i - 1/2) BZ`` of the centre beams, i = 1..5, shape (5,) [m]."""
        i = np.arange(1, N_CB + 1)
        return i * self.B + (i - 0.5) * self.BZ

    def z_box(self):
        """Positions ``(z_01, z_02) = (-c_box, W + c_box)`` of the XB box bearings, shape (2,) [m]."""
        return np.array([-self.c_box, self.W + self.c_box])

    def x_xb(self):
        """Lateral positions ``x_j = x_xb1 + (j - 1) s_xb`` of the crossbeams, shape (n_xb,) [m]."""
        return self.x_xb1 + np.arange(self.n_xb) * self.s_xb

    def replace(self, **changes):
        """A copy with some fields changed (``dataclasses.replace``), validated."""
        names = {f.name for f in fields(self)}
        unknown = set(changes) - names
        if unknown:
            raise TypeError(f"unknown MBEJ parameter(s): {sorted(unknown)}")
        values = {n: getattr(self, n) for n in names}
        values.update(changes)
        return MBEJParams(**values).validate()
