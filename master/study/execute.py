"""Running a study: crossings as tasks on a process pool, in this process, or on a Dask cluster.

A study is a list of points; a point is a crossing at some parameter values and its reference
run (the same scenario at ``ref_speed_kmh``, 10 km/h), which gives y_s for IM.  Both are
*crossings*, identified by a key: the SHA-256 of the scenario and of the engine (`EngineSpec`:
monolithic, or the co-simulation options and the digests of the two FMUs).  Every distinct
crossing is one task; points that differ only in speed share their reference, a 10 km/h point
*is* its reference, and the basic point shared by the speed, gap and k1 studies runs once.

Tasks are submitted by joint design, the longest first within a few designs at a time
(`schedule`: each design's modal basis computed once, the workers busy to the end); a point is
complete, and is stored, when its crossing and its reference are both done.  A worker returns only the peaks of its crossing (`compute_crossing`), not the history; the impact
factors are evaluated here from the peaks (`master.evaluation.summary.run_summary`).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from master.engines.cosim import CoSimulation, CosimOptions, cosim_fingerprint
from master.evaluation.impact import Peaks, peaks
from master.engines.monolithic import Monolithic
from master.evaluation.summary import fatigue_of, run_summary
from master.process import interrupt
from master.run.job import static_deflections
from master.coupling.observers import StopOnRequest
from master.inputs.scenario import ParameterError, ScenarioInput
from master.study.executors import SerialExecutor
from master.study.plan import point_input
from master.study.store import Store


@dataclass(frozen=True)
class EngineSpec:
    """What computes a study's crossings, as it travels to the workers: the monolithic engine,
    or the co-simulation with these options (the FMUs travel apart, as files or bytes)."""

    monolithic: bool
    options: CosimOptions | None = None
    fmu_digests: tuple = ()      # (("vehicle", sha256), ("mbej", sha256)) of the FMUs used
    fatigue: bool = False        # record the weld stresses and evaluate the fatigue of each crossing
    force: bool = False          # pass the size limits of master.run.plan (not part of the fingerprint)
    step_far: float | None = None  # monolithic: step while no tire is near the joint (None default, 0 none)
    tire_peaks: bool = True      # the crossing's peak tire forces count (False: a reference run, y_s only)

    @property
    def fingerprint(self):
        if self.monolithic:
            return Monolithic(self.fatigue, self.step_far, self.tire_peaks).fingerprint
        return cosim_fingerprint(self.options, self.fmu_digests, self.fatigue, self.tire_peaks)

    def cost(self, sc):
        """Relative cost of a crossing (number of steps) for scheduling the longest first."""
        h = sc.internal_step if self.monolithic else self.options.step
        return sc.stop_time / h

    def check(self, sc):
        """A point's scenario fits the engine (the communication step) and the size limits (its
        crossing and reference run together, `master.run.plan`) unless ``force``."""
        from master.run.plan import plan_run

        sc.check_reference()
        if not self.monolithic:
            self.options.check(sc)
        plan_run(sc, self.monolithic, self.options, self.fatigue,
                 step_far=self.step_far if self.monolithic else None).check(self.force)

    def make(self, fmus=None):
        """The engine, in a worker (``fmus``: an `FmuFiles` or `FmuBlobs`)."""
        if self.monolithic:
            return Monolithic(weld_stresses=self.fatigue, step_far=self.step_far, tire_peaks=self.tire_peaks)
        vehicle, mbej = fmus.paths()
        return CoSimulation(self.options, {"vehicle": vehicle, "mbej": mbej}, weld_stresses=self.fatigue,
                            tire_peaks=self.tire_peaks)


def crossing_key(sc, engine: EngineSpec):
    blob = json.dumps({"scenario": dataclasses.asdict(sc), "engine": engine.fingerprint},
                      sort_keys=True, default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def point_key(study, params, run_key, ref_key):
    return hashlib.sha256(json.dumps([study, params, run_key, ref_key], sort_keys=True).encode()).hexdigest()[:20]


@dataclass(frozen=True)
class FmuFiles:
    """FMUs on a file system the workers share (the process pool)."""

    vehicle: str
    mbej: str

    def paths(self):
        return self.vehicle, self.mbej


@dataclass(frozen=True)
class FmuBlobs:
    """FMUs as bytes (Dask): each worker host writes them once to its temp dir, by digest."""

    vehicle: bytes
    mbej: bytes
    mbej_designs: type | None = None  # the joint file wrapped for each design (run.fmus.JointForDesigns), or None

    def paths(self):
        out = []
        for name, blob in (("vehicle", self.vehicle), ("mbej", self.mbej)):
            digest = hashlib.sha256(blob).hexdigest()[:20]
            path = Path(tempfile.gettempdir()) / "mbej-cosim-fmus" / digest / f"{name}.fmu"
            if not (path.is_file() and path.stat().st_size == len(blob)):
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_name(f".{name}.{os.getpid()}.tmp")
                tmp.write_bytes(blob)
                os.replace(tmp, path)  # atomic: worker processes of one host may race
            out.append(str(path))
        if self.mbej_designs is not None:
            out[1] = self.mbej_designs(out[1])
        return tuple(out)


def engine_spec(monolithic, options=None, fmu_paths=None, scheduler=False, fatigue=False, force=False, step_far=None):
    """The `EngineSpec` of a study and how its FMUs travel (None, `FmuFiles` or, for a Dask
    cluster, `FmuBlobs`)."""
    if monolithic:
        return EngineSpec(True, fatigue=fatigue, force=force, step_far=step_far), None
    blobs = {n: Path(fmu_paths[n]).read_bytes() for n in ("vehicle", "mbej")}
    digests = tuple((n, hashlib.sha256(b).hexdigest()) for n, b in blobs.items())
    spec = EngineSpec(False, options, digests, fatigue, force)
    joint = fmu_paths["mbej"]
    designs = type(joint) if hasattr(joint, "for_design") else None  # a native joint made per design
    if scheduler:
        return spec, FmuBlobs(blobs["vehicle"], blobs["mbej"], designs)
    mbej = str(Path(joint).resolve())
    return spec, FmuFiles(str(Path(fmu_paths["vehicle"]).resolve()), designs(mbej) if designs else mbej)


class CrossingInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a crossing between two steps (`master.process.interrupt`): nothing of it is stored."""


def compute_crossing(sc, engine: EngineSpec, fmus=None):
    """Run one crossing in a worker; returns a small JSON-able record with its peaks.

    Keys: mode, stop_time, steps, wall_time_s, extra (the engine's details: algorithm,
    communication_step, ...), error (None or the message), F_static (4,) [N], and without an
    error F_peak (4,) [N], y_peak {front, rear} (5,) [m] (`impact.Peaks.to_json`).
    """
    eng = engine.make(fmus)
    with interrupt.deferred_sigint() as stop:  # Ctrl-C in this process (--workers 0); a pool worker ignores it
        h = eng.run(sc, observers=[StopOnRequest(stop)])
    if h.interrupted:  # a KeyboardInterrupt: no executor records it as the crossing's failure
        raise CrossingInterrupted(f"crossing interrupted at t = {h.t[-1] if len(h.t) else 0.0:g} s")
    if stop.requested:  # Ctrl-C after the loop's last step (the FMUs being freed): the study ends all the same
        raise CrossingInterrupted("crossing interrupted after its last step")
    rec = {"mode": eng.label, "stop_time": sc.stop_time, "steps": h.steps, "wall_time_s": h.wall_time,
           "extra": h.info, "error": h.error, "F_static": [float(x) for x in h.F_static]}
    if h.error is None:
        from master.engines.static_reference import monitor_flexibility  # (the joint model, once per design)
        rec.update(peaks(h, sc.W, monitor_flexibility(sc), sc.tire_window).to_json())  # with the per-beam loads
        fat = fatigue_of(h, sc)
        if fat is not None:
            rec["fatigue"] = fat
        if sc.reference == "static":  # the point's y_s: no reference run
            try:
                rec["y_static"] = static_deflections(sc)
            except (ArithmeticError, ValueError) as exc:
                rec["error"] = f"static reference: {exc}"
    return rec


def point_summary(sc, run_rec, ref_rec=None):
    """The ``run --json`` object of a point from its crossing and reference records (no reference
    record with ``sc.reference == "static"``: the crossing's record holds the static y_s)."""
    error = run_rec["error"]
    if error is None and ref_rec is not None and ref_rec["error"] is not None:
        error = f"reference run at {sc.ref_speed_kmh:g} km/h: {ref_rec['error']}"
    ok = error is None
    summary = run_summary(sc, run_rec["mode"], Peaks.from_json(run_rec) if ok else None,
                          Peaks.from_json(ref_rec) if ok and ref_rec is not None else None, run_rec["steps"],
                          run_rec["wall_time_s"], run_rec["extra"], error, run_rec.get("y_static"),
                          run_rec.get("fatigue"))
    summary["reference_wall_time_s"] = ref_rec["wall_time_s"] if ref_rec is not None else 0.0
    return summary


# ---------------------------------------------------------------------------------------------
# the study

@dataclass
class _Point:
    study: str
    params: dict
    sc: object = None
    error: str | None = None  # invalid parameters: the ParameterError message
    run_key: str | None = None
    ref_key: str | None = None
    ref_engine: object = None  # the EngineSpec of the reference crossing
    key: str | None = None
    result: dict | None = None


@dataclass
class StudyResult:
    points: list                  # point dicts in study order
    computed: int                 # crossings computed now
    reused: int                   # crossings taken from runs.jsonl
    wall_time: float              # [s]
    interrupted: bool = False
    files: list = field(default_factory=list)
    unreadable: int = 0           # stored lines that did not read back (damaged, edited): computed again


def _failed_point(p, message):
    return {"key": p.key, "study": p.study, "params": p.params, "status": message, "error": message}


def plan_points(named_params, base: ScenarioInput, engine: EngineSpec):
    """The points of a list of (study name, params): each with its scenario (or the reason it has
    none) and its keys."""
    points = []
    for name, params in named_params:
        p = _Point(name, params)
        try:
            p.sc = point_input(base, params).build()
            engine.check(p.sc)
        except ParameterError as exc:
            p.sc, p.error = None, str(exc)
        if p.sc is not None:
            p.run_key = crossing_key(p.sc, engine)
        points.append(p)
    # A reference gives y_s only, so it records no weld stresses (fatigue is the crossing's) and resolves
    # no tire-force peaks (far steps wherever the joint is quiet; job.reference_plan, the same rule for an
    # engine), unless it is another point's crossing anyway (the speed study's 10 km/h point), which
    # serves as it is.
    plain = dataclasses.replace(engine, fatigue=False, tire_peaks=False)
    crossings = {p.run_key for p in points if p.run_key is not None}
    for p in points:
        if p.sc is not None and p.sc.reference == "run":
            ref_sc = p.sc.at_reference_speed()
            p.ref_key, p.ref_engine = crossing_key(ref_sc, engine), engine
            if p.ref_key not in crossings:
                p.ref_key, p.ref_engine = crossing_key(ref_sc, plain), plain
        p.key = point_key(p.study, p.params, p.run_key, p.ref_key)
    return points


def schedule(todo, engine, group=4):
    """The order in which to submit the crossings ``todo`` (key -> scenario).

    A crossing of a joint design a worker has not met costs the design's modal basis first (~0.1 s
    of eigen-solution since it is solved per symmetry class, 0.8 s before: about the crossing's own
    time loop; then kept in the process and on disk, `mbej_fmu.basis_cache`: 16 designs).  A fit's batch has dozens of
    designs, 11 crossings each; sorted by length alone their crossings were spread over the whole
    batch, so that the disk's 16 were gone before a design's next crossing came and a fit computed
    each basis ~3 times (fit 5: 265 s of set-up in 1150 crossings, against 85 s for one basis per
    design).  So: the designs in groups of ``group``, those of the most work first; in each group
    first one crossing of each design (its longest: the bases computed side by side, no two
    workers on one), then the group's other crossings, longest first (they find their basis)."""
    cost = {k: engine.cost(sc) for k, sc in todo.items()}
    designs = {}
    for k, sc in todo.items():
        designs.setdefault(sc.joint, []).append(k)
    lists = sorted((sorted(ks, key=lambda k: -cost[k]) for ks in designs.values()),
                   key=lambda ks: -sum(cost[k] for k in ks))
    order = []
    for i in range(0, len(lists), group):
        chunk = lists[i:i + group]
        order += [ks[0] for ks in chunk]
        order += sorted((k for ks in chunk for k in ks[1:]), key=lambda k: -cost[k])
    return order


def _ready(p, store, failures):
    """Give point ``p`` its result (stored) if it has one now: its own error, a failed crossing,
    or both its crossings done; whether it got one."""
    if p.error is not None:
        p.result = _failed_point(p, p.error)
    elif p.run_key in failures or p.ref_key in failures:
        p.result = _failed_point(p, failures.get(p.run_key) or f"reference run: {failures[p.ref_key]}")
    elif p.run_key in store.runs and (p.ref_key is None or p.ref_key in store.runs):
        s = point_summary(p.sc, store.runs[p.run_key], store.runs.get(p.ref_key))
        p.result = {"key": p.key, "study": p.study, "params": p.params, "status": s.get("error", "ok"), **s}
    else:
        return False
    store.add_point(p.result)
    return True


def run_study(specs, base: ScenarioInput, engine: EngineSpec, fmus=None, executor=None, out=None, resume=False,
              progress=True, retry_failed=False, on_study=None):
    """Plan, run and store the points of ``specs``; returns a StudyResult.

    ``base``: the scenario input every point starts from; ``fmus``: how the FMUs reach the
    workers (`engine_spec`); ``executor``: `PoolExecutor`, `SerialExecutor` (default) or
    `DaskExecutor`; ``out``: the storage folder (`Store`), ``resume`` reuses what it holds
    (``retry_failed``: except the crossings that failed, which are computed again); ``on_study``
    as `run_points`'.
    """
    store = Store(out, resume)
    try:
        return run_points([(spec.name, params) for spec in specs for params in spec.grid()], base, engine,
                          store, fmus, executor, progress, retry_failed=retry_failed, on_study=on_study)
    finally:
        store.close()


def run_points(named_params, base: ScenarioInput, engine: EngineSpec, store: Store, fmus=None, executor=None,
               progress=True, desc="study", retry_failed=False, on_study=None):
    """Run the points (study name, params) not in ``store`` yet, their crossings on ``executor``
    (computing only crossings the store does not hold, and with ``retry_failed`` those it holds as
    failed), storing each as it finishes; returns a StudyResult with the points in the given order.
    The store stays open (the caller closes it).  Ctrl-C (KeyboardInterrupt) ends it with
    ``interrupted``: finished crossings and points are stored, a crossing cut short is not.

    ``on_study(name, points)``: called once per study, as soon as all its points are done (their
    results, in the given order), while the other studies' crossings go on (the study's figure
    drawn then, `study.job`).  An executor with a ``window`` (a local pool's) is given that many
    crossings at a time, not all at once, so that what ``on_study`` submits is not queued behind
    every crossing left."""
    t0 = time.perf_counter()
    if retry_failed:
        store.forget_failed()
    points = plan_points(named_params, base, engine)
    todo = {}  # crossing key -> scenario
    engines = {}  # crossing key -> its EngineSpec
    for p in points:
        old = store.points.get(p.key)
        if p.error is None and old is not None and old["status"] == "ok":
            p.result = old
            continue
        if p.error is not None:
            continue
        for key, sc, eng in ((p.run_key, p.sc, engine), (p.ref_key, p.sc.at_reference_speed(), p.ref_engine)):
            if key is not None and key not in store.runs:
                todo.setdefault(key, sc)
                engines.setdefault(key, eng)
    reused = len({k for p in points if p.sc is not None for k in (p.run_key, p.ref_key) if k} - set(todo))
    failures = {}  # crossing key -> message of a task that raised (not stored: retried on resume)
    left = {}  # study name -> its points not done yet (on_study called when it reaches 0)
    for p in points:
        left[p.study] = left.get(p.study, 0) + (p.result is None)

    def emit_ready():
        finished = [p.study for p in points if p.result is None and _ready(p, store, failures)]
        for name in dict.fromkeys(finished):
            left[name] -= finished.count(name)
        if on_study is not None:
            for name, n in left.items():
                if n == 0:
                    left[name] = None  # said once
                    on_study(name, [p.result for p in points if p.study == name])

    own = executor is None
    if own:
        executor = SerialExecutor()
    interrupted = False
    bar = None
    futures = {}
    computed = 0  # crossings computed and stored now (not the cancelled, not the failed)
    try:
        emit_ready()
        order = schedule(todo, engine)
        if progress and todo:
            from tqdm import tqdm
            bar = tqdm(total=len(order), unit="run", desc=desc, file=sys.stderr, mininterval=0.5,
                       smoothing=0.1)
            bar.set_postfix_str(f"points {sum(p.result is not None for p in points)}/{len(points)}")
        window = getattr(executor, "window", None)
        queue = list(enumerate(order))[::-1]
        seen = set()

        def submit_more():  # (a Dask scheduler runs the highest priority first)
            while queue and (window is None or len(futures) - len(seen) < window):
                n, k = queue.pop()
                f = executor.submit(compute_crossing, todo[k], engines[k], fmus, priority=len(order) - n,
                                    key=f"crossing-{k}")
                futures[f] = k

        submit_more()
        while len(seen) < len(futures):
            for f in executor.as_completed([f for f in futures if f not in seen]):
                seen.add(f)
                k = futures[f]
                try:
                    rec = f.result()
                except Exception as exc:  # noqa: BLE001 - a crashed task fails its points only
                    failures[k] = f"{type(exc).__name__}: {exc}"
                else:
                    rec["key"] = k
                    rec["scenario"] = {"speed_kmh": todo[k].speed_kmh, "gap_mm": todo[k].joint.B * 1e3,
                                       "k1_kN_per_mm": todo[k].joint.k1 / 1e6, "wheel_x": todo[k].wheel_x}
                    store.add_run(rec)
                    computed += 1
                emit_ready()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(f"points {sum(p.result is not None for p in points)}/{len(points)}")
                if queue:
                    submit_more()
                    break  # again over the crossings in flight, the new one among them
    except KeyboardInterrupt:
        interrupted = True
        executor.cancel([f for f in futures if not f.done()])
    finally:
        if bar is not None:
            bar.close()
        if own:
            executor.close()
    done = [p.result for p in points if p.result is not None]
    return StudyResult(done if interrupted else [p.result for p in points], computed, reused,
                       time.perf_counter() - t0, interrupted, unreadable=store.skipped)
