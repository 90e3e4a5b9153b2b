"""What both engines do with their two simulators: one crossing through the one time loop.

While no tire patch can touch the joint (the approach, the run-out, the stretch between the axles)
the joint is in free vibration under no force, which its modal transition steps exactly for any
length, and the vehicle rolls on a flat deck (its internal steps stay dt): both engines then take
far steps (`FarSteps`, default `STEP_FAR_DEFAULT`), skipping only the exchanges of values that do
not change (docs/performance.md, "Far steps": the study's figures within 1e-4 of the run without
them at every study point).

`simulate` couples a vehicle and a joint simulator (FMUs for `master.engines.cosim.CoSimulation`, the
in-process physics for `master.engines.monolithic.Monolithic`) with an algorithm, records every
communication point and returns the `history.History`; the caller's observers (progress, the
stop request) watch the same loop (`master.coupling.execution`).  The monolithic engine's runs on
the compiled kernels go through its C loop instead (`master.engines.pair_loop`), and the
co-simulation's Jacobi runs through theirs (`master.engines.fmi_loop`): each repeats the `FarSteps`
rule in C with this class's parameters and gives the same history.

The static tire loads come from the vehicle simulator (`read_static_loads`): its calculated
parameters ``F_static_<W>``, or, for a vehicle without them, its tire forces at t = 0 (a vehicle
starting in static equilibrium on the flat approach deck, as ours does).
"""
from __future__ import annotations

import math

from dataclasses import dataclass

import numpy as np

from master.coupling.algorithms import Coupling
from master.coupling.contract import JOINT_OUT, JOINT_SIGMA, VEHICLE_OUT, VEHICLE_STATIC, Layout
from master.coupling.execution import Execution, Outcome
from master.coupling.observers import Recording
from master.coupling.history import History
from master.inputs.scenario import Scenario


def read_static_loads(vehicle):
    """The vehicle's static tire loads (4,) [N] after initialisation (see the module); NaN where it
    has neither ``F_static_<W>`` nor ``F_<W>``."""
    missing = set(getattr(vehicle, "missing", ()))
    if not set(VEHICLE_STATIC["F_static"].names) & missing:
        return vehicle.get(vehicle.bind(VEHICLE_STATIC)).copy()
    tires = VEHICLE_OUT.only(["F_tire"])
    if not set(tires["F_tire"].names) & missing:
        return vehicle.get(vehicle.bind(tires)).copy()
    return np.full(4, np.nan)


def kinematics(sc: Scenario):
    """``t -> (z_front, z_rear)`` [m] of the scenario's constant-speed drive (for a vehicle that does
    not output its axle positions)."""
    z = sc.run_params()
    z0, v, wheelbase = z.z_start, z.v, sc.wheelbase

    def axles(t):
        zf = z0 + v * t
        return zf, zf - wheelbase
    return axles


STEP_FAR_DEFAULT = 4e-3  # longest step while no tire can touch the joint, unless the run says otherwise [s]


def far_multiple(step_far, step):
    """How many base steps ``step`` a far step spans: the most within ``step_far`` (None: within
    `STEP_FAR_DEFAULT`), at least one; 0 turns far steps off (1).  (A co-simulation's step_far is
    checked to be a multiple of its communication step; a monolithic run's base step, dz / v,
    differs between the crossing and its reference, so there it is a bound.)"""
    if step_far == 0:
        return 1
    return max(1, int((STEP_FAR_DEFAULT if step_far is None else step_far) / step * (1 + 1e-9)))


@dataclass(frozen=True)
class FarStepLimits:
    """What the far-step rule needs of a crossing, handed in by the engine
    (`master.engines.far_steps.far_step_limits`): the
    reach of a tire patch from its axle (1.5 a_s + 5 cm) [m], the speed [m/s], the joint's width W
    [m], the axles' start and wheelbase [m] (for a vehicle without axle outputs), half the S-N
    curve's cut-off [Pa] (a weld stress range below it does no damage; None: no fatigue), and the
    axle positions where a tire's peak counts for mu (`Scenario.tire_window`: a rough road's; None,
    everywhere)."""

    reach: float
    v: float
    W: float
    z_start: float
    wheelbase: float
    sigma_limit: float | None = None
    tire_window: tuple | None = None  # (lo, hi) [m]: a tire's peak counts only while its axle is there

    def axles(self, t):
        """(z_front, z_rear) [m] at t of the constant-speed drive."""
        zf = self.z_start + self.v * t
        return zf, zf - self.wheelbase


class FarSteps:
    """The event-aware schedule (`execution.Execution`'s ``schedule``): a step of ``far`` base steps
    where nothing it skips could be recorded, else one.  Far, when for the whole step

    * no tire patch can touch the joint [0, W] (its reach: 1.5 a_s + 5 cm, the patch half-length
      under the largest dynamic load, and a margin);
    * the joint's free vibration has died down: the monitor deflection stayed within 1 % of the
      largest so far over the last `WINDOW` (two periods of the joint's slowest mode, 41-46 Hz over
      the study's bearing stiffnesses), so a skipped peak of IM is below 1 % of the peak;
    * with ``tire_peaks`` (a run whose mu counts, not a reference run that gives y_s only): every tire
      force within 1e-4 of its static load (the wheel hop and the body's motion after a tire left the
      joint have died down: at 100 km/h the largest tire force came 0.28 m past the joint's exit,
      in the first rebound; in practice only the approach), unless its axle stays out of the limits'
      ``tire_window`` over the whole step (a rough road's tires never rest, but their peaks count
      only in the window: on the rough approach every point the step skips is one whose peak does
      not count);
    * with the weld stresses recorded: every weld stress within half the S-N curve's cut-off (a range
      skipped is below the cut-off: no damage).

    Before the front tire reaches the joint the vehicle is in its static equilibrium and the joint
    at rest: the approach is always far."""

    WINDOW = 0.1   # time the joint must have been quiet [s]
    Y_TOL = 1e-2   # quiet joint: monitor deflection over its largest so far [-]
    F_TOL = 1e-4   # quiet tires: |F - F_static| over F_static [-]

    def __init__(self, limits: "FarStepLimits", step, far, n_total, F_static, last_sigma=None, tire_peaks=True):
        self.h, self.far, self.n_total = step, int(far), n_total
        self.reach, self.v, self.W = limits.reach, limits.v, limits.W
        self.axles = limits.axles
        self.F_static = np.asarray(F_static, float)
        self.F_tol = self.F_TOL * np.abs(self.F_static) if tire_peaks else None
        self._F_static, self._F_tol = self.F_static.tolist(), None if self.F_tol is None else self.F_tol.tolist()
        self.y_peak = 0.0
        self.loud_until = 0.0  # the joint is quiet only from WINDOW after its last loud point [s]
        self.last_sigma = last_sigma  # () -> the weld stresses of the last point recorded, or None
        self.sigma_limit = limits.sigma_limit if last_sigma is not None else None
        self.tire_lo, self.tire_hi = limits.tire_window if limits.tire_window is not None else (-np.inf, np.inf)

    def _quiet(self, t, c):
        # plain floats, not numpy's reductions: a few values at every point (each numpy call on them costs
        # more than the arithmetic); the same IEEE operations and comparisons, NaN included
        if "y_mon" in c.joint_out:
            ys = c.joint_out["y_mon"].tolist()
            y = max(map(abs, ys))
            s = sum(ys)
            if s != s and any(v != v for v in ys):
                y = math.nan   # np.abs(y_mon).max(): a NaN wins
            if y > self.y_peak:
                self.y_peak = y
            if y > self.Y_TOL * self.y_peak:
                self.loud_until = t + self.WINDOW
        else:
            self.loud_until = float("inf")  # a joint without the monitor output: no far steps
        if t < self.loud_until:
            return False
        if self.F_tol is not None:
            out = c.vehicle_out
            if "F_tire" not in out:
                return False
            F = out["F_tire"].tolist()
            loud = [not abs(F[w] - self._F_static[w]) <= self._F_tol[w] for w in range(4)]
            if any(loud):   # a tire not at rest: it counts if its axle can be in the tire window in the step
                travel = self.v * self.far * self.h
                for z, tires in zip(self._axles(t, c), (loud[:2], loud[2:])):
                    if any(tires) and z + travel >= self.tire_lo and z <= self.tire_hi:
                        return False
        return self.stresses_quiet()

    def _axles(self, t, c):
        """(z_front, z_rear) [m] at the point: the vehicle's outputs, else the constant-speed drive."""
        if "z_front" in c.vehicle_out:
            return float(c.vehicle_out["z_front"]), float(c.vehicle_out["z_rear"])
        return self.axles(t)

    def stresses_quiet(self):
        """The last test of the quiet joint: every weld stress of the last point recorded within half the
        S-N curve's cut-off (True where they are not recorded).  Nothing else of the rule's state is read
        or changed: the C loop (`master.engines.pair_loop`) asks it where its own rule takes a far step."""
        if self.sigma_limit is not None:
            sigma = self.last_sigma()
            if sigma is not None and not np.all(np.abs(sigma) <= self.sigma_limit):
                return False
        return True

    def __call__(self, n, t, c):
        quiet = self._quiet(t, c)  # at every point: the joint's running peak and window are kept up
        if n + self.far > self.n_total or not quiet:
            return 1
        zf, zr = self._axles(t, c)
        travel, reach, W = self.v * self.far * self.h, self.reach, self.W
        for z in (zf, zr):
            if z + travel + reach > 0.0 and z - reach < W:
                return 1
        return self.far


def simulate(sc: Scenario, vehicle, joint, algorithm, step, n_total, F_static, weld_stresses=False, observers=(),
             far=1, tire_peaks=True, far_limits=None) -> tuple[History, Outcome]:
    """One crossing of ``sc`` with two initialised simulators.

    Parameters
    ----------
    sc : Scenario
    vehicle, joint : simulator.Simulator
        Initialised; their ``missing`` lists name the optional outputs they lack.
    algorithm : algorithms.Algorithm
    step : float
        Base communication step h [s]; the points are t_n = n h, n = 0 .. n_total.
    F_static : array (4,)
        The static tire loads [N] (`read_static_loads`).
    weld_stresses : bool
        Record the weld stresses at every point too (if the joint has them).
    observers : sequence of execution.Observer
        Watch the loop besides the recording (progress, stop request).
    far : int
        Base steps of a far step (`FarSteps`; 1: none).
    tire_peaks : bool
        The run's tire-force peaks count (mu): far steps only where the tires are at rest too (a
        reference run, which gives y_s only, takes them wherever the joint is quiet).
    far_limits : FarStepLimits
        What the far-step rule needs (the engine's `master.engines.far_steps.far_step_limits`);
        required with ``far`` > 1.

    Returns
    -------
    (History, execution.Outcome)
        The rows recorded (all of them on a failure or a stop: ``error``, ``interrupted``), with
        ``steps`` and ``wall_time`` of the loop; the outcome has the iterations.
    """
    rec, keys_v, keys_j = recording(sc, vehicle, joint, n_total, F_static, weld_stresses)
    c = Coupling(vehicle, joint, F_static, keys_v, keys_j)
    if far > 1 and far_limits is None:
        raise ValueError("far steps need their limits (far_limits)")
    schedule = (FarSteps(far_limits, step, far, n_total, F_static, rec.last_sigma if rec.n_xb else None, tire_peaks)
                if far > 1 else None)
    out = Execution(c, algorithm, step, n_total, [rec, *observers], schedule).run()
    return rec.history(steps=out.steps, wall_time=out.wall_time, error=out.error, interrupted=out.stopped), out


def recording(sc: Scenario, vehicle, joint, n_total, F_static, weld_stresses):
    """(the `Recording` of a crossing, the vehicle's and the joint's output signals it exchanges): the
    outputs the simulators have, the weld stresses if asked for and the joint has them."""
    missing_v, missing_j = set(getattr(vehicle, "missing", ())), set(getattr(joint, "missing", ()))
    n_xb = sc.joint.n_xb if weld_stresses and not set(JOINT_SIGMA["sigma"].names) & missing_j else None
    rec = Recording(n_total + 1, F_static, kinematics(sc), n_xb)
    return rec, _present(VEHICLE_OUT, missing_v), _present(JOINT_OUT, missing_j)


def _present(layout: Layout, missing):
    return [s.key for s in layout.signals if not set(s.names) & missing]
