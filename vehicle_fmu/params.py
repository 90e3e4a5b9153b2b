"""Parameters of the vehicle, of the joint surface it rolls over, and of a run (SI units).

Defaults are the estimates of docs/model.md §7; every one can be replaced.  Each dataclass is
frozen and checks its values when it is made: a value out of range raises
``cosim_common.parameters.ParameterError`` naming the parameter and its allowed range.  Unit,
meaning and allowed range of every field are in its metadata: they become the FMU's parameter
table, and the range table of the C model (``vehicle_fmu/kernel_build.py`` generates it from
:data:`PARAMETERS`), so each range is written once.

Two kinds of checks:

* a field's own range (``range=`` of its `parameter`): read by :func:`check_ranges` here and,
  generated, by ``vehicle_setup`` in ``vehicle_fmu/c/setup.c``;
* cross-field conditions (``a_s < r0``, ``|dh_i| < HZ``, and in the vehicle ``B < 2 a_s`` with
  the frozen supported patch, a tread stiffer than K_T): equations, written by hand here (and in
  ``vehicle_fmu/tire.py``, ``vehicle_fmu/assembly.py``) and in C; ``tests/test_native_model.py``
  checks on a matrix of bad values that both refuse the same sets with the same messages.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields

from cosim_common.parameters import parameter, require

G = 9.81  # gravitational acceleration [m/s^2]
WHEELS = ("FL", "FR", "RL", "RR")  # wheel order used in every array of shape (4, ...)
N_CB = 5  # number of centre beams of the joint [-]
DT_MAX = 1e-3  # largest internal step accepted [s]
COORD_MAX = 1e6  # largest magnitude of a position along or across the road [m]
OFFSETS = tuple(f"dh_{i}" for i in range(1, N_CB + 1)) + ("exit_step",)  # surface height offsets [m]

_INF = math.inf
# allowed ranges (lo, hi, lo_open, hi_open); a value must also be a finite number
POSITIVE = (0.0, _INF, True, False)
NON_NEGATIVE = (0.0, _INF, False, False)
FINITE = (-_INF, _INF, True, True)


def rule_text(rng, unit=None):
    """What a value in ``rng`` must be, as the error message says it ("> 0 kg", "in (0, 0.001] s")."""
    lo, hi, lo_open, hi_open = rng
    if hi == _INF and lo == 0.0:
        rule = "> 0" if lo_open else ">= 0"
    elif lo == -_INF and hi == _INF:
        rule = "a finite number"
    elif lo == -hi and lo_open and hi_open:
        rule = f"a finite number of magnitude < {hi:g}"
    else:
        rule = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    return f"{rule} {unit}" if unit and unit != "1" else rule


def in_rng(value, rng):
    """Whether ``value`` is a finite real number (not a bool) inside ``rng``."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value):
        return False
    lo, hi, lo_open, hi_open = rng
    return (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)


def check_ranges(obj):
    """Every field of a dataclass instance that declares a ``range`` is inside it (field order)."""
    for f in fields(obj):
        rng = f.metadata.get("range")
        if rng is not None:
            value = getattr(obj, f.name)
            require(in_rng(value, rng), f.name, value, rule_text(rng, f.metadata.get("unit")))


@dataclass(frozen=True)
class VehicleParams:
    """The 7-DOF two-axle truck and its flexible-roller tires (docs/model.md §2, §3, §7)."""

    m_C: float = parameter(15600.0, "kg", "sprung mass", range=POSITIVE)
    I_theta: float = parameter(8.5e4, "kg.m2", "pitch inertia", range=POSITIVE)
    I_phi: float = parameter(1.6e4, "kg.m2", "roll inertia", range=POSITIVE)
    m_w1: float = parameter(350.0, "kg", "unsprung mass per front wheel", range=POSITIVE)
    m_w2: float = parameter(850.0, "kg", "unsprung mass per rear side (twin tire)", range=POSITIVE)
    l1: float = parameter(2.95, "m", "CG to front axle", range=POSITIVE)
    l2: float = parameter(1.75, "m", "CG to rear axle", range=POSITIVE)
    b1: float = parameter(1.00, "m", "half track, front", range=POSITIVE)
    b2: float = parameter(0.93, "m", "half track, rear", range=POSITIVE)
    k_s1: float = parameter(3.0e5, "N/m", "suspension stiffness per front side", range=POSITIVE)
    k_s2: float = parameter(9.0e5, "N/m", "suspension stiffness per rear side", range=POSITIVE)
    c_s1: float = parameter(1.0e4, "N.s/m", "suspension damping per front side", range=NON_NEGATIVE)
    c_s2: float = parameter(2.0e4, "N.s/m", "suspension damping per rear side", range=NON_NEGATIVE)
    K_T1: float = parameter(1.0e6, "N/m", "lumped tire radial stiffness per front side", range=POSITIVE)
    K_T2: float = parameter(2.0e6, "N/m", "lumped tire radial stiffness per rear side", range=POSITIVE)
    C_T1: float = parameter(2.0e3, "N.s/m", "lumped tire damping per front side", range=NON_NEGATIVE)
    C_T2: float = parameter(4.0e3, "N.s/m", "lumped tire damping per rear side", range=NON_NEGATIVE)
    r0: float = parameter(0.5425, "m", "free tire radius", range=POSITIVE)
    a_s: float = parameter(0.11, "m", "static footprint half-length", range=POSITIVE)

    def __post_init__(self):
        check_ranges(self)
        # cross-field (also in vehicle_setup, vehicle_fmu/c/setup.c)
        require(self.a_s < self.r0, "a_s", self.a_s, f"< r0 = {self.r0!r}", "m")


@dataclass(frozen=True)
class SurfaceParams:
    """Geometry of the joint surface along the driving direction z (docs/model.md §1).

    The height offsets (docs/model.md §3, "Joint-surface mechanisms") are seen by the vehicle
    only: the surface on CB i's top is at ``dh_i + y_Zi(x, t)``, the exit deck at ``exit_step``,
    the approach deck at 0 (the joint's dynamics do not change).  Each must be a finite number
    of magnitude < HZ (a beam proud by more than its own height is no longer a tolerance).
    """

    B: float = parameter(0.060, "m", "gap width", range=POSITIVE)
    BZ: float = parameter(0.080, "m", "centre-beam top width", range=POSITIVE)
    HZ: float = parameter(0.120, "m", "centre-beam height (depth of the gaps)", range=POSITIVE)
    dh_1: float = parameter(0.0, "m", "top height of CB 1 above the approach deck (+ proud)", range=FINITE)
    dh_2: float = parameter(0.0, "m", "top height of CB 2 above the approach deck (+ proud)", range=FINITE)
    dh_3: float = parameter(0.0, "m", "top height of CB 3 above the approach deck (+ proud)", range=FINITE)
    dh_4: float = parameter(0.0, "m", "top height of CB 4 above the approach deck (+ proud)", range=FINITE)
    dh_5: float = parameter(0.0, "m", "top height of CB 5 above the approach deck (+ proud)", range=FINITE)
    exit_step: float = parameter(0.0, "m", "exit deck top height above the approach deck (+ up)", range=FINITE)

    def __post_init__(self):
        check_ranges(self)
        # cross-field (also in vehicle_setup, vehicle_fmu/c/setup.c)
        for name in OFFSETS:
            value = getattr(self, name)
            require(abs(value) < self.HZ, name, value, f"of magnitude < HZ = {self.HZ!r}", "m")

    def cb_offsets(self):
        """Top height offsets dh_1..dh_5 of the centre beams [m] (+ proud of the approach deck)."""
        return [getattr(self, f"dh_{i}") for i in range(1, N_CB + 1)]

    @property
    def W(self):
        """Joint width 6 B + 5 BZ [m]."""
        return (N_CB + 1) * self.B + N_CB * self.BZ

    def cb_tops(self):
        """List of (z_start, z_end) of the centre-beam tops i = 1..5 [m]."""
        return [(i * self.B + (i - 1) * self.BZ, i * (self.B + self.BZ)) for i in range(1, N_CB + 1)]

    def z_axes(self):
        """Axis positions z_i = i B + (i - 1/2) BZ of the centre beams [m]."""
        return [i * self.B + (i - 0.5) * self.BZ for i in range(1, N_CB + 1)]


_COORD = (-COORD_MAX, COORD_MAX, True, True)


@dataclass(frozen=True)
class RunParams:
    """Scenario of one crossing as the vehicle sees it (docs/model.md §2, §6)."""

    v: float = parameter(60.0 / 3.6, "m/s", "driving speed (0 = parked)", range=NON_NEGATIVE)
    z_start: float = parameter(-1.0, "m", "front-axle position at t = 0", range=_COORD)
    x_LR: float = parameter(6.0, "m", "lateral path of the left-rear wheel", range=_COORD)
    belt: bool = parameter(True, None, "belt rigid displacement on (True) or off")
    patch_variable: bool = parameter(
        True, None, "distributed tread stiffness follows the patch (True) or is frozen at static")
    dt: float = parameter(5e-5, "s", "internal (Zhai) time step", range=(0.0, DT_MAX, True, False))
    bridging: float = parameter(
        0.0, "1", "fraction of support the tread keeps over a gap (0: none, 1: the belt envelopes the gap)",
        range=(0.0, 1.0, False, False))
    patch_supported: bool = parameter(
        False, None, "tread stiffness spread over the supported part of the patch (True) or the whole patch")

    def __post_init__(self):
        check_ranges(self)


PARAMETER_CLASSES = (VehicleParams, SurfaceParams, RunParams)
# every parameter in the order of the C model's parameter vector (= the FMU interface's order)
PARAMETERS = tuple((cls, f) for cls in PARAMETER_CLASSES for f in fields(cls))


def parameter_vector(vp: VehicleParams, sp: SurfaceParams, rp: RunParams):
    """The parameters as the C model's parameter vector (floats; Booleans 0.0 / 1.0), `PARAMETERS` order."""
    objs = {VehicleParams: vp, SurfaceParams: sp, RunParams: rp}
    return [float(getattr(objs[cls], f.name)) for cls, f in PARAMETERS]
