"""The coupling algorithms and the time loop driven by fake simulators (``tests/fakes.py``: no FMU
is built), so the tests check what the algorithms promise in their docstrings: the call order at
each communication point, which values each exchanges when (held or extrapolated forces,
Gauss-Seidel's mean, the iterative secant velocity), the iteration count and the reporting of
steps that did not converge.
"""
from __future__ import annotations

import numpy as np
import pytest

from master.coupling.algorithms import EXTRAPOLATION_WEIGHTS, Coupling, GaussSeidel, Iterative, Jacobi
from master.coupling.contract import JOINT_OUT, VEHICLE_OUT
from master.engines.cosim import CosimOptions
from master.coupling.crossing import simulate
from master.inputs.scenario import build_scenario

from fakes import C, F0, K, FakeJoint, FakeVehicle  # noqa: E402  (tests/ is on the path)


@pytest.fixture
def system():
    log = []
    vehicle, joint = FakeVehicle(log), FakeJoint(log)
    c = Coupling(vehicle, joint, np.full(4, F0), ["F_beam"], ["y", "ydot"])
    return c, log


def _forces_into_joint(log):
    return [e[3].reshape(4, 5) for e in log if e[0] == "mbej" and e[1] == "set" and e[2] == ("F",)]


def test_initialise_gives_the_joint_the_vehicles_wheel_paths(system):
    c, log = system
    Jacobi().initialise(c)
    assert log == [("vehicle", "get", ("x_wheels",)),
                   ("mbej", "set", ("x",), log[1][3])]
    np.testing.assert_array_equal(log[1][3], [5.93, 7.93, 6.0, 7.86])
    assert c.joint.values["x_RL"] == 6.0


def test_observe_reads_the_joint_then_feeds_the_vehicle_then_reads_it(system):
    c, log = system
    c.joint.y[:] = np.arange(20) * 1e-4
    c.observe()
    assert [e[:3] for e in log] == [("mbej", "get", ("y", "ydot")), ("vehicle", "set", ("y_beam", "v_beam")),
                                    ("vehicle", "get", ("F_beam",))]
    # the vehicle's force reflects the joint's displacement at the same instant (feedthrough)
    np.testing.assert_allclose(c.vehicle_out["F_beam"].ravel(), F0 - K * np.arange(20) * 1e-4)


@pytest.mark.parametrize("order", [0, 1, 2])
def test_jacobi_steps_both_from_tn_and_holds_the_extrapolated_force(system, order):
    c, log = system
    algo = Jacobi(extrapolation=order)
    h = 1e-3
    sent, F_at = [], []
    for n in range(4):
        c.observe()
        F_at.append(c.vehicle_out["F_beam"].copy())
        del log[:]
        algo.step(c, n * h, h)
        assert [e[:2] for e in log] == [("mbej", "set"), ("vehicle", "do_step"), ("mbej", "do_step")]
        assert log[1][2:] == (n * h, h) and log[2][2:] == (n * h, h)
        sent.append(_forces_into_joint(log)[0])
    for n in range(4):  # the Adams-Bashforth mean of the last order + 1 forces (fewer at the start)
        w = EXTRAPOLATION_WEIGHTS[min(order, n)]
        expect = sum(wk * F_at[n - k] for k, wk in enumerate(w))
        np.testing.assert_allclose(sent[n], expect, rtol=1e-15)
    if order > 0:  # the criterion can fail: extrapolation really changed what was sent
        assert not np.allclose(sent[3], F_at[3], rtol=1e-9)


def test_a_changed_step_restarts_the_extrapolation_history(system):
    c, log = system
    algo = Jacobi(extrapolation=1)
    for n in range(2):
        c.observe()
        algo.step(c, n * 1e-3, 1e-3)
    c.observe()
    F_now = c.vehicle_out["F_beam"].copy()
    del log[:]
    algo.step(c, 2e-3, 4e-3, equal_steps=False)
    np.testing.assert_array_equal(_forces_into_joint(log)[0], F_now)  # held, not extrapolated


def test_gauss_seidel_steps_the_vehicle_first_and_gives_the_joint_the_mean_force(system):
    c, log = system
    algo = GaussSeidel()
    c.observe()
    c.observe()
    F_n = c.vehicle_out["F_beam"].copy()
    del log[:]
    algo.step(c, 0.0, 1e-2)
    assert [e[:2] for e in log] == [("vehicle", "do_step"), ("vehicle", "get"), ("mbej", "set"), ("mbej", "do_step")]
    # the vehicle's force at t + h with the beam extrapolated over the step (still zero here)
    F_end = F0 * (1 + 1e-2) * np.ones((4, 5))
    np.testing.assert_allclose(_forces_into_joint(log)[0], 0.5 * (F_n + F_end), rtol=1e-15)


def test_iterative_converges_to_the_coupled_step_and_frees_its_states(system):
    c, log = system
    algo = Iterative(extrapolation=0, rtol=1e-10, atol=1e-10, max_iter=50)
    h = 2e-3
    c.observe()
    del log[:]
    k = algo.step(c, 0.0, h)
    assert 2 < k < 50 and algo.not_converged == 0
    # the converged exchange: the joint held the mean force of the step's ends, the vehicle saw
    # the joint's end-of-step displacement through its secant velocity
    F_held = _forces_into_joint(log)[-1]
    y_end = c.joint.y.reshape(4, 5)
    F_end = F0 * (1 + h) - K * y_end
    np.testing.assert_allclose(F_held, 0.5 * (F0 + F_end), rtol=1e-8)
    np.testing.assert_allclose(y_end, -F_held / C * h, rtol=1e-12)
    # every saved state was restored before each re-step and freed at the end
    calls = [e[1] for e in log if e[1] in ("get_state", "set_state", "free_state")]
    assert calls.count("get_state") == 2 and calls.count("free_state") == 2
    assert calls.count("set_state") == 2 * (k - 1)
    assert c.vehicle.states == {} and c.joint.states == {}


def test_iterative_reports_steps_that_did_not_converge(system):
    c, _ = system
    algo = Iterative(extrapolation=0, rtol=1e-14, atol=1e-14, max_iter=2)
    c.observe()
    assert algo.step(c, 0.0, 2e-3) == 2
    assert algo.not_converged == 1


def test_the_time_loop_runs_on_the_integer_grid_and_reports_iterations():
    """`crossing.simulate`, the loop both engines run over their simulators, over the fakes."""
    sc = build_scenario(d_out=0.6)
    log = []
    vehicle, joint = FakeVehicle(log), FakeJoint(log)
    # the fakes have the couplings only: every recorded output is missing
    vehicle.missing = [n for s in VEHICLE_OUT.signals if s.key != "F_beam" for n in s.names]
    joint.missing = list(JOINT_OUT["y_mon"].names)
    opts = CosimOptions(algorithm="iterative", step=1e-3, rtol=1e-14, atol=1e-14, max_iter=3)
    n = int(np.ceil(sc.stop_time / 1e-3 - 1e-9))
    h, out = simulate(sc, vehicle, joint, opts.make_algorithm(), 1e-3, n, np.full(4, F0))
    h.info["iterations"] = out.iterations
    np.testing.assert_array_equal(h.t, np.arange(n + 1) * 1e-3)  # t = n h, no running sum
    steps = [e for e in log if e[0] == "vehicle" and e[1] == "do_step"]
    assert steps[0][2:] == (0.0, 1e-3) and steps[-1][2] == pytest.approx((n - 1) * 1e-3, abs=0)
    assert h.steps == n and h.info["iterations"]["max"] == 3
    assert h.info["iterations"]["not_converged"] == n  # the fakes never meet 1e-14
    # the fake vehicle has no axle-position outputs: the scenario's kinematics stand in
    np.testing.assert_allclose(h.z_front, -sc.d_in + sc.v * h.t, rtol=0, atol=1e-12)
    assert {"F_tire", "y_mon"} <= set(h.missing) and np.isnan(h.F_tire).all() and np.isnan(h.y_mon).all()
