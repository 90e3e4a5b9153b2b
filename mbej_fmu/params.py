"""Parameters of the modular bridge expansion joint (MBEJ) model (SI units).

Defaults are the estimates of docs/model.md §7 (they are replaceable); the mesh and modal
cut-off defaults were chosen by the convergence studies reported in ``mbej_fmu/README.md``.
The dataclass is frozen and checks its values when it is made: a value out of range raises
``cosim_common.parameters.ParameterError`` naming the parameter and its allowed range.  Unit
and meaning of every field are in its metadata (they become the FMU's parameter table).
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from cosim_common.parameters import check_fields, finite, in_range, integer, parameter, require

N_CB = 5  # number of centre beams of the joint [-]

_POSITIVE = ("E", "I_Z", "rhoA_Z", "I_H", "rhoA_H", "L_Z", "s_xb", "BZ", "HZ", "B",
             "k1", "k2", "f_cut")
_NON_NEGATIVE = ("x_xb1", "c_box", "c1", "c2")
# name -> (smallest, largest) allowed value.  The largest bounds each count on its own, far beyond the
# converged meshes (n_el_cb = 8, n_el_xb = 2: mbej_fmu/README.md) and the 10 crossbeams of a 12 m joint;
# the whole mesh is bounded again by its DOF where a scenario is checked (master.inputs.checks).  An
# unbounded count (n_el_cb = 1e308) overflowed the mesh arithmetic.
MESH_COUNT_MAX = 1000
_INTEGERS = {"n_xb": (2, MESH_COUNT_MAX), "n_el_cb": (1, MESH_COUNT_MAX), "n_el_xb": (1, MESH_COUNT_MAX)}


@dataclass(frozen=True)
class MBEJParams:
    """Centre beams, crossbeams and bearings of the MBEJ (docs/model.md §1, §4, §7).

    Centre beam (CB) i = 1..5 runs along x over [0, L_Z]; crossbeam (XB) j = 1..n_xb runs
    along z at ``x_j = x_xb1 + (j - 1) s_xb`` over [-c_box, W + c_box].
    """

    E: float = parameter(2.06e11, "Pa", "steel Young's modulus, CB and XB")
    I_Z: float = parameter(5.0e-6, "m4", "CB second moment of area")
    rhoA_Z: float = parameter(40.0, "kg/m", "CB mass per unit length")
    I_H: float = parameter(3.0e-6, "m4", "XB second moment of area")
    rhoA_H: float = parameter(30.0, "kg/m", "XB mass per unit length")
    L_Z: float = parameter(12.0, "m", "CB length (free ends at x = 0 and x = L_Z)")
    n_xb: int = parameter(10, None, "number of crossbeams")
    x_xb1: float = parameter(0.6, "m", "lateral position of XB 1")
    s_xb: float = parameter(1.2, "m", "XB spacing")
    BZ: float = parameter(0.080, "m", "CB top width")
    HZ: float = parameter(0.120, "m", "CB height (depth of the gaps)")
    B: float = parameter(0.060, "m", "gap width")
    c_box: float = parameter(0.20, "m", "distance of the XB box bearings outside the joint edges")
    k1: float = parameter(6.0e7, "N/m", "CB-XB sliding bearing stiffness")
    c1: float = parameter(1.0e4, "N.s/m", "CB-XB sliding bearing damping")
    k2: float = parameter(1.0e8, "N/m", "XB box bearing stiffness")
    c2: float = parameter(2.0e4, "N.s/m", "XB box bearing damping")
    zeta_s: float = parameter(0.0, "1", "modal damping ratio of the steel (all modes)")
    n_el_cb: int = parameter(8, None, "Hermite elements per XB spacing along a CB")
    n_el_xb: int = parameter(2, None, "Hermite elements per interval between nodes of an XB")
    f_cut: float = parameter(4000.0, "Hz", "modal cut-off frequency of the reduced stepper")
    W_Z: float = parameter(0.0, "m3", "CB elastic section modulus at the CB/XB weld (bottom fibre) for "
                           "the weld stresses; 0: 2 I_Z / HZ, a doubly symmetric section of depth HZ "
                           "with the model's I_Z")
    A_weld: float = parameter(0.0, "m2", "area of the CB/XB connection that carries the bearing force "
                              "(adds -F_H / A_weld to the weld stress); 0: no bearing-force term")

    def __post_init__(self):
        check_fields(self, _POSITIVE, _NON_NEGATIVE)
        for name, (lowest, highest) in _INTEGERS.items():
            integer(name, getattr(self, name), lowest, highest)
        in_range("zeta_s", self.zeta_s, 0.0, 1.0, hi_open=True)
        for name, unit, zero in (("W_Z", "m3", "2 I_Z / HZ"), ("A_weld", "m2", "no bearing-force term")):
            value = finite(name, getattr(self, name), unit)
            require(value >= 0, name, value, f"> 0 {unit} (or 0: {zero})")
        x_last = self.x_xb1 + (self.n_xb - 1) * self.s_xb
        require(x_last <= self.L_Z * (1 + 1e-12), "x_xb1", self.x_xb1,
                f"such that the crossbeams lie within [0, L_Z = {self.L_Z!r}] m, but with s_xb = "
                f"{self.s_xb!r} m and n_xb = {self.n_xb!r} XB {self.n_xb} would be at x = {x_last!r} m "
                f"(need x_xb1 + (n_xb - 1) s_xb <= L_Z)")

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

    def section_modulus(self):
        """Section modulus of the CB at the weld [m3]: ``W_Z``, or ``2 I_Z / HZ`` if W_Z = 0."""
        return self.W_Z if self.W_Z > 0 else 2.0 * self.I_Z / self.HZ

    def replace(self, **changes):
        """A copy with some fields changed (checked like a new instance)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise TypeError(f"unknown MBEJ parameter(s): {sorted(unknown)}")
        return replace(self, **changes)
