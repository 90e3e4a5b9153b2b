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

The targets, their conditions and the free parameters are `master.fit.targets`; the report
(optimum scenario, picture, table, figure) `master.fit.report`; both are re-exported here.
"""
from __future__ import annotations

import itertools
import sys
import time

import numpy as np

from master.fit.targets import BASE, Condition, base_value, condition_value
from master.fit.report import picture
from master.fit.result import FitResult
from master.inputs.scenario import ScenarioError

FD_STEP = 0.02          # forward-difference step in u (2 % of a parameter's range) [-]
INSENSITIVE = 0.1       # |d r / d u| below this for every parameter: no parameter moves the target [-]
FAILED_RESIDUAL = 1e3   # residual of an evaluation that failed (keeps the optimiser away from it) [-]


def no_conflict(params, condition_params):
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
        from master.study import run_points

        todo = [tuple(map(float, u)) for u in us]
        new = [u for u in dict.fromkeys(todo) if u not in self.cache]
        if new:
            named, spans = [], []
            for u in new:
                p, span = self.params(u), {}
                for c in self.conditions:
                    first = len(named)
                    named += [(f"fit {c.name}", no_conflict(p, cp)) for cp in c.points()]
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
                u0.append(min(max(f.u(float(base_value(self.base, f.name))), 0.0), 1.0))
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


def run_fit(targets, frees, base, engine, fmus, executor, store, progress=True, max_nfev=40, log=None, scan=0,
            conditions=None, sample=0, starts=1):
    """`fit_all` with timing: returns (results, info)."""
    t0 = time.perf_counter()
    results, computed, reused = fit_all(targets, frees, base, engine, fmus, executor, store, progress, max_nfev, log,
                                        scan, conditions, sample, starts)
    return results, {"crossings_computed": computed, "crossings_reused": reused,
                     "wall_time_s": time.perf_counter() - t0}
