"""How big and how long a run is, known before it runs: the plan ``run --dry-run`` prints, the
size limit every run is held to (unless ``--force``) and the expected wall time.

A run records one row per communication point (per internal step monolithic) of the crossing
and of its reference run: `row_bytes` each (44 values, 94 with the weld stresses of the
fatigue evaluation).  Its cost is a sum of measured per-step costs (`COSTS`).

Limits (``--force`` passes both):

* `MAX_HISTORY_BYTES`, 1 GiB of recorded histories.  The basic run records 15 MB; the limit
  leaves room for a run-out of hundreds of metres or a 1 km/h crossing (about 130 MB) and
  refuses what cannot fit (``d_out = 1e9`` asked numpy for 2 TiB, ``--speed 1e-6`` for 1.2 TiB).
* `MAX_INTERNAL_STEPS`, 2e7 internal steps of the physics (crossing and reference): nothing is
  recorded inside a communication step, so this bounds the work a run does between two rows
  (``--dz 1e-9`` would be 1e12 steps).  2e7 steps are 8-15 minutes monolithic, about as long
  inside the FMUs; the basic run takes 8e4.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .recorder import CHANNELS
from .scenario import Scenario, ScenarioError

MAX_HISTORY_BYTES = 1 << 30
MAX_INTERNAL_STEPS = 20_000_000
ANNOUNCE_S = 20.0  # say the expected time before a run expected to take longer than this [s]
MAX_STUDY_POINTS = 2000  # points of a study (or grid) run without --force: `study all` has 35, a 2-D grid of 40 x 50

# Wall time per step [s], measured with `python benchmarks/bench_limits.py` on this project's 2-core
# machine (load average 0.6-0.9, the compiled vehicle kernel, fmpy 0.3.32): monolithic 22 us per
# internal step, 38 us with the weld stresses; co-simulated 131 us per communication step (two FMUs:
# set, doStep, get; the joint's modal transition is one per step, whatever its length), 193 us when
# the joint's 50 weld stresses are read at every point as well, plus 0.8 us per internal step of the
# vehicle inside doStep; 0.85 s to load, instantiate and initialise both FMUs the first time in a
# process (0.06 s once the joint's modal basis is cached), 0.8 s to assemble and solve the joint
# model for a monolithic run.  Without the compiled kernel (pure Python vehicle) add 70 us per
# internal step (README, bench_kernel.py).  Another machine or load scales them all.
COSTS = {
    "monolithic_step": 22e-6, "monolithic_step_fatigue": 38e-6, "monolithic_setup": 0.8,
    "cosim_exchange": 131e-6, "cosim_exchange_fatigue": 193e-6, "cosim_internal": 0.8e-6, "cosim_setup": 0.85,
    "python_vehicle_step": 70e-6,
}


def row_bytes(sc: Scenario, fatigue=False):
    """Bytes of one recorded row: time and every channel of `recorder.CHANNELS` (and the weld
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
    rows: int
    internal_steps: int
    bytes: int
    seconds: float          # expected wall time


@dataclass
class Plan:
    """What a run will do (`plan_run`)."""

    engine: str
    parts: list = field(default_factory=list)
    kernel: bool = True

    @property
    def bytes(self):
        return sum(p.bytes for p in self.parts)

    @property
    def internal_steps(self):
        return sum(p.internal_steps for p in self.parts)

    @property
    def seconds(self):
        return sum(p.seconds for p in self.parts)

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
                "compiled_vehicle": self.kernel, "limits": {"bytes": MAX_HISTORY_BYTES,
                                                            "internal_steps": MAX_INTERNAL_STEPS}}

    def describe(self):
        """The plan as lines of text (``run --dry-run``)."""
        lines = [f"plan: {self.engine}"]
        for p in self.parts:
            lines.append(f"  {p.name:<14} {p.speed_kmh:g} km/h, {p.stop_time:.4g} s simulated: {p.rows - 1:,} steps of "
                         f"{p.exchange_step:.4g} s, internal step {p.internal_step:.4g} s ({p.internal_steps:,} "
                         f"internal steps), {_size(p.bytes)} of histories, about {duration(p.seconds)}")
        lines.append(f"  expected wall time about {duration(self.seconds)} (measured per-step costs of "
                     f"master/limits.py{'' if self.kernel else ', pure-Python vehicle'}; plus start-up and outputs)")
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


def _kernel_available():
    from .monolithic import compiled_vehicle
    return compiled_vehicle()


def plan_run(sc: Scenario, monolithic=True, options=None, fatigue=False, reference=True):
    """The `Plan` of a run of ``sc`` (and its reference run when ``sc.reference == "run"`` and
    ``reference``): monolithic, or co-simulated with `cosim.CosimOptions` ``options``."""
    kernel = _kernel_available() if monolithic else True
    plan = Plan("monolithic" if monolithic else f"co-simulation ({options.algorithm})", kernel=kernel)
    runs = [("crossing", sc)]
    if reference and sc.reference == "run":
        runs.append(("reference run", sc.at_reference_speed()))
    c = COSTS
    for name, s in runs:
        fatigue_here = fatigue and name == "crossing"  # the reference run records no weld stresses
        if monolithic:
            dt = s.internal_step
            n_int = int(math.ceil(s.stop_time / dt - 1e-9))
            rows = n_int + 1
            per = c["monolithic_step_fatigue" if fatigue_here else "monolithic_step"]
            if not kernel:
                per += c["python_vehicle_step"]
            seconds = c["monolithic_setup"] + n_int * per
            exchange = dt
        else:
            exchange = options.step
            dt = s.internal_step_within(exchange)
            n_ex = int(math.ceil(s.stop_time / exchange - 1e-9))
            rows = n_ex + 1
            n_int = n_ex * max(1, round(exchange / dt))
            seconds = (c["cosim_setup"] + n_ex * c["cosim_exchange_fatigue" if fatigue_here else "cosim_exchange"]
                       + n_int * c["cosim_internal"])
        plan.parts.append(Part(name, s.speed_kmh, s.stop_time, dt, exchange, rows, n_int, rows * row_bytes(s, fatigue_here),
                               seconds))
    return plan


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
