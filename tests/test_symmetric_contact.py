"""The C vehicle's shortcut for a symmetric vehicle on one profile (vehicle_fmu/c/vehicle.c
``same_as_left``): a right tire whose inputs are its left one's, bit for bit, takes that one's
contact instead of computing it again.  The Python reference computes every tire, and C and Python
give the same contact from the same state to the bit (tests/test_rough_belt_start.py), so each
check here moves one state into both and asks for equal bits:

* on one profile for both tracks, before the joint, the right tires' answers are the left ones'
  (the shortcut is taken) and equal Python's computed ones;
* wherever one input differs (the wheel's displacement or velocity, its belt start, the beams under
  it, the track), the right tire's answer is its own: Python's, not the left one's;
* a crossing over the joint (the wheel paths then cross the beams at other points) with the C
  vehicle stays within the parity bound of the Python one, as before.
"""
from __future__ import annotations

import numpy as np
import pytest

from vehicle_fmu import kernel, layout
from vehicle_fmu.params import N_CB, SurfaceParams
from tests.vehicle_pair_helpers import cross_side_by_side, rough_road, vehicle_on, worst_differences

SP = SurfaceParams()
pytestmark = pytest.mark.skipif(not kernel.status()["available"],
                                reason=f"no compiled kernel: {kernel.status()['reason']}")
KEYS = ("f_b", "F_tire", "F_beam", "a_patch")


def _pair(road, z_start=-6.0):
    return vehicle_on("python", road, z_start), vehicle_on("c", road, z_start)


def _answers(veh):
    return {k: np.array(getattr(veh, k), float) for k in KEYS}


def _evaluate_both(py, c, state):
    """The contact of ``state`` evaluated by each implementation: (Python's, C's) answers."""
    found = []
    for veh in (py, c):
        veh.set_state(state)
        veh.state.stale = True
        veh.evaluate()
        found.append(_answers(veh))
    return found


def _equal(a, b):
    return all(np.array_equal(a[k], b[k]) for k in KEYS)


def _drive(c, steps, beams=None):
    """Step the C vehicle ``steps`` internal steps, the beams under every wheel at rest (or ``beams(k)``)."""
    for k in range(steps):
        y, v = beams(k) if beams else (np.zeros((4, N_CB)), np.zeros((4, N_CB)))
        c.set_beam(y, v)
        c.advance(1)
        c.evaluate()


def test_on_one_profile_the_right_tires_answer_is_the_left_ones_and_pythons():
    py, c = _pair(rough_road("one", seed=5))
    for block in range(6):
        _drive(c, 40)
        p, k = _evaluate_both(py, c, c.get_state())
        assert _equal(p, k), block
        for w in (1, 3):  # the symmetric case: the shortcut is taken
            assert k["F_tire"][w] == k["F_tire"][w - 1] and k["f_b"][w] == k["f_b"][w - 1]
            assert np.array_equal(k["F_beam"][w], k["F_beam"][w - 1])
        assert k["F_tire"][0] != k["F_tire"][2]  # (and the axles differ: a test that can tell them apart)


def _nudged(state, offset):
    """``state`` (`Vehicle.get_state`) with the value at ``offset`` of the layout (`vehicle_fmu.layout`)
    moved by a tenth of a per mille (and away from 0)."""
    s = np.array(state["state"], float, copy=True)
    s[offset - layout.STATE_START] = s[offset - layout.STATE_START] * (1.0 + 1e-4) + 1e-9
    return {"state": s}


def _beams_alike(k):
    """The same beam motion under every wheel (the vehicle stays symmetric on the joint)."""
    row = 1e-3 * np.sin(60e-4 * k + np.arange(N_CB))
    return np.tile(row, (4, 1)), np.tile(60e-3 * np.cos(60e-4 * k + np.arange(N_CB)), (4, 1))


# the wheel's displacement and velocity and its belt start on the approach; the beams under it (which a tire
# reads only on the joint) with the front axle on the joint, the same beam motion under every wheel
CASES = [("X", 3, -6.0), ("VEL", 3, -6.0), ("FB", 0, -6.0), ("BY", None, SP.W / 2), ("BV", None, SP.W / 2)]


@pytest.mark.parametrize("what,first,z_start", CASES, ids=[c[0] for c in CASES])
def test_where_one_input_of_the_right_tire_differs_its_answer_is_its_own(what, first, z_start):
    py, c = _pair(rough_road("one", seed=5), z_start)
    _drive(c, 60, _beams_alike)
    base = c.get_state()
    p, k = _evaluate_both(py, c, base)
    assert _equal(p, k) and k["F_tire"][1] == k["F_tire"][0]  # symmetric before the nudge
    for w in ((1, 3) if first is not None else (1,)):
        # the beams: the one under the tire that carries most of its load
        off = layout.OFFSET[what] + (first + w if first is not None else N_CB * w + int(np.argmax(k["F_beam"][w])))
        p, k2 = _evaluate_both(py, c, _nudged(base, off))
        assert _equal(p, k2), (what, w)
        assert k2["f_b"][w] != k2["f_b"][w - 1] or k2["F_tire"][w] != k2["F_tire"][w - 1], (what, w)


def test_on_two_tracks_the_right_tires_answer_is_its_own():
    py, c = _pair(rough_road("two", seed=5))
    for block in range(4):
        _drive(c, 40)
        p, k = _evaluate_both(py, c, c.get_state())
        assert _equal(p, k), block
        assert k["F_tire"][1] != k["F_tire"][0] and k["F_tire"][3] != k["F_tire"][2]


def test_a_crossing_over_the_joint_is_pythons():
    """From the approach over the joint and past it, the beams moving differently under each wheel
    (the shortcut taken before the joint, not on it): C against Python within the parity bound of
    tests/test_kernel.py (1e-12 of each quantity's scale; the accelerations' 7 x 7 products differ
    by round-off, which the states carry along), every 50 communication steps each one's state
    moved into the other."""
    py, c = _pair(rough_road("one", seed=5), z_start=-0.9)
    hist = cross_side_by_side(py, c, 700, ("X", "F_tire", "F_beam", "f_b"))
    F = hist["F_tire"][0]
    assert np.array_equal(F[:20, 1], F[:20, 0])  # before the joint: the symmetric case
    assert not np.array_equal(F[-20:, 1], F[-20:, 0])  # on the joint the right wheel's own
    worst = worst_differences(hist, {"X": 0.0, "F_tire": 0.0, "F_beam": 0.0, "f_b": 0.0})
    assert max(worst.values()) <= 1e-12, worst
