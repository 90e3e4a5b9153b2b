"""The pythonfmu FMUs (issue 2), continued: state rollback and serialisation to the bit, a state from
before initialisation, two instances apart, no leak over instantiate/free cycles; and the errors:
parameters out of range, non-finite steps, any positive step size.
"""
from __future__ import annotations

import gc
import re
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402

from mbej_fmu import interface as mbej_if  # noqa: E402
from vehicle_fmu import interface as veh_if  # noqa: E402
from vehicle_fmu.params import RunParams  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
H = 1e-4          # communication step [s] (2 internal steps of 5e-5 s)
RTOL = 1e-12      # FMU vs physics called directly, relative to each output's max |value|
FAST_MBEJ = {"f_cut": 1500.0}  # fewer modes where the MBEJ is only a test object [Hz]


from fmus_helpers import (_drive, Instance, _beam_signal, _mbej_sources, _moving_load, _vehicle_sources,
                          fmus)  # noqa: F401


# --------------------------------------------------------------------------- state
@pytest.mark.parametrize("kind,params", [("vehicle", {}), ("mbej", FAST_MBEJ)])
def test_rollback_and_serialisation_are_bit_identical(fmus, kind, params):
    a = Instance(fmus[kind], "a").init(**params)
    n0 = 700 if kind == "vehicle" else 150       # the vehicle's front axle is on the joint
    _drive(a, kind, 0, n0)
    state = a.fmu.getFMUstate()
    first = _drive(a, kind, n0, n0 + 60)
    a.fmu.setFMUstate(state)
    again = _drive(a, kind, n0, n0 + 60)
    assert np.array_equal(first, again)
    blob = a.fmu.serializeFMUstate(state)
    a.fmu.freeFMUstate(state)
    a.free()
    b = Instance(fmus[kind], "b").init(**params)  # a fresh instance
    st = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(st)
    b.fmu.freeFMUstate(st)
    restored = _drive(b, kind, n0, n0 + 60)
    b.free()
    assert np.array_equal(first, restored)


@pytest.mark.parametrize("kind,params", [("vehicle", {}), ("mbej", FAST_MBEJ)])
def test_a_state_from_before_initialisation_restores_the_mode_too(fmus, kind, params):
    """A state taken right after instantiation (a master's 'reset' point) kept the stepping mode and the
    advanced physics when set after steps: doStep(0, h) went on from the wrong state.  Now, as in the
    native FMU, the restored instance is not initialised: steps are refused until it is, and its
    initialisation starts afresh, giving the first run again to the bit."""
    a = Instance(fmus[kind], "a")
    state = a.fmu.getFMUstate()          # instantiated, not initialised
    a.init(**params)
    first = _drive(a, kind, 0, 30)
    a.fmu.setFMUstate(state)
    with pytest.raises(FMICallException):
        a.fmu.doStep(0.0, H)
    assert "not initialised" in a.messages()
    a.init(**params)
    assert np.array_equal(_drive(a, kind, 0, 30), first)
    blob = a.fmu.serializeFMUstate(state)   # and through bytes
    a.fmu.freeFMUstate(state)
    st = a.fmu.deSerializeFMUstate(blob)
    a.fmu.setFMUstate(st)
    a.fmu.freeFMUstate(st)
    with pytest.raises(FMICallException):
        a.fmu.doStep(0.0, H)
    a.free()


@pytest.mark.parametrize("kind,params", [("vehicle", {}), ("mbej", FAST_MBEJ)])
def test_two_instances_do_not_interfere(fmus, kind, params):
    solo = Instance(fmus[kind], "solo").init(**params)
    ref = _drive(solo, kind, 0, 120)
    solo.free()
    other = {"v": 30 / 3.6} if kind == "vehicle" else {**params, "k1": 3e7}
    a = Instance(fmus[kind], "a").init(**params)
    b = Instance(fmus[kind], "b").init(**other)
    got_a, got_b = [], []
    for n in range(0, 120, 20):                  # interleave the two instances
        got_a.append(_drive(a, kind, n, n + 20))
        got_b.append(_drive(b, kind, n, n + 20))
    a.free()
    b.free()
    assert np.array_equal(np.vstack(got_a), ref)
    assert not np.array_equal(np.vstack(got_b), ref)


def _rss_kb():
    with open("/proc/self/status") as fh:
        return int(re.search(r"VmRSS:\s+(\d+)", fh.read()).group(1))


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc (Linux)")
def test_instantiate_free_cycles_do_not_leak(fmus):
    """200 instantiate/free cycles of each FMU (the vehicle also initialised each time).

    No slave object survives its instance (counted among the objects the garbage collector
    tracks: exact).  RSS still grows, by pythonfmu 0.7's own C++ allocations: measured 15-21 kB
    per instance of ours and 7 kB per instance of a one-variable pythonfmu FMU (it grows with
    the number of variables), alike on the FMUs of 0dec72c; bound 60 kB per cycle of both FMUs,
    well below what a leaked vehicle with its physics would add (~100 kB and more).
    """
    def cycle(kind, init):
        inst = Instance(fmus[kind], "cycle")
        if init:
            inst.init()
            inst.fmu.doStep(0.0, H)
            inst.fmu.terminate()
        inst.free()

    def slaves():
        return sum(type(o).__name__ in ("MbejVehicle", "MbejJoint") for o in gc.get_objects())

    for _ in range(20):                          # warm-up: imports, allocator pools
        cycle("vehicle", True)
        cycle("mbej", False)
    gc.collect()
    rss0, live0 = _rss_kb(), slaves()
    for _ in range(200):
        cycle("vehicle", True)
        cycle("mbej", False)
    gc.collect()
    assert slaves() == live0 == 0
    per_cycle = (_rss_kb() - rss0) / 200
    print(f"\nRSS growth {per_cycle:.1f} kB per cycle of both FMUs")
    assert per_cycle < 60.0, f"RSS grew by {per_cycle:.1f} kB per cycle"


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize("kind,param,value", [("vehicle", "m_C", -1.0), ("vehicle", "dt", 0.5),
                                              ("mbej", "k1", -5.0), ("mbej", "zeta_s", 1.5)])
def test_parameter_out_of_range_fails_initialisation(fmus, kind, param, value):
    """pythonfmu 0.7 cannot return an error status from fmi2ExitInitializationMode without an
    exception, and an exception there corrupts the host interpreter (a segfault at a later
    garbage collection); so the FMU logs the error at exitInitializationMode and refuses every
    step with the same message."""
    inst = Instance(fmus[kind])
    inst.init(**{param: value})
    pattern = rf"initialisation failed: parameter {param} = {value!r} is out of range"
    assert any(s >= 3 and re.search(pattern, m) for s, m in inst.log), inst.log  # logged as fmi2Error
    with pytest.raises(FMICallException) as exc:
        inst.fmu.doStep(0.0, H)
    assert exc.value.status == 2                 # fmi2Discard
    assert len(re.findall(pattern, inst.messages())) == 2, inst.messages()  # repeated by the step
    inst.free()


# the vehicle's tire law fails on a 1e300 m beam input; the linear MBEJ stays finite under
# 1e300 N (it scales), so it gets an infinite force
@pytest.mark.parametrize("kind,absurd,value", [("vehicle", "y_beam_FL_2", 1e300),
                                               ("mbej", "F_RL_2", float("inf"))])
def test_non_finite_step_is_an_error_without_nan_outputs(fmus, kind, absurd, value):
    iface = veh_if.INTERFACE if kind == "vehicle" else mbej_if.INTERFACE
    inst = Instance(fmus[kind]).init(**({} if kind == "vehicle" else FAST_MBEJ))
    # vehicle: front axle over CB 2 (z_F = 0.2 m), so the absurd beam input is felt
    n0 = round((1.0 + 0.2) / RunParams().v / H) if kind == "vehicle" else 10
    outs = inst.refs(r.name for r in iface.outputs)
    _drive(inst, kind, 0, n0)
    last = np.array(inst.fmu.getReal(outs))
    inst.fmu.setReal([inst.vr[absurd]], [value])
    with pytest.raises(FMICallException) as exc:
        inst.fmu.doStep(n0 * H, H)
    assert exc.value.status == 2                 # fmi2Discard (pythonfmu's non-fatal failure)
    assert any(s >= 3 for s, _ in inst.log), inst.log   # logged with status fmi2Error
    assert "failed" in inst.messages() or "non-finite" in inst.messages()
    now = np.array(inst.fmu.getReal(outs))
    assert np.all(np.isfinite(now))
    with pytest.raises(FMICallException):        # further steps are refused
        inst.fmu.doStep((n0 + 1) * H, H)
    assert "refused" in inst.messages()
    inst.free()
    assert np.isfinite(last).all()


def test_any_positive_step_size_is_accepted(fmus):
    """A step that is not a multiple of dt is taken (n steps of dt and a shorter last one,
    tests/test_fmu_host.py checks the results); a step that is not positive is refused."""
    inst = Instance(fmus["vehicle"]).init()
    inst.fmu.doStep(0.0, 7.5e-5)
    inst.fmu.doStep(7.5e-5, 2e-4)
    assert not any(s >= 2 for s, _ in inst.log), inst.log
    with pytest.raises(FMICallException) as exc:
        inst.fmu.doStep(2.75e-4, 0.0)
    assert exc.value.status == 2
    assert "communication step 0.0 s refused: it must be a positive finite number" in inst.messages()
    inst.free()
