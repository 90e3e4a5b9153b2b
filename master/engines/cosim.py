"""The co-simulation engine: the two FMUs coupled by an algorithm of `master.coupling.algorithms`.

`CoSimulation(options, fmus).run(scenario)` loads both FMU files (`simulator.FMUSimulator` for FMI
2.0, `fmi3_simulator.FMU3Simulator` for 3.0, by `coupling.fmus.open_simulator`, which check their model descriptions against
`master.coupling.contract` before anything is instantiated), sets
the scenario as FMU parameters, reads the vehicle's static tire loads from it, and runs the
crossing through the one time loop (`master.coupling.crossing.simulate`): communication points on the
integer grid t_n = n h (h the base communication step; an event-aware run takes far steps of m h
while no tire patch is near the joint), an `Algorithm` per step, a recorded row per point.  The
engine knows the FMUs by their files and model descriptions only; building them is the command
line's (`fmu_build`).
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

from cosim_common.parameters import ParameterError, in_range, integer, one_of, positive, require

from master.coupling.algorithms import ALGORITHMS
from master.coupling.contract import (expected_variables, joint_parameters, missing_road_parameters, road_parameters,
                                      vehicle_parameters)
from master.engines import fmi_loop
from master.engines.far_steps import far_step_limits
from master.coupling.crossing import far_multiple, read_static_loads, simulate
from master.inputs.files import MAX_ARCHIVE_BYTES, check_input_file
from master.coupling.history import History
from master.inputs.scenario import Scenario, ScenarioError, check_exchanges, steps_per
from master.coupling.simulator import InterfaceError, SimulatorError
from master.coupling.fmus import check_fmu, open_simulator

MAX_ITER = 100  # most iterations per step of the iterative coupling
STEP_MIN = 1e-9  # shortest communication step [s]: whole nanoseconds, as libcosim counts (run-ssp's rule too);
                 # --step 1e-300 divided by zero


@dataclass(frozen=True)
class CosimOptions:
    """How to co-simulate (checked when made; the step against the scenario's dt in `check`)."""

    algorithm: str = "jacobi"   # jacobi | gauss-seidel | iterative
    step: float = 2e-4          # communication step [s] (the internal step divides it: docs/model.md §5)
    extrapolation: int = 1      # order of the force extrapolation into the joint: 0, 1, 2
    rtol: float = 1e-6          # iterative: relative tolerance [-]
    atol: float = 1e-6          # iterative: absolute tolerance on normalised values [-]
    max_iter: int = 10          # iterative: most iterations per step [-]
    step_far: float | None = None  # step while no tire patch is near the joint [s]: None the default
                                   # (engine.STEP_FAR_DEFAULT, in whole steps), 0 none

    def __post_init__(self):
        one_of("algorithm", self.algorithm, tuple(ALGORITHMS))
        positive("step", self.step, "s")
        require(self.step >= STEP_MIN, "step", self.step, f">= {STEP_MIN:g} s (whole nanoseconds, as libcosim counts)")
        one_of("extrapolation", self.extrapolation, (0, 1, 2))
        # a tolerance above 1 (of normalised values) accepts anything; 100 iterations of a step that
        # has not converged in 10 (the default) only cost time
        in_range("rtol", self.rtol, 0.0, 1.0, lo_open=True)
        in_range("atol", self.atol, 0.0, 1.0, lo_open=True)
        integer("max_iter", self.max_iter, 1)
        require(self.max_iter <= MAX_ITER, "max_iter", self.max_iter, f"an integer in [1, {MAX_ITER}]")
        if self.step_far is not None and self.step_far != 0:
            steps_per(self.step_far, self.step, "step_far", "step (or 0: no far steps)")

    def check(self, sc: Scenario):
        """The communication step fits the scenario: a multiple of a given dt, and short enough that
        the coupling exchanges at least `scenario.MIN_EXCHANGES` times while a tire patch is on the
        joint, at the crossing's and the reference run's speed; returns self."""
        if sc.road.file is not None:  # the vehicle FMUs generate their road from parameters (road_*)
            raise ScenarioError(f"[road] file = {sc.road.file!r}: the vehicle FMU generates its road from its road_* "
                                f"parameters (an ISO 8608 class and seed) and takes no measured profile; run a "
                                f"measured road with --monolithic")
        if sc.road.rough:  # the FMU's road_* take a narrower range than [road] (an FMI Integer seed, ...)
            try:
                road_parameters(sc.road.spec)
            except ParameterError as exc:
                raise ParameterError("road." + exc.name.removeprefix("road_"), exc.value,
                                     f"{exc.rule} in a co-simulation (the vehicle FMU's {exc.name}; the monolithic "
                                     f"engine takes more)") from None
        sc.internal_step_within(self.step)
        for kmh in sc.speeds:
            check_exchanges(sc, self.step, "step", kmh)
        if self.step_far:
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
        # a FIFO, a device (/dev/zero: read until memory runs out), a folder: refused naming the option
        check_input_file(path, f"--{option.replace('_', '-')}", MAX_ARCHIVE_BYTES, "an FMU file")
        check_fmu(path, role, expected_variables(role))


def cosim_fingerprint(options, fmu_digests, weld_stresses, tire_peaks):
    """What identifies a co-simulation's results ({name: SHA-256} of its FMU files)."""
    return {"engine": "cosim", "options": dataclasses.asdict(options), "fmus": dict(fmu_digests),
            **({"fatigue": True} if weld_stresses else {}), **({} if tire_peaks else {"tire_peaks": False})}


@dataclass(frozen=True)
class CoSimulation:
    """The co-simulation engine: ``options`` and the two FMU files ``fmus`` {"vehicle", "mbej"}."""

    options: CosimOptions = CosimOptions()
    fmus: dict = None
    weld_stresses: bool = False  # read the joint's weld stresses (sigma_<j>_<i>) at every communication point
    tire_peaks: bool = True  # the run's peak tire forces count (False: a reference run, y_s only; far steps)
    time_loop: str | None = None  # auto | c | python (None: $MBEJ_COSIM_LOOP, else auto): `_time_loop`

    @property
    def label(self):
        return f"co-simulation ({self.options.algorithm})"

    @cached_property
    def fingerprint(self):
        """What identifies this engine's results: the options and the SHA-256 of both FMU files."""
        digests = {n: hashlib.sha256(Path(self.fmus[n]).read_bytes()).hexdigest() for n in ("vehicle", "mbej")}
        return cosim_fingerprint(self.options, digests, self.weld_stresses, self.tire_peaks)

    def cost(self, sc: Scenario):
        """Relative cost of a crossing (communication steps), for scheduling the longest first."""
        return sc.stop_time / self.options.step

    def run(self, sc: Scenario, observers=()) -> History:
        """Co-simulate one crossing.  An FMU that fails ends the run with its message in
        ``error``, its instance freed and the rows up to the failure kept; an observer that asks to
        stop (`observers.StopOnRequest`: Ctrl-C) ends it the same way between two communication
        steps (``interrupted``).  BLAS runs single-threaded in this process meanwhile."""
        with threadpool_limits(limits=1):
            return self._run(sc, observers)

    def _run(self, sc: Scenario, observers) -> History:
        opts = self.options.check(sc)
        dt = sc.internal_step_within(opts.step)
        joint_file = self.fmus["mbej"]
        if hasattr(joint_file, "for_design"):  # the native joint: the FMU of this crossing's design
            try:
                joint_file = joint_file.for_design(sc.joint)
            except (OSError, ValueError, RuntimeError) as exc:  # a design it cannot step: the crossing fails
                history = History.failed(f"no native joint FMU for the scenario's joint design: {exc} "
                                         f"(--joint-fmu fmus/mbej.fmu runs the PythonFMU joint, any design)")
                history.info.update(options_info(opts), iterations={"total": 0, "mean": 0.0, "max": 0,
                                                                     "not_converged": 0},
                                    init_time_s=0.0, internal_step=dt)
                return history
        # both model descriptions are checked before either FMU is instantiated
        vehicle = open_simulator(self.fmus["vehicle"], "vehicle", expected_variables("vehicle"))  # FMI 2.0 or 3.0
        joint = open_simulator(joint_file, "mbej", expected_variables("mbej"))
        t_init = time.perf_counter()
        try:
            try:
                lacking = missing_road_parameters(sc, vehicle.vars)
                if lacking:
                    raise InterfaceError(f"vehicle: the FMU has no road parameters ({', '.join(lacking)}), so it cannot "
                                         f"drive the scenario's rough road ([road] profile = "
                                         f"{sc.road.spec.profile!r}); use fmus/vehicle-native.fmu or fmus/vehicle.fmu")
                vehicle.instantiate(vehicle_parameters(sc, dt=dt))
                joint.instantiate(joint_parameters(sc, dt=dt))
                F_static = read_static_loads(vehicle)
            except (SimulatorError, InterfaceError) as exc:
                init_time = time.perf_counter() - t_init
                history = History.failed(str(exc))
                iterations = {"total": 0, "mean": 0.0, "max": 0, "not_converged": 0}
            else:
                init_time = time.perf_counter() - t_init
                n_total = int(math.ceil(sc.stop_time / opts.step - 1e-9))
                algorithm = opts.make_algorithm()
                loop = self._time_loop(vehicle, joint, algorithm, observers)
                run = fmi_loop.simulate if loop == "c" else simulate
                history, outcome = run(sc, vehicle, joint, algorithm, opts.step, n_total, F_static, self.weld_stresses,
                                       observers, far_multiple(opts.step_far, opts.step), self.tire_peaks,
                                       far_step_limits(sc))
                history.info["time_loop"] = loop
                iterations = outcome.iterations
        finally:
            messages = {"vehicle": list(vehicle.messages), "mbej": list(joint.messages)}
            vehicle.free()
            joint.free()
        history.info.update(options_info(opts), iterations=iterations, init_time_s=init_time, internal_step=dt)
        missing = {name: sim.missing + sim.missing_parameters for name, sim in (("vehicle", vehicle),
                                                                                 ("mbej", joint))}
        if any(missing.values()):
            history.info["missing"] = {k: v for k, v in missing.items() if v}
        history.messages = messages
        return history

    def _time_loop(self, vehicle, joint, algorithm, observers):
        """"c" or "python": the C loop (`master.engines.fmi_loop`: the same history to the bit) where it can
        run this co-simulation, unless ``time_loop`` (else ``$MBEJ_COSIM_LOOP``) says "python"; "c" asks
        for it (a RuntimeError saying why it cannot run)."""
        want = fmi_loop.requested(self.time_loop)
        if want == "python":
            return "python"
        why = fmi_loop.why_not(vehicle, joint, algorithm, observers)
        if why and want == "c":
            raise RuntimeError(f"the C co-simulation loop was asked for but cannot run: {why}")
        return "python" if why else "c"


def options_info(o: CosimOptions):
    """The options as the run summary reports them."""
    info = {"algorithm": o.algorithm, "communication_step": o.step, "extrapolation": o.extrapolation}
    m = far_multiple(o.step_far, o.step)
    if m > 1:
        info["communication_step_far"] = m * o.step
    return info
