"""The one time loop (`master.coupling.execution`) and its observers over fake simulators (``tests/fakes.py``).

The loop owns the grid t_n = n h and calls its observers at every point; recording, progress and
the stop request are observers the caller passes, so each is tested here on its own, and Ctrl-C's
path is tested through the stop request the SIGINT handler sets (`master.process.interrupt`).
"""
from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from master.process import interrupt
from master.coupling.algorithms import Coupling, Jacobi
from master.coupling.crossing import kinematics
from master.coupling.execution import Execution
from master.coupling.observers import ProgressReport, Recording, StopOnRequest
from master.inputs.scenario import build_scenario
from master.coupling.simulator import SimulatorError

from fakes import F0, FakeJoint, FakeVehicle  # noqa: E402  (tests/ is on the path)

H = 1e-3  # communication step [s]


def _coupling():
    log = []
    vehicle, joint = FakeVehicle(log), FakeJoint(log)
    return Coupling(vehicle, joint, np.full(4, F0), ["F_beam"], ["y", "ydot"]), log


class Watch:
    """An observer that notes every call."""

    def __init__(self, stop_at=None, log=None):
        self.calls, self.stop_at, self.log = [], stop_at, log

    def started(self, execution):
        self.calls.append(("started", execution.step))

    def observe(self, n, t, c):
        self.calls.append(("observe", n, t))
        if self.log is not None:
            self.log.append(("watch", "observe", n))
        return n == self.stop_at

    def finished(self, outcome):
        self.calls.append(("finished", outcome.steps, outcome.stopped))


def test_the_loop_calls_each_observer_once_per_point_on_the_integer_grid():
    c, log = _coupling()
    w = Watch(log=log)
    out = Execution(c, Jacobi(), H, 10, [w]).run()
    assert w.calls[0] == ("started", H) and w.calls[-1] == ("finished", 10, False)
    points = [call for call in w.calls if call[0] == "observe"]
    assert [p[1] for p in points] == list(range(11))
    assert [p[2] for p in points] == [n * H for n in range(11)]  # n h exactly, no running sum
    assert out.points == 11 and out.error is None
    # observers see each point after the coupling observed it: at every point both simulators were read
    # (the joint's outputs, the vehicle's) after the last step and before the observer is called
    observed = [k for k, e in enumerate(log) if e[:2] == ("watch", "observe")]
    assert len(observed) == 11
    previous = -1
    for k in observed:
        since = [e[:2] for e in log[previous + 1:k]]
        assert ("mbej", "get") in since and ("vehicle", "get") in since, (k, since)
        steps = [i for i, e in enumerate(log[:k]) if e[1] == "do_step"]
        gets = [i for i, e in enumerate(log[:k]) if e[:2] == ("mbej", "get")]
        assert not steps or gets[-1] > steps[-1]  # the point's values, read after its step
        previous = k


def test_an_observer_that_returns_true_ends_the_run_after_that_point():
    c, log = _coupling()
    w = Watch(stop_at=3)
    out = Execution(c, Jacobi(), H, 10, [w]).run()
    assert out.stopped and out.steps == 3 and out.points == 4
    assert [e for e in log if e[1] == "do_step"][-1][2] == pytest.approx(2 * H)


def test_recording_keeps_a_row_per_point_and_the_kinematics_stand_in_for_missing_positions():
    sc = build_scenario(d_out=0.6)
    c, _ = _coupling()
    rec = Recording(6, np.full(4, F0), kinematics(sc))
    out = Execution(c, Jacobi(), H, 5, [rec]).run()
    h = rec.history(steps=out.steps, wall_time=out.wall_time)
    np.testing.assert_array_equal(h.t, np.arange(6) * H)
    np.testing.assert_allclose(h.z_front, -sc.d_in + sc.v * h.t, rtol=0, atol=1e-12)
    assert h.F_beam.shape == (6, 4, 5) and np.isfinite(h.F_beam).all()
    np.testing.assert_array_equal(h.F_beam[0], np.full((4, 5), F0))  # the fake's force at t = 0, y = 0
    assert "F_tire" in h.missing and np.isnan(h.F_tire).all()


def test_progress_is_reported_every_so_many_points():
    class Sink:
        def __init__(self):
            self.t = []

        def update(self, t):
            self.t.append(t)

    c, _ = _coupling()
    sink = Sink()
    Execution(c, Jacobi(), H, 20, [ProgressReport(sink, every=8)]).run()
    assert sink.t == [0.0, 8 * H, 16 * H]


def test_a_stop_request_ends_the_run_between_two_steps():
    c, _ = _coupling()
    request = interrupt.StopRequest()

    class SetAt:  # sets the request at point 4, as Ctrl-C would, from outside the loop's own logic
        def started(self, execution):
            pass

        def observe(self, n, t, c):
            if n == 4:
                request.set()

        def finished(self, outcome):
            pass

    out = Execution(c, Jacobi(), H, 50, [SetAt(), StopOnRequest(request)]).run()
    assert out.stopped and out.steps == 4


def test_ctrl_c_sets_the_stop_request_instead_of_raising():
    """SIGINT inside `deferred_sigint` sets the block's request (the loop's StopOnRequest ends the run
    at the next point); no KeyboardInterrupt is raised, and the old handler comes back after."""
    c, _ = _coupling()
    before = signal.getsignal(signal.SIGINT)

    class CtrlC:
        def started(self, execution):
            pass

        def observe(self, n, t, c):
            if n == 2:
                os.kill(os.getpid(), signal.SIGINT)  # delivered at the next bytecode, inside this call

        def finished(self, outcome):
            pass

    with interrupt.deferred_sigint() as request:
        out = Execution(c, Jacobi(), H, 50, [CtrlC(), StopOnRequest(request)]).run()
        with interrupt.deferred_sigint() as inner:  # a nested block shares the outer request
            assert inner is request
    assert request.requested and out.stopped and out.steps in (2, 3)
    assert signal.getsignal(signal.SIGINT) is before


def test_a_nested_block_with_its_own_request_is_set_by_ctrl_c_too():
    """A caller's request given to a nested block (run_crossing(stop=...) inside run_job's block) was
    dropped for the outer one: Ctrl-C never reached it."""
    mine = interrupt.StopRequest()
    with interrupt.deferred_sigint() as outer:
        with interrupt.deferred_sigint(mine) as inner:
            assert inner is mine
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # the handler runs at the next bytecode
                if mine.requested:
                    break
        assert mine.requested and outer.requested
        with interrupt.deferred_sigint(outer) as same:
            assert same is outer


def test_a_simulator_failure_ends_the_loop_with_its_message_and_the_points_so_far():
    c, _ = _coupling()

    def fail(t, h):
        if t >= 3 * H - 1e-15:
            raise SimulatorError("the fake joint went non-finite")
        FakeJoint.do_step(c.joint, t, h)

    c.joint.do_step = fail
    w = Watch()
    out = Execution(c, Jacobi(), H, 10, [w]).run()
    assert out.error == "the fake joint went non-finite" and out.points == 4
    assert w.calls[-1][0] == "finished"
