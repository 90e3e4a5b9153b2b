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
from .study.plan import check_param_name, parse_value, point_input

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


# ---------------------------------------------------------------------------------------- targets
@dataclass(frozen=True)
class Target:
    """A value the model should reproduce, within ``tol`` (its standard deviation)."""

    name: str
    value: float
    tol: float


def target_value(summary, name):
    """The model's value of target ``name`` in a run summary (None if it has none)."""
    if name.startswith("mu_"):
        return summary.get("mu", {}).get(name[3:])
    _, ev, cb = name.split("_")
    im = summary.get("IM", {}).get(ev)
    return None if im is None else im[int(cb[2:]) - 1]


def read_targets(path):
    """Targets and base scenario tables of a targets file.

    The file is TOML: a ``[targets]`` table of ``NAME = {value = V, tol = T}`` (names: mu_FL ..
    mu_RR, IM_front_CB1 .. IM_rear_CB5) and an optional ``[scenario]`` table holding scenario
    tables (``[scenario.run]``, ``[scenario.vehicle]``, ``[scenario.joint]``) the fit starts from.
    Returns (targets, scenario tables); bad content raises ScenarioError naming it.
    """
    data = load_scenario_file(path, "targets file")
    for key in data:
        if key not in ("targets", "scenario", "description"):
            raise ScenarioError(f"targets file {str(path)!r}: unknown table [{key}]; allowed: [targets], [scenario], "
                                f"description")
    raw = data.get("targets")
    if not isinstance(raw, dict) or not raw:
        raise ScenarioError(f"targets file {str(path)!r} has no [targets] table")
    targets = []
    for name, spec in raw.items():
        if name not in TARGET_NAMES:
            raise ScenarioError(f"targets file {str(path)!r}: unknown target {name!r}; allowed: {', '.join(TARGET_NAMES)}")
        if not isinstance(spec, dict):
            raise ScenarioError(f"targets file {str(path)!r}: target {name} must be a table {{value = V, tol = T}}")
        unknown = set(spec) - {"value", "tol", "note"}
        if unknown:
            raise ScenarioError(f"targets file {str(path)!r}: target {name} has unknown key(s) {sorted(unknown)}; "
                                f"allowed: value, tol, note")
        for key in ("value", "tol"):
            if key not in spec:
                raise ScenarioError(f"targets file {str(path)!r}: target {name} has no {key}")
            v = spec[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"{name}.{key}", v, "a finite number")
        # an impact factor is a ratio minus 1: its target lies in (-1, TARGET_MAX], its tolerance between
        # TOL_MIN (below the digits a crossing's factor holds) and TARGET_MAX (a target that accepts anything)
        require(-1.0 < spec["value"] <= TARGET_MAX, f"{name}.value", spec["value"], f"in (-1, {TARGET_MAX:g}] "
                "(an impact factor: a peak over its reference, minus 1)")
        require(TOL_MIN <= spec["tol"] <= TARGET_MAX, f"{name}.tol", spec["tol"], f"in [{TOL_MIN:g}, {TARGET_MAX:g}] "
                "(the residual is (model - value) / tol: a tolerance below the digits of a crossing's factors "
                "makes it noise)")
        targets.append(Target(name, float(spec["value"]), float(spec["tol"])))
    scenario = data.get("scenario", {})
    if not isinstance(scenario, dict):
        raise ScenarioError(f"targets file {str(path)!r}: [scenario] must hold scenario tables")
    return targets, scenario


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
    targets: list               # per target: name, value, tol, model, residual, met, movable
    cost: float                 # sum of squared residuals
    evaluations: int            # distinct parameter points evaluated
    status: str                 # least_squares' message
    params: dict = field(default_factory=dict)  # all point parameters of the optimum (free + fixed)

    def to_json(self):
        return {"fixed": self.fixed, "fitted": self.x, "standard_error": self.standard_error,
                "bounds": {f.name: [f.lo, f.hi] for f in self.free},
                "correlation": self.correlation, "targets": self.targets, "cost": self.cost,
                "evaluations": self.evaluations, "status": self.status, "params": self.params}


class Fitter:
    """Evaluates parameter points as study points and fits them to the targets.

    Parameters
    ----------
    targets : list of Target
    free : list of Free (continuous)
    fixed : dict
        Parameters held at a value (the discrete ones of this fit).
    base : ScenarioInput
    engine, fmus, executor, store :
        As for `master.study.run_points` (``store`` keeps every crossing; a resumed fit reuses them).
    """

    def __init__(self, targets, free, fixed, base, engine, fmus, executor, store, progress=True, log=None):
        self.targets, self.free, self.fixed = targets, free, dict(fixed)
        self.base, self.engine, self.fmus, self.executor, self.store = base, engine, fmus, executor, store
        self.progress = progress
        self.log = log or (lambda msg: print(msg, file=sys.stderr))
        self.cache = {}      # u (tuple) -> (residuals, summary)
        self.computed = 0    # crossings computed by this fitter
        self.reused = 0

    def params(self, u):
        p = dict(self.fixed)
        for f, ui in zip(self.free, u):
            p[f.name] = float(f.x(ui))
        return p

    def residuals_at(self, us):
        """Residual vectors of the points u (evaluated together, cached)."""
        from .study import run_points

        todo = [tuple(map(float, u)) for u in us]
        new = [u for u in dict.fromkeys(todo) if u not in self.cache]
        if new:
            res = run_points([("fit", self.params(u)) for u in new], self.base, self.engine, self.store, self.fmus,
                             self.executor, progress=self.progress, desc="fit")
            if res.interrupted:
                raise KeyboardInterrupt
            self.computed += res.computed
            self.reused += res.reused
            for u, point in zip(new, res.points):
                r = []
                for t in self.targets:
                    v = target_value(point, t.name) if point["status"] == "ok" else None
                    r.append(FAILED_RESIDUAL if v is None or not math.isfinite(v) else (v - t.value) / t.tol)
                self.cache[u] = (np.array(r), point)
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

    def scan(self, levels):
        """The best point of a coarse grid (``levels`` values per parameter, the range's ends
        included) and the base scenario's values, evaluated in one parallel batch: a start for the
        local fit that does not depend on where the base happens to lie (a least-squares fit
        from the base point finds the minimum of its own basin only)."""
        grid = [self.start()]
        if levels >= 2:
            axis = np.linspace(0.0, 1.0, int(levels))
            grid += [np.array(p) for p in itertools.product(axis, repeat=len(self.free))]
        values = self.residuals_at(grid)
        costs = [float(r @ r) for r in values]
        k = int(np.argmin(costs))
        self.log(f"  fit {self._fixed_text()}: scanned {len(grid)} points, best cost {costs[k]:.4g} at "
                 + ", ".join(f"{f.name} = {f.x(ui):.6g}" for f, ui in zip(self.free, grid[k])))
        return grid[k]

    def fit(self, max_nfev=40, scan=0):
        from scipy.optimize import least_squares

        if not self.free:  # nothing continuous: one evaluation
            u = np.zeros(0)
            r = self.residuals_at([u])[0]
            return self._result(u, r, np.zeros((len(r), 0)), "no continuous parameter: evaluated once")
        u0 = self.scan(scan) if scan else self.start()

        def fun(u):
            r = self.residuals_at([u])[0]
            self.log(f"  fit {self._fixed_text()}: " + ", ".join(
                f"{f.name} = {f.x(ui):.6g}" for f, ui in zip(self.free, u)) + f"  ->  cost {float(r @ r):.4g}")
            return r

        # least_squares sees v = 1 + u in [1, 2]: its first trust region is |v0| wide, which for
        # a start at u ~ 0 would be ~0 and end the fit at once
        sol = least_squares(lambda v: fun(v - 1.0), u0 + 1.0, jac=lambda v: self.jacobian(v - 1.0),
                            bounds=(1.0, 2.0), method="trf", x_scale=1.0, ftol=1e-4, xtol=1e-4, gtol=1e-6,
                            max_nfev=max_nfev)
        u = np.clip(sol.x - 1.0, 0.0, 1.0)
        J = self.jacobian(u)
        return self._result(u, self.residuals_at([u])[0], J, sol.message)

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
        summary = self.cache.get(tuple(map(float, u)), (None, {}))[1]
        rows = []
        for k, t in enumerate(self.targets):
            model = target_value(summary, t.name) if summary.get("status") == "ok" else None
            movable = bool(n and np.abs(J[k]).max() >= INSENSITIVE)
            rows.append({"name": t.name, "target": t.value, "tol": t.tol, "model": model, "residual": float(r[k]),
                         "met": bool(abs(r[k]) <= 1.0), "movable": movable})
        return FitResult(dict(self.fixed), list(self.free), x, se, corr, rows, float(r @ r), len(self.cache),
                         str(status), self.params(u))


def fit_all(targets, frees, base, engine, fmus, executor, store, progress=True, max_nfev=40, log=None, scan=0):
    """One fit per combination of the discrete parameters' values (each started from the best point
    of a ``scan``-level grid if scan >= 2, else from the base); results best (lowest cost) first."""
    cont = [f for f in frees if not f.discrete]
    disc = [f for f in frees if f.discrete]
    results = []
    computed = reused = 0
    for combo in itertools.product(*(f.values for f in disc)) if disc else [()]:
        fixed = {f.name: v for f, v in zip(disc, combo)}
        fitter = Fitter(targets, cont, fixed, base, engine, fmus, executor, store, progress, log)
        results.append(fitter.fit(max_nfev, scan))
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


def format_fit(results, targets):
    """Readable report of the fits (best first)."""
    out = []
    for k, r in enumerate(results):
        head = "best fit" if k == 0 else "other fit"
        fixed = ", ".join(f"{n} = {v}" for n, v in r.fixed.items())
        out.append(f"{head}{' (' + fixed + ')' if fixed else ''}: cost {r.cost:.4g} (sum of squared residuals), "
                   f"{r.evaluations} parameter points; {r.status}")
        for f in r.free:
            se = r.standard_error[f.name]
            bound = " (at a bound)" if min(abs(r.x[f.name] - f.lo), abs(r.x[f.name] - f.hi)) < 1e-6 * (f.hi - f.lo) else ""
            out.append(f"  {f.name:<18} = {r.x[f.name]:>12.6g}  +- {se:.3g}   [{f.lo:g}, {f.hi:g}]{bound}")
        if len(r.free) > 1:
            out.append("  correlation: " + "; ".join(
                f"{a.name}/{b.name} {r.correlation[i][j]:+.2f}" for i, a in enumerate(r.free)
                for j, b in enumerate(r.free) if j > i))
        out.append(f"  {'target':<16}{'target':>9}{'tol':>8}{'model':>9}{'residual':>10}")
        for t in r.targets:
            model = "failed" if t["model"] is None else f"{t['model']:.4f}"
            note = "" if t["met"] else ("   cannot meet" if t["movable"] else "   no parameter can move it")
            if t["met"] and not t["movable"]:
                note = "   (no parameter moves it)"
            out.append(f"  {t['name']:<16}{t['target']:>9.4f}{t['tol']:>8.3f}{model:>9}{t['residual']:>10.2f}{note}")
        out.append("")
    return "\n".join(out)


def plot_fit(results, path):
    """Bar chart of each target against the model at each fit's optimum (error bars: the
    tolerances).  Returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [t["name"] for t in results[0].targets]
    fig, ax = plt.subplots(figsize=(1.6 + 1.5 * len(names), 4))
    x = np.arange(len(names))
    width = 0.8 / (len(results) + 1)
    ax.bar(x, [t["target"] for t in results[0].targets], width, yerr=[t["tol"] for t in results[0].targets],
           capsize=3, color="0.6", label="target")
    for k, r in enumerate(results):
        fixed = ", ".join(f"{n}={v}" for n, v in r.fixed.items())
        ax.bar(x + (k + 1) * width, [t["model"] if t["model"] is not None else np.nan for t in r.targets], width,
               label=f"fit{' ' + fixed if fixed else ''} (cost {r.cost:.3g})")
    ax.set_xticks(x + width * len(results) / 2, names)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylabel("impact factor [-]")
    ax.legend(fontsize="small")
    ax.grid(True, axis="y", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run_fit(targets, frees, base, engine, fmus, executor, store, progress=True, max_nfev=40, log=None, scan=0):
    """`fit_all` with timing: returns (results, info)."""
    t0 = time.perf_counter()
    results, computed, reused = fit_all(targets, frees, base, engine, fmus, executor, store, progress, max_nfev, log,
                                        scan)
    return results, {"crossings_computed": computed, "crossings_reused": reused,
                     "wall_time_s": time.perf_counter() - t0}
