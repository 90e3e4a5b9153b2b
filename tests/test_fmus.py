"""The two FMUs (vehicle, MBEJ) as FMI 2.0 co-simulation units, run in fmpy.

The FMUs are the session's (``fmus_built``: built once per test run).
Tolerances: an FMU runs the same numpy code as the physics called directly, in the same
order, so results agree to round-off; 1e-12 relative to each output's largest magnitude
leaves room for nothing but reordering.  After an fmi2Error/fmi2Fatal only freeInstance
is called (FMI_NOTES: anything else can crash the host).
"""
from __future__ import annotations

import gc
import re
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2CallbackFunctions,  # noqa: E402
                       fmi2CallbackLoggerTYPE)
from fmpy.validation import validate_fmu  # noqa: E402

from fmu_build import build_fmus, source_hash, SPECS  # noqa: E402
from fmu_build.model_description import SYSTEM_STEP, default_experiment, extract_section, readme_section  # noqa: E402
from cosim_common.fmi_table import UNITS  # noqa: E402
from mbej_fmu import interface as mbej_if  # noqa: E402
from mbej_fmu.model import MBEJModel, modal_stepper  # noqa: E402
from mbej_fmu.params import MBEJParams  # noqa: E402
from vehicle_fmu import interface as veh_if  # noqa: E402
from vehicle_fmu.model import Vehicle  # noqa: E402
from vehicle_fmu.params import RunParams, SurfaceParams, VehicleParams  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
H = 1e-4          # communication step [s] (2 internal steps of 5e-5 s)
RTOL = 1e-12      # FMU vs physics called directly, relative to each output's max |value|
FAST_MBEJ = {"f_cut": 1500.0}  # fewer modes where the MBEJ is only a test object [Hz]


@pytest.fixture(scope="session")
def fmus(fmus_built, tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus_x")
    return {k: {"path": p, "md": read_model_description(str(p)),
                "dir": extract(str(p), str(out / f"{k}_x"))} for k, p in fmus_built.items()}


class Instance:
    """One fmpy FMU2Slave instance with a log collector and name-based access."""

    def __init__(self, fmu, name="inst"):
        md = fmu["md"]
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.log = []

        def logger(env, instance, status, category, message):
            self.log.append((status, message.decode(errors="replace")))

        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(logger)
        self._cb.allocateMemory = defaultCallbacks.allocateMemory
        self._cb.freeMemory = defaultCallbacks.freeMemory
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmu["dir"],
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._cb, loggingOn=True)

    def init(self, **params):
        f = self.fmu
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        for k, v in params.items():
            ref = [self.vr[k]]
            {"Real": f.setReal, "Integer": f.setInteger, "Boolean": f.setBoolean}[self.types[k]](ref, [v])
        f.exitInitializationMode()
        return self

    def refs(self, names):
        return [self.vr[n] for n in names]

    def messages(self):
        return " | ".join(m for _, m in self.log)

    def free(self):
        self.fmu.freeInstance()


def _vehicle_sources(v):
    v.evaluate()
    return {"F_beam": v.F_beam, "F_tire": v.F_tire, "z_front": v.z_front, "z_rear": v.z_rear,
            "x_wheels": v.x_wheels, "y_C": v.y_C, "theta_C": v.theta_C, "phi_C": v.phi_C,
            "y_w": v.y_w, "acc_w": v.acc_w, "a_patch": v.a_patch, "f_b": v.f_b}


def _mbej_sources(s):
    F_H, F_0 = s.bearing_forces()
    pad_H = np.zeros((mbej_if.N_XB_OUT, 5))
    pad_0 = np.zeros((mbej_if.N_XB_OUT, 2))
    pad_H[:len(F_H)], pad_0[:len(F_0)] = F_H, F_0
    pad_M, pad_s = np.zeros((mbej_if.N_XB_OUT, 5)), np.zeros((mbej_if.N_XB_OUT, 5))
    pad_M[:len(F_H)], pad_s[:len(F_H)] = s.weld_moments(), s.weld_stresses()
    return {"y": s.y, "ydot": s.ydot, "y_mon": s.y_monitor, "F_H": pad_H, "F_box": pad_0,
            "M": pad_M, "sigma": pad_s}


def _moving_load(n):
    """A prescribed moving load (4, 5) [N] at step n: each axle's wheels cross CB 1..5."""
    F = np.zeros((4, 5))
    z = -0.1 + 16.67 * n * H                  # a front-axle position [m]
    tops = np.array([(i * 0.06 + (i - 1) * 0.08, i * 0.14) for i in range(1, 6)])
    for w, zw in enumerate((z, z, z - 0.3, z - 0.3)):
        on = (zw > tops[:, 0] - 0.1) & (zw < tops[:, 1] + 0.1)
        F[w, on] = (3e4 if w < 2 else 5.6e4) * (1 + 0.2 * np.sin(40 * n * H + w))
    return F


def _beam_signal(n):
    """Small prescribed beam motion (y (4, 5) [m], v (4, 5) [m/s]) at step n."""
    t = n * H
    k = np.arange(20).reshape(4, 5)
    return 1e-3 * np.sin(60 * t + k), 60e-3 * np.cos(60 * t + k)


# --------------------------------------------------------------------------- description
def test_fmus_validate(fmus):
    for k, f in fmus.items():
        assert validate_fmu(str(f["path"])) == [], k


@pytest.mark.parametrize("name,iface", [("vehicle", veh_if.INTERFACE), ("mbej", mbej_if.INTERFACE)])
def test_model_description_units_descriptions_structure(fmus, name, iface):
    md = fmus[name]["md"]
    assert md.generationTool.startswith("PythonFMU 0.7") and "mbej-cosim" in md.generationTool
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    units = {u.name for u in md.unitDefinitions}
    assert units <= set(UNITS)
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real":
            assert v.unit in units, v.name
    # the table itself: every Real has a unit, every variable a description
    for r in iface.rows:
        assert r.description and (r.type != "Real" or r.unit in UNITS), r.name
    names = {v.name: v for v in md.modelVariables}
    assert set(names) == set(iface.by_name)
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    for r in iface.outputs:
        assert deps[r.name] == sorted(r.depends_on), r.name
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == default_experiment(iface)
    assert float(de.stepSize) == SYSTEM_STEP  # the coupled system's step (what an exported SSD says)


def test_declared_dependencies():
    # vehicle: contact quantities of wheel W feed through from W's beam inputs only
    deps = {r.name: set(r.depends_on) for r in veh_if.INTERFACE.outputs}
    beam_FL = {f"{q}_FL_{i}" for q in ("y_beam", "v_beam") for i in range(1, 6)}
    for name in ("F_FL_3", "F_FL", "acc_w_FL", "a_FL", "f_b_FL"):
        assert deps[name] == beam_FL
    for name in ("y_C", "theta_C", "phi_C", "z_front", "x_FL", "y_w_FL"):
        assert deps[name] == set()
    # MBEJ: nothing feeds through from the forces; y/v_beam are read at the wheel path
    deps = {r.name: set(r.depends_on) for r in mbej_if.INTERFACE.outputs}
    assert deps["y_beam_RL_2"] == {"x_RL"} and deps["F_H_3_2"] == set() == deps["y_mon_1"]


def test_parameters_follow_the_dataclasses():
    for iface, classes in ((veh_if.INTERFACE, (VehicleParams, SurfaceParams, RunParams)),
                           (mbej_if.INTERFACE, (MBEJParams,))):
        for cls in classes:
            assert iface.parameters_of(cls, {r.name: r.start for r in iface.params}) == cls()
    assert [r.type for r in veh_if.INTERFACE.params if r.name in ("belt", "patch_variable")] == ["Boolean"] * 2
    assert {r.name: r.type for r in mbej_if.INTERFACE.params}["n_xb"] == "Integer"


def test_default_experiment_and_wheel_paths_are_consistent():
    vp, sp, rp = VehicleParams(), SurfaceParams(), RunParams()
    stop = (-rp.z_start + sp.W + 3.0 + vp.l1 + vp.l2) / rp.v
    assert veh_if.STOP_TIME == mbej_if.STOP_TIME and abs(veh_if.STOP_TIME - stop) < 1e-4
    v = Vehicle(vp, sp, rp)
    np.testing.assert_allclose(v.x_wheels, [mbej_if.X_WHEELS_START[w] for w in mbej_if.WHEELS],
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("pkg,iface", [("vehicle_fmu", veh_if.INTERFACE), ("mbej_fmu", mbej_if.INTERFACE)])
def test_readme_interface_section_is_generated(pkg, iface):
    readme = ROOT / pkg / "README.md"
    assert readme.exists(), f"{readme} missing: run python -m fmu_build --readme"
    assert extract_section(readme.read_text()) == readme_section(iface), \
        f"{readme}: '## FMI interface' is out of date: run python -m fmu_build --readme"


def test_staleness_does_not_depend_on_how_the_python_is_spelled(monkeypatch, tmp_path):
    """venv/bin/python and venv/bin/python3 (a console script's) are one interpreter: the FMUs'
    source hash is the same for both, so pytest and mbej-cosim do not rebuild each other's
    fmus/ (issue 17).  Another installation (another prefix) is another build input."""
    import sys
    spec = [s for s in SPECS if s.name == "vehicle"][0]
    hashes = set()
    for name in ("python", "python3", f"python{sys.version_info[0]}.{sys.version_info[1]}"):
        monkeypatch.setattr(sys, "executable", str(Path(sys.prefix) / "bin" / name))
        hashes.add(source_hash(spec))
    assert len(hashes) == 1
    monkeypatch.setattr(sys, "prefix", str(tmp_path))  # another installation (no python there: its executable)
    monkeypatch.setattr(sys, "executable", str(tmp_path / "bin" / "python3"))
    assert source_hash(spec) not in hashes


def test_rebuild_only_when_sources_change(tmp_path):
    path = build_fmus(tmp_path, only=("mbej",))["mbej"]
    stamp = Path(str(path) + ".sha256").read_text()
    assert source_hash([s for s in SPECS if s.name == "mbej"][0]) in stamp
    mtime = path.stat().st_mtime_ns
    assert build_fmus(tmp_path, only=("mbej",))["mbej"].stat().st_mtime_ns == mtime  # reused
    assert build_fmus(tmp_path, force=True, only=("mbej",))["mbej"].stat().st_mtime_ns != mtime


# --------------------------------------------------------------------------- each FMU alone
def test_vehicle_fmu_matches_physics_over_the_crossing(fmus):
    """Rigid joint (beam inputs 0) for the whole default crossing."""
    iface = veh_if.INTERFACE
    inst = Instance(fmus["vehicle"]).init()
    f = inst.fmu
    ins, outs = inst.refs(r.name for r in iface.inputs), inst.refs(r.name for r in iface.outputs)
    veh = Vehicle(VehicleParams(), SurfaceParams(), RunParams())
    veh.reset()
    n_steps = round(veh_if.STOP_TIME / H)
    got, ref = np.empty((n_steps, len(outs))), np.empty((n_steps, len(outs)))
    zero = np.zeros((4, 5))
    for n in range(n_steps):
        f.setReal(ins, [0.0] * len(ins))
        f.doStep(n * H, H)
        got[n] = f.getReal(outs)
        veh.set_beam(zero, zero)
        veh.advance(2)
        ref[n] = iface.gather_outputs(_vehicle_sources(veh))
    inst.free()
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
    assert np.max(np.abs(got - ref) / scale) <= RTOL
    assert ref[:, [iface.outputs.index(iface.by_name["F_RL_3"])]].max() > 1e4  # CBs were loaded


def test_vehicle_contact_forces_feed_through(fmus):
    iface = veh_if.INTERFACE
    inst = Instance(fmus["vehicle"]).init()
    f = inst.fmu
    ins, outs = inst.refs(r.name for r in iface.inputs), inst.refs(r.name for r in iface.outputs)
    veh = Vehicle(VehicleParams(), SurfaceParams(), RunParams())
    veh.reset()
    n0 = round((1.0 + 0.3) / RunParams().v / H)   # front axle near CB 3
    for n in range(n0):
        y, v = _beam_signal(n)
        f.setReal(ins, list(np.concatenate([y.ravel(), v.ravel()])))
        f.doStep(n * H, H)
        veh.set_beam(y, v)
        veh.advance(2)
        _vehicle_sources(veh)  # the FMU evaluates its outputs after each step; the belt
        # root solve starts from the last evaluation, so keep the same call sequence
    before = np.array(f.getReal(outs))
    y, v = _beam_signal(n0)
    y[0] -= 2e-3                                # push the FL beams down by 2 mm
    f.setReal(ins, list(np.concatenate([y.ravel(), v.ravel()])))
    after = np.array(f.getReal(outs))           # same instant, new inputs
    veh.set_beam(y, v)
    ref = iface.gather_outputs(_vehicle_sources(veh))
    inst.free()
    np.testing.assert_allclose(after, ref, rtol=RTOL, atol=0)
    names = [r.name for r in iface.outputs]
    changed = {names[k] for k in np.flatnonzero(after != before)}
    assert "F_FL" in changed and changed & {f"F_FL_{i}" for i in range(1, 6)}
    declared = {r.name for r in iface.outputs if r.depends_on}
    assert changed <= declared                  # nothing changed that was declared independent


@threadpool_limits.wrap(limits=1)  # the FMU runs its BLAS on one thread (cosim_common/blas_threads.py):
def test_mbej_fmu_matches_physics_under_a_moving_load(fmus):  # so does the reference (else 2e-9)
    iface = mbej_if.INTERFACE
    inst = Instance(fmus["mbej"]).init(**FAST_MBEJ)
    f = inst.fmu
    ins, outs = inst.refs(r.name for r in iface.inputs[:20]), inst.refs(r.name for r in iface.outputs)
    st = modal_stepper(MBEJModel(MBEJParams(**FAST_MBEJ)), 5e-5,
                      [mbej_if.X_WHEELS_START[w] for w in mbej_if.WHEELS], 6.0)
    st.reset()
    n_steps = 600
    got, ref = np.empty((n_steps, len(outs))), np.empty((n_steps, len(outs)))
    for n in range(n_steps):
        F = _moving_load(n)
        f.setReal(ins, list(F.ravel()))
        f.doStep(n * H, H)
        got[n] = f.getReal(outs)
        st.step_n(F, 2)
        ref[n] = iface.gather_outputs(_mbej_sources(st))
    inst.free()
    scale = np.abs(ref).max(axis=0)
    live = scale > 0                            # bearing outputs of XBs beyond n_xb are 0
    assert np.max(np.abs(got - ref)[:, live] / scale[live]) <= RTOL
    assert np.all(got[:, ~live] == 0)
    assert ref[:, iface.outputs.index(iface.by_name["y_beam_RL_3"])].min() < -1e-4


def test_mbej_beam_outputs_follow_a_new_wheel_path_at_once(fmus):
    """y/v_beam are read at x_<W> (declared dependency), the forces do not feed through."""
    inst = Instance(fmus["mbej"]).init(**FAST_MBEJ)
    _drive(inst, "mbej", 0, 100)
    names = [f"y_beam_RL_{i}" for i in range(1, 6)] + ["y_mon_3", "F_H_5_3"]
    before = np.array(inst.fmu.getReal(inst.refs(names)))
    inst.fmu.setReal(inst.refs([f"F_RL_{i}" for i in range(1, 6)]), [1e5] * 5)
    assert np.array_equal(np.array(inst.fmu.getReal(inst.refs(names))), before)
    inst.fmu.setReal([inst.vr["x_RL"]], [3.0])
    after = np.array(inst.fmu.getReal(inst.refs(names)))
    inst.free()
    assert np.all(after[:5] != before[:5]) and np.array_equal(after[5:], before[5:])


# --------------------------------------------------------------------------- state
def _drive(inst, kind, n_from, n_to):
    f = inst.fmu
    iface = veh_if.INTERFACE if kind == "vehicle" else mbej_if.INTERFACE
    outs = inst.refs(r.name for r in iface.outputs)
    if kind == "vehicle":
        ins = inst.refs(r.name for r in iface.inputs)
    else:
        ins = inst.refs(r.name for r in iface.inputs[:20])
    rows = []
    for n in range(n_from, n_to):
        if kind == "vehicle":
            y, v = _beam_signal(n)
            f.setReal(ins, list(np.concatenate([y.ravel(), v.ravel()]) * 0.5))
        else:
            f.setReal(ins, list(_moving_load(n).ravel()))
        f.doStep(n * H, H)
        rows.append(f.getReal(outs))
    return np.array(rows)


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
