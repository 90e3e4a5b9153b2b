"""Identification: fit free scenario parameters to target impact factors (``mbej-cosim fit``).

The study the model implements reports impact factors (mu per tire, IM per centre beam and axle
event) but not all of its parameters; which mechanism of the joint surface (docs/model.md §3) or
which tire and joint properties produce them has to be identified.  A fit minimises

    sum_k r_k^2,   r_k = (model_k(x) - target_k) / tol_k

over the free parameters x within bounds (`scipy.optimize.least_squares`, trust-region reflective,
in coordinates u = (x - lo) / (hi - lo) in [0, 1]), started from the best point of a coarse grid
(``--scan``, 3 levels per parameter by default): a local fit finds the minimum of its own basin
only, and the model's is not convex (the identification runs found fits from the base point stuck
at a bound far from a better basin).  Each model evaluation is a crossing and its
reference (a study point, `master.study`): evaluations run on the study's executors (process pool
or Dask), the forward-difference Jacobian's points in parallel, and every crossing is stored, so a
cut fit resumes from what it computed.

At the optimum it reports: the fitted values; each target's model value and residual; standard
errors and correlations from the Jacobian, cov(x) = (J^T J)^-1 with the residuals scaled by the
tolerances (the tolerances act as the targets' standard deviations); the targets the model cannot
meet (|r| > 1 at the optimum); the targets no free parameter can move (every entry of their
Jacobian row below 0.1: less than a tenth of the tolerance over a parameter's whole range); and
the scenario of the optimum.  A discrete parameter (``patch_length``, ``belt``, ``patch``) is
fitted per value: one fit of the continuous ones for each value, the best reported first.

Parameters are named as in a study (`master.study.plan.PARAMETERS`, in the command line's units:
speed km/h, gap mm, dh_i mm, ...; ``vehicle.<field>`` and ``joint.<field>`` in SI).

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

import itertools
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from mbej_common.parameters import ParameterError, require
from vehicle_fmu.params import N_CB, WHEELS

from .scenario import ScenarioError, ScenarioInput, load_scenario_file
from .study.plan import STUDIES, check_param_name, check_values, parse_value, point_input

TARGET_NAMES = ([f"mu_{w}" for w in WHEELS]
                + [f"IM_{ev}_CB{i}" for ev in ("front", "rear") for i in range(1, N_CB + 1)])
DISCRETE = {"patch_length": ("geometric", "supported"), "belt": ("on", "off"), "patch": ("variable", "static"),
            "reference": ("run", "static")}
# default bounds (command-line units) where a parameter's natural range is not its whole domain
DEFAULT_BOUNDS = {"bridging": (0.0, 1.0), **{f"dh_{i}": (-5.0, 5.0) for i in range(1, N_CB + 1)},
                  "exit_step": (-5.0, 5.0), "speed": (40.0, 80.0)}
FD_STEP = 0.02          # forward-difference step in u (2 % of a parameter's range) [-]
INSENSITIVE = 0.1       # |d r / d u| below this for every parameter: no parameter moves the target [-]
FAILED_RESIDUAL = 1e3   # residual of an evaluation that failed (keeps the optimiser away from it) [-]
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
    data = load_scenario_file(path, "targets file")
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
    ``engine.check``, the reference-speed and size limits, if given): ScenarioError naming the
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


def _base_value(base: ScenarioInput, name):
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
        v = _base_value(base, name)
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


# ---------------------------------------------------------------------------------------- result
@dataclass
class FitResult:
    """One fit (one assignment of the discrete parameters)."""

    fixed: dict                 # discrete parameter -> value
    free: list                  # continuous Free parameters
    x: dict                     # fitted values, parameter units
    standard_error: dict        # parameter -> standard error (NaN where undetermined)
    correlation: list           # (n, n)
    targets: list               # per target: name, condition, label, value, tol, model, residual, met, movable
    cost: float                 # sum of squared residuals
    evaluations: int            # distinct parameter points evaluated
    status: str                 # least_squares' message
    params: dict = field(default_factory=dict)  # all point parameters of the optimum (free + fixed)
    cost_by_condition: dict = field(default_factory=dict)  # condition -> its targets' sum of squared residuals
    start: dict = field(default_factory=dict)   # where the local fit that won began: x, cost
    points: dict = field(default_factory=dict)  # condition -> the optimum's point summaries
    picture: dict = field(default_factory=dict)  # condition -> `picture` of the optimum there

    def to_json(self):
        return {"fixed": self.fixed, "fitted": self.x, "standard_error": self.standard_error,
                "bounds": {f.name: [f.lo, f.hi] for f in self.free},
                "correlation": self.correlation, "targets": self.targets, "cost": self.cost,
                "cost_by_condition": self.cost_by_condition, "evaluations": self.evaluations,
                "status": self.status, "params": self.params, "start": self.start, "picture": self.picture}


def _no_conflict(params, condition_params):
    """The point's parameters with a condition's on top: a condition's position replaces a free
    wheel_x and the other way round (they exclude each other)."""
    p = dict(params)
    if "position" in condition_params:
        p.pop("wheel_x", None)
    if "wheel_x" in condition_params:
        p.pop("position", None)
    return {**p, **condition_params}


class Fitter:
    """Evaluates parameter points as study points, at every condition of the targets, and fits
    them to the targets.

    Parameters
    ----------
    targets : list of Target
    free : list of Free (continuous)
    fixed : dict
        Parameters held at a value (the discrete ones of this fit).
    base : ScenarioInput
    engine, fmus, executor, store :
        As for `master.study.run_points` (``store`` keeps every crossing; a resumed fit reuses them).
    conditions : dict name -> Condition, optional
        The conditions the targets name (default: the base scenario only).
    """

    def __init__(self, targets, free, fixed, base, engine, fmus, executor, store, progress=True, log=None,
                 conditions=None):
        self.targets, self.free, self.fixed = targets, free, dict(fixed)
        self.base, self.engine, self.fmus, self.executor, self.store = base, engine, fmus, executor, store
        conditions = conditions or {BASE: Condition(BASE)}
        used = list(dict.fromkeys(t.condition for t in targets))
        missing = [c for c in used if c not in conditions]
        if missing:
            raise ScenarioError(f"targets at undefined condition(s) {missing}")
        self.conditions = [conditions[c] for c in used]
        self.progress = progress
        self.log = log or (lambda msg: print(msg, file=sys.stderr))
        self.cache = {}      # u (tuple) -> (residuals, model values per target, {condition: [point summaries]})
        self.computed = 0    # crossings computed by this fitter
        self.reused = 0

    def params(self, u):
        p = dict(self.fixed)
        for f, ui in zip(self.free, u):
            p[f.name] = float(f.x(ui))
        return p

    def residuals_at(self, us):
        """Residual vectors of the points u: every condition's crossings of every new point in one
        parallel batch (`master.study.run_points`: each distinct crossing once, stored); cached."""
        from .study import run_points

        todo = [tuple(map(float, u)) for u in us]
        new = [u for u in dict.fromkeys(todo) if u not in self.cache]
        if new:
            named, spans = [], []
            for u in new:
                p, span = self.params(u), {}
                for c in self.conditions:
                    first = len(named)
                    named += [(f"fit {c.name}", _no_conflict(p, cp)) for cp in c.points()]
                    span[c.name] = (first, len(named))
                spans.append(span)
            res = run_points(named, self.base, self.engine, self.store, self.fmus, self.executor,
                             progress=self.progress, desc="fit")
            if res.interrupted:
                raise KeyboardInterrupt
            self.computed += res.computed
            self.reused += res.reused
            for u, span in zip(new, spans):
                points = {name: res.points[a:b] for name, (a, b) in span.items()}
                values = [condition_value(points[t.condition], t.name) for t in self.targets]
                r = [FAILED_RESIDUAL if v is None else (v - t.value) / t.tol for v, t in zip(values, self.targets)]
                self.cache[u] = (np.array(r), values, points)
        return [self.cache[u][0] for u in todo]

    def jacobian(self, u):
        """Forward differences (backward at the upper bound) of the residuals in u, points in parallel."""
        u = np.asarray(u, float)
        steps = []
        for j in range(len(u)):
            h = FD_STEP if u[j] + FD_STEP <= 1.0 else -FD_STEP
            e = u.copy()
            e[j] += h
            steps.append((e, h))
        values = self.residuals_at([u] + [e for e, _ in steps])
        r0 = values[0]
        return np.column_stack([(r - r0) / h for r, (_, h) in zip(values[1:], steps)])

    def start(self):
        """Start point: the base scenario's values (clipped into the bounds)."""
        u0 = []
        for f in self.free:
            try:
                u0.append(min(max(f.u(float(_base_value(self.base, f.name))), 0.0), 1.0))
            except (TypeError, ValueError):
                u0.append(0.5)
        return np.array(u0)

    def scan(self, levels, sample=0, starts=1):
        """The ``starts`` best points of a coarse grid (``levels`` values per parameter, the range's
        ends included; up to 4 parameters), of ``sample`` quasi-random points (a scrambled Sobol
        sequence, seed 0: the same points every time; any number of parameters) and of the base
        scenario's values, evaluated in one parallel batch: starts for the local fit that do not
        depend on where the base happens to lie (a least-squares fit from the base point finds the
        minimum of its own basin only).  Returns [(u, cost)], best first."""
        grid = [self.start()]
        n = len(self.free)
        if levels >= 2 and n <= 4:
            axis = np.linspace(0.0, 1.0, int(levels))
            grid += [np.array(p) for p in itertools.product(axis, repeat=n)]
        if sample > 0:
            import warnings

            from scipy.stats import qmc
            with warnings.catch_warnings():  # a sample size not a power of 2 is balanced less well: wanted
                warnings.simplefilter("ignore", UserWarning)
                grid += list(qmc.Sobol(d=n, scramble=True, seed=0).random(int(sample)))
        values = self.residuals_at(grid)
        costs = [float(r @ r) for r in values]
        order = sorted(range(len(grid)), key=lambda k: costs[k])
        k = order[0]
        self.log(f"  fit {self._fixed_text()}: scanned {len(grid)} points, best cost {costs[k]:.4g} at "
                 + ", ".join(f"{f.name} = {f.x(ui):.6g}" for f, ui in zip(self.free, grid[k])))
        picked = []
        for k in order:  # distinct starts only
            if all(np.abs(grid[k] - u).max() > 1e-9 for u, _ in picked):
                picked.append((grid[k], costs[k]))
            if len(picked) >= max(1, int(starts)):
                break
        return picked

    def fit(self, max_nfev=40, scan=0, sample=0, starts=1):
        """The local fit (``max_nfev`` residual evaluations at most) from each start (`scan`, or the
        base point without a scan or sample); the lowest cost wins."""
        from scipy.optimize import least_squares

        if not self.free:  # nothing continuous: one evaluation
            u = np.zeros(0)
            r = self.residuals_at([u])[0]
            return self._result(u, r, np.zeros((len(r), 0)), "no continuous parameter: evaluated once")
        if scan or sample:
            begins = self.scan(scan, sample, starts)
        else:
            u0 = self.start()
            r0 = self.residuals_at([u0])[0]
            begins = [(u0, float(r0 @ r0))]

        def fun(u):
            r = self.residuals_at([u])[0]
            self.log(f"  fit {self._fixed_text()}: " + ", ".join(
                f"{f.name} = {f.x(ui):.6g}" for f, ui in zip(self.free, u)) + f"  ->  cost {float(r @ r):.4g}")
            return r

        best = None
        for u0, c0 in begins:
            # least_squares sees v = 1 + u in [1, 2]: its first trust region is |v0| wide, which for
            # a start at u ~ 0 would be ~0 and end the fit at once
            sol = least_squares(lambda v: fun(v - 1.0), u0 + 1.0, jac=lambda v: self.jacobian(v - 1.0),
                                bounds=(1.0, 2.0), method="trf", x_scale=1.0, ftol=1e-4, xtol=1e-4, gtol=1e-6,
                                max_nfev=max_nfev)
            u = np.clip(sol.x - 1.0, 0.0, 1.0)
            r = self.residuals_at([u])[0]
            if best is None or float(r @ r) < best[1]:
                best = (u, float(r @ r), sol.message, u0, c0)
        u, _, message, u0, c0 = best
        J = self.jacobian(u)
        result = self._result(u, self.residuals_at([u])[0], J, message)
        result.start = {"x": {f.name: float(f.x(ui)) for f, ui in zip(self.free, u0)}, "cost": c0,
                        "starts": len(begins)}
        return result

    def _fixed_text(self):
        return ", ".join(f"{k} = {v}" for k, v in self.fixed.items()) or "-"

    def _result(self, u, r, J, status):
        n = len(self.free)
        x = {f.name: float(f.x(ui)) for f, ui in zip(self.free, u)}
        se = {f.name: float("nan") for f in self.free}
        corr = [[float("nan")] * n for _ in range(n)]
        if n:
            JtJ = J.T @ J
            try:
                cov_u = np.linalg.inv(JtJ) if np.linalg.cond(JtJ) < 1e12 else np.linalg.pinv(JtJ)
            except np.linalg.LinAlgError:
                cov_u = np.full((n, n), np.nan)
            scale = np.array([f.hi - f.lo for f in self.free])
            sd_u = np.sqrt(np.clip(np.diag(cov_u), 0.0, None))
            se = {f.name: float(sd_u[j] * scale[j]) for j, f in enumerate(self.free)}
            with np.errstate(invalid="ignore", divide="ignore"):
                c = cov_u / np.outer(sd_u, sd_u)
            corr = [[float(v) for v in row] for row in c]
        _, values, points = self.cache.get(tuple(map(float, u)), (None, [None] * len(self.targets), {}))
        rows = []
        by_condition = {c.name: 0.0 for c in self.conditions}
        for k, t in enumerate(self.targets):
            movable = bool(np.abs(J[k]).max() >= INSENSITIVE) if n else None  # None: nothing was free to move it
            by_condition[t.condition] += float(r[k]) ** 2
            rows.append({"name": t.name, "condition": t.condition, "label": t.label, "target": t.value, "tol": t.tol,
                         "model": values[k], "residual": float(r[k]), "met": bool(abs(r[k]) <= 1.0),
                         "movable": movable})
        return FitResult(dict(self.fixed), list(self.free), x, se, corr, rows, float(r @ r), len(self.cache),
                         str(status), self.params(u), by_condition, {}, points,
                         {c.name: picture(c, points.get(c.name, [])) for c in self.conditions})


def fit_all(targets, frees, base, engine, fmus, executor, store, progress=True, max_nfev=40, log=None, scan=0,
            conditions=None, sample=0, starts=1):
    """One fit per combination of the discrete parameters' values (each started from the best
    ``starts`` points of a ``scan``-level grid and a ``sample`` of quasi-random points if either
    is given, else from the base); results best (lowest cost) first."""
    cont = [f for f in frees if not f.discrete]
    disc = [f for f in frees if f.discrete]
    results = []
    computed = reused = 0
    for combo in itertools.product(*(f.values for f in disc)) if disc else [()]:
        fixed = {f.name: v for f, v in zip(disc, combo)}
        fitter = Fitter(targets, cont, fixed, base, engine, fmus, executor, store, progress, log, conditions)
        results.append(fitter.fit(max_nfev, scan, sample, starts))
        computed += fitter.computed
        reused += fitter.reused
    results.sort(key=lambda r: r.cost)
    return results, computed, reused


def optimum_scenario(base: ScenarioInput, result: FitResult):
    """The Scenario of a fit's optimum."""
    return point_input(base, result.params).build()


def scenario_toml(sc, header=""):
    """A scenario file (TOML, SI) that builds exactly ``sc`` (every parameter written out)."""
    import dataclasses

    def fmt(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, int):
            return str(v)
        return repr(float(v))

    lines = [f"# {line}" for line in header.splitlines()] + [""] if header else []
    for table, obj in (("vehicle", sc.vehicle), ("joint", sc.joint), ("fatigue", sc.fatigue)):
        lines.append(f"[{table}]")
        lines += [f"{f.name} = {fmt(getattr(obj, f.name))}" for f in dataclasses.fields(obj)]
        lines.append("")
    lines.append("[run]")
    for f in dataclasses.fields(sc):
        if f.name in ("vehicle", "joint", "fatigue"):
            continue
        v = getattr(sc, f.name)
        if v is None:
            continue
        if f.name == "belt":
            v = "on" if v else "off"
        lines.append(f"{f.name} = {fmt(v)}")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------- picture
def where_on_joint(z, B, BZ):
    """Where a tire at z [m] stands (docs/model.md §1): 'approach deck', 'gap n', 'CB i' or 'exit
    deck', with the distance from the joint off it."""
    W = (N_CB + 1) * B + N_CB * BZ
    if z < 0.0:
        return f"approach deck, {-z:.3f} m before the joint"
    if z >= W:
        return f"exit deck, {z - W:.3f} m behind the joint"
    n = int(z // (B + BZ))
    return f"gap {n + 1}" if z - n * (B + BZ) < B else f"CB{n + 1}"


def _point_picture(p):
    """What a point shows beyond its targets: the largest tire load and where it fell, the peak
    deflection of CB1..CB5 [m, down +], IM, and the per-beam amplification A and load factor L
    (`master.impact`), front and rear."""
    mu, j = p["mu"], p["scenario"]["joint"]
    w = max((w for w in WHEELS if mu.get(w) is not None), key=lambda w: mu[w], default=None)
    z = (p.get("peak_tire_position") or {}).get(w) if w else None
    ba = p.get("beam_amplification") or {}
    return {"largest_tire_load": {"wheel": w, "mu": mu.get(w) if w else None, "z": z,
                                  "where": where_on_joint(z, j["B"], j["BZ"]) if z is not None else None},
            "peak_deflection": p["peak_beam_deflection"], "IM": p["IM"],
            "amplification": ba.get("factor"), "load_factor": ba.get("load_factor"),
            "pulse_duration": ba.get("pulse_duration")}


def picture(condition, points):
    """The qualitative picture of a parameter point at ``condition`` from its point summaries
    (docs/calibration.md): `_point_picture` of a single point; for a condition over a study, the
    swept values with mu_FL, mu_RL, IM_front_CB1 and IM_rear_CB1 at each (its trend) and the
    picture of the point where IM_front_CB1 is largest.  None if a point failed."""
    if not points or any(p.get("status") != "ok" for p in points):
        return None
    if not condition.largest_over:
        return _point_picture(points[0])
    trend = {"swept": condition.swept, "values": [p["params"][condition.swept] for p in points]}
    for name in ("mu_FL", "mu_RL", "IM_front_CB1", "IM_rear_CB1"):
        trend[name] = [target_value(p, name) for p in points]
    k = int(np.argmax([v if v is not None else -np.inf for v in trend["IM_front_CB1"]]))
    return {"trend": trend, "at_largest_IM_front_CB1": {condition.swept: trend["values"][k],
                                                        **_point_picture(points[k])}}


def _fmt_list(values, scale=1.0, fmt=".2f"):
    return " ".join("n/a" if v is None else format(v * scale, fmt) for v in values)


def format_picture(pic):
    """Lines of a fit's picture (`picture` per condition)."""
    out = []
    for name, c in pic.items():
        if c is None:
            out.append(f"  {name}: a point failed")
            continue
        if "trend" in c:
            tr = c["trend"]
            out.append(f"  {name}: over {tr['swept']} = {_fmt_list(tr['values'], fmt='g')}")
            for key in ("mu_FL", "mu_RL", "IM_front_CB1", "IM_rear_CB1"):
                out.append(f"    {key:<13} {_fmt_list(tr[key])}")
            c = c["at_largest_IM_front_CB1"]
            out.append(f"    at its largest IM_front_CB1 ({tr['swept']} = {c[tr['swept']]}):")
        else:
            out.append(f"  {name}:")
        lt = c["largest_tire_load"]
        if lt["wheel"] is not None:
            z = "n/a" if lt["z"] is None else f"{lt['z']:.3f} m ({lt['where']})"
            out.append(f"    largest tire load {lt['wheel']} (mu {lt['mu']:.3f}) at z = {z}")
        for ev in ("front", "rear"):
            line = f"    {ev:<5} y_max [mm] {_fmt_list(c['peak_deflection'][ev], 1e3)}   IM {_fmt_list(c['IM'][ev])}"
            if c.get("amplification"):
                line += f"   A {_fmt_list(c['amplification'][ev])}   L {_fmt_list(c['load_factor'][ev])}"
            out.append(line)
    return out


def format_fit(results, targets):
    """Readable report of the fits (best first): per fit its values, the cost per condition, the
    targets; for the best fit the picture at each condition."""
    out = []
    for k, r in enumerate(results):
        head = "best fit" if k == 0 else "other fit"
        fixed = ", ".join(f"{n} = {v}" for n, v in r.fixed.items())
        out.append(f"{head}{' (' + fixed + ')' if fixed else ''}: cost {r.cost:.4g} (sum of squared residuals), "
                   f"{r.evaluations} parameter points; {r.status}")
        if r.start:
            out.append("  started from " + ", ".join(f"{n} = {v:.6g}" for n, v in r.start["x"].items())
                       + f" (cost {r.start['cost']:.4g}, the best of {r.start.get('starts', 1)} start(s))")
        for f in r.free:
            se = r.standard_error[f.name]
            at_bound = min(abs(r.x[f.name] - f.lo), abs(r.x[f.name] - f.hi)) < 1e-6 * (f.hi - f.lo)
            bound = " (at a bound)" if at_bound else ""
            out.append(f"  {f.name:<18} = {r.x[f.name]:>12.6g}  +- {se:.3g}   [{f.lo:g}, {f.hi:g}]{bound}")
        if len(r.free) > 1:
            out.append("  correlation: " + "; ".join(
                f"{a.name}/{b.name} {r.correlation[i][j]:+.2f}" for i, a in enumerate(r.free)
                for j, b in enumerate(r.free) if j > i))
        if len(r.cost_by_condition) > 1:
            out.append("  cost per condition: " + ", ".join(f"{c} {v:.3g}" for c, v in r.cost_by_condition.items()))
        width = max([16] + [len(t["label"]) + 2 for t in r.targets])
        out.append(f"  {'target':<{width}}{'target':>9}{'tol':>8}{'model':>9}{'residual':>10}")
        for t in r.targets:
            model = "failed" if t["model"] is None else f"{t['model']:.4f}"
            note = "" if t["met"] else ("   cannot meet" if t["movable"] else "   no parameter can move it")
            if t["met"] and not t["movable"]:
                note = "   (no parameter moves it)"
            if t["movable"] is None:  # no continuous parameter: a single evaluation
                note = "" if t["met"] else "   not met"
            out.append(f"  {t['label']:<{width}}{t['target']:>9.4f}{t['tol']:>8.3f}{model:>9}{t['residual']:>10.2f}"
                       f"{note}")
        met = sum(t["met"] for t in r.targets)
        out.append(f"  {met} of {len(r.targets)} targets met")
        if k == 0 and r.picture:
            out.append("  at the optimum (y_max: peak CB deflection at the monitor point; A, L: per-beam amplification "
                       "and load factor, 1 + IM = A L):")
            out += format_picture(r.picture)
        out.append("")
    return "\n".join(out)


def plot_fit(results, path):
    """Bar chart of each target against the model at each fit's optimum (error bars: the
    tolerances).  Returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [t["label"] for t in results[0].targets]
    fig, ax = plt.subplots(figsize=(1.6 + 1.1 * len(names), 4.6))
    x = np.arange(len(names))
    width = 0.8 / (len(results) + 1)
    ax.bar(x, [t["target"] for t in results[0].targets], width, yerr=[t["tol"] for t in results[0].targets],
           capsize=3, color="0.6", label="target")
    for k, r in enumerate(results):
        fixed = ", ".join(f"{n}={v}" for n, v in r.fixed.items())
        ax.bar(x + (k + 1) * width, [t["model"] if t["model"] is not None else np.nan for t in r.targets], width,
               label=f"fit{' ' + fixed if fixed else ''} (cost {r.cost:.3g})")
    ax.set_xticks(x + width * len(results) / 2, names, rotation=45 if len(names) > 6 else 0,
                  ha="right" if len(names) > 6 else "center", fontsize="small")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylabel("impact factor [-]")
    ax.legend(fontsize="small")
    ax.grid(True, axis="y", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run_fit(targets, frees, base, engine, fmus, executor, store, progress=True, max_nfev=40, log=None, scan=0,
            conditions=None, sample=0, starts=1):
    """`fit_all` with timing: returns (results, info)."""
    t0 = time.perf_counter()
    results, computed, reused = fit_all(targets, frees, base, engine, fmus, executor, store, progress, max_nfev, log,
                                        scan, conditions, sample, starts)
    return results, {"crossings_computed": computed, "crossings_reused": reused,
                     "wall_time_s": time.perf_counter() - t0}
