"""How big and how long a run is, known before it runs: the plan ``run --dry-run`` prints, the
size limit every run is held to (unless ``--force``), the expected wall time and peak memory.

A run records one row per communication point (per internal step monolithic, each far step one
point) of the crossing and of its reference run: `row_bytes` each (44 values, 94 with the weld
stresses of the fatigue evaluation); how many points the far steps leave is estimated from the
run's timeline (`expected_steps`).  Its cost is a sum of measured per-point and per-step costs
(`COSTS`), its memory a measured base per process and a multiple of the histories.

Limits (``--force`` passes both):

* `MAX_HISTORY_BYTES`, 1 GiB of recorded histories.  The basic run records 8 MB; the limit
  leaves room for a run-out of hundreds of metres or a 1 km/h crossing and refuses what cannot
  fit (``d_out = 1e9`` asked numpy for 2 TiB, ``--speed 1e-6`` for 1.2 TiB).
* `MAX_INTERNAL_STEPS`, 2e7 internal steps of the physics (crossing and reference): nothing is
  recorded inside a communication step, so this bounds the work a run does between two rows
  (``--dz 1e-9`` would be 1e12 steps).  2e7 steps are 8-15 minutes monolithic, about as long
  inside the FMUs; the basic run takes 8e4.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from master.coupling.history import CHANNELS
from master.engines.costs import c_cosim_loop, c_time_loop, compiled_kernel, slowest_decay
from master.inputs.scenario import Scenario, ScenarioError

MAX_HISTORY_BYTES = 1 << 30
MAX_INTERNAL_STEPS = 20_000_000
ANNOUNCE_S = 20.0  # say the expected time before a run expected to take longer than this [s]
MAX_STUDY_POINTS = 2000  # points of a study (or grid) run without --force: `study all` has 35, a 2-D grid of 40 x 50

# Wall time per step [s], measured with `python benchmarks/bench_limits.py` on this project's 2-core
# machine, quiet (its numpy reference workload 0.176 s): a recorded point (monolithic: the joint's
# modal transition, the coupling, the recording; co-simulated: an exchange with both FMUs, set,
# doStep, get), more with the weld stresses read and recorded at every point (fatigue), plus each
# internal step of the vehicle (dt; inside doStep co-simulated); the set-up of a run (monolithic:
# the joint model and its basis from the cache, the vehicle; co-simulated: loading, instantiating
# and initialising both FMUs in a fresh process, as `run`'s timings give it: the bench's process
# has the libraries imported already).  Without the compiled vehicle kernel add
# `python_vehicle_step` per internal step.  Another machine or load scales them all (under a load
# of 2-3, with the reference workload at 0.30 s, they measured 0.9-2.3x these).
COSTS = {
    "monolithic_point": 26e-6, "monolithic_point_fatigue": 33e-6, "monolithic_internal": 1.1e-6,
    # the C time loop (master.engines.pair_loop; bench_monolithic.py under load, scaled by the reference
    # workload to these quiet figures: 5.0 and 11.0 us with the workload at 0.282 s), internal steps included
    "monolithic_point_c": 3.1e-6, "monolithic_point_c_fatigue": 6.9e-6,
    "monolithic_setup": 0.3,
    # co-simulated through the Python loop (gauss-seidel, iterative, foreign FMUs; measured with the
    # PythonFMU joint: an upper bound with the native one), and through the C loop (master.engines.fmi_loop,
    # jacobi: 7 and 19 us with bench_limits.py's workload at 0.248 s, 2026-12-25, both native FMUs); the
    # set-up as `run`'s timings give it with the native FMUs (fmu_startup_s 0.14 s, workload 0.26 s)
    "cosim_exchange": 57e-6, "cosim_exchange_fatigue": 98e-6, "cosim_internal": 1.2e-6, "cosim_setup": 0.1,
    "cosim_exchange_c": 5e-6, "cosim_exchange_c_fatigue": 13.5e-6,
    "python_vehicle_step": 70e-6,
    "static_reference": 0.3,   # the parked vehicle's equilibrium, one process alone: 0.33-0.38 s where its full
                               # FE check solves (scipy.linalg imported), 0.13 s where the cache has it (workload 0.25 s)
    "worker_start": 0.6,       # a spawned worker's interpreter and imports before the reference run begins
}

# The far steps' timeline (`crossing.FarSteps`), estimated: a point every base step while an axle's
# tires can reach the joint, and after each axle until the run is quiet again: the joint
# `SETTLE_JOINT_S` (its monitor deflection within 1 % of its peak for 0.1 s: measured 0.3-0.4 s on
# the default joint at 10 km/h) and, when the run's tire peaks count (the crossing, not its reference),
# the tires `SETTLE_TIRE_TAU` time constants of the vehicle's slowest mode (their forces within 1e-4
# of the static loads: measured 5.5-6.9 s after the rear axle at 30-100 km/h, the slowest mode
# decaying at 0.89 1/s: 4.9-6.1 time constants).
SETTLE_JOINT_S = 0.4
SETTLE_TIRE_TAU = 5.5
# Memory: each process of a run (the command, its reference-run and plot workers: Python, numpy,
# scipy, fmpy, the FMUs) `BASE_PROCESS_BYTES`, and each run's histories `HISTORY_COPIES` times their
# size (the recorder's rows, the History cut from them, the CSV written, the copy sent from a
# worker); measured with `python benchmarks/bench_estimates.py`.
BASE_PROCESS_BYTES = 130 << 20
HISTORY_COPIES = 3.5


def row_bytes(sc: Scenario, fatigue=False):
    """Bytes of one recorded row: time and every channel of `history.CHANNELS` (and the weld
    stresses, n_xb x 5, with ``fatigue``), float64."""
    values = 1 + sum(math.prod(shape) for shape in CHANNELS.values())
    if fatigue:
        values += sc.joint.n_xb * 5
    return 8 * values


@dataclass
class Part:
    """One run of a plan: the crossing or its reference run."""

    name: str
    speed_kmh: float
    stop_time: float        # [s]
    internal_step: float    # [s]
    exchange_step: float    # [s]: the communication step (the internal step monolithic)
    rows: int               # recorded points (fewer than steps of the base step where it takes far steps)
    internal_steps: int
    bytes: int              # its histories (a row per recorded point)
    seconds: float          # expected wall time
    base_rows: int = 0      # rows without far steps (one per base step)


@dataclass
class Plan:
    """What a run will do (`plan_run`)."""

    engine: str
    parts: list = field(default_factory=list)
    kernel: bool = True
    processes: int = 1      # processes the run uses (the command, a reference-run worker, a plot worker)
    beside: bool = False    # the reference run in a second process, beside the crossing (`job.ReferenceRun`)
    cores: int = 1          # CPUs the processes share
    static: bool = True     # the static reference computed after the crossing

    @property
    def bytes(self):
        return sum(p.bytes for p in self.parts)

    @property
    def internal_steps(self):
        return sum(p.internal_steps for p in self.parts)

    @property
    def seconds(self):
        """Expected wall time of the runs [s]: the crossing and the static reference, then the
        reference run, or the longer of the two chains when the reference runs side by side (its
        worker's start first); processes busy at once on fewer CPUs share them (3 processes on 2
        CPUs: 1.5x each, as measured with ``python benchmarks/bench_estimates.py``)."""
        chain = [p.seconds for p in self.parts]
        chain[0] += COSTS["static_reference"] if self.static else 0.0
        if self.beside and len(chain) == 2:
            return max(chain[0], COSTS["worker_start"] + chain[1]) * max(1.0, self.processes / max(1, self.cores))
        return sum(chain)

    @property
    def memory_bytes(self):
        """Expected peak memory of the run's processes together [bytes]."""
        return int(self.processes * BASE_PROCESS_BYTES + HISTORY_COPIES * self.bytes)

    def check(self, force=False):
        """ScenarioError (exit 2) if the run exceeds a size limit, unless ``force``; returns self."""
        if force:
            return self
        hint = ("shorten the run (d_in, d_out), coarsen it (--step, --dz or --dt), raise the speed, "
                "or give --force to run it anyway")
        if self.bytes > MAX_HISTORY_BYTES:
            raise ScenarioError(
                f"run too large: {self.rows_text()} recorded rows of histories take {_size(self.bytes)}, more than "
                f"the limit of {_size(MAX_HISTORY_BYTES)}; {hint}")
        if self.internal_steps > MAX_INTERNAL_STEPS:
            raise ScenarioError(
                f"run too large: {self.internal_steps:.3g} internal steps (crossing and reference), more than the "
                f"limit of {MAX_INTERNAL_STEPS:.3g} (expected {duration(self.seconds)}); {hint}")
        return self

    def rows_text(self):
        return " + ".join(f"{p.rows:,}" for p in self.parts)

    def to_json(self):
        """The plan as ``run --dry-run --json`` prints it."""
        import dataclasses
        return {"engine": self.engine, "parts": [dataclasses.asdict(p) for p in self.parts], "bytes": self.bytes,
                "internal_steps": self.internal_steps, "expected_wall_time_s": self.seconds,
                "expected_peak_memory_bytes": self.memory_bytes,
                "compiled_vehicle": self.kernel, "limits": {"bytes": MAX_HISTORY_BYTES,
                                                            "internal_steps": MAX_INTERNAL_STEPS}}

    def describe(self):
        """The plan as lines of text (``run --dry-run``)."""
        lines = [f"plan: {self.engine}"]
        for p in self.parts:
            steps = (f"{p.rows - 1:,} steps expected ({p.base_rows - 1:,} of {p.exchange_step:.4g} s without far "
                     f"steps)" if p.rows < p.base_rows else f"{p.rows - 1:,} steps of {p.exchange_step:.4g} s")
            lines.append(f"  {p.name:<14} {p.speed_kmh:g} km/h, {p.stop_time:.4g} s simulated: {steps}, internal step "
                         f"{p.internal_step:.4g} s ({p.internal_steps:,} internal steps), {_size(p.bytes)} of "
                         f"histories, about {duration(p.seconds)}")
        lines.append(f"  expected wall time about {duration(self.seconds)} ({'the two runs side by side; ' if self.beside else ''}"
                     f"measured per-step costs of master/run/plan.py{'' if self.kernel else ', pure-Python vehicle'}; plus "
                     f"start-up and outputs), "
                     f"peak memory about {_size(self.memory_bytes)}")
        lines.append(f"  size {_size(self.bytes)} of {_size(MAX_HISTORY_BYTES)}, {self.internal_steps:,} of "
                     f"{MAX_INTERNAL_STEPS:,} internal steps allowed without --force")
        return lines


def _size(n):
    for unit, k in (("GiB", 1 << 30), ("MiB", 1 << 20), ("kiB", 1 << 10)):
        if n >= k:
            return f"{n / k:.3g} {unit}"
    return f"{n} B"


def duration(seconds):
    """A wall time for people: 12 s, 3.5 min, 2.1 h."""
    if not math.isfinite(seconds):
        return "forever"
    if seconds < 90:
        return f"{seconds:.2g} s" if seconds < 10 else f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def _fine_time(sc: Scenario, far_span, tire_peaks):
    """Simulated time [s] in which the far steps' schedule takes base steps (see `SETTLE_JOINT_S`)."""
    rp = sc.run_params()
    v, reach = rp.v, 1.5 * sc.vehicle.a_s + 0.05
    settle = SETTLE_JOINT_S
    if tire_peaks:
        rate = slowest_decay(sc)
        settle = max(settle, SETTLE_TIRE_TAU / rate if rate > 0 else math.inf)
    spans = []
    for shift in (0.0, sc.wheelbase):  # the front axle, the rear one (its position: z_start - wheelbase + v t)
        z0 = rp.z_start - shift
        t_in = (-reach - v * far_span - z0) / v      # a far step may not bring a tire within reach
        t_out = (sc.W + reach - z0) / v
        spans.append((max(0.0, t_in), min(sc.stop_time, t_out + settle)))
    (a0, a1), (b0, b1) = sorted(spans)
    return (a1 - a0) + max(0.0, b1 - max(b0, a1))


def expected_steps(sc: Scenario, step, far, tire_peaks=True):
    """Expected steps of a run at base step ``step`` [s] with far steps of ``far`` base steps (it
    records one point more)."""
    n_total = int(math.ceil(sc.stop_time / step - 1e-9))
    if far <= 1:
        return n_total
    fine = min(sc.stop_time, _fine_time(sc, far * step, tire_peaks))
    return min(n_total, int(math.ceil(fine / step + (sc.stop_time - fine) / (far * step))))


def plan_run(sc: Scenario, monolithic=True, options=None, fatigue=False, reference=True, step_far=None,
             processes=1, beside=False, cores=None):
    """The `Plan` of a run of ``sc`` (and its reference run when ``sc.reference == "run"`` and
    ``reference``): monolithic (far steps of ``step_far``: None the default, 0 none), or
    co-simulated with `cosim.CosimOptions` ``options``; ``processes``: how many the run uses;
    ``beside``: the reference run in a second process beside the crossing; ``cores``: the CPUs they
    share (default: this process's, `side.cores`)."""
    from master.coupling.crossing import far_multiple
    from master.process.side import cores as cpus

    kernel = compiled_kernel() if monolithic else True
    c_loop = monolithic and kernel and c_time_loop()
    plan = Plan("monolithic" if monolithic else f"co-simulation ({options.algorithm})", kernel=kernel,
                processes=processes, beside=beside, cores=cpus() if cores is None else cores,
                static=reference)
    runs = [("crossing", sc)]
    if reference and sc.reference == "run":
        runs.append(("reference run", sc.at_reference_speed()))
    c = COSTS
    for name, s in runs:
        crossing = name == "crossing"
        fatigue_here = fatigue and crossing  # the reference run records no weld stresses
        if monolithic:
            base = dt = s.internal_step
            far = far_multiple(step_far, base)
            if c_loop:
                per_point = c["monolithic_point_c_fatigue" if fatigue_here else "monolithic_point_c"]
                per_internal = 0.0
            else:
                per_point = c["monolithic_point_fatigue" if fatigue_here else "monolithic_point"]
                per_internal = c["monolithic_internal"] + (0.0 if kernel else c["python_vehicle_step"])
            setup = c["monolithic_setup"]
        else:
            base = options.step
            dt = s.internal_step_within(base)
            far = far_multiple(options.step_far, base)
            loop = "_c" if options.algorithm == "jacobi" and c_cosim_loop() else ""
            per_point = c[f"cosim_exchange{loop}_fatigue" if fatigue_here else f"cosim_exchange{loop}"]
            per_internal, setup = c["cosim_internal"], c["cosim_setup"]
        n_base = int(math.ceil(s.stop_time / base - 1e-9))
        n_int = n_base * max(1, round(base / dt))
        steps = expected_steps(s, base, far, tire_peaks=crossing)
        seconds = setup + steps * per_point + n_int * per_internal
        plan.parts.append(Part(name, s.speed_kmh, s.stop_time, dt, base, steps + 1, n_int,
                               (steps + 1) * row_bytes(s, fatigue_here), seconds, n_base + 1))
    return plan


def reference_loop_seconds(sc: Scenario, monolithic=True, options=None, step_far=None):
    """Expected wall time of the reference run's time loop [s] (its part of `plan_run` without the set-up:
    the command's process has the physics, or the FMUs loaded, already); 0 without a reference run."""
    plan = plan_run(sc, monolithic, options, False, True, step_far)
    if len(plan.parts) < 2:
        return 0.0
    return max(0.0, plan.parts[1].seconds - COSTS["monolithic_setup" if monolithic else "cosim_setup"])


def check_study_size(n_points, base: Scenario, monolithic, options, fatigue, workers, force=False):
    """ScenarioError (exit 2) for a study of more than `MAX_STUDY_POINTS` points unless ``force``,
    with the count and the expected wall time (each point costs about what the base scenario's
    crossing and reference cost, spread over ``workers``), before any point is planned (planning a
    point builds its scenario: 1.6 million of them took minutes before anything ran)."""
    if force or n_points <= MAX_STUDY_POINTS:
        return
    per_point = plan_run(base, monolithic, options, fatigue).seconds
    raise ScenarioError(f"study too large: {n_points:,} points (more than the {MAX_STUDY_POINTS:,} a study runs "
                        f"without --force), expected wall time about {duration(n_points * per_point / max(workers, 1))} "
                        f"on {workers} worker{'s' if workers != 1 else ''} (each point about {duration(per_point)}, as "
                        f"the base scenario); use fewer values, or --force to run it anyway")
