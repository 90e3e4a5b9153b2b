"""The native vehicle FMUs (issue 19): the C model behind the generic FMI layer, FMI 2.0 and 3.0.

They replace the pythonfmu vehicle one for one: the same interface (checked against the pythonfmu
FMU's model description), the same numbers in our master (the basic short crossing; μ, IM and the
peaks to 1e-12 relative, the issue's bound: both FMUs run the same C model through the same call
sequence, so they agree to the bit, and 1e-12 leaves room only for the summation order of a
compiler), the same behaviour at the FMI boundary where pythonfmu could do it, and errors where it
could not.  FMUs: the session's ``native_fmus`` (built once, kept in pytest's cache) and
``fmus_built`` (the pythonfmu pair).  Each error case names the status FMI prescribes and the
message the FMU logs.
"""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from vehicle_fmu.interface import INTERFACE
from vehicle_fmu.params import RunParams

from native_fmu_helpers import (BEAM_IN, DISCARD, DT, ERROR, GOLDEN, OK, OUTPUTS, RTOL, WHEELS, Inst, _status,  # noqa: F401
                                unpacked)


# --------------------------------------------------------------------------- the interface
def _variables(md):
    return {v.name: v for v in md.modelVariables}


def test_model_descriptions_declare_the_pythonfmu_vehicles_interface(native_fmus, fmus_built):
    """Every variable of the pythonfmu vehicle, in both native FMUs, with its value reference, type,
    causality, variability, initial, unit, description and start value, and every output with the
    same direct dependencies; nothing else but FMI 3.0's independent variable ``time``.  Start values:
    equal to 1e-15 relative, since pythonfmu writes 16 significant digits (v = 16.66666666666667 for
    60/3.6 = 16.666666666666668, the value it runs with) and the native FMUs write the exact double."""
    ref = read_model_description(str(fmus_built["vehicle"]))
    rv = _variables(ref)
    for key in ("fmi2", "fmi3"):
        md = read_model_description(str(native_fmus[key]))
        nv = _variables(md)
        extra = set(nv) - set(rv)
        assert extra == (set() if key == "fmi2" else {"time"}), extra
        inexact = []
        for name, r in rv.items():
            n = nv[name]
            assert n.valueReference == r.valueReference, name
            assert (n.causality, n.variability, n.initial, n.unit, n.description) == \
                (r.causality, r.variability, r.initial, r.unit, r.description), name
            assert n.type == ({"Real": "Float64", "Integer": "Int32"}.get(r.type, r.type) if key == "fmi3" else r.type), name
            if r.start is None or n.start is None:
                assert r.start is None and n.start is None, name
            elif r.type == "Boolean":
                assert str(n.start).lower() == str(r.start).lower(), name
            else:
                a, b = float(n.start), float(r.start)
                assert a == pytest.approx(b, rel=1e-15, abs=0), name
                if a != b:
                    inexact.append(f"{name}: {b!r} -> {a!r}")
        deps = {u.variable.name: sorted(d.name for d in (u.dependencies or [])) for u in md.outputs}
        assert deps == {u.variable.name: sorted(d.name for d in (u.dependencies or [])) for u in ref.outputs}
        assert {u.variable.name for u in md.initialUnknowns} == {u.variable.name for u in ref.initialUnknowns}
        assert md.defaultExperiment.stopTime == ref.defaultExperiment.stopTime
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        assert md.coSimulation.canHandleVariableCommunicationStepSize
        if key == "fmi3":
            assert nv["time"].causality == "independent" and nv["time"].valueReference == len(INTERFACE.rows)
            assert md.coSimulation.hasEventMode is False and md.coSimulation.mightReturnEarlyFromDoStep is False
        print(f"\n{key}: {len(rv)} variables as pythonfmu's; start values written exactly where pythonfmu rounds: "
              f"{inexact}")
    assert any("16.66666666666667" in s for s in inexact)  # the comparison saw the one it must


@pytest.mark.parametrize("member", ["/tmp/mbej-evil.txt", "resources/../../evil.txt"])
@pytest.mark.parametrize("key", ["fmi2", "fmi3"])
def test_an_archive_with_a_member_outside_its_folder_is_refused_in_both_versions(native_fmus, key, member, tmp_path):
    """The archive checks are one function for FMI 2.0 and 3.0 (the 3.0 reader had none of them):
    `master.inputs.files.check_members`, an InterfaceError (exit 2) naming the member."""
    from master.coupling.simulator import InterfaceError
    from master.coupling.fmus import check_fmu
    from master.coupling.contract import expected_variables

    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(native_fmus[key]) as src, zipfile.ZipFile(bad, "w") as out:
        for info in src.infolist():
            out.writestr(info, src.read(info))
        out.writestr(member, "x")
    with pytest.raises(InterfaceError, match=r"archive member .* (an absolute path|a parent-folder component).*"
                                             r"refused \(an unpacker could write outside its folder"):
        check_fmu(bad, "vehicle", expected_variables("vehicle"))


def test_both_validate_in_fmpy(native_fmus):
    for key in ("fmi2", "fmi3"):
        assert validate_fmu(str(native_fmus[key])) == [], key
    assert read_model_description(str(native_fmus["fmi3"])).fmiVersion == "3.0"


def _broken_copy(src, dest):
    """A copy with one illegal variable (a continuous calculated parameter)."""
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dest, "w") as o:
        for item in z.infolist():
            data = z.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'causality="calculatedParameter" variability="fixed"',
                                    b'causality="calculatedParameter" variability="continuous"', 1)
            o.writestr(item, data)
    return dest


@pytest.mark.slow  # a tool in a subprocess
@pytest.mark.parametrize("key", ["fmi2", "fmi3"])
def test_fmu_manipulation_toolbox_finds_no_error(native_fmus, key, tmp_path):
    fmutool = shutil.which("fmutool") or str(Path(sys.executable).with_name("fmutool"))
    if not Path(fmutool).exists():
        pytest.skip("fmu-manipulation-toolbox is not installed (the test extra)")
    run = subprocess.run([fmutool, "-input", str(native_fmus[key]), "-check"], capture_output=True, text=True,
                         timeout=900)
    text = run.stdout + run.stderr
    version = "2" if key == "fmi2" else "3"
    assert run.returncode == 0 and f"No semantic error against the FMI-{version} standard" in text, text
    bad = subprocess.run([fmutool, "-input", str(_broken_copy(native_fmus[key], tmp_path / "bad.fmu")), "-check"],
                         capture_output=True, text=True, timeout=900)
    assert bad.returncode != 0 and "cannot be combined" in bad.stdout + bad.stderr  # the check can fail


# --------------------------------------------------------------------------- in our master
@pytest.fixture(scope="module")
def crossings(native_fmus, fmus_built):
    """The short crossing (tests/data/golden_0dec72c/short.toml: d_out 0.6 m, reference at 30 km/h) in
    our master's default co-simulation, with the joint FMU and each vehicle FMU: the pythonfmu one,
    the native FMI 2.0 one and the native FMI 3.0 one (the engine opens each through
    master.coupling.fmus.open_simulator: FMUSimulator for 2.0, FMU3Simulator for 3.0)."""
    from master.engines.cosim import CoSimulation, CosimOptions
    from master.run.job import run_crossing
    from master.inputs.scenario import ScenarioInput
    from master.evaluation.summary import crossing_summary

    sc = ScenarioInput.from_file(GOLDEN / "short.toml").build()
    out = {}
    for key, path in (("pythonfmu", fmus_built["vehicle"]), ("fmi2", native_fmus["fmi2"]),
                      ("fmi3", native_fmus["fmi3"])):
        c = run_crossing(sc, CoSimulation(CosimOptions(), {"vehicle": path, "mbej": fmus_built["mbej"]}))
        assert c.error is None, (key, c.error)
        out[key] = crossing_summary(c)
    return out


def _flat(d, prefix=""):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _flat(v, f"{prefix}.{k}")
    elif isinstance(d, list):
        for k, v in enumerate(d):
            yield from _flat(v, f"{prefix}[{k}]")
    else:
        yield prefix, d


@pytest.mark.parametrize("key", ["fmi2", "fmi3"])
def test_native_vehicle_gives_the_pythonfmu_vehicles_crossing(crossings, key):
    ref, got = crossings["pythonfmu"], crossings[key]
    worst = 0.0
    for part in ("mu", "IM", "peak_tire_force", "peak_beam_deflection", "static_beam_deflection", "static_tire_force"):
        for (pa, a), (pb, b) in zip(_flat(ref[part], part), _flat(got[part], part)):
            assert pa == pb
            assert b == pytest.approx(a, rel=RTOL, abs=0), (pa, a, b)
            worst = max(worst, abs(b - a) / max(abs(a), 1e-300))
    assert got["steps"] == ref["steps"] and got["mode"] == ref["mode"]
    assert ref["mu"]["RL"] > 0.01  # a crossing that loads the tires
    print(f"\nnative {key} vs pythonfmu vehicle in the master, short crossing: worst relative difference {worst:.1e}")


def test_fmi3_alone_in_fmpy_equals_fmi2(native_fmus):
    """fmpy.simulate_fmu of each native FMU alone (inputs at their start values: a rigid joint) over
    the default experiment: every output equal to the bit (the same binary code, the same calls)."""
    kw = dict(stop_time=INTERFACE.default_experiment[1], output_interval=1e-4, output=OUTPUTS)
    a = simulate_fmu(str(native_fmus["fmi2"]), **kw)
    b = simulate_fmu(str(native_fmus["fmi3"]), **kw)
    assert len(a) == len(b) == round(kw["stop_time"] / 1e-4) + 1
    for name in OUTPUTS:
        np.testing.assert_array_equal(b[name], a[name], err_msg=name)
    assert a["F_RL"].max() > 1.1 * a["F_RL"][0]  # the rigid joint shows


# --------------------------------------------------------------------------- behaviour
def _beam(k, h):
    """Beam inputs (4 x 5 displacements, then velocities) at communication point k."""
    t = k * h
    y = -1e-3 * (1 + np.sin(60 * t + np.arange(20)))
    v = -60e-3 * np.cos(60 * t + np.arange(20))
    return np.concatenate([y, v])


def _drive(inst, n, h, z_start=-0.2, t0=0.0, k0=0):
    rows = []
    for k in range(k0, k0 + n):
        inst.set_many(BEAM_IN, _beam(k, h))
        rows.append(inst.get(OUTPUTS))
        inst.step(t0 + (k - k0) * h, h)
    rows.append(inst.get(OUTPUTS))
    return np.array(rows)


@pytest.mark.parametrize("h", [2 * DT, 1.37 * DT])
def test_steps_of_any_length_with_feedthrough_equal_pythonfmu(native_fmus, unpacked, fmus_built, tmp_path, h):
    """400 communication steps over the joint with moving beam inputs (set before each step, read back
    through the feedthrough first), of 2 dt and of 1.37 dt (a step of dt and a shorter one: Zhai with
    the step ratio, the compensated clock): the native FMUs' outputs are the pythonfmu vehicle's
    (1e-12 of each output's largest magnitude; measured equal)."""
    py = Inst(fmus_built["vehicle"], extract(str(fmus_built["vehicle"]), str(tmp_path / "py"))).init(z_start=-0.2)
    ref = _drive(py, 400, h)
    py.free()
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
    for key in ("fmi2", "fmi3"):
        inst = Inst(native_fmus[key], unpacked[key]).init(z_start=-0.2)
        got = _drive(inst, 400, h)
        assert not inst.errors(), inst.errors()
        inst.free()
        worst = float(np.max(np.abs(got - ref) / scale))
        assert worst <= RTOL, (key, worst)
    assert np.ptp(ref[:, OUTPUTS.index("F_FL_1")]) > 1e3  # the front tires crossed CB 1


def test_no_clock_drift_over_many_steps_shorter_than_dt(native_fmus, unpacked):
    """60000 communication steps of 0.37 dt (each one step shorter than dt), from t = k h: every step is
    accepted (the FMU's own time matches the master's grid to 1e-9 relative) and the FMU's time at
    the end is k h to within 2 ulp (its clock: an integer count of dt plus a compensated sum), where a
    plain running sum of the steps has drifted by several hundred ulp."""
    from fmpy.fmi2 import fmi2LastSuccessfulTime
    h = 0.37 * DT
    n = 60000
    inst = Inst(native_fmus["fmi2"], unpacked["fmi2"]).init(v=0.0)   # parked: any time is in the run
    do_step, comp = inst.fmu._functions["fmi2DoStep"], inst.fmu.component
    plain = 0.0
    for k in range(n):
        assert do_step(comp, k * h, h, 1) == OK, (k, inst.errors())
        plain += h
    t = inst.fmu.getRealStatus(fmi2LastSuccessfulTime)
    inst.free()
    ulp = math.ulp(n * h)
    assert abs(t - n * h) <= 2 * ulp, (t, n * h)
    assert abs(plain - n * h) > 100 * ulp   # the criterion can fail: what a running sum gives
    print(f"\n{n} steps of 0.37 dt: FMU time {abs(t - n * h) / ulp:.0f} ulp from n h, a running sum "
          f"{abs(plain - n * h) / ulp:.0f} ulp")


def test_outputs_in_initialization_mode_are_those_after_it(native_fmus, unpacked):
    for key in ("fmi2", "fmi3"):
        inst = Inst(native_fmus[key], unpacked[key])
        if inst.v3:
            inst.fmu.enterInitializationMode(startTime=0.0)
        else:
            inst.fmu.setupExperiment(startTime=0.0)
            inst.fmu.enterInitializationMode()
        inst.set(z_start=-0.8, m_C=14000.0)
        names = OUTPUTS + [f"F_static_{w}" for w in WHEELS]
        during = inst.get(names)
        inst.fmu.exitInitializationMode()
        after = inst.get(names)
        assert not inst.errors(), inst.errors()
        inst.free()
        np.testing.assert_array_equal(during, after)
        assert during[names.index("z_front")] == -0.8 and during[names.index("F_static_FL")] > 1e4


def test_fmi3_time_variable_reads_the_fmus_time(native_fmus, unpacked):
    inst = Inst(native_fmus["fmi3"], unpacked["fmi3"]).init()
    for k in range(7):
        inst.step(k * 1.37 * DT, 1.37 * DT)
    t, z = inst.get(["time", "z_front"])
    assert t == pytest.approx(7 * 1.37 * DT, rel=1e-15)   # 14 steps summed exactly to the last bits
    assert z == -1.0 + RunParams().v * t                  # the axle position the FMU computed at that time
    with pytest.raises(FMICallException):
        inst.set(time=1.0)   # the independent variable is not set by the host
    inst.free()


def test_several_instances_share_nothing(native_fmus, unpacked):
    """Two instances of each FMU with other parameters, stepped in turn, give what each gives alone."""
    alone = {}
    for z in (-0.2, -0.5):
        inst = Inst(native_fmus["fmi2"], unpacked["fmi2"]).init(z_start=z)
        alone[z] = _drive(inst, 150, 2 * DT)
        inst.free()
    for key in ("fmi2", "fmi3"):
        a = Inst(native_fmus[key], unpacked[key], "a").init(z_start=-0.2)
        b = Inst(native_fmus[key], unpacked[key], "b").init(z_start=-0.5)
        ra, rb = [], []
        for k in range(150):
            for inst, rows in ((a, ra), (b, rb)):
                inst.set_many(BEAM_IN, _beam(k, 2 * DT))
                rows.append(inst.get(OUTPUTS))
                inst.step(k * 2 * DT, 2 * DT)
        ra.append(a.get(OUTPUTS))
        rb.append(b.get(OUTPUTS))
        np.testing.assert_array_equal(np.array(ra), alone[-0.2])
        np.testing.assert_array_equal(np.array(rb), alone[-0.5])
        a.free()
        b.free()


def test_a_numerical_failure_is_discarded_and_a_restored_state_steps_on(native_fmus, unpacked):
    """A beam input of 1e300 m: the step returns Discard with the reason logged, the outputs stay the
    last finite ones, the next step is refused (Error) until a saved state is restored; from it the
    instance steps on as an uninterrupted one."""
    h = 2 * DT
    for key in ("fmi2", "fmi3"):
        inst = Inst(native_fmus[key], unpacked[key]).init(z_start=-0.1)
        _drive(inst, 20, h)
        state = inst.fmu.getFMUstate() if not inst.v3 else inst.fmu.getFMUState()
        before = inst.get(OUTPUTS)
        inst.set(y_beam_FL_2=1e300)
        with pytest.raises(FMICallException) as e:
            inst.step(20 * h, h)
        assert _status(e) == DISCARD
        assert any("non-finite contact force" in m or "did not converge" in m for _, m in inst.errors()), inst.log
        np.testing.assert_array_equal(inst.get(OUTPUTS), before)
        with pytest.raises(FMICallException) as e:
            inst.step(21 * h, h)
        assert _status(e) == ERROR
        assert "refused" in inst.errors()[-1][1] or "not allowed" in inst.errors()[-1][1]
        (inst.fmu.setFMUState if inst.v3 else inst.fmu.setFMUstate)(state)
        after = _drive(inst, 10, h, t0=20 * h, k0=20)
        ref = Inst(native_fmus[key], unpacked[key], "ref").init(z_start=-0.1)
        _drive(ref, 20, h)
        np.testing.assert_array_equal(after, _drive(ref, 10, h, t0=20 * h, k0=20))
        inst.free()
        ref.free()


def test_serialized_states_restore_into_another_instance(native_fmus, unpacked):
    for key in ("fmi2", "fmi3"):
        a = Inst(native_fmus[key], unpacked[key], "a").init(z_start=-0.1, bridging=0.5)
        _drive(a, 30, 2 * DT)
        f = a.fmu
        blob = (f.serializeFMUState(f.getFMUState()) if a.v3 else f.serializeFMUstate(f.getFMUstate()))
        ref = _drive(a, 20, 2 * DT, t0=30 * 2 * DT, k0=30)
        b = Inst(native_fmus[key], unpacked[key], "b").init()   # other parameters: the state brings its own
        g = b.fmu
        state = g.deserializeFMUState(blob) if b.v3 else g.deSerializeFMUstate(blob)
        (g.setFMUState if b.v3 else g.setFMUstate)(state)
        np.testing.assert_array_equal(_drive(b, 20, 2 * DT, t0=30 * 2 * DT, k0=30), ref)
        assert b.get(["bridging"])[0] == 0.5   # the parameters came with the state
        a.free()
        b.free()


# --------------------------------------------------------------------------- the build
def test_without_zig_the_build_makes_the_hosts_platform_and_names_the_others(tmp_path, monkeypatch):
    """No ziglang: the host's binary only (the system compiler), the log and the stamp say which
    platforms were left out and why; the FMUs still validate, and are rebuilt only when asked or when
    an input changes (here: the platforms, when zig is back)."""
    from fmu_build import native_models as native
    from fmu_build import platforms
    monkeypatch.setattr(platforms, "zig_command", lambda: None)
    lines = []
    fmus = native.build_native_fmus(tmp_path, log=lines.append)
    left = [line for line in lines if "left out" in line]
    assert len(left) == 1 and all(p in left[0] for p in ("aarch64-linux", "x86_64-windows", "x86_64-darwin",
                                                          "aarch64-darwin", "no zig (pip install ziglang"))
    for key, folder in (("vehicle-native", "linux64"), ("vehicle-native-fmi3", "x86_64-linux")):
        with zipfile.ZipFile(fmus[key]) as z:
            assert [n for n in z.namelist() if n.startswith("binaries/")] == \
                [f"binaries/{folder}/MbejVehicleNative.so"]
        assert validate_fmu(str(fmus[key])) == []
        assert set(json.loads(Path(f"{fmus[key]}.sha256").read_text())["left_out"]) == {
            "aarch64-linux", "x86_64-windows", "x86_64-darwin", "aarch64-darwin"}
    mtime = fmus["vehicle-native"].stat().st_mtime_ns
    assert native.build_native_fmus(tmp_path)["vehicle-native"].stat().st_mtime_ns == mtime   # reused
    assert native.build_native_fmus(tmp_path, force=True)["vehicle-native"].stat().st_mtime_ns != mtime
    host_only = native.inputs_digest(native.VEHICLE, platforms.plan()[0])
    monkeypatch.undo()
    if platforms.zig_command() is not None:   # zig back: other platforms, another digest, a rebuild
        assert native.inputs_digest(native.VEHICLE, platforms.plan()[0]) != host_only
