"""The two FMUs (vehicle, MBEJ) as FMI 2.0 co-simulation units, run in fmpy.

The FMUs are the session's (``fmus_built``: built once per test run).
Tolerances: an FMU runs the same numpy code as the physics called directly, in the same
order, so results agree to round-off; 1e-12 relative to each output's largest magnitude
leaves room for nothing but reordering.  After an fmi2Error/fmi2Fatal only freeInstance
is called (FMI_NOTES: anything else can crash the host).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

fmpy = pytest.importorskip("fmpy")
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


from fmus_helpers import (_drive, Instance, _beam_signal, _mbej_sources, _moving_load, _vehicle_sources,
                          fmus)  # noqa: F401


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


