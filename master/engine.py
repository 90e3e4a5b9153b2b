"""What both engines do with their two simulators: one crossing through the one time loop.

`simulate` couples a vehicle and a joint simulator (FMUs for `master.cosim.CoSimulation`, the
in-process physics for `master.monolithic.Monolithic`) with an algorithm, records every
communication point and returns the `recorder.History`; the caller's observers (progress, the
stop request) watch the same loop (`master.execution`).

The static tire loads come from the vehicle simulator (`read_static_loads`): its calculated
parameters ``F_static_<W>``, or, for a vehicle without them, its tire forces at t = 0 (a vehicle
starting in static equilibrium on the flat approach deck, as ours does).
"""
from __future__ import annotations

import numpy as np

from .algorithms import Coupling
from .contract import JOINT_OUT, JOINT_SIGMA, VEHICLE_OUT, VEHICLE_STATIC, Layout
from .execution import Execution, Outcome
from .observers import Recording
from .recorder import History
from .scenario import Scenario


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


class FarSteps:
    """The event-aware schedule: steps of ``far`` base steps while no tire patch can touch the joint
    [0, W] during the step, else one (`execution.Execution`'s ``schedule``)."""

    def __init__(self, sc: Scenario, step, far, n_total):
        self.sc, self.h, self.far, self.n_total = sc, step, int(far), n_total
        self.reach = 1.5 * sc.vehicle.a_s + 0.05  # bound of a patch's half-length [m]
        self.axles = kinematics(sc)

    def __call__(self, n, t, c):
        if n + self.far > self.n_total:
            return 1
        if "z_front" in c.vehicle_out:
            zf, zr = float(c.vehicle_out["z_front"]), float(c.vehicle_out["z_rear"])
        else:
            zf, zr = self.axles(t)
        travel, reach, W = self.sc.v * self.far * self.h, self.reach, self.sc.W
        for z in (zf, zr):
            if z + travel + reach > 0.0 and z - reach < W:
                return 1
        return self.far


def simulate(sc: Scenario, vehicle, joint, algorithm, step, n_total, F_static, weld_stresses=False, observers=(),
             schedule=None) -> tuple[History, Outcome]:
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
    schedule : callable, optional
        The execution's schedule (`FarSteps`).

    Returns
    -------
    (History, execution.Outcome)
        The rows recorded (all of them on a failure or a stop: ``error``, ``interrupted``), with
        ``steps`` and ``wall_time`` of the loop; the outcome has the iterations.
    """
    missing_v, missing_j = set(getattr(vehicle, "missing", ())), set(getattr(joint, "missing", ()))
    n_xb = sc.joint.n_xb if weld_stresses and not set(JOINT_SIGMA["sigma"].names) & missing_j else None
    rec = Recording(n_total + 1, F_static, kinematics(sc), n_xb)
    c = Coupling(vehicle, joint, F_static, _present(VEHICLE_OUT, missing_v), _present(JOINT_OUT, missing_j))
    out = Execution(c, algorithm, step, n_total, [rec, *observers], schedule).run()
    return rec.history(steps=out.steps, wall_time=out.wall_time, error=out.error, interrupted=out.stopped), out


def _present(layout: Layout, missing):
    return [s.key for s in layout.signals if not set(s.names) & missing]
