"""A crossing scenario: every parameter of vehicle, joint and run, checked when it is made.

A scenario file is TOML with three optional tables, all in SI units with the names of the
parameter tables (docs/model.md §7):

    [vehicle]          # any field of vehicle_fmu.params.VehicleParams, e.g. m_C = 15600.0
    [joint]            # any field of mbej_fmu.params.MBEJParams, e.g. B = 0.06, k1 = 6.0e7
    [fatigue]          # any field of master.evaluation.fatigue.FatigueOptions, e.g. detail_category = 71
    [road]             # the decks' roughness: profile = "B", seed, ... or file (master.inputs.road)
    [run]              # speed_kmh, wheel_x, position, belt, patch, dt, d_in, d_out, x_monitor,
                       # ref_speed_kmh, reference, and the joint-surface mechanisms
                       # (docs/model.md §3): bridging, patch_length, dh (5 values) or dh_1..dh_5,
                       # exit_step

Options (the command line's, in its units: ``speed_kmh``, ``gap_mm``, ``k1_kN_per_mm``, ...)
override the file.  Unknown keys are an error.  A `Scenario` cannot be out of range: it checks
itself when made (`cosim_common.parameters.ParameterError` naming the parameter).

Data flow: `ScenarioInput` (the file's tables and the options, as given) -> `ScenarioInput.build`
-> `Scenario`; a study point is the base input with some values replaced
(`ScenarioInput.with_values`), so the file is read once.
"""
from __future__ import annotations

import copy
import math
import sys
from functools import cached_property
from dataclasses import dataclass, field, fields, replace

from cosim_common.parameters import ParameterError, in_range, one_of, parameter, positive, require, same_as
from mbej_fmu.params import MBEJParams
from vehicle_fmu import validity
from vehicle_fmu.params import DT_MAX, N_CB, OFFSETS, RunParams, SurfaceParams, VehicleParams

from master.inputs.fatigue_options import FatigueOptions
from master.inputs.road import Road, check_road, road_from_table
from master.inputs.files import MAX_INPUT_BYTES, read_input_file  # noqa: F401 (re-exported)
from master.inputs.checks import (MIN_EXCHANGES, ScenarioError, check_exchanges, check_joint,  # noqa: F401 (re-exported)
                              check_joint_ranges, check_surface, check_tires, check_vehicle, check_zhai,
                              exchanges_on_joint, steps_per)

DZ_DEFAULT = 5e-5 * 60.0 / 3.6  # resolution along the road of the 60 km/h crossing at 5e-5 s (0.83 mm) [m]
DZ_MAX = 0.01  # coarsest resolution accepted [m]
DZ_MIN = 1e-9  # finest resolution accepted [m] (1e-300 made the internal step 0)
# shortest internal step [s]: a step must advance the clock, and at the longest run allowed (2 D_MAX at
# 1 km/h, 7200 s) t + dt differs from t only for dt above its spacing of floats, 9.1e-13 s
DT_MIN = 1e-12
# Plausibility limits of the scenario's own values (the others: master.inputs.checks)
SPEED_RANGE_KMH = (1.0, 200.0)  # a truck from walking pace to far above any road limit (studies: 10..120)
D_MAX = 1000.0  # longest approach / run-out [m] (the size limit of master.run.plan bounds the run itself)
VEHICLE_GEOMETRY_MAX = {"l1": 20.0, "l2": 20.0, "b1": 5.0, "b2": 5.0, "r0": 2.0}  # [m]: far beyond any truck


if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 (the tomli dependency, see pyproject.toml)
    import tomli as tomllib


@dataclass(frozen=True)
class Scenario:
    """One crossing: vehicle, joint and run parameters (SI units unless the name says otherwise)."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    joint: MBEJParams = field(default_factory=MBEJParams)
    fatigue: FatigueOptions = field(default_factory=FatigueOptions)
    road: Road = field(default_factory=Road)  # the decks' roughness (master.inputs.road; flat by default)
    speed_kmh: float = parameter(60.0, "km/h", "driving speed")
    wheel_x: float = parameter(6.0, "m", "lateral path of the left-rear wheel (basic: L_Z / 2)")
    belt: bool = parameter(True, None, "belt rigid displacement on")
    patch: str = parameter("variable", None, "distributed tread stiffness follows the patch "
                                             "('variable') or is frozen at static ('static')")
    dz: float = parameter(DZ_DEFAULT, "m", "resolution along the road: the internal step is dz / v (at most "
                                           "1e-3 s) unless dt is given; default 60 km/h x 5e-5 s")
    dt: float | None = parameter(None, "s", "internal step of both subsystems, overriding dz / v")
    d_in: float = parameter(1.0, "m", "front axle starts this far before the joint")
    d_out: float = parameter(3.0, "m", "run ends when the rear axle is this far past the joint exit")
    x_monitor: float | None = parameter(None, "m", "monitor point of every centre beam (None: under "
                                                   "the left-rear wheel)")
    ref_speed_kmh: float = parameter(10.0, "km/h", "speed of the reference run that gives y_s")
    reference: str = parameter("run", None, "where y_s of IM comes from: 'run' (the crossing at ref_speed_kmh, "
                                            "the study's definition) or 'static' (the parked vehicle, an axle "
                                            "over each CB axis)")
    # joint-surface mechanisms (docs/model.md §3); the defaults are the model as first specified
    bridging: float = parameter(0.0, "1", "fraction of support the tread keeps over a gap")
    patch_length: str = parameter("geometric", None, "the patch the tread stiffness is spread over: "
                                                      "'geometric' (2a) or 'supported' (its supported part)")
    # the surface's height offsets (OFFSETS), as vehicle_fmu.params.SurfaceParams defines them
    dh_1: float = same_as(SurfaceParams, "dh_1")
    dh_2: float = same_as(SurfaceParams, "dh_2")
    dh_3: float = same_as(SurfaceParams, "dh_3")
    dh_4: float = same_as(SurfaceParams, "dh_4")
    dh_5: float = same_as(SurfaceParams, "dh_5")
    exit_step: float = same_as(SurfaceParams, "exit_step")

    def __post_init__(self):
        lo, hi = SPEED_RANGE_KMH
        in_range("speed", self.speed_kmh, lo, hi, "km/h")
        in_range("ref_speed_kmh", self.ref_speed_kmh, lo, hi, "km/h")
        one_of("patch", self.patch, ("variable", "static"))
        one_of("patch_length", self.patch_length, ("geometric", "supported"))
        one_of("reference", self.reference, ("run", "static"))
        in_range("dz", self.dz, DZ_MIN, DZ_MAX, "m")
        if self.dt is not None:
            in_range("dt", self.dt, DT_MIN, DT_MAX, "s")
        check_joint_ranges(self.joint)  # magnitudes first: the checks below compute with them
        self.surface  # the height offsets and the joint's geometry, checked (ParameterError)
        vp, L = self.vehicle, self.joint.L_Z
        for name, hi in VEHICLE_GEOMETRY_MAX.items():
            in_range(name, getattr(vp, name), 0.0, hi, "m", lo_open=True)
        check_vehicle(vp)
        lo = max(0.0, vp.b1 - vp.b2)
        hi = min(L - 2 * vp.b2, L - vp.b2 - vp.b1)
        require(isinstance(self.wheel_x, (int, float)) and lo <= self.wheel_x <= hi, "wheel_x", self.wheel_x,
                f"such that all four wheel paths lie on the centre beams (0..L_Z = {L} m), so "
                f"wheel_x must be in [{lo:.4g}, {hi:.4g}] m")
        in_range("x_monitor", self.monitor, 0.0, L, "m")
        if self.x_monitor is not None:
            # on the beam between its first and last crossbeam: beyond them the CB overhangs to a free end
            # whose deflection under the slow reference is near zero (x_monitor = 0 gave IM 7.41)
            x_1, x_n = self.joint.x_xb1, self.joint.x_xb1 + (self.joint.n_xb - 1) * self.joint.s_xb
            require(x_1 - 1e-12 <= self.x_monitor <= x_n + 1e-12, "x_monitor", self.x_monitor,
                    f"in [{x_1:.4g}, {x_n:.4g}] m: on the centre beams between the first and the last crossbeam "
                    f"(x_xb1 + (n_xb - 1) s_xb), not on an overhang to a free end, where the reference deflection "
                    f"is near zero and IM meaningless")
        r0 = vp.r0
        in_range("d_in", self.d_in, -D_MAX, D_MAX, "m")
        in_range("d_out", self.d_out, -D_MAX, D_MAX, "m")
        require(self.d_in >= r0, "d_in", self.d_in,
                f"such that the front tire starts on the approach deck, d_in >= r0 = {r0} m")
        require(self.d_out >= r0, "d_out", self.d_out,
                f"such that the run crosses the joint (the rear tire must leave it), d_out >= r0 = {r0} m")
        check_road(self.road, self.W, self.d_in)
        self.run_params()  # bridging
        check_joint(self.joint)
        check_tires(self.vehicle, self.belt, self.patch == "variable")
        check_surface(self.vehicle, self.joint, self.belt, self.patch == "variable",
                      {name: getattr(self, name) for name in OFFSETS})

        name, value = ("dt", self.dt) if self.dt is not None else ("dz", self.dz)
        for kmh in self.speeds:
            step = self.internal_step_at(kmh)
            check_zhai(self.vehicle, self.belt, self.patch == "variable", step, name, value, kmh)
            check_exchanges(self, step, name, kmh, value)

    def check_reference(self):
        """The reference run is slower than the crossing (ParameterError otherwise): it gives y_s of
        IM, the deflection of a slow, near-static crossing; a faster one makes IM meaningless.  Checked
        where a reference run is made (``run``, a study's point), not for every scenario (a 2 km/h
        crossing run alone is one).  Returns self."""
        if self.reference == "run":
            require(self.ref_speed_kmh <= self.speed_kmh, "ref_speed_kmh", self.ref_speed_kmh,
                    f"<= the crossing's speed {self.speed_kmh:g} km/h (the reference run gives y_s of IM: a slow, "
                    f"near-static crossing); set ref_speed_kmh, or --reference static (the parked vehicle)")
        return self

    # ------------------------------------------------------------------ derived
    @property
    def v(self):
        """Driving speed [m/s]."""
        return self.speed_kmh / 3.6

    @cached_property
    def surface(self):
        """The joint surface the vehicle rolls over: the joint's geometry and the height offsets
        (made once: a frozen scenario's fields do not change, and a study's plan asked for it ~30
        times per point, each a checked SurfaceParams)."""
        return SurfaceParams(B=self.joint.B, BZ=self.joint.BZ, HZ=self.joint.HZ,
                             **{name: getattr(self, name) for name in OFFSETS})

    @property
    def W(self):
        return self.surface.W

    @property
    def monitor(self):
        return self.wheel_x if self.x_monitor is None else self.x_monitor

    @property
    def wheelbase(self):
        return self.vehicle.l1 + self.vehicle.l2

    @property
    def stop_time(self):
        """Simulated duration [s]: front axle from -d_in until the rear axle is d_out past W."""
        return (self.d_in + self.W + self.d_out + self.wheelbase) / self.v

    @property
    def internal_step(self):
        """The internal step of both subsystems [s]: ``dt`` if given, else dz / v (at most 1e-3 s), so
        that every speed resolves the road alike (docs/model.md §5)."""
        return self.internal_step_at(self.speed_kmh)

    def internal_step_at(self, speed_kmh):
        """The internal step of this scenario driven at ``speed_kmh`` [s]."""
        if self.dt is not None:
            return self.dt
        return min(self.dz / (speed_kmh / 3.6), DT_MAX)

    @property
    def speeds(self):
        """The speeds a run of this scenario drives [km/h]: the crossing's, and the reference run's."""
        return (self.speed_kmh, self.ref_speed_kmh) if self.reference == "run" else (self.speed_kmh,)

    def internal_step_within(self, step):
        """The internal step to use inside communication steps of ``step`` [s]: ``dt`` if given (it
        must divide the step: ParameterError otherwise), else the largest step <= dz / v that
        divides it (step / ceil(step v / dz))."""
        if self.dt is not None:
            steps_per(step, self.dt, "step", "the internal step dt")
            return self.dt
        return step / max(1, math.ceil(step / self.internal_step - 1e-9))  # a step below dz / v: itself

    @property
    def n_steps(self):
        """Number of internal steps of the crossing (stop time rounded up to the grid)."""
        return int(math.ceil(self.stop_time / self.internal_step - 1e-9))

    def run_params(self, speed_kmh=None, dt=None):
        """The vehicle's run parameters (at ``speed_kmh``, internal step ``dt``: defaults the scenario's)."""
        return RunParams(v=(self.speed_kmh if speed_kmh is None else speed_kmh) / 3.6, z_start=-self.d_in,
                         x_LR=self.wheel_x, belt=self.belt, patch_variable=(self.patch == "variable"),
                         dt=self.internal_step if dt is None else dt,
                         bridging=self.bridging, patch_supported=(self.patch_length == "supported"))

    @property
    def tire_window(self):
        """Where a tire's peak counts for μ: None on a flat road (the whole run); on a rough road the
        axle positions of the basic crossing's run, from the default d_in before the joint to the
        default d_out past it [m] (peaks of the road alone, farther away, are not the joint's)."""
        if not self.road.rough:
            return None
        return -_D_IN_DEFAULT, self.W + _D_OUT_DEFAULT

    def at_reference_speed(self):
        """The same scenario at the reference speed (10 km/h): the run that gives y_s for IM.  On a
        rough road the reference runs on flat decks from the default start: y_s is the joint's
        response to the static loads, and the road's roughness part of the dynamic loading measured
        against it (so a study's profiles share one reference, and it does not drive 20 m at 10 km/h)."""
        if self.road.rough:
            return replace(self, speed_kmh=self.ref_speed_kmh, road=Road(), d_in=_D_IN_DEFAULT)
        return replace(self, speed_kmh=self.ref_speed_kmh)

    @property
    def x_wheels(self):
        return validity.wheel_paths(self.vehicle, self.wheel_x)


TABLES = ("vehicle", "joint", "run", "fatigue", "road")
_D_IN_DEFAULT = Scenario.__dataclass_fields__["d_in"].default    # [m]
_D_OUT_DEFAULT = Scenario.__dataclass_fields__["d_out"].default  # [m]
RUN_KEYS = ("speed_kmh", "wheel_x", "position", "belt", "patch", "dz", "dt", "d_in", "d_out", "x_monitor",
            "ref_speed_kmh", "reference", "bridging", "patch_length", "dh", *OFFSETS)
STRING_KEYS = ("patch", "patch_length", "reference")
# option name -> (table, key, factor to SI): the command line's shorthands in its units
SHORTHANDS = {"gap_mm": ("joint", "B", 1e-3), "k1_kN_per_mm": ("joint", "k1", 1e6)}
# option name -> (run key, factor to SI)
RUN_SHORTHANDS = {**{f"dh_{i}_mm": (f"dh_{i}", 1e-3) for i in range(1, N_CB + 1)}, "exit_step_mm": ("exit_step", 1e-3)}


def position_to_wheel_x(position, joint: MBEJParams):
    """Vehicle position p = 1..8 (docs/model.md §6) -> left-rear wheel path x = x_1 + (p - 1) s_XB / 2 [m]."""
    ok = not isinstance(position, bool) and isinstance(position, (int, float)) and math.isfinite(position) \
        and position == int(position) and 1 <= position <= 8
    require(ok, "position", position, "an integer in 1..8")
    return joint.x_xb1 + (int(position) - 1) * joint.s_xb / 2


def _coerce(cls, section, values):
    names = {f.name: f for f in fields(cls)}
    out = {}
    for key, value in values.items():
        if key not in names:
            raise ScenarioError(f"unknown scenario key [{section}] {key!r}; allowed: {', '.join(sorted(names))}")
        typ = names[key].type
        # a number, not a Boolean (TOML `B = true` is no gap width) nor a string
        if isinstance(value, (bool, str)) or not isinstance(value, (int, float)):
            raise ParameterError(key, value, "an integer" if typ in (int, "int") else "a number")
        try:
            if typ in (int, "int"):
                if not math.isfinite(value) or float(value) != int(value):
                    raise ValueError
                out[key] = int(value)
            else:
                out[key] = float(value)
        except (TypeError, ValueError, OverflowError):
            raise ParameterError(key, value, "an integer" if typ in (int, "int") else "a number") from None
    return replace(cls(), **out)


@dataclass(frozen=True)
class ScenarioInput:
    """What the user gave: the tables of a scenario file and the options that override it.

    ``tables``: {"vehicle": {...}, "joint": {...}, "run": {...}} in SI; ``options``: run keys
    (``speed_kmh``, ``wheel_x``, ``position`` ...), the shorthands ``gap_mm`` and
    ``k1_kN_per_mm``, and ``vehicle``/``joint`` dicts of SI values; None values are "not given".
    """

    tables: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)

    @classmethod
    def from_file(cls, path=None, **options):
        return cls(load_scenario_file(path) if path is not None else {}, options)

    def build(self) -> Scenario:
        return build_scenario(self.tables, **self.options)

    def with_values(self, run=None, vehicle=None, joint=None, road=None):
        """A copy with run options, vehicle/joint fields (SI) and [road] keys replaced, as a study point does.

        A new ``position`` replaces a wheel path given anywhere, a new ``wheel_x`` a position, and
        ``x_monitor = "none"`` restores the default monitor point."""
        tables = copy.deepcopy(self.tables)
        if road:  # a road key of the point's (road.seed, road.profile ...) over the file's [road]
            tables["road"] = {**tables.get("road", {}), **road}
            if "profile" in road and "Gd_n0" not in road:
                tables["road"].pop("Gd_n0", None)  # another class: its own Gd(n0)
        options = {k: v for k, v in self.options.items() if v is not None}
        options["vehicle"] = {**(options.get("vehicle") or {}), **(vehicle or {})}
        options["joint"] = {**(options.get("joint") or {}), **(joint or {})}
        for key, value in (run or {}).items():
            if key == "position":
                options.pop("wheel_x", None)
                tables.get("run", {}).pop("wheel_x", None)
            if key == "wheel_x":
                options.pop("position", None)
                tables.get("run", {}).pop("position", None)
            if key == "x_monitor" and isinstance(value, str) and value.lower() == "none":
                value = None
                tables.get("run", {}).pop("x_monitor", None)
                options.pop("x_monitor", None)
                continue
            options[key] = value
        return ScenarioInput(tables, options)


def build_scenario(data=None, **overrides):
    """Scenario from a dict of TOML tables plus overrides (options; None means 'not given').

    ``overrides`` take run keys (``speed_kmh``, ``wheel_x``, ``position`` ...), the shorthands
    ``gap_mm`` and ``k1_kN_per_mm``, and ``vehicle``/``joint`` dicts of SI values.
    """
    data = dict(data or {})
    for key in data:
        if key not in TABLES:
            raise ScenarioError(f"unknown scenario table [{key}]; allowed: {', '.join(f'[{t}]' for t in TABLES)}")
        if not isinstance(data[key], dict):
            raise ScenarioError(f"scenario table [{key}] must be a table of key = value")
    values = {t: dict(data.get(t, {})) for t in TABLES}
    for key in values["run"]:
        if key not in RUN_KEYS:
            raise ScenarioError(f"unknown scenario key [run] {key!r}; allowed: {', '.join(sorted(RUN_KEYS))}")
    overrides = {k: v for k, v in overrides.items() if v is not None}
    values["vehicle"].update(overrides.pop("vehicle", {}) or {})
    values["joint"].update(overrides.pop("joint", {}) or {})
    values["fatigue"].update(overrides.pop("fatigue", {}) or {})
    if "speed_kmh" in overrides:
        in_range("speed", overrides["speed_kmh"], *SPEED_RANGE_KMH, "km/h")
    if "gap_mm" in overrides:
        in_range("gap", overrides["gap_mm"], 0.0, 1000.0, "mm", lo_open=True, hi_open=True)
    if "k1_kN_per_mm" in overrides:
        positive("k1", overrides["k1_kN_per_mm"], "kN/mm")
    for key, (table, name, factor) in SHORTHANDS.items():
        if key in overrides:
            values[table][name] = float(overrides.pop(key)) * factor
    if "dh_mm" in overrides:
        dh = overrides.pop("dh_mm")
        require(isinstance(dh, (list, tuple)) and len(dh) == N_CB, "dh", dh, f"{N_CB} values [mm], one per CB")
        for i, value in enumerate(dh, 1):
            overrides[f"dh_{i}_mm"] = value
    for key, (name, factor) in RUN_SHORTHANDS.items():
        if key in overrides:
            value = overrides.pop(key)
            require(isinstance(value, (int, float)) and not isinstance(value, bool), name, value, "a number [mm]")
            overrides[name] = float(value) * factor
    for key in overrides:
        if key not in RUN_KEYS:
            raise ScenarioError(f"unknown scenario key {key!r}")
    run_values = values["run"]
    if "dh" in run_values:  # [run] dh = [5 values] (m)
        both = [k for k in run_values if k.startswith("dh_")]
        if both:
            raise ScenarioError(f"scenario keys [run] dh and {', '.join(both)} exclude each other: give the five "
                                f"heights as dh = [...] or as dh_1..dh_5, not both")
        dh = run_values.pop("dh")
        require(isinstance(dh, (list, tuple)) and len(dh) == N_CB, "dh", dh, f"a list of {N_CB} values [m], one per CB")
        for i, value in enumerate(dh, 1):
            run_values.setdefault(f"dh_{i}", value)
    run_values.update(overrides)
    vehicle = _coerce(VehicleParams, "vehicle", values["vehicle"])
    joint = _coerce(MBEJParams, "joint", values["joint"])
    for key in values["fatigue"]:
        if key not in {f.name for f in fields(FatigueOptions)}:
            raise ScenarioError(f"unknown scenario key [fatigue] {key!r}; allowed: "
                                f"{', '.join(f.name for f in fields(FatigueOptions))}")
    fatigue = FatigueOptions(**values["fatigue"])
    file_run = data.get("run", {})
    if "position" in file_run and "wheel_x" in file_run:
        raise ScenarioError("scenario keys [run] position and wheel_x exclude each other: give one")
    position = run_values.pop("position", None)
    if "position" in overrides and "wheel_x" in overrides:
        raise ScenarioError("parameters position and wheel_x exclude each other: give one")
    # a CLI wheel_x overrides a file's position, a CLI position a file's wheel_x
    if position is not None and not ("wheel_x" in overrides and "position" not in overrides):
        run_values["wheel_x"] = position_to_wheel_x(position, joint)
    kwargs = {}
    for key, value in run_values.items():
        if key == "belt":
            if isinstance(value, str):
                one_of("belt", value, ("on", "off"))
                value = value == "on"
            require(isinstance(value, bool), "belt", value, "true or false (or 'on' / 'off')")
            kwargs[key] = value
        elif key in STRING_KEYS:
            require(isinstance(value, str), key, value, "a string")
            kwargs[key] = value
        else:
            require(isinstance(value, (int, float)) and not isinstance(value, bool), key, value, "a number")
            kwargs[key] = float(value)
    return Scenario(vehicle=vehicle, joint=joint, fatigue=fatigue, road=road_from_table(values["road"]), **kwargs)


def load_scenario_file(path, label="--scenario file"):
    """The tables of a TOML scenario (or targets) file (not yet checked); ``label`` names the file in
    messages."""
    data = read_input_file(path, label, MAX_INPUT_BYTES, "a TOML file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{label} {str(path)!r} is not UTF-8 text (TOML is UTF-8): byte "
                            f"{exc.object[exc.start:exc.start + 1]!r} at offset {exc.start}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{label} {str(path)!r} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{label} {str(path)!r}: its tables or arrays are nested too deeply to read "
                            f"(a scenario's are one level deep)") from None
