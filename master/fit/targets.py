"""The targets of a fit (``mbej-cosim fit --targets FILE``), the conditions they hold at and the
free parameters (`master.fit.fitter`).

Targets hold at *conditions* (`Condition`): the base scenario, the base scenario with some study
parameters set (``speed = 120``), or the largest value over the points of a study
(``largest_over = "positions"``).  A parameter point is evaluated as the crossings of every
condition its targets name, all in one parallel batch (`Fitter.residuals_at`); a condition's
value overrides a free parameter of the same name (the 120 km/h condition keeps its speed when the
basic speed is free).  The targets file (`read_targets`):

    [scenario.run]                  # optional: the base scenario's tables
    speed_kmh = 60.0
    [conditions.positions]          # optional: named conditions (a target without one: the base)
    largest_over = "positions"      # a study of master.study.STUDIES; values = [...] to choose its points
    [conditions.speed_120]
    speed = 120                     # any study parameter, in its units (joint.k1 = 6e7: SI)
    [targets]
    mu_FL = {value = 0.23, tol = 0.03}          # at the base scenario
    [targets.speed_120]
    mu_FL = {value = 0.33, tol = 0.03}          # at the condition speed_120
"""
from __future__ import annotations

import math
from dataclasses import dataclass


from cosim_common.parameters import ParameterError, require
from master.coupling.contract import N_CB, WHEELS

from master.inputs.scenario import ScenarioError, ScenarioInput, load_scenario_file
from master.study.plan import STUDIES, check_param_name, check_values, parse_value, point_input

TARGET_NAMES = ([f"mu_{w}" for w in WHEELS]
                + [f"IM_{ev}_CB{i}" for ev in ("front", "rear") for i in range(1, N_CB + 1)])
DISCRETE = {"patch_length": ("geometric", "supported"), "belt": ("on", "off"), "patch": ("variable", "static"),
            "reference": ("run", "static")}
# default bounds (command-line units) where a parameter's natural range is not its whole domain
DEFAULT_BOUNDS = {"bridging": (0.0, 1.0), **{f"dh_{i}": (-5.0, 5.0) for i in range(1, N_CB + 1)},
                  "exit_step": (-5.0, 5.0), "speed": (40.0, 80.0)}
TARGET_MAX = 100.0      # largest target impact factor and tolerance (the codes' factors are 0.3 and 0.75) [-]
TOL_MIN = 1e-6          # smallest tolerance: a crossing's factors hold ~1e-8 (step, root solves); 1e-6 is a margin [-]
BASE = "base"           # the condition of a target given without one: the base scenario


# ---------------------------------------------------------------------------------------- targets
@dataclass(frozen=True)
class Target:
    """A value the model should reproduce, within ``tol`` (its standard deviation), at the
    condition named ``condition`` (`Condition`)."""

    name: str
    value: float
    tol: float
    condition: str = BASE

    @property
    def label(self):
        """``name`` at the base, ``name@condition`` elsewhere (how reports name the target)."""
        return self.name if self.condition == BASE else f"{self.name}@{self.condition}"


@dataclass(frozen=True)
class Condition:
    """Where targets hold: the base scenario with ``params`` (study parameters in their units,
    ``((name, value), ...)``) and, with ``largest_over`` (a study of `STUDIES`), the largest value
    of each target over that study's points (``values`` of its parameter, the study's own by
    default)."""

    name: str
    params: tuple = ()
    largest_over: str | None = None
    values: tuple = ()
    note: str = ""

    @property
    def swept(self):
        """The parameter the condition's study sweeps (None without ``largest_over``)."""
        return STUDIES[self.largest_over][0] if self.largest_over else None

    def points(self):
        """The parameter dicts of the condition's crossings: one, or one per value of its study."""
        fixed = dict(self.params)
        return [fixed] if not self.largest_over else [{**fixed, self.swept: v} for v in self.values]

    def describe(self):
        parts = [f"{k} = {v}" for k, v in self.params]
        if self.largest_over:
            parts.append(f"largest over the {self.largest_over} study ({self.swept} = "
                         f"{', '.join(str(v) for v in self.values)})")
        return ", ".join(parts) or "the base scenario"


def target_value(summary, name):
    """The model's value of target ``name`` in a run summary (None if it has none)."""
    if name.startswith("mu_"):
        return summary.get("mu", {}).get(name[3:])
    _, ev, cb = name.split("_")
    im = summary.get("IM", {}).get(ev)
    return None if im is None else im[int(cb[2:]) - 1]


def condition_value(summaries, name):
    """Target ``name`` over a condition's point summaries: its value at a single point, the largest
    over a study's; None if a point failed or has no value."""
    values = [target_value(p, name) if p.get("status", "ok") == "ok" else None for p in summaries]
    if not values or any(v is None or not math.isfinite(v) for v in values):
        return None
    return max(values)


def _read_conditions(where, raw):
    """The [conditions] table: name -> Condition (the base always there)."""
    conditions = {BASE: Condition(BASE)}
    if raw is None:
        return conditions
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: [conditions] must hold tables [conditions.NAME]")
    for name, spec in raw.items():
        what = f"{where}: condition {name!r}"
        if name in TARGET_NAMES or name == BASE:
            raise ScenarioError(f"{what}: a condition may not be named {name!r} (a target's name, or the base's)")
        if not isinstance(spec, dict):
            raise ScenarioError(f"{what} must be a table of parameter = value (and largest_over, values, note)")
        spec = dict(spec)
        for table in ("vehicle", "joint"):  # joint.k1 = 6e7 written as a TOML dotted key
            if isinstance(spec.get(table), dict):
                spec.update({f"{table}.{k}": v for k, v in spec.pop(table).items()})
        largest, values, note = spec.pop("largest_over", None), spec.pop("values", None), spec.pop("note", "")
        if largest is not None and largest not in STUDIES:
            raise ScenarioError(f"{what}: largest_over = {largest!r} is not a study; the studies: "
                                f"{', '.join(STUDIES)}")
        if values is not None and largest is None:
            raise ScenarioError(f"{what}: values = {values!r} need largest_over = STUDY (the study they sweep)")
        if values is not None and (not isinstance(values, list) or not values):
            raise ScenarioError(f"{what}: values must be a non-empty list")
        params = []
        for key, value in spec.items():
            try:
                check_param_name(key)
                check_values(key, [value])
            except ScenarioError as exc:
                raise ScenarioError(f"{what}: {exc}") from None
            if isinstance(value, float) and not math.isfinite(value):
                raise ScenarioError(f"{what}: {key} = {value!r} is not a finite number")
            params.append((key, value))
        swept = STUDIES[largest][0] if largest else None
        if swept is not None and swept in dict(params):
            raise ScenarioError(f"{what}: {swept} is both set and swept (largest_over = {largest!r})")
        if largest is not None:
            try:
                values = check_values(swept, STUDIES[largest][1] if values is None else values)
            except ScenarioError as exc:
                raise ScenarioError(f"{what}: {exc}") from None
        conditions[name] = Condition(name, tuple(params), largest, tuple(values or ()), str(note))
    return conditions


def _read_target(where, condition, name, spec):
    label = name if condition == BASE else f"{condition}.{name}"
    if not isinstance(spec, dict):
        raise ScenarioError(f"{where}: target {label} must be a table {{value = V, tol = T}}")
    unknown = set(spec) - {"value", "tol", "note"}
    if unknown:
        raise ScenarioError(f"{where}: target {label} has unknown key(s) {sorted(unknown)}; allowed: value, tol, note")
    for key in ("value", "tol"):
        if key not in spec:
            raise ScenarioError(f"{where}: target {label} has no {key}")
        v = spec[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"{label}.{key}", v, "a finite number")
    # an impact factor is a ratio minus 1: its target lies in (-1, TARGET_MAX], its tolerance between
    # TOL_MIN (below the digits a crossing's factor holds) and TARGET_MAX (a target that accepts anything)
    require(-1.0 < spec["value"] <= TARGET_MAX, f"{label}.value", spec["value"], f"in (-1, {TARGET_MAX:g}] "
            "(an impact factor: a peak over its reference, minus 1)")
    require(TOL_MIN <= spec["tol"] <= TARGET_MAX, f"{label}.tol", spec["tol"], f"in [{TOL_MIN:g}, {TARGET_MAX:g}] "
            "(the residual is (model - value) / tol: a tolerance below the digits of a crossing's factors "
            "makes it noise)")
    return Target(name, float(spec["value"]), float(spec["tol"]), condition)


def read_targets(path):
    """Targets, base scenario tables and conditions of a targets file (module docstring).

    ``[targets]`` holds ``NAME = {value = V, tol = T}`` (names: mu_FL .. mu_RR, IM_front_CB1 ..
    IM_rear_CB5), at the base scenario, and tables ``[targets.CONDITION]`` of the same at the
    conditions defined in ``[conditions.CONDITION]``; the optional ``[scenario]`` holds scenario
    tables (``[scenario.run]``, ``[scenario.vehicle]``, ``[scenario.joint]``) the fit starts from.
    Returns (targets, scenario tables, {name: Condition} of the conditions the targets use); bad
    content raises ScenarioError naming it (a condition's values are checked against the base
    scenario by `check_conditions`).
    """
    where = f"targets file {str(path)!r}"
    data = load_scenario_file(path, "--targets file")
    for key in data:
        if key not in ("targets", "scenario", "conditions", "description"):
            raise ScenarioError(f"{where}: unknown table [{key}]; allowed: [targets], [conditions], [scenario], "
                                f"description")
    conditions = _read_conditions(where, data.get("conditions"))
    raw = data.get("targets")
    if not isinstance(raw, dict) or not raw:
        raise ScenarioError(f"{where} has no [targets] table")
    targets = []
    for key, spec in raw.items():
        if key in TARGET_NAMES:
            targets.append(_read_target(where, BASE, key, spec))
        elif key in conditions and isinstance(spec, dict):
            if not spec:
                raise ScenarioError(f"{where}: [targets.{key}] holds no target")
            for name, sub in spec.items():
                if name not in TARGET_NAMES:
                    raise ScenarioError(f"{where}: unknown target {name!r} in [targets.{key}]; allowed: "
                                        f"{', '.join(TARGET_NAMES)}")
                targets.append(_read_target(where, key, name, sub))
        elif isinstance(spec, dict) and spec and not ({"value", "tol"} & set(spec)):
            defined = ", ".join(c for c in conditions if c != BASE) or "none"
            raise ScenarioError(f"{where}: [targets.{key}]: unknown condition {key!r}; the conditions defined in "
                                f"[conditions]: {defined}")
        else:
            raise ScenarioError(f"{where}: unknown target {key!r}; allowed: {', '.join(TARGET_NAMES)}, or a table "
                                f"[targets.CONDITION]")
    scenario = data.get("scenario", {})
    if not isinstance(scenario, dict):
        raise ScenarioError(f"{where}: [scenario] must hold scenario tables")
    used = {t.condition for t in targets}
    return targets, scenario, {n: c for n, c in conditions.items() if n in used}


def check_conditions(conditions, base: ScenarioInput, engine=None):
    """Every point of every condition builds a valid scenario from ``base`` (and passes
    ``crossing.check``, the reference-speed and size limits, if given): ScenarioError naming the
    condition and the value otherwise, before anything runs."""
    for c in conditions.values():
        for params in c.points():
            try:
                sc = point_input(base, params).build()
                if engine is not None:
                    engine.check(sc)
            except ParameterError as exc:
                at = ", ".join(f"{k} = {v}" for k, v in params.items()) or "the base scenario"
                raise ScenarioError(f"condition {c.name!r} ({at}): {exc}") from None


# ---------------------------------------------------------------------------------------- free
@dataclass(frozen=True)
class Free:
    """A free parameter: continuous within [lo, hi], or one of ``values``."""

    name: str
    lo: float | None = None
    hi: float | None = None
    values: tuple = ()

    @property
    def discrete(self):
        return bool(self.values)

    def x(self, u):
        return self.lo + u * (self.hi - self.lo)

    def u(self, x):
        return (x - self.lo) / (self.hi - self.lo)


# how to read a study parameter's value off a Scenario, in the parameter's units
_READ = {"speed": lambda sc: sc.speed_kmh, "gap": lambda sc: sc.joint.B * 1e3, "k1": lambda sc: sc.joint.k1 / 1e6,
         "wheel_x": lambda sc: sc.wheel_x, "dz": lambda sc: sc.dz, "dt": lambda sc: sc.internal_step,
         "d_in": lambda sc: sc.d_in, "d_out": lambda sc: sc.d_out, "x_monitor": lambda sc: sc.monitor,
         "ref_speed_kmh": lambda sc: sc.ref_speed_kmh, "bridging": lambda sc: sc.bridging,
         "exit_step": lambda sc: sc.exit_step * 1e3,
         **{f"dh_{i}": (lambda sc, i=i: getattr(sc, f"dh_{i}") * 1e3) for i in range(1, N_CB + 1)}}


def base_value(base: ScenarioInput, name):
    """The value of parameter ``name`` in the base scenario, in the parameter's units (None if it
    has no single value, e.g. ``position``)."""
    sc = base.build()
    if name in _READ:
        return _READ[name](sc)
    table, _, fld = name.partition(".")
    if table in ("vehicle", "joint"):
        return getattr(sc.vehicle if table == "vehicle" else sc.joint, fld)
    return None


def parse_free(spec, base: ScenarioInput):
    """A `Free` from ``NAME``, ``NAME=lo:hi`` or ``NAME=v1,v2,...``; the name and both bounds are
    checked (the scenario at each bound must be valid) before anything runs."""
    name, _, rng = spec.partition("=")
    name = name.strip()
    check_param_name(name)
    if name in DISCRETE and not rng:
        return Free(name, values=DISCRETE[name])
    if rng and ":" not in rng:
        values = tuple(parse_value(v.strip()) for v in rng.split(",") if v.strip())
        if not values:
            raise ScenarioError(f"--free {spec}: give lo:hi or a list of values")
        free = Free(name, values=values)
        for v in values:
            _check_point(base, name, v, f"--free {name}: value {v!r}")
        return free
    if name in DISCRETE:
        raise ScenarioError(f"--free {spec}: {name} is discrete; give its values ({', '.join(DISCRETE[name])})")
    if rng:
        lo_s, _, hi_s = rng.partition(":")
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            raise ScenarioError(f"--free {spec}: bounds must be numbers, lo:hi") from None
    elif name in DEFAULT_BOUNDS:
        lo, hi = DEFAULT_BOUNDS[name]
    else:
        v = base_value(base, name)
        if not (isinstance(v, (int, float)) and v > 0):
            raise ScenarioError(f"--free {name}: no default range around {v!r}; give NAME=lo:hi")
        lo, hi = 0.5 * v, 2.0 * v
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ScenarioError(f"--free {spec}: bounds must be finite with lo < hi")
    for which, v in (("lower", lo), ("upper", hi)):
        _check_point(base, name, v, f"--free {name}: {which} bound {v!r} is outside the parameter's range")
    return Free(name, lo, hi)


def _check_point(base, name, value, what):
    try:
        point_input(base, {name: value}).build()
    except ParameterError as exc:
        raise ScenarioError(f"{what}: {exc}") from None
