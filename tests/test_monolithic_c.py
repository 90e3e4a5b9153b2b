"""The monolithic engine's C time loop (master/engines/pair_loop.py, c/pair_loop.c; issue 26) against
its Python loop (master/coupling/crossing.py simulate): the same histories to the bit, far steps and
weld stresses and all; a stop request ends it within one chunk of points, a failure keeps the rows up
to it with the Python loop's message; where it cannot run, the Python loop runs.

The C loop calls the two compiled kernels' own functions and computes what it adds (the exchange, the
row, the far-step rule, the held force) operation for operation as the Python loop does, so nothing
but bit-identity is accepted; `test_the_comparison_catches_a_run_that_differs_by_1e_9` shows that the
comparison sees a change far below the 1e-13 the compiled kernels are bound to.
"""
import ctypes
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from master.coupling.crossing import FarStepLimits, FarSteps
from master.coupling.history import CHANNELS
from master.coupling.observers import ProgressReport, StopOnRequest
from master.engines import monolithic, pair_loop
from master.engines.inprocess import JointSimulator, VehicleSimulator
from master.engines.monolithic import Monolithic, joint_model, make_vehicle
from master.inputs.scenario import build_scenario
from master.process.interrupt import StopRequest
from mbej_fmu.model import modal_stepper
from vehicle_fmu.model import Vehicle

pytestmark = pytest.mark.skipif(not pair_loop.status()["available"] or pair_loop.requested() == "python",
                                reason="the C time loop is not built or not selected")

FIELDS = ("t", *CHANNELS)


def differences(a, b):
    """What differs between two histories, to the bit (NaN equal to NaN): a list of lines."""
    out = []
    for key in ("steps", "error", "interrupted", "missing"):
        if getattr(a, key) != getattr(b, key):
            out.append(f"{key}: {getattr(a, key)!r} != {getattr(b, key)!r}")
    for key in (*FIELDS, "F_static"):
        x, y = getattr(a, key), getattr(b, key)
        if x.shape != y.shape:
            out.append(f"{key}: shape {x.shape} != {y.shape}")
        elif not np.array_equal(x, y, equal_nan=True):
            k = np.flatnonzero((x != y).ravel() & ~(np.isnan(x) & np.isnan(y)).ravel())
            out.append(f"{key}: {k.size} values differ, first at flat index {k[0]}")
    if (a.sigma is None) != (b.sigma is None):
        out.append("sigma: recorded by one only")
    return out


def both(sc, **engine):
    """(C loop's history, Python loop's history) of the same run."""
    hc = Monolithic(time_loop="c", **engine).run(sc)
    hp = Monolithic(time_loop="python", **engine).run(sc)
    assert hc.info["time_loop"] == "c" and hp.info["time_loop"] == "python"
    return hc, hp


@pytest.fixture(scope="module")
def short():
    return build_scenario(d_out=0.6)


@pytest.fixture(scope="module")
def short_runs(short):
    return both(short)


# --------------------------------------------------------------------------- the same history
def test_the_basic_crossing_is_the_python_loop_s_to_the_bit():
    sc = build_scenario()
    hc, hp = both(sc)
    assert not differences(hc, hp), differences(hc, hp)
    assert hc.ok and hc.steps < sc.n_steps  # far steps were taken (the approach)
    assert Monolithic().run(sc).info["time_loop"] == "c"  # the default where both kernels are compiled


@pytest.mark.parametrize("engine, speed", [({"step_far": 0}, None), ({"tire_peaks": False}, 10.0), ({}, 10.0),
                                           ({"step_far": 1e-3}, 100.0)],
                         ids=["no far steps", "10 km/h reference", "10 km/h, tires quiet between the axles",
                              "1 ms far steps at 100 km/h"])
def test_shorter_runs_are_the_python_loop_s_to_the_bit(short, engine, speed):
    sc = short if speed is None else replace(short, speed_kmh=speed)
    hc, hp = both(sc, **engine)
    assert not differences(hc, hp), differences(hc, hp)
    assert hc.ok and len(hc.t) == hc.steps + 1
    if engine.get("step_far") != 0:
        assert hc.steps < sc.n_steps  # far steps, the same ones in both loops (t is compared)
        assert np.diff(np.round(hc.t / sc.internal_step)).max() > 1
    else:
        assert hc.steps == sc.n_steps


def test_the_far_steps_fall_on_the_same_points(short_runs, short):
    hc, hp = short_runs
    assert not differences(hc, hp), differences(hc, hp)
    jumps = np.flatnonzero(np.diff(np.round(hc.t / short.internal_step)) > 1)
    assert jumps.size > 3 and hc.steps == hp.steps < short.n_steps


def test_small_chunks_and_a_shorter_run_change_nothing(short, short_runs, monkeypatch):
    """Every chunk boundary is a point where the loop returns to Python and comes back: with chunks of
    97 points there are dozens, and the history is the same; a run cut short (``n_steps``) too."""
    monkeypatch.setattr(pair_loop, "CHUNK", 97)
    hc = Monolithic(time_loop="c").run(short)
    assert not differences(hc, short_runs[1]), differences(hc, short_runs[1])
    n = short.n_steps // 3
    hc, hp = (Monolithic(time_loop=loop).run(short, n_steps=n) for loop in ("c", "python"))
    assert not differences(hc, hp), differences(hc, hp)
    assert hc.t[-1] == n * short.internal_step


def test_the_joint_s_flush_falls_on_the_python_loop_s_steps(short, monkeypatch):
    """ModalStepper.step sets the state's tiny coordinates to 0 every FLUSH_EVERY steps (1e-200: no
    visible change in a crossing); here every 7 steps below 1e-6, which changes the outputs, so both
    loops must count the joint's steps alike, far steps (step_n, which flushes too) included."""
    def flushing(sc):
        st = modal_stepper(joint_model(sc), sc.internal_step, sc.x_wheels, sc.monitor)
        st.FLUSH_EVERY, st.TINY = 7, 1e-6
        return st
    monkeypatch.setattr(monolithic, "joint_stepper", flushing)
    monkeypatch.setattr(pair_loop, "CHUNK", 97)
    hc, hp = both(short)
    assert not differences(hc, hp), differences(hc, hp)
    monkeypatch.undo()
    assert differences(hc, Monolithic(time_loop="c").run(short))  # the flush did change the outputs


def test_the_comparison_catches_a_run_that_differs_by_1e_9(short, short_runs):
    hc = short_runs[0]
    h2 = replace(hc, F_beam=hc.F_beam.copy())
    k = np.flatnonzero(h2.F_beam)[len(np.flatnonzero(h2.F_beam)) // 2]
    h2.F_beam.ravel()[k] = np.nextafter(h2.F_beam.ravel()[k], np.inf)  # one bit of one value
    assert differences(hc, h2) == [f"F_beam: 1 values differ, first at flat index {k}"]
    c_s1 = short.vehicle.c_s1 * (1 + 1e-9)
    other = Monolithic(time_loop="c").run(replace(short, vehicle=replace(short.vehicle, c_s1=c_s1)))
    assert differences(hc, other) and other.F_tire.shape == hc.F_tire.shape
    assert 0 < np.abs(other.F_tire - hc.F_tire).max() < 1e-6 * np.abs(hc.F_tire).max()  # a small change


def test_the_c_far_step_rule_decides_as_farsteps_does_at_its_edges():
    """The rule is repeated in C (c/pair_loop.c far_rule): at points whose axles, tire forces and monitor
    deflections sit on and one bit either side of each of its edges, it takes the same step as
    `FarSteps` and keeps the same running peak and loud window."""
    h, far, n_total = 2e-4, 80, 4000
    F_static = np.array([3.1e4, 3.1e4, 5.3e4, 5.3e4])
    rng = np.random.default_rng(26)
    lib = pair_loop.library()
    for tire_peaks, window in ((True, None), (False, None), (True, (-1.0, 3.76))):   # a rough road's window
        limits = FarStepLimits(reach=0.2, v=16.5, W=0.76, z_start=-3.0, wheelbase=4.7, tire_window=window)
        rule = FarSteps(limits, h, far, n_total, F_static, None, tire_peaks)
        s = pair_loop.PairLoop()
        pair_loop.set_rule(s, rule)
        travel, reach, W = rule.v * rule.far * rule.h, rule.reach, rule.W
        edges = [-travel - reach, W + reach, -reach, 0.0] + ([] if window is None else [window[0] - travel, window[1]])
        zs = [z for e in edges for z in (np.nextafter(e, -1.0), e, np.nextafter(e, 1.0))] + [-9.0, -5.0, 3.0, 9.0]
        tol = FarSteps.F_TOL * np.abs(F_static)
        answers = []
        for n in [*range(0, n_total - 2 * far, 3), *range(n_total - far - 3, n_total)]:
            t = n * h
            loud = n % 1500 < 40  # a loud joint now and then, a decaying one between
            y_mon = 1e-3 * (1.0 if loud else np.exp(-(n % 1500) * h / 0.02)) * rng.standard_normal(5)
            if n % 500 == 249:
                y_mon[3] = np.nan  # the largest deflection is NaN then, as numpy's max says
            F = F_static + rng.choice([0.0, 1.0, -1.0, 1 + 1e-15, 0.5], 4) * tol
            zf, zr = rng.choice(zs), rng.choice(zs)
            row = np.zeros(pair_loop.ROW)
            for key, value in (("t", t), ("z_front", zf), ("z_rear", zr), ("F_tire", F), ("y_mon", y_mon)):
                start, shape = pair_loop.COLUMNS[key]
                row[start:start + int(np.prod(shape, dtype=int))] = value
            c = SimpleNamespace(vehicle_out={"F_tire": F, "z_front": np.float64(zf), "z_rear": np.float64(zr)},
                                joint_out={"y_mon": y_mon})
            s.n = n
            m = lib.pair_loop_far_rule(ctypes.byref(s), row.ctypes.data)
            assert m == rule(n, t, c), (tire_peaks, window, n, zf, zr, F - F_static)
            assert (s.y_peak, s.loud_until) == (rule.y_peak, rule.loud_until)
            answers.append(m)
        assert answers.count(far) > 10 and answers.count(1) > 10


@pytest.mark.parametrize("joint, sigma_limit", [({}, None), ({"A_weld": 2e-3}, None), ({}, 1e4)],
                         ids=["moments", "moments and bearing forces", "stresses keep the joint loud"])
def test_the_weld_stresses_are_the_python_loop_s_to_the_bit(joint, sigma_limit, monkeypatch):
    """At 10 km/h, where the tires need not be quiet, far steps come between the axles and after them
    while the welds still carry up to 0.1 MPa: FarSteps' last test, of the weld stresses, made in Python
    where the C rule takes a far step, lets them through under the default limit (half the S-N curve's
    cut-off) and holds some back under 1e4 Pa."""
    sc = build_scenario(d_out=0.6, speed_kmh=10.0, joint=joint)
    if sigma_limit is not None:
        limits = monolithic.far_step_limits
        monkeypatch.setattr(monolithic, "far_step_limits", lambda s: replace(limits(s), sigma_limit=sigma_limit))
    hc, hp = both(sc, weld_stresses=True, tire_peaks=False)
    assert not differences(hc, hp), differences(hc, hp)
    assert np.array_equal(hc.sigma, hp.sigma) and hc.sigma.shape == (len(hc.t), sc.joint.n_xb, 5)
    assert np.abs(hc.sigma).max() > 1e6 and hc.steps < sc.n_steps
    if sigma_limit is not None:
        monkeypatch.undo()
        assert Monolithic(time_loop="c", weld_stresses=True, tire_peaks=False).run(sc).steps < hc.steps


# --------------------------------------------------------------------------- observers, stop
class _Sink:
    def __init__(self):
        self.seen = []

    def update(self, t):
        self.seen.append(t)


class _StopAfter:
    """A request that becomes true once the progress sink has seen a time at or past ``t``."""

    def __init__(self, sink, t):
        self.sink, self.t = sink, t

    @property
    def requested(self):
        return bool(self.sink.seen) and self.sink.seen[-1] >= self.t


@pytest.mark.parametrize("chunk", [97, pair_loop.CHUNK])
def test_a_stop_request_ends_the_run_within_one_chunk_with_the_points_so_far(short, short_runs, chunk, monkeypatch):
    monkeypatch.setattr(pair_loop, "CHUNK", chunk)
    full = short_runs[1]
    t_stop = full.t[len(full.t) // 2]
    sink = _Sink()
    h = Monolithic(time_loop="c").run(short, observers=[ProgressReport(sink), StopOnRequest(_StopAfter(sink, t_stop))])
    assert h.info["time_loop"] == "c" and h.interrupted and h.error is None and not h.ok
    n_seen = int(np.searchsorted(full.t, sink.seen[-1]))
    assert full.t[n_seen] == sink.seen[-1] >= t_stop
    assert n_seen < len(h.t) <= n_seen + chunk  # ended after the chunk in which the request was seen
    assert len(h.t) < len(full.t) and h.steps == len(h.t) - 1  # stopped after a point, before its step
    cut = replace(full, **{k: getattr(full, k)[:len(h.t)] for k in FIELDS}, steps=h.steps, interrupted=True)
    assert not differences(h, cut), differences(h, cut)  # the points so far: the Python loop's
    assert all(a < b for a, b in zip(sink.seen, sink.seen[1:]))


def test_a_request_set_before_the_run_stops_it_after_the_first_chunk(short, monkeypatch):
    monkeypatch.setattr(pair_loop, "CHUNK", 97)
    request = StopRequest()
    request.set()
    h = Monolithic(time_loop="c").run(short, observers=[StopOnRequest(request)])
    hp = Monolithic(time_loop="python").run(short, observers=[StopOnRequest(request)])
    assert h.interrupted and hp.interrupted and len(hp.t) == 1
    assert 1 <= len(h.t) <= 97 and h.steps == len(h.t) - 1


def test_progress_per_chunk_tells_the_sink_the_last_time_it_would_have_been_told():
    t = np.arange(1000) * 0.5
    for sizes in ([1000], [1] * 130, [63, 1, 64, 65, 200, 7, 600], [64] * 15 + [40]):
        per_point, per_chunk = _Sink(), _Sink()
        a, b = ProgressReport(per_point, every=64), ProgressReport(per_chunk, every=64)
        a.started(None)
        b.started(None)
        start = 0
        expected = []
        for size in sizes:
            for n in range(start, start + size):
                a.observe(n, t[n], None)
            if per_point.seen and (not expected or per_point.seen[-1] != expected[-1]):
                expected.append(per_point.seen[-1])
            b.observe_points(t[start:start + size])
            start += size
        assert per_chunk.seen == expected, sizes


# --------------------------------------------------------------------------- failures
def _diverging_stepper(factor):
    """A joint whose first modal coordinate grows by ``factor`` per step: it overflows, and the
    vehicle's contact goes non-finite, some hundreds of points after the tires load it."""
    def make(sc):
        st = modal_stepper(joint_model(sc), sc.internal_step, sc.x_wheels, sc.monitor)  # not the cached one
        st._adv[0] *= factor
        return st
    return make


@pytest.mark.parametrize("factor, chunk", [(1.03, pair_loop.CHUNK), (1.03, 97), (2.0, 97)])
def test_a_failure_mid_chunk_keeps_the_rows_up_to_it_with_the_python_loop_s_message(short, monkeypatch, factor,
                                                                                   chunk):
    monkeypatch.setattr(monolithic, "joint_stepper", _diverging_stepper(factor))
    monkeypatch.setattr(pair_loop, "CHUNK", chunk)
    hc, hp = both(short)
    assert not differences(hc, hp), differences(hc, hp)
    assert "non-finite contact force" in hc.error and "evaluating the contact" in hc.error
    assert len(hc.t) > 100 and len(hc.t) % chunk  # not on a chunk's boundary
    assert np.all(np.isfinite(hc.F_tire))


def test_a_vehicle_step_failure_is_the_python_loop_s_too(short, monkeypatch):
    """The other place the vehicle can fail, its step (made to fail here: the C model's internal step
    negated, so that vk_advance_span refuses the step while Python's checks, on RunParams.dt, pass):
    the point is recorded, the step's message is the Python loop's."""
    runs = []
    for loop in ("c", "python"):
        veh = make_vehicle(short)
        veh.state.array[pair_loop.vehicle_layout.OFFSET["DT"]] *= -1.0
        monkeypatch.setattr(monolithic, "make_vehicle", lambda sc, v=veh: v)
        runs.append(Monolithic(time_loop=loop, step_far=0).run(short, n_steps=20))
    assert not differences(*runs), differences(*runs)
    assert runs[0].error is not None and "the step of" in runs[0].error and len(runs[0].t) == 1


# --------------------------------------------------------------------------- where it cannot run
def test_where_the_c_loop_cannot_run_the_python_loop_runs(short):
    sc = short
    vehicle, joint = VehicleSimulator(make_vehicle(sc)), JointSimulator(monolithic.joint_stepper(sc))
    assert pair_loop.why_not(vehicle, joint, [ProgressReport(_Sink()), StopOnRequest(StopRequest())]) == ""
    numpy_joint = JointSimulator(modal_stepper(joint_model(sc), sc.internal_step, sc.x_wheels, sc.monitor,
                                               impl="python"))
    python_vehicle = VehicleSimulator(Vehicle(sc.vehicle, sc.surface, sc.run_params(), impl="python"))
    assert "numpy" in pair_loop.why_not(vehicle, numpy_joint, ())
    assert "Python" in pair_loop.why_not(python_vehicle, joint, ())

    class PerPoint:
        def started(self, execution):
            self.points = 0

        def observe(self, n, t, c):
            self.points += 1

        def finished(self, outcome):
            pass

    watcher = PerPoint()
    h = Monolithic().run(sc, observers=[watcher])
    assert h.info["time_loop"] == "python" and watcher.points == len(h.t)
    with pytest.raises(RuntimeError, match="PerPoint"):
        Monolithic(time_loop="c").run(sc, n_steps=50, observers=[watcher])
    assert Monolithic(time_loop="python").run(sc, n_steps=50).info["time_loop"] == "python"


def test_the_library_is_checked_against_this_source_and_struct():
    text = pair_loop.library().pair_loop_layout().decode()
    assert text == pair_loop.layout_text() and f"row={pair_loop.ROW}" in text
    assert "size=" in text and len(text.split()) == 13 + len(pair_loop.PairLoop._fields_)
