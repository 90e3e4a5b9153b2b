"""A study's figures drawn while its crossings go on (issue 26): `run_points` says when each study's
points are done (``on_study``) and gives a pool its crossings a window at a time, so that what
is submitted then runs before the crossings left; `EarlyPlots` draws each study's figure then and
writes whole files; the joint models are shared by the engine and the static reference.

The crossings are short (d_out = 0.6 m, dt = step = 5e-4 s, reference at 20 km/h) and monolithic:
what is tested is the bookkeeping."""
from __future__ import annotations

from concurrent.futures import Future
from pathlib import Path

import pytest

from master.inputs.scenario import ScenarioInput
from master.study import execute
from master.study.execute import engine_spec, run_points
from master.study.plots import EarlyPlots
from master.study.store import Store

SHORT = {"run": {"d_out": 0.6, "ref_speed_kmh": 20.0, "dt": 5e-4}}
POINTS = [("speed", {"speed": 30.0}), ("speed", {"speed": 60.0}), ("gap", {"gap": 40.0}), ("gap", {"gap": 80.0})]
MORE = [*POINTS, *(("gap", {"gap": g}) for g in (50.0, 60.0, 70.0))]  # 13 crossings, the gap study's last


@pytest.fixture
def base():
    return ScenarioInput(SHORT, {})


class _Windowed:
    """An executor that runs a task only when `as_completed` reaches it (as a pool's workers would
    later) and records how many were in flight at once; ``window`` as a local pool's."""

    def __init__(self, window):
        self.window, self.in_flight, self.most, self.order = window, 0, 0, []

    def submit(self, fn, *a, priority=0, key=None):
        f = Future()
        f.task = (fn, a)
        self.in_flight += 1
        self.most = max(self.most, self.in_flight)
        self.order.append(fn.__name__)
        return f

    def as_completed(self, futures):
        for f in list(futures):
            if not f.done():
                fn, a = f.task
                f.set_result(fn(*a))
                self.in_flight -= 1
            yield f

    def cancel(self, futures):
        pass

    def close(self):
        pass


def test_each_study_is_said_once_when_its_points_are_done_before_the_last_crossing(base, monkeypatch):
    computed = []
    real = execute.compute_crossing

    def counted(*a):
        computed.append(1)
        return real(*a)

    monkeypatch.setattr(execute, "compute_crossing", counted)
    said = []
    res = run_points(POINTS, base, engine_spec(True)[0], Store(None, False), executor=_Windowed(2), progress=False,
                     on_study=lambda name, pts: said.append((name, len(computed), [p["status"] for p in pts])))
    total = len(computed)
    assert sorted(name for name, _, _ in said) == ["gap", "speed"]        # once each
    assert all(statuses == ["ok", "ok"] for _, _, statuses in said)      # with all its points, done
    assert min(n for _, n, _ in said) < total                            # the first before the last crossing
    assert res.computed == total and not res.interrupted


def test_a_pool_is_given_its_window_of_crossings_and_what_comes_later_runs_before_the_rest(base):
    ex = _Windowed(2)
    submitted_at = {}

    def on_study(name, pts):
        submitted_at[name] = len(ex.order)
        ex.submit(len, [])       # a figure: submitted now, among the crossings in flight

    run_points(MORE, base, engine_spec(True)[0], Store(None, False), executor=ex, progress=False, on_study=on_study)
    crossings = ex.order.count("compute_crossing")
    assert crossings > 3
    assert ex.most <= 2 + 1     # the window (and the figure beside it)
    assert min(submitted_at.values()) < crossings   # the first figure went in before the last crossing


def test_an_executor_without_a_window_gets_every_crossing_at_once(base):
    ex = _Windowed(None)
    run_points(POINTS, base, engine_spec(True)[0], Store(None, False), executor=ex, progress=False)
    assert ex.most == ex.order.count("compute_crossing")


def test_early_plots_draw_each_study_whole_and_cancel_keeps_only_the_finished(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    pts = [{"study": "speed", "params": {"speed": v}, "status": "ok", "mu": {"FL": 0.1, "RL": 0.2},
            "IM": {"front": [0.1] * 5, "rear": [0.2] * 5}} for v in (30.0, 60.0)]
    with ThreadPoolExecutor(1) as pool:
        early = EarlyPlots(tmp_path, pool.submit)
        early.study_done("speed", pts)
        paths = early.paths()
    assert [Path(p).name for p in paths] == ["study_speed.png"]
    assert Path(paths[0]).stat().st_size > 10_000
    assert not list(tmp_path.glob("*.part"))            # written whole, then renamed
    never = EarlyPlots(tmp_path, lambda fn, *a: Future())    # a figure not begun when Ctrl-C came
    never.study_done("speed", pts)
    assert never.cancel() == []


def test_the_engine_and_the_static_reference_share_one_joint_model():
    from master.engines import monolithic, static_reference
    from master.inputs.scenario import Scenario

    sc = Scenario()
    assert static_reference.joint_modes(sc.joint)[0] is monolithic.joint_model(sc)
