"""The monolithic engine: vehicle and joint in one process, exchanging contact forces and beam
displacements at every internal step (no FMI).  It is the reference the co-simulation
converges to.

The two physics run as in-process simulators (`master.engines.inprocess`) through the same time loop as
the co-simulation (`master.coupling.crossing.simulate`), coupled by the plain Jacobi algorithm with a
communication step equal to the internal step.  Per internal step n -> n+1:

1. the joint's displacement/velocity under the wheels at t_n go to the vehicle;
2. the vehicle's contact forces at t_n follow from them (the vehicle feeds through, the joint
   does not), and are recorded with the rest of the state at t_n;
3. the joint advances exactly under a force held over the step, the vehicle by one Zhai step.

The held force is the Adams-Bashforth mean over the step, 1.5 F_n - 0.5 F_{n-1} (F_0 on the
first step; the algorithm's extrapolation of order 1): the modal stepper is exact for a constant
force, so this makes the exchange second order in dt instead of the first order of a plain hold
(measured: at dt = 5e-5 the hold moves mu by 5e-6 from its dt -> 0 limit, the extrapolated mean
by 3e-8).  The co-simulation with ``--step`` equal to the internal step and ``--extrapolation 1``
is this run, exchanged through FMI.

Where both physics run on their compiled kernels, the internal steps between observation points run
in C (`master.engines.pair_loop`: one call per chunk of points, the far steps, the observers and the
history in Python), with the same arithmetic: the history is the Python loop's to the bit, the weld
stresses included.  The numpy physics and observers that take no chunks go through the Python loop.
"""
from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

from mbej_fmu.model import modal_stepper
from vehicle_fmu.model import Vehicle

from master.process.side import one_blas_thread
from master.coupling.algorithms import Jacobi
from master.engines import pair_loop
from master.engines.joint_models import model_of
from master.engines.far_steps import far_step_limits
from master.coupling.crossing import far_multiple, simulate
from master.engines.inprocess import JointSimulator, VehicleSimulator
from master.coupling.history import History
from master.inputs.scenario import Scenario

_STEPPER_CACHE = OrderedDict()
# least recently used out: a study's worker meets each joint and wheel path many times
# (`master.study.execute` orders a study's crossings so that those of one joint follow each other);
# a stepper with its model is ~50 MB (the FE matrices and the modal basis of a 1070-DOF joint)
_CACHE_SIZE = 8


def _cached(cache, key, make):
    """``cache[key]``, made by ``make()`` if missing; least recently used first out."""
    value = cache.get(key)
    if value is None:
        value = cache[key] = make()
        while len(cache) > _CACHE_SIZE:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return value


def joint_model(sc: Scenario):
    """The assembled joint model of a scenario (cached per joint parameters: assembly and the
    eigen-solution are the expensive part and depend on nothing else)."""
    return model_of(sc.joint)


def joint_stepper(sc: Scenario):
    """A reset modal stepper for the scenario (cached per joint, step, wheel paths and monitor)."""
    key = (sc.joint, sc.internal_step, tuple(sc.x_wheels), sc.monitor)
    st = _cached(_STEPPER_CACHE, key,
                 lambda: modal_stepper(joint_model(sc), sc.internal_step, sc.x_wheels, sc.monitor))
    st.reset()
    return st


def make_vehicle(sc: Scenario):
    """The vehicle physics of a scenario, in static equilibrium at the start (on flat ground: a rough
    road's run-in starts at 0 ahead of the vehicle, `master.inputs.road.check_road`)."""
    veh = Vehicle(sc.vehicle, sc.surface, sc.run_params())
    road = sc.road.profile(sc.W)
    if road is not None:
        veh.set_road(road.x0, road.dx, road.left, road.right)
        veh.reset()
    return veh


@dataclass(frozen=True)
class Monolithic:
    """The monolithic engine.  ``run(sc, observers=())`` -> `History`; with ``weld_stresses`` it
    records the weld stresses too (docs/model.md §8; about 20 µs more per step in the Python loop,
    docs/performance.md has the C loop's)."""

    weld_stresses: bool = False  # record the weld stresses (the crossing's fatigue) too
    step_far: float | None = None  # step while no tire is near the joint [s]: None the default, 0 none
    tire_peaks: bool = True  # the run's peak tire forces count (False: a reference run, y_s only; far steps)
    time_loop: str | None = None  # "c", "python", or None / "auto" (see `run`); the results are the same
    label = "monolithic"

    @property
    def fingerprint(self):
        """What identifies this engine's results (a study's crossing keys)."""
        return {"engine": "monolithic", **({"fatigue": True} if self.weld_stresses else {}),
                **({"step_far": self.step_far} if self.step_far is not None else {}),
                **({} if self.tire_peaks else {"tire_peaks": False})}

    def cost(self, sc: Scenario):
        """Relative cost of a crossing (steps), for scheduling the longest first."""
        return sc.stop_time / sc.internal_step

    def run(self, sc: Scenario, n_steps=None, observers=()) -> History:
        """Run one crossing (``n_steps`` internal steps, default the whole crossing).

        BLAS runs single-threaded inside (the products are small; threads only fight over the
        cores).  A numerical failure ends the run: the rows up to it are kept, ``error`` says why;
        an observer that asks to stop (`observers.StopOnRequest`) ends it between two steps
        (``interrupted``).

        The time loop (``info["time_loop"]``): the C loop (`master.engines.pair_loop`: the same
        history to the bit) where both physics run on their compiled kernels, the loop's library
        loads and the run allows it (`pair_loop.why_not`: observers that take chunks, no static
        correction), else the Python loop of the co-simulation (`master.coupling.crossing.simulate`).
        ``time_loop`` "python" always takes the Python loop, "c" the C loop or a RuntimeError saying why
        not; None or "auto" (default: ``$MBEJ_PAIR_LOOP``, else auto) the C loop where it can."""
        with one_blas_thread():  # (scipy's BLAS too, loaded with the stepper's scipy.linalg)
            t0 = time.perf_counter()
            vehicle, joint = VehicleSimulator(make_vehicle(sc)), JointSimulator(joint_stepper(sc))
            setup = time.perf_counter() - t0
            dt = sc.internal_step
            n_steps = sc.n_steps if n_steps is None else int(n_steps)
            m = far_multiple(self.step_far, dt)
            loop = self._time_loop(vehicle, joint, observers)
            if loop == "c":
                h, _ = pair_loop.simulate(vehicle, joint, dt, n_steps, vehicle.vehicle.F_static, observers,
                                          self.weld_stresses, m, self.tire_peaks, far_step_limits(sc))
            else:
                h, _ = simulate(sc, vehicle, joint, Jacobi(extrapolation=1), dt, n_steps, vehicle.vehicle.F_static,
                                self.weld_stresses, observers, m, self.tire_peaks, far_step_limits(sc))
        h.info.update(internal_step=dt, setup_time_s=setup, time_loop=loop)
        if m > 1:
            h.info["step_far"] = m * dt
        return h

    def _time_loop(self, vehicle, joint, observers):
        """"c" or "python": the loop of this run (see `run`)."""
        want = pair_loop.KERNEL.requested(self.time_loop)
        if want == "python":
            return "python"
        why = pair_loop.why_not(vehicle, joint, observers)
        if why and want == "c":
            raise RuntimeError(f"the C time loop was asked for but cannot run: {why}")
        return "python" if why else "c"
