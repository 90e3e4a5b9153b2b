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
# sloped road pieces under a tire (both decks together): the grid points within the patch |xi| <= r0
# plus 2, so a road profile must have dx >= 2 r0 / (NRAMP_MAX - 4) (8.75 mm for r0 = 0.5425 m)
NRAMP_MAX = 128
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


def field_rule(f):
    """The rule of a dataclass field's ``range`` as its error message says it (the C model's table too)."""
    rng = f.metadata["range"]
    if f.metadata.get("integer"):
        lo, hi, lo_open, hi_open = rng
        return f"an integer in {'(' if lo_open else '['}{int(lo)}, {int(hi)}{')' if hi_open else ']'}"
    return rule_text(rng, f.metadata.get("unit"))


def check_ranges(obj):
    """Every field of a dataclass instance that declares a ``range`` is inside it (field order); an
    Integer field (``integer=True``) must be a whole number too (a float of one is shown as the int)."""
    for f in fields(obj):
        rng = f.metadata.get("range")
        if rng is not None:
            value = getattr(obj, f.name)
            if f.metadata.get("integer"):
                whole = in_rng(value, rng) and float(value) == math.floor(value)
                shown = int(value) if isinstance(value, numbers.Real) and not isinstance(value, bool) and \
                    math.isfinite(value) and float(value) == math.floor(value) else value
                require(whole, f.name, shown, field_rule(f))
                object.__setattr__(obj, f.name, int(value))
            else:
                require(in_rng(value, rng), f.name, value, field_rule(f))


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


ROAD_CLASSES = ("flat", "A", "B", "C", "D", "E", "custom")  # road_class 0 .. 6 (cosim_common.road.PROFILES)
ROAD_LENGTH_MAX = 1e4  # longest rough stretch [m]


def _integer(default, description, lo, hi):
    return parameter(default, None, description, range=(lo, hi, False, False), integer=True)


@dataclass(frozen=True)
class RoadParams:
    """The road the vehicle arrives on and leaves by, as FMU parameters (issue 28): an ISO 8608 profile
    generated by `cosim_common.road` (in C by ``cosim_common/c/road.c``, the same bits), ahead of
    the joint over ``road_length_before`` and after it over ``road_length_after``, both wheel tracks
    on one profile, zero over the joint and at both its edges (`vehicle_fmu.road_params.road_spec`: the
    `RoadSpec` it stands for).

    ``road_class`` 0 (the default) is the flat road of every earlier build.  A rough road needs the
    front axle to start before it (``z_start <= -road_length_before``: the vehicle starts in static
    equilibrium on flat ground) and a grid no finer than the tire's patch can hold
    (`NRAMP_MAX`); `Vehicle` checks both (`vehicle_fmu.road_params.check_road_fits`: they involve the
    other parameters)."""

    road_class: int = _integer(0, "road profile: 0 flat, 1..5 ISO 8608 class A..E, 6 custom (road_Gd_n0)", 0, 6)
    road_Gd_n0: float = parameter(0.0, "m3", "displacement PSD at n0 = 0.1 cycles/m of a custom road (road_class "
                                             "6; 0 for the others, which have their class's)", range=NON_NEGATIVE)
    road_waviness: float = parameter(2.0, "1", "exponent w of Gd(n) = Gd(n0) (n/n0)^-w",
                                     range=(0.0, 5.0, True, False))
    road_seed: int = _integer(0, "seed of the profile's random phases (SplitMix64)", 0, 2 ** 31 - 1)
    road_length_before: float = parameter(20.0, "m", "rough stretch before the joint",
                                          range=(0.0, ROAD_LENGTH_MAX, False, False))
    road_length_after: float = parameter(10.0, "m", "rough stretch after the joint",
                                         range=(0.0, ROAD_LENGTH_MAX, False, False))
    road_n_min: float = parameter(0.011, "1/m", "lowest spatial frequency of the profile [cycles/m]", range=POSITIVE)
    road_n_max: float = parameter(2.83, "1/m", "highest spatial frequency of the profile [cycles/m]", range=POSITIVE)
    road_n_harmonics: int = _integer(200, "harmonics of the profile (log-spaced bands)", 1, 100_000)
    road_taper: float = parameter(3.0, "m", "raised-cosine run-in and run-out at the rough stretches' far ends",
                                  range=(0.0, ROAD_LENGTH_MAX, False, False))
    road_dx: float = parameter(0.0, "m", "largest spacing of the profile's grid (0: min(1/(4 road_n_max), 0.05 m))",
                               range=NON_NEGATIVE)

    def __post_init__(self):
        check_ranges(self)
        # cross-field (also in vehicle_setup, vehicle_fmu/c/setup.c)
        require(self.road_class == 6 or self.road_Gd_n0 == 0, "road_Gd_n0", self.road_Gd_n0,
                "0 unless road_class = 6 (custom; classes 1..5 have their own)")
        require(self.road_n_min < self.road_n_max, "road_n_min", self.road_n_min,
                f"< road_n_max = {self.road_n_max!r}", "1/m")
        quarter = 0.25 / self.road_n_max
        require(self.road_dx <= quarter, "road_dx", self.road_dx,
                f"<= 1/(4 road_n_max) = {quarter!r} m (four grid points per shortest wavelength; 0: the default)")

    @property
    def rough(self):
        """Whether the road is not flat (a class, or a custom one of Gd(n0) > 0)."""
        return 1 <= self.road_class <= 5 or self.road_Gd_n0 > 0

    @classmethod
    def of_spec(cls, spec):
        """The parameters of a `cosim_common.road.RoadSpec` (a scenario's generated [road])."""
        return cls(road_class=ROAD_CLASSES.index(spec.profile), road_Gd_n0=spec.Gd_n0 if spec.profile == "custom"
                   else 0.0, road_waviness=spec.waviness, road_seed=spec.seed, road_length_before=spec.length_before,
                   road_length_after=spec.length_after, road_n_min=spec.n_min, road_n_max=spec.n_max,
                   road_n_harmonics=spec.n_harmonics, road_taper=spec.taper, road_dx=spec.dx)


PARAMETER_CLASSES = (VehicleParams, SurfaceParams, RunParams, RoadParams)
# every parameter in the order of the C model's parameter vector (= the FMU interface's order)
PARAMETERS = tuple((cls, f) for cls in PARAMETER_CLASSES for f in fields(cls))


def parameter_vector(vp: VehicleParams, sp: SurfaceParams, rp: RunParams, road: RoadParams | None = None):
    """The parameters as the C model's parameter vector (floats; Booleans 0.0 / 1.0), `PARAMETERS` order
    (``road`` None: the flat road)."""
    objs = {VehicleParams: vp, SurfaceParams: sp, RunParams: rp, RoadParams: RoadParams() if road is None else road}
    return [float(getattr(objs[cls], f.name)) for cls, f in PARAMETERS]
