"""The job of ``mbej-cosim run`` with its reference run in a second process beside the crossing
(`master.run.job.ReferenceRun`): the same results to the bit as run in line, Ctrl-C passed on to it,
and a worker that dies reported as the reference's failure, the crossing kept."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from master.process import interrupt
from master.engines.cosim import CoSimulation, CosimOptions
from master.run.job import run_crossing, run_job, ReferenceRun
from master.engines.monolithic import Monolithic
from master.inputs.scenario import build_scenario

from fakes import DiesInAnotherProcess  # noqa: E402  (tests/ is on the path)

SHORT = dict(d_out=0.6, ref_speed_kmh=20.0, dt=5e-4)


def _same_history(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert type(x) is type(y), f.name
        if isinstance(x, np.ndarray):
            assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), f.name
    assert (a.steps, a.error, a.interrupted, a.missing) == (b.steps, b.error, b.interrupted, b.missing)


@pytest.mark.parametrize("engine", ["cosim", "monolithic"])
def test_the_reference_run_beside_the_crossing_gives_the_same_results_to_the_bit(engine, fmus_built, tmp_path):
    sc = build_scenario(**SHORT)
    eng = (CoSimulation(CosimOptions(step=5e-4), {"vehicle": fmus_built["vehicle"], "mbej": fmus_built["mbej"]})
           if engine == "cosim" else Monolithic())
    serial = run_job(sc, eng, parallel=False)
    beside = run_job(sc, eng, tmp_path, parallel=True, beside=True)
    assert beside.exit_status == 0 and serial.exit_status == 0, (beside.crossing.error, serial.crossing.error)
    _same_history(serial.crossing.history, beside.crossing.history)
    _same_history(serial.crossing.reference_history, beside.crossing.reference_history)
    drop = ("timings", "wall_time_total_s", "wall_time_s", "init_time_s", "setup_time_s")  # times
    assert {k: v for k, v in beside.summary.items() if k not in drop} == \
        {k: v for k, v in serial.summary.items() if k not in drop}
    parts = beside.summary["timings"]
    ref = parts["reference"]
    assert "own_process_s" not in serial.summary["timings"]["reference"]
    # the wait counts in the command's time (it may exceed the reference's own duration: the worker's
    # start-up too), its own duration beside it: no part negative (counting the own duration as a part
    # made 'other' negative)
    assert ref["total_s"] >= 0 and ref["own_process_s"] >= ref["time_loop_s"] > 0
    assert all(p["total_s"] >= 0 for p in parts.values()), parts
    assert (tmp_path / "reference.csv").is_file()


class _StopInTheReference:
    """A progress sink that requests a stop once the job waits for the reference run."""

    def __init__(self, stop):
        self.stop, self.part = stop, None

    def phase(self, name, total=None):
        self.part = name

    def update(self, t):
        if self.part.startswith("reference run") and t > 0.05:
            self.stop.set()

    def close(self):
        pass


def test_a_stop_request_while_waiting_ends_the_reference_between_two_steps_in_its_process():
    # a long reference, so that the stop lands in its loop: at 5 km/h with a 200 m run-out, 300 000 steps
    # (about 1.5 s in the monolithic engine's C loop, which ran the 0.6 m run-out's 10 000 before the
    # job began to wait for it)
    sc = build_scenario(**dict(SHORT, ref_speed_kmh=5.0, d_out=200.0))
    eng = Monolithic(step_far=0)
    stop = interrupt.StopRequest()
    c = run_crossing(sc, eng, progress=_StopInTheReference(stop), stop=stop, beside=ReferenceRun(sc, eng))
    assert c.history.ok and c.reference_history.interrupted and c.reference_history.error is None
    part = c.interruption
    assert part.part == "reference run" and 0.05 < part.at_s < sc.at_reference_speed().stop_time, part
    assert len(c.reference_history.t) == c.reference_history.steps + 1  # the rows up to there are kept


def test_a_reference_process_that_dies_is_the_reference_runs_failure_and_the_crossing_is_kept():
    sc = build_scenario(**SHORT)
    res = run_job(sc, DiesInAnotherProcess(), parallel=True, beside=True)
    c = res.crossing
    assert c.history.ok and len(c.history.t) > 100
    assert "its process ended without a result (it crashed or was killed)" == c.reference_history.error
    assert c.error.startswith("reference run at 20 km/h: its process ended") and res.exit_status == 1
    assert res.summary["error"] == c.error and "mu" not in res.summary  # as for any failed reference run


@pytest.mark.parametrize("overrides", [{}, {"d_in": 50.0}, {"speed_kmh": 100.0, "d_out": 20.0}])
def test_the_plan_expects_the_points_the_far_steps_leave(overrides):
    """`plan.expected_steps` against the monolithic runs (crossing and reference): within 3 %
    (measured: crossings +0.2 to +0.4 %, reference runs +1.1 to +2.0 %; a 500 m run-out's crossing
    +2.8 %, where the tires' settling after the joint is estimated from the vehicle's slowest mode)."""
    from master.coupling.crossing import far_multiple
    from master.run.plan import expected_steps

    sc = build_scenario(**overrides)
    for s, tire_peaks in ((sc, True), (sc.at_reference_speed(), False)):
        h = Monolithic(tire_peaks=tire_peaks).run(s)
        expected = expected_steps(s, s.internal_step, far_multiple(None, s.internal_step), tire_peaks)
        assert expected == pytest.approx(h.steps, rel=0.03), (overrides, tire_peaks, expected, h.steps)


def _kernels_here():
    from mbej_fmu import kernel as joint_kernel
    from vehicle_fmu import kernel
    return [(k.status()["path"], k.requested()) for k in (kernel, joint_kernel)]


def test_a_worker_computes_on_its_parents_kernels():
    # a fresh clone's tests load kernels built into a temporary folder (conftest), which a spawned
    # worker would not find: its reference run fell back to numpy and differed in the last bits
    from master.process import side as side_process
    from vehicle_fmu import kernel

    parent = _kernels_here()
    pool = side_process.pool(1)
    try:
        assert pool.submit(_kernels_here).result(timeout=900) == parent
    finally:
        side_process.stop(pool)
    kernel.set_default("python")
    try:
        pool = side_process.pool(1)
        try:
            assert pool.submit(_kernels_here).result(timeout=900)[0][1] == "python"
        finally:
            side_process.stop(pool)
    finally:
        kernel.set_default(None)


def test_a_second_process_only_where_a_cpu_is_idle_now(monkeypatch):
    from master.process import side as side_process

    if side_process.runnable() is not None:  # Linux: this thread is runnable while it asks
        assert side_process.runnable() >= 1
    monkeypatch.setattr(side_process, "cores", lambda: 2)
    monkeypatch.setattr(side_process, "runnable", lambda: 1)  # this process alone
    assert side_process.spare_core()
    monkeypatch.setattr(side_process, "runnable", lambda: 2)  # another one busy
    assert not side_process.spare_core()
    monkeypatch.setattr(side_process, "runnable", lambda: None)  # unknown: the last minute's load
    monkeypatch.setattr(side_process.os, "getloadavg", lambda: (1.9, 0.0, 0.0))
    assert not side_process.spare_core()
    monkeypatch.setattr(side_process, "cores", lambda: 1)
    monkeypatch.setattr(side_process, "runnable", lambda: 1)
    assert not side_process.spare_core()


def test_a_stopped_pool_has_ended_its_manager_thread_before_the_command_goes_on():
    # a command exiting while the pool's manager thread still closed its wake-up pipe printed
    # "Exception ignored ... Bad file descriptor" from concurrent.futures' exit hook after Ctrl-C
    from master.process import side as side_process

    for terminate in (False, True):
        pool = side_process.pool(1)
        assert pool.submit(int, "7").result(timeout=900) == 7
        manager = pool._executor_manager_thread
        side_process.stop(pool, terminate=terminate)
        assert manager is not None and not manager.is_alive()
