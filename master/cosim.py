"""The co-simulation runner: the main job of ``mbej-cosim run``.

It builds the FMUs if they are missing or stale, loads them through `Simulator` (which checks
their model descriptions against the interface below before anything is instantiated), sets
the scenario as FMU parameters, and owns the time loop: communication points on the integer
grid t_n = n h (h the base communication step; an event-aware run takes far steps of m h while
no tire patch is near the joint), an `Algorithm` per step, a `Recorder` per point.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vehicle_fmu.model import static_tire_loads
from vehicle_fmu.params import N_CB, WHEELS

from .algorithms import ALGORITHMS, N_F
from .impact import History
from .monolithic import Recorder
from .scenario import Scenario, ScenarioError
from .simulator import FMUError, InterfaceError, Simulator

CB = range(1, N_CB + 1)
BEAM_NAMES = [f"y_beam_{w}_{i}" for w in WHEELS for i in CB] + [f"v_beam_{w}_{i}" for w in WHEELS for i in CB]
FORCE_NAMES = [f"F_{w}_{i}" for w in WHEELS for i in CB]
PATH_NAMES = [f"x_{w}" for w in WHEELS]
VEHICLE_OUT = (FORCE_NAMES + [f"F_{w}" for w in WHEELS] + [f"y_w_{w}" for w in WHEELS]
               + [f"acc_w_{w}" for w in WHEELS] + [f"a_{w}" for w in WHEELS] + ["z_front", "z_rear"])
JOINT_OUT = BEAM_NAMES + [f"y_mon_{i}" for i in CB]

# unit of each exchanged or recorded variable, by name prefix (longest prefix first)
_UNITS = (("y_beam", "m"), ("v_beam", "m/s"), ("y_mon", "m"), ("y_w", "m"), ("acc_w", "m/s2"), ("F", "N"),
          ("x", "m"), ("a", "m"), ("z", "m"))


def _unit(name):
    return next(unit for prefix, unit in _UNITS if name.startswith(prefix))


def vehicle_parameters(sc: Scenario, speed_kmh=None):
    """FMU parameters of the vehicle for a scenario (SI)."""
    p = dataclasses.asdict(sc.vehicle)
    p.update(B=sc.joint.B, BZ=sc.joint.BZ, HZ=sc.joint.HZ)
    p.update(dataclasses.asdict(sc.run_params(speed_kmh)))
    return p


def joint_parameters(sc: Scenario):
    """FMU parameters of the MBEJ for a scenario (SI)."""
    p = dataclasses.asdict(sc.joint)
    p.update(x_monitor=sc.monitor, dt=sc.dt)
    return p


def expected_vehicle(sc):
    exp = {n: ("input", _unit(n)) for n in BEAM_NAMES}
    exp.update({n: ("output", _unit(n)) for n in VEHICLE_OUT + PATH_NAMES})
    exp.update({n: ("parameter", None) for n in vehicle_parameters(sc)})
    return exp


def expected_joint(sc):
    exp = {n: ("input", "N") for n in FORCE_NAMES}
    exp.update({n: ("input", "m") for n in PATH_NAMES})
    exp.update({n: ("output", _unit(n)) for n in JOINT_OUT})
    exp.update({n: ("parameter", None) for n in joint_parameters(sc)})
    return exp


@dataclass(frozen=True)
class CosimOptions:
    """How to co-simulate (validated before any FMU is loaded)."""

    algorithm: str = "jacobi"   # jacobi | gauss-seidel | iterative
    step: float = 2e-4          # communication step [s] (a multiple of the internal step dt)
    extrapolation: int = 1      # order of the force extrapolation into the joint: 0, 1, 2
    rtol: float = 1e-6          # iterative: relative tolerance [-]
    atol: float = 1e-6          # iterative: absolute tolerance on normalised values [-]
    max_iter: int = 10          # iterative: most iterations per step [-]
    step_far: float | None = None  # event-aware: step while no tire patch is near the joint [s]
    fmu_dir: str = "fmus"       # where the FMUs are (built if missing or stale)
    vehicle_fmu: str | None = None  # use this vehicle FMU instead of fmu_dir/vehicle.fmu
    joint_fmu: str | None = None    # use this MBEJ FMU instead of fmu_dir/mbej.fmu

    @classmethod
    def from_args(cls, args):
        kw = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls)
              if getattr(args, f.name, None) is not None}
        return cls(**kw)

    def validate(self, sc: Scenario):
        if self.algorithm not in ALGORITHMS:
            raise ScenarioError(f"parameter algorithm = {self.algorithm!r} is out of range: it must be one of "
                                f"{', '.join(ALGORITHMS)}")
        ratio = self.step / sc.dt
        if not (self.step > 0 and abs(ratio - round(ratio)) < 1e-9 * ratio and round(ratio) >= 1):
            raise ScenarioError(f"parameter step = {self.step!r} s is out of range: it must be a positive integer "
                                f"multiple of the internal step dt = {sc.dt!r} s")
        if self.extrapolation not in (0, 1, 2):
            raise ScenarioError(f"parameter extrapolation = {self.extrapolation!r} is out of range: it must be 0, 1 or 2")
        if not (self.rtol > 0 and self.atol > 0):
            raise ScenarioError(f"parameters rtol = {self.rtol!r}, atol = {self.atol!r} are out of range: both must be > 0")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ScenarioError(f"parameter max_iter = {self.max_iter!r} is out of range: it must be an integer >= 1")
        if self.step_far is not None:
            r = self.step_far / self.step
            if not (abs(r - round(r)) < 1e-9 * r and round(r) >= 1):
                raise ScenarioError(f"parameter step_far = {self.step_far!r} s is out of range: it must be a positive "
                                    f"integer multiple of step = {self.step!r} s")
        for name in ("vehicle_fmu", "joint_fmu"):
            path = getattr(self, name)
            if path is not None and not Path(path).is_file():
                raise ScenarioError(f"parameter {name} = {path!r}: no such file")
        return self

    def make_algorithm(self):
        cls = ALGORITHMS[self.algorithm]
        if cls.name == "iterative":
            return cls(self.extrapolation, self.rtol, self.atol, self.max_iter)
        return cls(self.extrapolation)


def add_cosim_options(p):
    p.add_argument("--algorithm", choices=list(ALGORITHMS), help="coupling algorithm (default jacobi)")
    p.add_argument("--step", type=float, metavar="S", help="communication step [s] (default 2e-4)")
    p.add_argument("--extrapolation", type=int, choices=[0, 1, 2],
                   help="order of the force extrapolation into the joint (default 1)")
    p.add_argument("--rtol", type=float, help="iterative: relative tolerance (default 1e-6)")
    p.add_argument("--atol", type=float, help="iterative: absolute tolerance, normalised values (default 1e-6)")
    p.add_argument("--max-iter", type=int, dest="max_iter", help="iterative: iterations per step (default 10)")
    p.add_argument("--step-far", type=float, dest="step_far", metavar="S",
                   help="event-aware: communication step while no tire patch is near the joint [s]")
    p.add_argument("--fmu-dir", dest="fmu_dir", metavar="DIR", help="where the FMUs are built (default fmus)")
    p.add_argument("--vehicle-fmu", dest="vehicle_fmu", metavar="FMU", help="use another vehicle FMU")
    p.add_argument("--joint-fmu", dest="joint_fmu", metavar="FMU", help="use another MBEJ FMU")


class Coupling:
    """The two simulators and the prebuilt groups of exchanged variables."""

    def __init__(self, vehicle: Simulator, joint: Simulator, F_static):
        self.vehicle, self.joint = vehicle, joint
        self.vehicle_in = vehicle.group(BEAM_NAMES)
        self.vehicle_out = vehicle.group(VEHICLE_OUT)
        self.joint_in = joint.group(FORCE_NAMES)
        self.joint_out = joint.group(JOINT_OUT)
        self.F_static = np.asarray(F_static, float)

    def observe(self):
        """Outputs at the current communication point, consistent with each other (see algorithms)."""
        self.joint.get(self.joint_out)
        self.vehicle_in.values[:] = self.joint_out.values[:2 * N_F]
        self.vehicle.set(self.vehicle_in)
        self.vehicle.get(self.vehicle_out)

    def set_joint_forces(self, F):
        self.joint.set(self.joint_in, F)


@dataclass
class CosimRun:
    """One co-simulated crossing."""

    history: History
    steps: int                 # communication steps taken
    iterations: int            # coupling iterations in all (= steps unless iterative)
    max_iterations: int
    error: str | None = None   # the failing FMU's message, if any
    wall_time: float = 0.0     # the time loop [s]
    messages: dict = field(default_factory=dict)
    init_time: float = 0.0     # loading, instantiating and initialising both FMUs [s]


def fmu_paths(opts: CosimOptions):
    """The FMU files of a run: ``--vehicle-fmu``/``--joint-fmu`` if given, else built (if stale) in fmu_dir."""
    from .build import build_fmus

    if opts.vehicle_fmu and opts.joint_fmu:
        return {"vehicle": Path(opts.vehicle_fmu), "mbej": Path(opts.joint_fmu)}
    paths = build_fmus(opts.fmu_dir)
    if opts.vehicle_fmu:
        paths["vehicle"] = Path(opts.vehicle_fmu)
    if opts.joint_fmu:
        paths["mbej"] = Path(opts.joint_fmu)
    return paths


def _near_joint(zf, zr, reach, sc: Scenario, h):
    """Whether any tire patch can touch [0, W] during the next step of length h."""
    travel = sc.v * h
    for z in (zf, zr):
        if z + travel + reach > 0.0 and z - reach < sc.W:
            return True
    return False


def run_cosim(sc: Scenario, opts: CosimOptions, speed_kmh=None, paths=None):
    """Co-simulate one crossing (at ``speed_kmh`` if given, else the scenario's speed)."""
    if speed_kmh is not None:
        sc = dataclasses.replace(sc, speed_kmh=speed_kmh)
    sc.validate()
    opts.validate(sc)
    paths = paths or fmu_paths(opts)
    h = opts.step
    far = 1 if opts.step_far is None else int(round(opts.step_far / h))
    n_total = int(math.ceil(sc.stop_time / h - 1e-9))
    F_static = static_tire_loads(sc.vehicle)
    rec = Recorder(n_total + 1, F_static)
    # both model descriptions are checked before either FMU is instantiated
    vehicle = Simulator(paths["vehicle"], "vehicle", expected_vehicle(sc))
    joint = Simulator(paths["mbej"], "mbej", expected_joint(sc))
    t_init = time.perf_counter()
    t0 = None
    steps = iterations = max_it = 0
    error = None
    try:
        vehicle.instantiate(vehicle_parameters(sc))
        joint.instantiate(joint_parameters(sc))
        t0 = time.perf_counter()
        # the wheel paths are constant during a crossing: connected once, after initialisation
        x = vehicle.get(vehicle.group(PATH_NAMES)).copy()
        joint.set(joint.group(PATH_NAMES), x)
        c = Coupling(vehicle, joint, F_static)
        algo = opts.make_algorithm()
        reach = 1.5 * sc.vehicle.a_s + 0.05  # patch half-length bound for the event-aware step [m]
        n = 0
        last_m = 1
        out = c.vehicle_out.values
        while True:
            c.observe()
            t = n * h
            rec.record(t, out[36], out[37], out[20:24], out[:N_F].reshape(4, N_CB), out[24:28], out[28:32],
                       out[32:36], c.joint_out.values[2 * N_F:])
            if n >= n_total:
                break
            m = 1
            if far > 1 and n + far <= n_total and not _near_joint(out[36], out[37], reach, sc, far * h):
                m = far
            k = algo.step(c, t, m * h, equal_steps=(m == last_m))
            last_m = m
            n += m
            steps += 1
            iterations += k
            max_it = max(max_it, k)
    except (FMUError, InterfaceError) as exc:
        error = str(exc)
    finally:
        t_end = time.perf_counter()
        init_time = (t_end if t0 is None else t0) - t_init
        wall = 0.0 if t0 is None else t_end - t0
        messages = {"vehicle": list(vehicle.messages), "mbej": list(joint.messages)}
        vehicle.free()
        joint.free()
    return CosimRun(rec.history(), steps, iterations, max_it, error, wall, messages, init_time)


@dataclass
class CrossingResult:
    """A co-simulated crossing and its 10 km/h reference, as the CLI reports them."""

    history: History
    reference: History | None
    wall_time: float
    steps: int
    error: str | None
    extra: dict


def run_crossing(sc: Scenario, opts: CosimOptions, ref_cache=None, reference=True):
    """The main job: co-simulate the crossing and its 10 km/h reference (shared via ``ref_cache``;
    ``reference=False`` runs the crossing alone, ``reference`` is then None)."""
    sc.validate()
    opts.validate(sc)
    paths = fmu_paths(opts)
    run = run_cosim(sc, opts, paths=paths)
    extra = {"algorithm": opts.algorithm, "communication_step": opts.step, "extrapolation": opts.extrapolation,
             "init_time_s": run.init_time,
             "iterations": {"total": run.iterations, "mean": run.iterations / max(run.steps, 1),
                            "max": run.max_iterations}}
    if opts.step_far is not None:
        extra["communication_step_far"] = opts.step_far
    if run.error is not None or not reference:
        return CrossingResult(run.history, None, run.wall_time, run.steps, run.error, extra)
    key = repr((sc.reference(), opts))
    if ref_cache is not None and key in ref_cache:
        ref = ref_cache[key]
    else:
        ref_run = run_cosim(sc, opts, speed_kmh=sc.ref_speed_kmh, paths=paths)
        if ref_run.error is not None:
            return CrossingResult(run.history, ref_run.history, run.wall_time, run.steps,
                                  f"reference run at {sc.ref_speed_kmh:g} km/h: {ref_run.error}", extra)
        ref = ref_run.history
        if ref_cache is not None:
            ref_cache[key] = ref
    return CrossingResult(run.history, ref, run.wall_time, run.steps, None, extra)
