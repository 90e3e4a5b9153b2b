"""The belt root's start value on a rough road (issue 28): the last three steps' roots extrapolated.

On a rough deck the belt root moves by more than the Newton's acceptance step (1e-8 m) from one
step to the next, so starting from the last root needs a second tread-force evaluation nearly
every time; the quadratic extrapolation 3 f1 - 3 f2 + f3 of the roots at the last three steps
lands within it most of the time (`PythonBackend._belt_guess`, vehicle_fmu/c/vehicle.c
``belt_guess``).  What is checked here:

* on a rough road the start value is the extrapolation at the first evaluation after a step
  (once three steps are known; before, the last root), and the re-evaluation at the same time
  after new beam inputs starts from the root just found and leaves the history alone;
* the evaluations per contact fall (measured: from 2.0 to 1.1);
* on flat decks and on a level road the start value is the last root, as before;
* C and Python use the same start value (the same bits from any state);
* the history is state: a vehicle, and both vehicle FMUs (PythonFMU, native FMI 2.0), restored on
  a rough road continue bit for bit; without it they would not.
"""
from __future__ import annotations

import numpy as np
import pytest

from vehicle_fmu import kernel, layout
from vehicle_fmu.python_backend import PythonBackend
from vehicle_fmu.tire import FlexibleRollerTire
from fmus_helpers import Instance, _drive, fmus  # noqa: F401  (fmus: a fixture)
from tests.vehicle_pair_helpers import rough_road, vehicle_on

needs_kernel = pytest.mark.skipif(not kernel.status()["available"],
                                  reason=f"no compiled kernel: {kernel.status()['reason']}")
IMPLS = ["python", pytest.param("c", marks=needs_kernel)]


def _beams(k):
    t = 1e-4 * k
    phase = np.arange(20).reshape(4, 5)
    return 1e-3 * np.sin(50 * t + phase), 50e-3 * np.cos(50 * t + phase)


def _guesses(monkeypatch):
    """The start values PythonBackend.tire is given, per call (w, f_b_guess)."""
    calls, tire = [], PythonBackend.tire

    def recorded(self, w, zk, y_w, ydot_w, by, bv, tau, f_b_guess, row):
        calls.append(f_b_guess)
        return tire(self, w, zk, y_w, ydot_w, by, bv, tau, f_b_guess, row)

    monkeypatch.setattr(PythonBackend, "tire", recorded)
    return calls


def _extrapolated(s):
    return [3.0 * f1 - 3.0 * f2 + f3 for f1, f2, f3 in s.fb_hist.tolist()]


def test_on_a_rough_road_the_start_is_the_last_three_steps_extrapolated(monkeypatch):
    veh = vehicle_on("python", rough_road())
    s = veh.state
    calls = _guesses(monkeypatch)
    assert s.n_fb_hist == 0 and s.fb_now   # the reset's evaluation
    veh.advance(1)
    for k in range(1, 40):
        n, hist = s.n_fb_hist, s.fb_hist.copy()
        assert n == min(k, 3) and not s.fb_now
        want = _extrapolated(s) if n == 3 else s.fb.tolist()
        del calls[:]
        veh.evaluate()                        # the first evaluation at this time
        assert calls == want and s.fb_now
        root = s.fb.tolist()
        del calls[:]
        veh.set_beam(*_beams(k))
        veh.evaluate()                        # again after new beam inputs: from the root just found
        assert calls == root and s.fb_now
        assert np.array_equal(s.fb_hist, hist) and s.n_fb_hist == n   # ... and the history stays
        root = s.fb.tolist()
        veh.advance(1)                        # the step taken: its roots join the history
        assert s.fb_hist[:, 0].tolist() == root and np.array_equal(s.fb_hist[:, 1:], hist[:, :2])
    assert any(g != f for g, f in zip(want, s.fb_hist[:, 0].tolist()))


def test_the_extrapolated_start_saves_the_second_evaluation(monkeypatch):
    count = [0]
    tread = FlexibleRollerTire._tread_force

    def counted(self, *args):
        count[0] += 1
        return tread(self, *args)

    monkeypatch.setattr(FlexibleRollerTire, "_tread_force", counted)
    per_contact = {}
    for name, guess in (("extrapolated", PythonBackend._belt_guess), ("last root", lambda b: b.state.fb.tolist())):
        monkeypatch.setattr(PythonBackend, "_belt_guess", guess)
        veh = vehicle_on("python", rough_road(), z_start=-2.0)   # both axles on the rough approach deck
        veh.advance(10)
        count[0] = 0
        veh.advance(600)
        per_contact[name] = count[0] / (4 * 600)
    print(f"\nevaluations per contact on a rough deck: {per_contact}")
    assert per_contact["extrapolated"] < 1.25 and per_contact["last root"] > 1.8


@pytest.mark.parametrize("road", [None, "level"])
def test_on_flat_decks_and_a_level_road_the_start_is_the_last_root(monkeypatch, road):
    veh = vehicle_on("python", None if road is None else rough_road("level"))
    s = veh.state
    calls = _guesses(monkeypatch)
    for k in range(30):
        root = s.fb.tolist()
        del calls[:]
        veh.set_beam(*_beams(k))
        veh.advance(1)
        assert calls == root
    assert s.n_fb_hist == 3   # kept, not used


@needs_kernel
def test_c_and_python_start_from_the_same_value():
    py, c = vehicle_on("python", rough_road()), vehicle_on("c", rough_road())
    for k in range(30):
        py.set_beam(*_beams(k))
        py.advance(1)
    saved = py.get_state()
    # extrapolated (from a moved history), the last root (evaluated since the step; a count not a number)
    for now, shift, count in ((0.0, 0.0, 3.0), (0.0, 3e-7, 3.0), (1.0, 3e-7, 3.0), (0.0, 3e-7, np.nan)):
        found = []
        for veh in (py, c):
            veh.set_state(saved)
            veh.state.fb_hist[:, 2] += shift
            veh.state.array[layout.OFFSET["FBNOW"]] = now
            veh.state.array[layout.OFFSET["NFBH"]] = count
            veh.state.stale = True
            veh.evaluate()
            found.append(np.concatenate([veh.f_b, veh.F_tire, veh.F_beam.ravel(), veh.a_patch]))
        assert np.array_equal(found[0], found[1]), (now, shift, count)
        if shift and not now and count == 3.0:
            assert not np.array_equal(found[0], unmoved)   # the history is what the start is made of
        unmoved = found[0]


def _continue(veh, k0, steps):
    out = []
    for k in range(k0, k0 + steps):
        veh.set_beam(*_beams(k))
        veh.advance(2)
        veh.evaluate()
        out.append(np.concatenate([veh.X, veh.F_tire, veh.F_beam.ravel(), veh.f_b]))
    return np.array(out)


@pytest.mark.parametrize("impl", IMPLS)
def test_a_state_restored_on_a_rough_road_continues_bit_for_bit(impl):
    veh = vehicle_on(impl, rough_road())
    _continue(veh, 0, 150)
    saved = veh.get_state()
    first = _continue(veh, 150, 100)
    veh.set_state(saved)
    assert np.array_equal(_continue(veh, 150, 100), first)
    other = vehicle_on(impl, rough_road())          # a fresh vehicle on the same road
    other.set_state(saved)
    assert np.array_equal(_continue(other, 150, 100), first)
    forgot = dict(saved, state=saved["state"].copy())   # the history wiped: the results move, by round-off
    forgot["state"][layout.OFFSET["NFBH"] - layout.STATE_START] = 0.0
    other.set_state(forgot)
    moved = _continue(other, 150, 100)
    assert not np.array_equal(moved, first)
    F = slice(7, 11)
    assert np.abs(moved[:, F] - first[:, F]).max() < 1e-9 * np.abs(first[:, F]).max()


ROAD_FMU = {"road_class": 2, "road_seed": 4, "road_length_before": 1.0, "road_length_after": 1.0,
            "road_taper": 0.3}   # class B from the vehicle's start (z_start = -1 m)


@pytest.mark.parametrize("key", ["pythonfmu", "native"])
def test_a_vehicle_fmu_state_on_a_rough_road_restores_the_history(fmus, native_fmus, tmp_path, key):
    from fmpy import extract, read_model_description
    if key == "native":
        p = native_fmus["fmi2"]
        fmu = {"path": p, "md": read_model_description(str(p)), "dir": extract(str(p), str(tmp_path / "x"))}
    else:
        fmu = fmus["vehicle"]
    a = Instance(fmu, "a").init(**ROAD_FMU)
    _drive(a, "vehicle", 0, 200)
    state = a.fmu.getFMUstate()
    first = _drive(a, "vehicle", 200, 260)
    a.fmu.setFMUstate(state)
    assert np.array_equal(_drive(a, "vehicle", 200, 260), first)
    blob = a.fmu.serializeFMUstate(state)
    a.fmu.freeFMUstate(state)
    a.free()
    b = Instance(fmu, "b").init(**ROAD_FMU)
    st = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(st)
    b.fmu.freeFMUstate(st)
    assert np.array_equal(_drive(b, "vehicle", 200, 260), first)
    b.free()
