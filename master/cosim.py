"""The co-simulation engine: the two FMUs coupled by an algorithm of `master.algorithms`.

`CoSimulation(options, fmus).run(scenario)` loads both FMUs through `FMUSimulator` (which checks
their model descriptions against `master.coupling` before anything is instantiated), sets the
scenario as FMU parameters, and owns the time loop: communication points on the integer grid
t_n = n h (h the base communication step; an event-aware run takes far steps of m h while no
tire patch is near the joint), an `Algorithm` per step, a `Recorder` row per point.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from threadpoolctl import threadpool_limits

from mbej_common.parameters import ParameterError, in_range, integer, one_of, positive, require
from vehicle_fmu.model import static_tire_loads

from . import interrupt, progress
from .algorithms import ALGORITHMS, Coupling
from .coupling import (JOINT_OUT, JOINT_SIGMA, VEHICLE_OUT, expected_variables, joint_parameters,
                       vehicle_parameters)
from .recorder import History, Recorder
from .scenario import Scenario, check_exchanges, steps_per
from .simulator import FMUError, FMUSimulator, InterfaceError, check_interface, read_fmu

MAX_ITER = 100  # most iterations per step of the iterative coupling


@dataclass(frozen=True)
class CosimOptions:
    """How to co-simulate (checked when made; the step against the scenario's dt in `check`)."""

    algorithm: str = "jacobi"   # jacobi | gauss-seidel | iterative
    step: float = 2e-4          # communication step [s] (the internal step divides it: docs/model.md §5)
    extrapolation: int = 1      # order of the force extrapolation into the joint: 0, 1, 2
    rtol: float = 1e-6          # iterative: relative tolerance [-]
    atol: float = 1e-6          # iterative: absolute tolerance on normalised values [-]
    max_iter: int = 10          # iterative: most iterations per step [-]
    step_far: float | None = None  # event-aware: step while no tire patch is near the joint [s]

    def __post_init__(self):
        one_of("algorithm", self.algorithm, tuple(ALGORITHMS))
        positive("step", self.step, "s")
        one_of("extrapolation", self.extrapolation, (0, 1, 2))
        # a tolerance above 1 (of normalised values) accepts anything; 100 iterations of a step that
        # has not converged in 10 (the default) only cost time
        in_range("rtol", self.rtol, 0.0, 1.0, lo_open=True)
        in_range("atol", self.atol, 0.0, 1.0, lo_open=True)
        integer("max_iter", self.max_iter, 1)
        require(self.max_iter <= MAX_ITER, "max_iter", self.max_iter, f"an integer in [1, {MAX_ITER}]")
        if self.step_far is not None:
            steps_per(self.step_far, self.step, "step_far", "step")

    def check(self, sc: Scenario):
        """The communication step fits the scenario: a multiple of a given dt, and short enough that
        the coupling exchanges at least `scenario.MIN_EXCHANGES` times while a tire patch is on the
        joint, at the crossing's and the reference run's speed; returns self."""
        sc.internal_step_within(self.step)
        for kmh in sc.speeds:
            check_exchanges(sc, self.step, "step", kmh)
        if self.step_far is not None:
            require(self.step_far < sc.stop_time, "step_far", self.step_far,
                    f"shorter than the run (stop time {sc.stop_time:.4g} s), else it is never taken", "s")
        return self

    def make_algorithm(self):
        cls = ALGORITHMS[self.algorithm]
        if cls.name == "iterative":
            return cls(self.extrapolation, self.rtol, self.atol, self.max_iter)
        return cls(self.extrapolation)


def check_fmu_files(vehicle_fmu=None, joint_fmu=None):
    """The FMU files given instead of the built ones exist, are FMUs for this platform and offer
    the interface the master exchanges (model descriptions only: nothing is loaded)."""
    for option, role, path in (("vehicle_fmu", "vehicle", vehicle_fmu), ("joint_fmu", "mbej", joint_fmu)):
        if path is None:
            continue
        if not Path(path).exists():
            raise ParameterError(option, str(path), "an existing FMU file")
        md = read_fmu(path, role)
        check_interface(md, expected_variables(role), f"{role} FMU {str(path)!r}")


def fmu_paths(fmu_dir="fmus", vehicle_fmu=None, joint_fmu=None, log=None):
    """The FMU files of a run: the given ones, else built (only if stale) in ``fmu_dir`` (``log``:
    `build.build_fmus`'s)."""
    from mbej_build import build_fmus

    check_fmu_files(vehicle_fmu, joint_fmu)
    if vehicle_fmu and joint_fmu:
        return {"vehicle": Path(vehicle_fmu), "mbej": Path(joint_fmu)}
    paths = build_fmus(fmu_dir, only=[n for n, p in (("vehicle", vehicle_fmu), ("mbej", joint_fmu)) if not p],
                       log=log)
    if vehicle_fmu:
        paths["vehicle"] = Path(vehicle_fmu)
    if joint_fmu:
        paths["mbej"] = Path(joint_fmu)
    return paths


def _near_joint(zf, zr, reach, sc: Scenario, h):
    """Whether any tire patch can touch [0, W] during the next step of length h."""
    travel = sc.v * h
    for z in (zf, zr):
        if z + travel + reach > 0.0 and z - reach < sc.W:
            return True
    return False


@dataclass(frozen=True)
class CoSimulation:
    """The co-simulation engine: ``options`` and the two FMU files ``fmus`` {"vehicle", "mbej"}."""

    options: CosimOptions = CosimOptions()
    fmus: dict = None
    fatigue: bool = False  # read the joint's weld stresses (sigma_<j>_<i>) at every communication point

    @property
    def label(self):
        return f"co-simulation ({self.options.algorithm})"

    @cached_property
    def fingerprint(self):
        """What identifies this engine's results: the options and the SHA-256 of both FMU files."""
        digests = {n: hashlib.sha256(Path(self.fmus[n]).read_bytes()).hexdigest() for n in ("vehicle", "mbej")}
        return {"engine": "cosim", "options": dataclasses.asdict(self.options), "fmus": digests,
                **({"fatigue": True} if self.fatigue else {})}

    def cost(self, sc: Scenario):
        """Relative cost of a crossing (communication steps), for scheduling the longest first."""
        return sc.stop_time / self.options.step

    def run(self, sc: Scenario) -> History:
        """Co-simulate one crossing.  An FMU that fails ends the run with its message in
        ``error``, its instance freed and the rows up to the failure kept; Ctrl-C ends it the
        same way between two communication steps (``interrupted``): SIGINT only sets a flag while
        the FMUs are loaded (`master.interrupt`), so no KeyboardInterrupt is raised in an FMU."""
        with threadpool_limits(limits=1), interrupt.deferred_sigint():
            return self._run(sc)

    def _run(self, sc: Scenario) -> History:
        opts = self.options.check(sc)
        # both model descriptions are checked before either FMU is instantiated
        vehicle = FMUSimulator(self.fmus["vehicle"], "vehicle", expected_variables("vehicle"))
        joint = FMUSimulator(self.fmus["mbej"], "mbej", expected_variables("mbej"))
        t_init = time.perf_counter()
        try:
            dt = sc.internal_step_within(opts.step)
            vehicle.instantiate(vehicle_parameters(sc, dt=dt))
            joint.instantiate(joint_parameters(sc, dt=dt))
        except (FMUError, InterfaceError) as exc:
            init_error = str(exc)
        else:
            init_error = None
        init_time = time.perf_counter() - t_init
        try:
            if init_error is None:
                h = run_coupled(sc, opts, vehicle, joint, self.fatigue)
            else:
                h = Recorder(1, static_tire_loads(sc.vehicle)).history(error=init_error)
                h.info.update(options_info(opts), iterations={"total": 0, "mean": 0.0, "max": 0, "not_converged": 0})
        finally:
            h_messages = {"vehicle": list(vehicle.messages), "mbej": list(joint.messages)}
            vehicle.free()
            joint.free()
        h.info["init_time_s"] = init_time
        h.info["internal_step"] = sc.internal_step_within(opts.step)
        missing = {name: sim.missing + sim.missing_parameters for name, sim in (("vehicle", vehicle),
                                                                                 ("mbej", joint))}
        if any(missing.values()):
            h.info["missing"] = {k: v for k, v in missing.items() if v}
        h.messages = h_messages
        return h


def options_info(o: CosimOptions):
    """The options as the run summary reports them."""
    info = {"algorithm": o.algorithm, "communication_step": o.step, "extrapolation": o.extrapolation}
    if o.step_far is not None:
        info["communication_step_far"] = o.step_far
    return info


def run_coupled(sc: Scenario, opts: CosimOptions, vehicle, joint, fatigue=False) -> History:
    """The time loop over two initialised simulators (any `simulator.Simulator`: FMUs, or fakes in
    the tests): the algorithm's initialise phase, then at every communication point t_n = n h
    observe, record, step.  A failing call (`FMUError`) ends the loop; the rows so far are kept.

    Returns the `History` with ``info``: algorithm, communication_step, extrapolation,
    iterations {total, mean, max, not_converged} (and communication_step_far).  With ``fatigue``
    (and a joint that has them) the weld stresses ``sigma_<j>_<i>`` are read at every point too.
    Between two steps the loop ends if Ctrl-C was pressed (`master.interrupt.requested`; the
    History is ``interrupted``)."""
    h = opts.step
    far = 1 if opts.step_far is None else int(round(opts.step_far / h))
    n_total = int(math.ceil(sc.stop_time / h - 1e-9))
    F_static = static_tire_loads(sc.vehicle)
    fatigue = fatigue and not set(JOINT_SIGMA["sigma"].names) & set(getattr(joint, "missing", ()))
    n_xb = sc.joint.n_xb
    rec = Recorder(n_total + 1, F_static, (n_xb, JOINT_SIGMA["sigma"].shape[1]) if fatigue else None)
    steps = iterations = max_it = 0
    error = None
    stopped = False
    state = interrupt._state  # the SIGINT flag, tested between steps
    algo = opts.make_algorithm()
    t0 = time.perf_counter()
    try:
        missing_v, missing_j = set(getattr(vehicle, "missing", ())), set(getattr(joint, "missing", ()))
        c = Coupling(vehicle, joint, F_static,
                     [s.key for s in VEHICLE_OUT.signals if not set(s.names) & missing_v],
                     [s.key for s in JOINT_OUT.signals if not set(s.names) & missing_j])
        algo.initialise(c)
        sig = joint.bind(JOINT_SIGMA) if fatigue else None
        reach = 1.5 * sc.vehicle.a_s + 0.05  # patch half-length bound for the event-aware step [m]
        z = sc.run_params()
        n = 0
        last_m = 1
        while True:
            c.observe()
            t = n * h
            stress = None
            if sig is not None:
                joint.get(sig)
                stress = sig["sigma"][:n_xb]
            if "z_front" in c.vehicle_out:
                zf, zr = float(c.vehicle_out["z_front"]), float(c.vehicle_out["z_rear"])
                rec.record(t, c.vehicle_out, c.joint_out, sigma=stress)
            else:  # a foreign vehicle without axle positions: the scenario's kinematics
                zf = z.z_start + z.v * t
                zr = zf - sc.wheelbase
                rec.record(t, c.vehicle_out, c.joint_out, {"z_front": zf, "z_rear": zr}, sigma=stress)
            if n >= n_total:
                break
            if state["requested"]:
                stopped = True
                break
            if not steps & 63:
                progress.update(t)
            m = 1
            if far > 1 and n + far <= n_total and not _near_joint(zf, zr, reach, sc, far * h):
                m = far
            k = algo.step(c, t, m * h, equal_steps=(m == last_m))
            last_m = m
            n += m
            steps += 1
            iterations += k
            max_it = max(max_it, k)
    except (FMUError, InterfaceError) as exc:
        error = str(exc)
    wall = time.perf_counter() - t0
    info = options_info(opts)
    info["iterations"] = {"total": iterations, "mean": iterations / max(steps, 1), "max": max_it,
                          "not_converged": algo.not_converged}
    return rec.history(steps=steps, wall_time=wall, error=error, info=info, interrupted=stopped)
