"""The main job: a crossing, its references, its summary and its files, for any engine.

``run_job(scenario, engine, out) -> RunResult`` is what ``mbej-cosim run`` does between parsing
and printing: `run_crossing` (the crossing, the static reference, the reference run), the summary
with its timings (`master.evaluation.summary.crossing_summary`), every file written once (`master.evaluation.outputs`),
and what was written, what failed and whether Ctrl-C came, all on the result.

An engine is an object with ``run(scenario, observers=()) -> History``, ``label``,
``fingerprint`` (what identifies its results) and ``cost(scenario)``:
`master.engines.monolithic.Monolithic` and `master.engines.cosim.CoSimulation`.  The references that give y_s for
IM (docs/model.md §6), written once for both engines:

* ``reference = "run"`` (the study's definition): the same scenario at ``ref_speed_kmh`` run by
  the same engine;
* always, being cheap (a tenth of a second): the static reference, the coupled static
  equilibrium of the parked vehicle with an axle over each CB axis (`master.engines.static_reference`),
  from the physics of the scenario; with ``reference = "static"`` it is the one IM uses and no
  reference run is made.

Ctrl-C (inside `master.process.interrupt.deferred_sigint`) ends the running part between two steps and
keeps the next from starting; the `Crossing` says which part (`Crossing.interruption`, the one
place that works it out).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from master.coupling.history import History
from master.coupling.observers import ProgressReport, StopOnRequest
from master.inputs.scenario import Scenario
from master.process import interrupt

PARTS = ("crossing", "static reference", "reference run")


@dataclass(frozen=True)
class Interruption:
    """Where Ctrl-C stopped a crossing: the ``part`` it cut or kept from starting (`PARTS`), the
    last instant recorded of the part it cut (``at_s``, None if it was not begun) and the steps
    that part took."""

    part: str
    at_s: float | None
    steps: int = 0

    def describe(self, stop_time=None):
        """'the crossing at t = 0.21 s of 0.57 s', '... before its first step (FMU start-up)', ..."""
        if self.at_s is None:
            where = " before it began"
        elif self.steps == 0:
            where = " before its first step (FMU start-up)"
        else:
            where = f" at t = {self.at_s:.4g} s" + (f" of {stop_time:.4g} s" if stop_time else "")
        return f"the {self.part}{where}"


@dataclass
class Crossing:
    """A crossing computed: its `History`, its reference run's (None if not run), the static
    reference, the engine, and each part's wall time."""

    scenario: Scenario
    engine: object
    history: History
    reference_history: History | None
    static: dict | None = None          # static reference {"front": (5,), "rear": (5,)} [m, down +]
    static_error: str | None = None     # why there is none
    timings: dict = field(default_factory=dict)  # wall time [s] of each part: crossing, static_reference, reference
    not_begun: str | None = None        # the part Ctrl-C kept from starting
    flexibility: np.ndarray | None = None  # the joint's G_mon for the per-beam loads (static_reference.monitor_flexibility)

    @property
    def interruption(self):
        """The `Interruption`, or None if Ctrl-C stopped nothing."""
        for part, h in (("crossing", self.history), ("reference run", self.reference_history)):
            if h is not None and h.interrupted:
                return Interruption(part, float(h.t[-1]) if len(h.t) else None, h.steps)
        if self.not_begun is not None:
            return Interruption(self.not_begun, None)
        return None

    @property
    def error(self):
        """Why the crossing has no impact factors (the run's or the reference's failure), or None."""
        if self.history.error is not None:
            return self.history.error
        if self.scenario.reference == "run":
            if self.reference_history is not None and self.reference_history.error is not None:
                return f"reference run at {self.scenario.ref_speed_kmh:g} km/h: {self.reference_history.error}"
        elif self.static is None and self.static_error is not None:
            return f"static reference: {self.static_error}"
        return None


def static_deflections(sc: Scenario):
    """The static reference y_s of the scenario: {"front": (5,), "rear": (5,)} [m, down +]."""
    from master.engines.static_reference import static_reference
    from master.process.side import one_blas_thread

    with one_blas_thread():  # small products: BLAS threads only fight over the cores
        return static_reference(sc.vehicle, sc.surface, sc.run_params(), sc.joint, sc.monitor).as_dict()


def reference_plan(sc: Scenario, engine):
    """The reference run of ``sc``: (the scenario at its reference speed, the engine that runs it).
    The reference gives y_s only: no weld stresses to record (fatigue is the crossing's), no
    tire-force peaks to resolve (mu is the crossing's), so far steps wherever the joint is quiet."""
    ref_engine = replace(engine, weld_stresses=False, tire_peaks=False) if hasattr(engine, "tire_peaks") else engine
    return sc.at_reference_speed(), ref_engine


_SIDE = {}  # in a ReferenceRun's worker: the parent's stop flag and the simulated time it reads


def _side_init(stop_flag, sim_time):
    _SIDE["stop"], _SIDE["t"] = stop_flag, sim_time


class _FlagRequest:
    """A stop request read from the parent's shared flag (a `StopRequest` to `StopOnRequest`)."""

    __slots__ = ("flag",)

    def __init__(self, flag):
        self.flag = flag

    @property
    def requested(self):
        return bool(self.flag.value)


class _SharedTime:
    """A progress sink that leaves the simulated time where the parent reads it."""

    def __init__(self, value):
        self.value = value

    def update(self, t):
        self.value.value = t


def _reference_in_side(ref_sc, ref_engine):
    t0 = time.perf_counter()
    observers = [StopOnRequest(_FlagRequest(_SIDE["stop"])), ProgressReport(_SharedTime(_SIDE["t"]))]
    h = ref_engine.run(ref_sc, observers=observers)
    return h, time.perf_counter() - t0


class ReferenceRun:
    """The reference run in a second process (`side_process`), started with the command so that
    it runs while this process runs the crossing and the static reference (on two cores the run
    then takes about the longer of the two instead of their sum).  The same code on the same
    inputs: the same History to the bit.  `result` waits for it (showing its progress, passing
    Ctrl-C on as a request to stop between two steps); `cancel` ends it unwanted (the crossing
    failed or was interrupted).  ``started`` is False where no process could be started: the job
    then runs the reference itself."""

    def __init__(self, sc: Scenario, engine):
        import multiprocessing

        from master.process import side as side_process

        ctx = multiprocessing.get_context("spawn")
        self._stop, self._t = ctx.RawValue("b", 0), ctx.RawValue("d", 0.0)
        self.scenario, self.engine = reference_plan(sc, engine)
        self._pool, self._future = side_process.start(_side_init, (self._stop, self._t),
                                                      _reference_in_side, (self.scenario, self.engine))

    @property
    def started(self):
        return self._pool is not None

    def result(self, stop, progress=None):
        """(the reference History, its own wall time in its process [s]); a worker that died (a crash
        in an FMU) gives a History that failed, saying so; what the engine raised there is raised
        here, as it would be in line."""
        from concurrent.futures import TimeoutError as FutureTimeout
        from concurrent.futures.process import BrokenProcessPool

        from master.process import side as side_process
        try:
            while True:
                if stop.requested:
                    self._stop.value = 1
                if progress is not None:
                    progress.update(self._t.value)  # where its loop is (the bar shows what ran meanwhile)
                try:
                    return self._future.result(timeout=0.05)
                except FutureTimeout:
                    pass
                except BrokenProcessPool:
                    return History.failed("its process ended without a result (it crashed or was killed)"), 0.0
        finally:  # (an exception while it still runs: its result is not wanted)
            side_process.stop(self._pool, terminate=not self._future.done())
            self._pool = None

    def cancel(self):
        from master.process import side as side_process

        self._stop.value = 1
        side_process.stop(self._pool, terminate=True)
        self._pool = None


def run_crossing(sc: Scenario, engine, reference_cache=None, reference=True, progress=None, stop=None,
                 on_crossing=None, beside=None) -> Crossing:
    """A crossing and its references.

    ``reference_cache`` (a dict) shares reference runs between scenarios that differ only in
    speed; ``reference=False`` runs the crossing alone.  The reference is not run after a failed
    or interrupted crossing.  ``progress``: a sink (`master.process.progress`) told each part and the
    simulated time; ``stop``: a `interrupt.StopRequest` that ends the running part between two
    steps and keeps the next from starting (default: Ctrl-C's, inside `interrupt.deferred_sigint`);
    ``on_crossing``: called with the crossing's `History` as soon as it is done, before the
    references (the plots are drawn meanwhile, `outputs.PlotWorker`); ``beside``: a started
    `ReferenceRun` of ``sc`` and ``engine`` (the reference run in a second process, waited for
    after the static reference, cancelled if the crossing fails or is interrupted).
    """
    with interrupt.deferred_sigint(stop) as stop:
        observers = [StopOnRequest(stop)] + ([ProgressReport(progress)] if progress is not None else [])
        try:
            return _run_parts(sc, engine, reference_cache, reference, progress, stop, observers, on_crossing,
                              beside)
        finally:
            if beside is not None:
                beside.cancel()  # nothing once its result was taken; else it is not wanted


def _run_parts(sc, engine, reference_cache, reference, progress, stop, observers, on_crossing=None, beside=None):
    timings = {}
    parts = {"history": None, "reference_history": None}

    def phase(name, total=None):
        if progress is not None:
            progress.phase(name, total)

    def done(not_begun=None, **more):
        if progress is not None:
            progress.close()
        from master.engines.static_reference import monitor_flexibility  # (the joint model: when a crossing ran)

        h = parts["history"]
        flex = monitor_flexibility(sc) if h is not None and h.error is None and not h.info.get("missing") else None
        return Crossing(sc, engine, timings=timings, not_begun=not_begun, flexibility=flex, **parts, **more)

    t0 = time.perf_counter()
    phase("crossing", sc.stop_time)
    parts["history"] = h = engine.run(sc, observers=observers)
    timings["crossing"] = time.perf_counter() - t0
    if on_crossing is not None:
        on_crossing(h)
    if not reference or h.error is not None or h.interrupted:
        return done()
    if stop.requested:
        return done("static reference")
    static, static_error = None, None
    t0 = time.perf_counter()
    if h.info.get("missing"):  # a foreign FMU: our physics does not describe it
        static_error = "not computed: an FMU lacks parameters or outputs of ours (see missing)"
    else:
        phase("static reference")
        try:
            static = static_deflections(sc)
        except (ArithmeticError, ValueError) as exc:
            static_error = str(exc)
    timings["static_reference"] = time.perf_counter() - t0
    if sc.reference == "run":
        if stop.requested and beside is None:
            return done("reference run", static=static, static_error=static_error)
        ref_sc, ref_engine = reference_plan(sc, engine)
        key = repr((ref_sc, ref_engine.fingerprint)) if reference_cache is not None else None  # (digests the FMUs)
        t0 = time.perf_counter()
        if beside is not None:
            phase(f"reference run ({ref_sc.speed_kmh:g} km/h)", ref_sc.stop_time)
            ref, timings["reference_own"] = beside.result(stop, progress)
        elif key is not None and key in reference_cache:
            ref = reference_cache[key]
        else:
            phase(f"reference run ({ref_sc.speed_kmh:g} km/h)", ref_sc.stop_time)
            ref = ref_engine.run(ref_sc, observers=observers)
            if reference_cache is not None and ref.error is None and not ref.interrupted:
                reference_cache[key] = ref
        parts["reference_history"] = ref
        timings["reference"] = time.perf_counter() - t0
    return done(static=static, static_error=static_error)


# ------------------------------------------------------------------------------------------
# the job of `mbej-cosim run`
# ------------------------------------------------------------------------------------------
@dataclass
class RunResult:
    """What `run_job` did: the crossing, its summary (``run --json``), the files written and
    those that failed ([(what, reason)]), and whether Ctrl-C came after the last step (the results
    are complete then)."""

    crossing: Crossing
    summary: dict
    written: list
    failed: list
    interrupted_after: bool = False

    @property
    def interruption(self):
        return self.crossing.interruption

    @property
    def exit_status(self):
        """0 done, 1 a failure (the run's or a file's), 130 Ctrl-C."""
        if self.interruption is not None or self.interrupted_after:
            return interrupt.EXIT_INTERRUPTED
        return 1 if self.crossing.error is not None or self.failed else 0


def reference_beside(sc: Scenario, parallel=None, monolithic=True, options=None, step_far=None):
    """Whether `run_job` runs the reference run in a second process beside the crossing: where a CPU
    is free for it (``parallel``: default `side.spare_core`) and its time loop is expected to take
    longer than a worker's start (`master.run.plan.reference_loop_seconds` of the engine,
    ``monolithic`` or co-simulated with `cosim.CosimOptions` ``options``, against
    `COSTS`'s ``worker_start``): else the worker costs more than it saves.  (The basic run's
    reference through the C loops takes 0.1-0.2 s here after the static reference; beside, the run
    took 0.34 s longer: 2.77 against 2.43 s, medians of 5 interleaved runs, workload 0.25 s.)"""
    from master.process import side as side_process
    from master.run.plan import COSTS, reference_loop_seconds

    if parallel is None:
        parallel = side_process.spare_core()
    if not (parallel and sc.reference == "run"):
        return False
    return reference_loop_seconds(sc, monolithic, options, step_far) > COSTS["worker_start"]


def engine_plan(engine):
    """(monolithic, options, step_far) of an engine, as `reference_beside` and `master.run.plan` take them."""
    options = getattr(engine, "options", None)
    return options is None, options, getattr(engine, "step_far", None) if options is None else None


def run_processes(sc: Scenario, out=None, parallel=None, monolithic=True, options=None, step_far=None):
    """The processes `run_job` uses: its own and, where a CPU is free for them (``parallel``: default
    `side.spare_core`), the reference run's beside it (`reference_beside`) and the plot worker's
    (``out``)."""
    from master.process import side as side_process

    if parallel is None:
        parallel = side_process.spare_core()
    return 1 + reference_beside(sc, parallel, monolithic, options, step_far) + (bool(parallel) and out is not None)


def run_job(sc: Scenario, engine, out=None, progress=None, started=None, parallel=None, beside=None,
            plots=None) -> RunResult:
    """The crossing of ``sc`` with ``engine`` and its references, the summary with the wall time
    of every part, and (with ``out``, a folder checked writable beforehand) its files: the
    histories as CSV and the plots, then summary.json, once, with the timings of everything
    before it.

    ``started``: when the command began (``time.perf_counter()``), for the total wall time and
    the part spent outside the runs (default: now).  ``parallel``: the plots, and the reference run
    where it pays (`reference_beside`; ``beside`` True or False says it instead), in second processes
    (`PlotWorker`, `ReferenceRun`; the same results to the bit); default: where this process may use
    two CPUs or more.  ``plots``: a `PlotWorker` the caller started already (its interpreter and
    matplotlib load meanwhile), closed here; default one started here with ``out``."""
    from master.evaluation.outputs import PlotWorker, write_json_file, write_run_files
    from master.evaluation.summary import crossing_fatigue, crossing_summary, json_safe

    from master.process import side as side_process

    started = time.perf_counter() if started is None else started
    if parallel is None:  # decided once: the reference's worker, once started, is a runnable process too
        parallel = side_process.spare_core()
    if beside is None:
        beside = reference_beside(sc, parallel, *engine_plan(engine))
    beside = ReferenceRun(sc, engine) if beside and parallel and sc.reference == "run" else None
    if beside is not None and not beside.started:
        beside = None
    if plots is None and out is not None:
        plots = PlotWorker(parallel)  # draws the crossing's plots while the references run

    fatigue = {}  # the crossing's, evaluated once: for its plots and its summary

    def crossing_done(h):
        fatigue["crossing"] = crossing_fatigue(h, sc)
        plots.submit(out, h, sc, fatigue["crossing"])

    try:
        with interrupt.deferred_sigint() as stop:  # summary.json too is written before Ctrl-C may end the process
            c = run_crossing(sc, engine, progress=progress, stop=stop,
                             on_crossing=crossing_done if plots is not None else None, beside=beside)
            summary = json_safe(crossing_summary(c, fatigue["crossing"]) if fatigue else crossing_summary(c))
            written, failed, t_out = [], [], None
            if out is not None:
                t0 = time.perf_counter()
                written, failed = write_run_files(out, c)
                w, f = plots.result()
                written, failed = written + w, failed + f
                t_out = time.perf_counter() - t0
            total = time.perf_counter() - started
            summary["wall_time_total_s"] = total
            summary["timings"] = json_safe(timings(c, t_out, total))
            if out is not None:
                written, failed = write_json_file(out, "summary.json", summary, written, failed)
            return RunResult(c, summary, written, failed, interrupted_after=stop.requested and c.interruption is None)
    finally:  # the workers ended however the job ends (an error propagates to the command's handlers)
        if plots is not None:
            plots.close()
        if beside is not None:
            beside.cancel()


def timings(c: Crossing, t_outputs, t_total):
    """The wall time of a run's parts {name: {"total_s", ...}} [s]: each part (with the FMU start-up,
    the time loop and its steps where it had one), the outputs, and the rest of ``t_total``
    (start-up of Python and the libraries, checks, FMU build).  The parts' ``total_s`` add up to
    ``t_total``: a reference run in a second process counts with the time the command waited for
    it after the crossing and the static reference, and gives its own duration as
    ``own_process_s``."""
    parts = {}
    for key, h in (("crossing", c.history), ("static_reference", None), ("reference", c.reference_history)):
        if key not in c.timings:
            continue
        if h is None:  # no time loop (or a reference reused from a cache)
            parts[key] = {"total_s": c.timings[key]}
        else:
            parts[key] = {"total_s": c.timings[key], "time_loop_s": h.wall_time, "steps": h.steps}
            if key == "reference" and "reference_own" in c.timings:
                parts[key]["own_process_s"] = c.timings["reference_own"]
            if "init_time_s" in h.info:      # co-simulated: loading and initialising the FMUs
                parts[key]["fmu_startup_s"] = h.info["init_time_s"]
            if "setup_time_s" in h.info:     # monolithic: building the physics
                parts[key]["setup_s"] = h.info["setup_time_s"]
    if t_outputs is not None:
        parts["outputs"] = {"total_s": t_outputs}
    parts["other"] = {"total_s": t_total - sum(p["total_s"] for p in parts.values())}
    return parts
