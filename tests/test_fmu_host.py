"""The FMUs in a host that is not our master (issue 10, items 1-5): an own fmpy loop, fmpy's
``simulate_fmu``, and what a careful FMI host does: read outputs in Initialization Mode, step with
any step size, keep its own BLAS threads, expect error statuses for wrong writes, store states.

Each test fails on the FMUs before this work (outputs 0.0 in Initialization Mode, a step that
is not a multiple of dt refused, BLAS threads of the host inside the FMU, fixed parameters
writable after initialisation, pickled states).  The FMUs are the session's ``fmus_built``.
After an fmi2Error only what FMI allows is called, after fmi2Fatal only freeInstance.
"""
from __future__ import annotations

import gc
import hashlib
import pickle
import pickletools
import re
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2CallbackFunctions,  # noqa: E402
                       fmi2CallbackLoggerTYPE)
from threadpoolctl import threadpool_info, threadpool_limits  # noqa: E402

from vehicle_fmu.model import Vehicle  # noqa: E402
from vehicle_fmu.params import RunParams, SurfaceParams, VehicleParams  # noqa: E402

FAST_MBEJ = {"f_cut": 1500.0}  # fewer modes where the joint is only a test object [Hz]
DT = 5e-5                      # internal step of both FMUs (default) [s]
ERROR, FATAL = 3, 4            # fmi2Error, fmi2Fatal


@pytest.fixture(scope="module")
def unpacked(fmus_built, tmp_path_factory):
    """{kind: (path, model description, unzipped folder)} of the session's FMUs."""
    out = tmp_path_factory.mktemp("host")
    return {k: (p, read_model_description(str(p)), extract(str(p), str(out / k))) for k, p in fmus_built.items()}


class Host:
    """One instance in a plain fmpy host (logging on, messages collected, access by name)."""

    def __init__(self, fmu, name="host"):
        self.path, md, self.dir = fmu
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        self.log = []
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(
            lambda env, inst, status, cat, msg: self.log.append((status, msg.decode(errors="replace"))))
        self._cb.allocateMemory = defaultCallbacks.allocateMemory
        self._cb.freeMemory = defaultCallbacks.freeMemory
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self._cb, loggingOn=True)

    def get(self, names):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def set(self, **values):
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def enter(self, **params):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        setters = {float: self.fmu.setReal, int: self.fmu.setInteger, bool: self.fmu.setBoolean}
        for k, v in params.items():
            setters[type(v)]([self.vr[k]], [v])
        return self

    def errors(self):
        return [m for s, m in self.log if s >= ERROR]

    def slave(self):
        """This instance's Python slave object (found among the live objects: only for checks)."""
        model = self.fmu.modelIdentifier
        found = [o for o in gc.get_objects() if type(o).__name__ == model and getattr(o, "instance_name", None)
                 == self.fmu.instanceName]
        assert len(found) == 1, found
        return found[0]

    def free(self):
        self.fmu.freeInstance()


def _slave_module(fmu):
    """The slave module an FMU runs in this process (named in resources/slavemodule.txt)."""
    name = (Path(fmu[2]) / "resources" / "slavemodule.txt").read_text().strip()
    return sys.modules[name]


# ------------------------------------------------------------------------- 1. initialisation
@pytest.mark.parametrize("kind,params,inputs", [
    ("vehicle", {"x_LR": 5.5, "z_start": -0.8}, {}),
    ("mbej", {**FAST_MBEJ, "k1": 4e7}, {"x_RL": 3.0, "F_RL_3": 5e4}),
])
def test_outputs_read_in_initialization_mode_are_their_values_after_it(unpacked, kind, params, inputs):
    """All outputs read in Initialization Mode (after the parameters and inputs are set) equal,
    bit for bit, what they read after fmi2ExitInitializationMode; the physics built for that
    read is the one initialisation keeps (no second build: the joint's costs ~1 s)."""
    h = Host(unpacked[kind]).enter(**params)
    if inputs:
        h.set(**inputs)
    during = h.get(h.outputs)
    built = h.slave().physics
    h.fmu.exitInitializationMode()
    after = h.get(h.outputs)
    kept = h.slave().physics is built
    assert not h.errors(), h.errors()
    h.free()
    assert np.array_equal(during, after)
    assert built is not None and kept
    if kind == "vehicle":   # the values a host passes on during initialisation
        names = h.outputs
        assert during[names.index("x_RL")] == 5.5 and during[names.index("z_rear")] == pytest.approx(-0.8 - VehicleParams().l1 - VehicleParams().l2)
        assert during[names.index("F_RL")] == pytest.approx(56365.755, rel=1e-6)


def test_a_parameter_changed_after_an_initialization_mode_read_is_taken(unpacked):
    h = Host(unpacked["vehicle"]).enter(x_LR=5.5)
    assert h.get(["x_RL", "x_FL"])[0] == 5.5
    first = h.slave().physics
    h.fmu.setReal([h.vr["x_LR"]], [6.5])             # still Initialization Mode: allowed
    assert h.get(["x_RL"])[0] == 6.5                   # rebuilt for the new value
    assert h.slave().physics is not first
    h.fmu.exitInitializationMode()
    assert h.get(["x_RL"])[0] == 6.5
    h.free()


def test_the_static_tire_loads_are_calculated_parameters_known_in_initialization_mode(unpacked):
    """F_static_<W> (what a master needs for mu before the first step, without the vehicle's
    physics of its own) read in Initialization Mode are the loads of the masses set, unchanged by
    exitInitializationMode, and refused as a write."""
    from vehicle_fmu.model import static_tire_loads
    h = Host(unpacked["vehicle"]).enter(m_C=20000.0, l1=3.1)
    names = [f"F_static_{w}" for w in ("FL", "FR", "RL", "RR")]
    during = h.get(names)
    np.testing.assert_array_equal(during, static_tire_loads(VehicleParams(m_C=20000.0, l1=3.1)))
    h.fmu.exitInitializationMode()
    np.testing.assert_array_equal(h.get(names), during)
    with pytest.raises(FMICallException):
        h.set(F_static_FL=1.0)
    assert any("F_static_FL is a calculated parameter" in m for m in h.errors())
    np.testing.assert_array_equal(h.get(names), during)
    h.free()


def test_a_bad_parameter_read_in_initialization_mode_is_an_error(unpacked):
    h = Host(unpacked["mbej"]).enter(**FAST_MBEJ, k1=-5.0)
    with pytest.raises(FMICallException) as exc:
        h.get(["y_beam_RL_3"])
    assert exc.value.status == ERROR
    assert any("parameter k1 = -5.0 is out of range" in m for m in h.errors()), h.log
    h.free()


# ------------------------------------------------------------------------- 2. step sizes
def _rigid_vehicle_force_error(T):
    """Largest difference [N] of the tire forces between Zhai at dt and at dt / 2 (the physics
    called directly, rigid joint) at the multiples of 1e-4 s up to T: an estimate of the
    discretisation error of the forces at dt (Richardson: that error is ~4/3 of it)."""
    runs = []
    for dt in (DT, DT / 2):
        v = Vehicle(VehicleParams(), SurfaceParams(), RunParams(dt=dt))
        rows = []
        for _ in range(int(round(T / 1e-4))):
            v.advance(round(1e-4 / dt))
            rows.append(v.evaluate().F_tire.copy())
        runs.append(np.array(rows))
    return np.abs(runs[0] - runs[1]).max()


def _meeting_rows(odd, ref):
    """Row indices (i_odd, i_ref) where the two results have the same time (to 1e-12 s)."""
    i = np.searchsorted(ref["time"], odd["time"] - 1e-12)
    i = np.minimum(i, len(ref) - 1)
    hit = np.abs(ref["time"][i] - odd["time"]) < 1e-12
    return np.flatnonzero(hit), i[hit]


@pytest.mark.parametrize("stop,interval", [(0.1234567, 7.3e-5), (0.12, 1 / 30000)])
def test_simulate_fmu_with_odd_steps_gives_the_whole_grid_on_the_dt_solution(unpacked, stop, interval):
    """fmpy.simulate_fmu with an odd stop time or an output interval that is no multiple of dt
    (1.46 dt: one step of dt and one of 0.46 dt each time; dt / 1.5: every step shorter than dt)
    runs to the stop time on the whole grid.  Where its grid meets that of a run at 1e-4 s
    (2 dt), the vehicle's tire forces (vehicle alone: rigid joint; the front axle crosses the
    joint's surface) agree within 3x Zhai's own discretisation error of the forces at dt.
    Argument: both runs take steps of at most dt with a second-order method (tests/test_zhai.py);
    the error of the dt run is ~4/3 of its difference to a dt / 2 run, the odd run's is of the
    same kind and size (same method, no longer steps), so the two differ by at most ~8/3 of that
    difference (measured: 1.5x, 0.038 N against 0.025 N, peak swing ~10 kN)."""
    path = str(unpacked["vehicle"][0])
    forces = ["F_FL", "F_FR", "F_RL", "F_RR"]
    names = forces + ["z_front"]
    odd = simulate_fmu(path, stop_time=stop, output_interval=interval, output=names)
    n_rows = int(np.ceil(stop / interval - 1e-9)) + 1
    assert len(odd) == n_rows and odd["time"][-1] == pytest.approx(stop, abs=1e-15)
    np.testing.assert_allclose(odd["z_front"], -1.0 + RunParams().v * odd["time"], rtol=0, atol=1e-12)
    ref = simulate_fmu(path, stop_time=0.12, output_interval=1e-4, output=names)
    i_odd, i_ref = _meeting_rows(odd, ref)
    assert len(i_odd) >= 15                                 # every 7.3e-3 s, or every 1e-4 s
    err = _rigid_vehicle_force_error(0.12)
    diff = max(np.abs(odd[n][i_odd] - ref[n][i_ref]).max() for n in forces)
    assert np.abs(ref["F_FL"] - ref["F_FL"][0]).max() > 500.0   # the front tires felt the joint [N]
    assert 0 < diff <= 3 * err, (diff, err)


def test_simulate_fmu_odd_steps_of_the_joint_are_exact(unpacked):
    """The joint under a constant force (a step load from t = 0, held exactly by both runs) with
    an odd stop time and an output interval of 1.5 dt against a run at 2 dt, where the grids meet: the modal
    transition is exact for any length, so only round-off separates them (1e-11 of each output's
    largest value: ~300 steps, each rounding amplified by cond(V) ~ 1e2..1e3 at most; measured
    6e-15)."""
    path = str(unpacked["mbej"][0])
    names = ["y_beam_RL_3", "v_beam_RL_3", "y_mon_3", "F_H_5_3"]
    start = {**FAST_MBEJ, "F_RL_3": 5e4}
    odd = simulate_fmu(path, stop_time=0.0234567, output_interval=7.5e-5, output=names, start_values=start)
    assert len(odd) == int(np.ceil(0.0234567 / 7.5e-5)) + 1 and odd["time"][-1] == pytest.approx(0.0234567)
    ref = simulate_fmu(path, stop_time=0.0234, output_interval=1e-4, output=names, start_values=start)
    i_odd, i_ref = _meeting_rows(odd, ref)
    assert len(i_odd) >= 70                                 # every 3e-4 s
    for n in names:
        scale = np.abs(ref[n]).max()
        assert scale > 0, n
        assert np.abs(odd[n][i_odd] - ref[n][i_ref]).max() <= 1e-11 * scale, n


def test_the_clock_does_not_drift_over_many_odd_steps(unpacked):
    """10 000 steps of 1/30000 s with the host's time as t_n = n h (no running sum): every step is
    accepted, so the FMU's clock (whole steps of dt plus a compensated sum of the shorter ones)
    stays within the 1e-9 relative check of the host's."""
    h = Host(unpacked["vehicle"]).enter()
    h.fmu.exitInitializationMode()
    step = 1 / 30000
    for n in range(10_000):
        h.fmu.doStep(n * step, step)
    z = h.get(["z_front"])[0]
    assert not h.errors(), h.errors()[:3]
    h.free()
    assert z == pytest.approx(-1.0 + RunParams().v * 10_000 * step, abs=1e-9)


# ------------------------------------------------------------------------- 3. BLAS threads
def test_blas_runs_one_thread_inside_the_fmu_whatever_the_host_set(unpacked, monkeypatch):
    """A host running BLAS with 2 threads: inside each physics call of the joint FMU (build,
    step, feedthrough, lazy outputs) the BLAS libraries run 1 thread; after the call the host
    has its 2 back."""
    with threadpool_limits(limits=2, user_api="blas"):
        if any(i["num_threads"] < 2 for i in threadpool_info() if i["user_api"] == "blas"):
            pytest.skip("BLAS cannot run 2 threads here")
        mod = _slave_module(unpacked["mbej"])
        cls = mod.MbejJoint
        seen = {}
        for hook in ("_build", "_advance", "_refresh", "_lazy_sources"):
            original = getattr(cls, hook)

            def spy(self, *args, _original=original, _hook=hook):
                seen.setdefault(_hook, set()).update(
                    i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
                return _original(self, *args)
            monkeypatch.setattr(cls, hook, spy)
        h = Host(unpacked["mbej"]).enter(**FAST_MBEJ)
        h.fmu.exitInitializationMode()
        h.set(F_RL_3=5e4)
        h.fmu.doStep(0.0, 2e-4)
        h.set(x_RL=3.0)
        h.get(["y_beam_RL_3", "F_H_5_3"])
        h.free()
        after = {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
    assert set(seen) == {"_build", "_advance", "_refresh", "_lazy_sources"}, seen
    assert all(v == {1} for v in seen.values()), seen
    assert after == {2}


# ------------------------------------------------------------------------- 4. wrong writes
@pytest.mark.parametrize("kind,name,setter,value", [
    ("vehicle", "m_C", "setReal", 1.0), ("vehicle", "belt", "setBoolean", False),
    ("mbej", "n_xb", "setInteger", 3), ("mbej", "k1", "setReal", 1e9),
])
def test_a_fixed_parameter_set_after_initialisation_is_an_error_and_keeps_its_value(unpacked, kind, name, setter,
                                                                                    value):
    h = Host(unpacked[kind]).enter(**({} if kind == "vehicle" else FAST_MBEJ))
    h.fmu.exitInitializationMode()
    get = {"setReal": h.fmu.getReal, "setInteger": h.fmu.getInteger, "setBoolean": h.fmu.getBoolean}[setter]
    before = get([h.vr[name]])
    with pytest.raises(FMICallException) as exc:
        getattr(h.fmu, setter)([h.vr[name]], [value])
    assert exc.value.status == ERROR
    assert get([h.vr[name]]) == before
    assert any(re.search(rf"parameter {name} is fixed: it cannot be set after initialisation", m)
               for m in h.errors()), h.log
    # an output cannot be set at all; the instance goes on (its values and physics unchanged)
    out = h.outputs[0]
    old = h.get([out])
    with pytest.raises(FMICallException) as exc:
        h.set(**{out: 123.0})
    assert exc.value.status == ERROR and np.array_equal(h.get([out]), old)
    h.fmu.doStep(0.0, 1e-4)
    h.free()


def test_the_refused_write_leaves_the_physics_as_it_was(unpacked):
    """A vehicle that was refused a new mass steps exactly like one that never was asked."""
    rows = []
    for attempt in (False, True):
        h = Host(unpacked["vehicle"], f"v{attempt}").enter()
        h.fmu.exitInitializationMode()
        if attempt:
            with pytest.raises(FMICallException):
                h.fmu.setReal([h.vr["m_C"]], [1000.0])
        for n in range(800):
            h.fmu.doStep(n * 1e-4, 1e-4)
        rows.append(h.get(h.outputs))
        h.free()
    assert np.array_equal(rows[0], rows[1])


# ------------------------------------------------------------------------- 5. states
def _mark_ran():
    """Called by the pickle below if something unpickles it."""
    _mark_ran.ran = True


_mark_ran.ran = False


class _Payload:
    def __reduce__(self):
        return _mark_ran, ()


def _state_blob(h, steps=50):
    h.fmu.exitInitializationMode()
    for n in range(steps):
        h.fmu.doStep(n * 1e-4, 1e-4)
    s = h.fmu.getFMUstate()
    blob = bytes(h.fmu.serializeFMUstate(s))
    h.fmu.freeFMUstate(s)
    return blob


def _with_header_field(blob, field, new):
    """The blob with its model (field 0) or build (field 1) replaced and the checksum recomputed:
    what another model or build would have written."""
    pos = 10
    for k in range(2):
        n = blob[pos]
        if k == field:
            body = blob[:pos] + struct.pack("<B", len(new)) + new + blob[pos + 1 + n:-32]
            return body + hashlib.sha256(body).digest()
        pos += 1 + n
    raise AssertionError


def test_a_serialised_state_is_no_pickle_and_reads_back(unpacked):
    h = Host(unpacked["vehicle"]).enter()
    blob = _state_blob(h)
    assert blob.startswith(b"MBEJSTAT")
    with pytest.raises(ValueError):           # not a pickle: pickletools finds no valid opcodes
        list(pickletools.genops(blob))
    st = h.fmu.deSerializeFMUstate(blob)      # and it is a state
    h.fmu.setFMUstate(st)
    h.fmu.freeFMUstate(st)
    h.fmu.doStep(50 * 1e-4, 1e-4)
    assert not h.errors(), h.errors()
    h.free()


def test_a_pickle_given_as_a_state_is_refused_without_running_it(unpacked):
    h = Host(unpacked["vehicle"]).enter()
    h.fmu.exitInitializationMode()
    evil = pickle.dumps(_Payload())
    with pytest.raises(FMICallException) as exc:
        h.fmu.deSerializeFMUstate(evil)
    assert exc.value.status == ERROR
    assert not _mark_ran.ran                  # nothing in the bytes was executed
    assert any("fmi2DeSerializeFMUstate refused the state: the bytes are not an FMU state" in m
               for m in h.errors()), h.log
    h.fmu.doStep(0.0, 1e-4)                   # the instance is unaffected
    h.free()


@pytest.mark.parametrize("change,message", [
    ("tamper", "SHA-256 checksum does not match"),
    ("truncate", "SHA-256 checksum does not match"),
    ("build", "saved by MbejVehicle build '0badc0de', this is build"),
    ("model", "saved by model 'MbejJoint', this is 'MbejVehicle'"),
], ids=["tampered", "truncated", "other-build", "other-model"])
def test_a_changed_or_foreign_state_is_refused_with_the_reason(unpacked, change, message):
    h = Host(unpacked["vehicle"]).enter()
    blob = _state_blob(h)
    bad = {"tamper": lambda b: b[:200] + bytes([b[200] ^ 1]) + b[201:],
           "truncate": lambda b: b[:-40],
           "build": lambda b: _with_header_field(b, 1, b"0badc0de"),
           "model": lambda b: _with_header_field(b, 0, b"MbejJoint")}[change](blob)
    with pytest.raises(FMICallException) as exc:
        h.fmu.deSerializeFMUstate(bad)
    assert exc.value.status == ERROR
    assert any(message in m for m in h.errors()), h.log
    st = h.fmu.deSerializeFMUstate(blob)      # the genuine one still restores
    h.fmu.setFMUstate(st)
    h.fmu.freeFMUstate(st)
    h.free()
