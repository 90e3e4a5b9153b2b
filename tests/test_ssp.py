"""The exported SSP archive in other FMI tools (libcosim, fmpy's SSP runner) against our master,
and the archive check on bad input.

Scenario: the basic crossing with a short approach and exit (d_in = 0.6 m, d_out = 0.8 m; both axles
cross the joint), communication step 2e-4 s.  Our master runs plain Jacobi (extrapolation 0),
which is what libcosim's fixed-step algorithm and fmpy's runner do (inputs held over a step).
"""
from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest

from master import ssp
from master.cli import main, make_parser, scenario_input
from master.coupling.contract import VEHICLE_IN, Layout, expected_variables, table_signal, vehicle_parameters, VEHICLE_TABLE
from master.engines.cosim import CoSimulation, CosimOptions
from master.inputs.scenario import build_scenario
from master.coupling.simulator import FMUSimulator

STEP = 2e-4        # communication step [s]
STEP_NS = 200_000  # the same in libcosim's integer nanoseconds
RUN = {"d_in": 0.6, "d_out": 0.8}  # d_out leaves room for the wider joint at B = 80 mm
# the tools differ from our master in one thing only: the forces they pass to the joint at t_n
# are the vehicle's outputs at the end of its step (beam inputs extrapolated), ours are
# re-evaluated with the joint's state at t_n (feedthrough); measured difference <= 1e-3 relative
TOL = 5e-3


@pytest.fixture(scope="module")
def fmus(fmus_built):
    return fmus_built


@pytest.fixture(scope="module")
def sc():
    return build_scenario({"run": RUN})


@pytest.fixture(scope="module")
def archive(fmus, sc, tmp_path_factory):
    return ssp.export_ssp(sc, tmp_path_factory.mktemp("ssp") / "system.ssp", step=STEP, fmu_paths=fmus)


def master_peaks(sc, fmus):
    h = CoSimulation(CosimOptions(algorithm="jacobi", step=STEP, extrapolation=0), fmus).run(sc)
    assert h.error is None
    return {"F_tire_max": h.F_tire.max(axis=0), "deflection_max": (-h.y_mon).max(axis=0)}


@pytest.fixture(scope="module")
def ours(sc, fmus):
    return master_peaks(sc, fmus)


@pytest.fixture(scope="module")
def libcosim_run(archive):
    return ssp.run_libcosim(archive)


def assert_peaks_close(got, want, tol=TOL):
    for key in ("F_tire_max", "deflection_max"):
        rel = np.abs(got[key] / want[key] - 1)
        assert rel.max() < tol, f"{key}: {got[key]} vs {want[key]} (relative {rel})"


def rewrite(src, dst, edits):
    """Copy an archive, replacing members: edits = {member: bytes, or fn(bytes) -> bytes, or None (drop)}."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename in edits:
                e = edits[item.filename]
                if e is None:
                    continue
                data = e(data) if callable(e) else e
            zout.writestr(item.filename, data)
        for name, e in edits.items():
            if name not in zin.namelist() and isinstance(e, bytes):
                zout.writestr(name, e)
    return dst


def edit_text(fn):
    return lambda data: fn(data.decode()).encode()


# ------------------------------------------------------------------------------------ the archive
def test_archive_is_standard_ssp(archive, sc):
    from fmpy.ssp.ssd import read_ssd

    with zipfile.ZipFile(archive) as zf:
        assert {"SystemStructure.ssd", "resources/vehicle.fmu", "resources/mbej.fmu",
                "resources/vehicle.ssv", "resources/mbej.ssv"} <= set(zf.namelist())
        ssv = {c: zf.read(f"resources/{c}.ssv").decode() for c in ("vehicle", "mbej")}
    ssd = read_ssd(str(archive), validate=True)  # fmpy checks the SSD and SSV against the SSP 1.0 schemas
    comps = {c.name: c for c in ssd.system.elements}
    assert {c: comps[c].source for c in comps} == {"vehicle": "resources/vehicle.fmu", "mbej": "resources/mbej.fmu"}
    for name, c in comps.items():
        assert [b.source for b in c.parameterBindings] == [f"resources/{name}.ssv"]  # each its own names
    got = {(k.startElement, k.startConnector, k.endElement, k.endConnector) for k in ssd.system.connections}
    assert got == set(ssp.coupling_connections()) and len(got) == 2 * 40 // 2 + 20 + 4
    # the gap width is in both sets, once each, with one value
    assert [len(re.findall(r'name="B"', ssv[c])) for c in ssv] == [1, 1]
    system = ssp.check_ssp(archive)
    assert system.warnings == []
    assert system.start_time == 0.0 and system.stop_time == pytest.approx(sc.stop_time, rel=1e-15)
    assert system.step == STEP
    assert ssp.scenario_from_ssp(system) == sc


# ------------------------------------------------------------------------------------ other tools
@pytest.mark.slow
def test_libcosim_matches_master(libcosim_run, ours, sc):
    assert len(libcosim_run.t) == int(np.ceil(sc.stop_time / STEP - 1e-9))
    assert libcosim_run.t[-1] == pytest.approx(len(libcosim_run.t) * STEP, abs=1e-12)
    assert ours["deflection_max"].max() > 1e-3  # the joint is loaded in this run
    assert_peaks_close(libcosim_run.peak_values(), ours)


@pytest.mark.slow
def test_fmpy_ssp_runner_matches_master_and_libcosim(archive, ours, libcosim_run):
    res = ssp.run_fmpy(archive)
    assert_peaks_close(res.peak_values(), ours)
    # fmpy starts every connector at 0.0, so its first joint step sees x_<W> = 0 instead of the
    # wheel paths libcosim passes at initialisation; the joint starts at rest and gets zero force
    # (the tires start on the deck), so this changes nothing: the two tools agree to round-off
    # (fmpy's clock is a running sum, time += step: it drifts by round-off from n h; the tire's
    # belt root solve starts from an iterate that depends on the call history, and its accepted
    # Newton update leaves ~1e-14 relative of it, which the dynamics may amplify a hundredfold)
    np.testing.assert_allclose(res.t, libcosim_run.t, rtol=0, atol=1e-12)
    for key, values in libcosim_run.values.items():
        np.testing.assert_allclose(res.values[key], values, rtol=1e-10, atol=1e-10 * np.abs(values).max(),
                                   err_msg=key)


@pytest.mark.slow
def test_vehicle_fmu_alone_in_libcosim_is_our_rigid_joint_run(fmus, tmp_path):
    """The vehicle FMU in libcosim with its beam inputs unconnected (held at their start value 0, a
    rigid joint) and a non-default speed, against our Simulator driving it with zero beam inputs."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    sc = build_scenario({"run": RUN}, speed_kmh=45.0)
    n = int(np.ceil(sc.stop_time / STEP - 1e-9))
    names = [f"F_{w}" for w in ("FL", "FR", "RL", "RR")] + ["z_front"]
    params = vehicle_parameters(sc)

    sim = FMUSimulator(fmus["vehicle"], "vehicle", expected_variables("vehicle"))
    ours = np.empty((n, len(names)))
    try:
        sim.instantiate(params)
        beams = sim.bind(VEHICLE_IN)
        out = sim.bind(Layout(tuple(table_signal(VEHICLE_TABLE, "output", k) for k in ("F_tire", "z_front"))))
        assert out.layout.names == names
        sim.set(beams)  # zeros
        for k in range(n):
            sim.do_step(k * STEP, STEP)
            ours[k] = sim.get(out)
    finally:
        sim.free()

    ex = CosimExecution.from_step_size(STEP_NS)
    idx = ex.add_local_slave(CosimLocalSlave(str(fmus["vehicle"]), "vehicle"))
    refs = {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(idx)}
    for name, value in params.items():
        vr, typ = refs[name]
        if typ == CosimVariableType.BOOLEAN.value:
            ex.boolean_initial_value(idx, vr, bool(value))
        else:
            ex.real_initial_value(idx, vr, float(value))
    obs = CosimObserver.create_time_series(buffer_size=n + 16)
    ex.add_observer(obs)
    for name in names:
        obs.start_time_series(idx, refs[name][0], CosimVariableType.REAL)
    assert ex.step(n)
    theirs = np.array([obs.time_series_real_samples(idx, refs[m][0], from_step=1, sample_count=n)[2]
                       for m in names]).T
    ex.stop()
    assert theirs.shape == ours.shape
    assert ours[:, 4][-1] == pytest.approx(n * STEP * sc.v - sc.d_in, rel=1e-9)  # the speed reached the FMU
    assert ours[:, :4].max() > 1.2 * ours[0, :4].max()  # the gap excites the tires
    np.testing.assert_allclose(theirs, ours, rtol=1e-12, atol=1e-9)


@pytest.mark.slow
def test_parameter_set_change_changes_libcosim_as_cli_option_changes_ours(archive, fmus, sc, ours, libcosim_run,
                                                                          tmp_path):
    """B = 80 mm in the archive's parameter sets (one edit in each; both FMUs take it) against --gap 80."""
    gap80 = edit_text(lambda s: re.sub(r'(name="B"[^>]*>\s*<ssv:Real value=")[^"]+', r"\g<1>0.08", s))
    edited = rewrite(archive, tmp_path / "gap80.ssp", {"resources/vehicle.ssv": gap80, "resources/mbej.ssv": gap80})
    system = ssp.check_ssp(edited)
    for comp in system.components.values():
        assert comp.effective_parameters()["B"] == 0.08
    toml = tmp_path / "run.toml"
    toml.write_text("[run]\n" + "".join(f"{k} = {v}\n" for k, v in RUN.items()))
    sc80 = scenario_input(make_parser().parse_args(["run", "--scenario", str(toml), "--gap", "80"])).build()
    assert sc80.joint.B == 0.08
    ours80 = master_peaks(sc80, fmus)
    theirs80 = ssp.run_libcosim(edited, stop=sc80.stop_time)
    assert_peaks_close(theirs80.peak_values(), ours80)
    # ... and the change is real: far larger than the tools' disagreement
    change = np.abs(ours80["F_tire_max"] / ours["F_tire_max"] - 1).max()
    assert change > 10 * TOL
    change_theirs = theirs80.peak_values()["F_tire_max"] / libcosim_run.peak_values()["F_tire_max"] - 1
    np.testing.assert_allclose(change_theirs, ours80["F_tire_max"] / ours["F_tire_max"] - 1, atol=TOL)


# ------------------------------------------------------------------------------------ bad input
def _model_description_edit(fn):
    """Edit modelDescription.xml inside an FMU (bytes -> bytes)."""
    def edit(fmu_bytes):
        import io
        src, dst = io.BytesIO(fmu_bytes), io.BytesIO()
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = fn(data.decode()).encode()
                zout.writestr(item.filename, data)
        return dst.getvalue()
    return edit


SSD = "SystemStructure.ssd"
VEHICLE_FMU_BYTES = []  # filled by the test from the archive
BAD = {
    "missing FMU": ({"resources/mbej.fmu": None}, r"FMU 'resources/mbej.fmu' is not in the archive"),
    "missing parameter set": ({"resources/mbej.ssv": None}, r"parameter set 'resources/mbej.ssv' is not in"),
    "units differ": ({SSD: edit_text(lambda s: s.replace(
        'startElement="mbej" startConnector="y_beam_FL_1"', 'startElement="mbej" startConnector="v_beam_FL_2"'))},
        r"units differ: mbej.v_beam_FL_2 is in 'm/s', vehicle.y_beam_FL_1 in 'm'"),
    "connector unit": ({SSD: edit_text(lambda s: re.sub(
        r'(<ssd:Connector name="F_FL_1" kind="input"[^>]*>\s*<ssc:Real unit=")N', r"\1kN", s))},
        r"connector mbej.F_FL_1 is declared in unit 'kN', the FMU's variable is in 'N'"),
    "causality": ({SSD: edit_text(lambda s: s.replace(
        'startElement="vehicle" startConnector="F_FL_1"', 'startElement="vehicle" startConnector="y_beam_FL_1"'))},
        r"vehicle.y_beam_FL_1 has causality 'input', a connection starts at an output"),
    "unknown variable": ({SSD: edit_text(lambda s: s.replace('endConnector="x_RR"', 'endConnector="x_XX"'))},
                         r"MbejJoint \(mbej\) has no variable 'x_XX'"),
    "missing coupling": ({SSD: edit_text(lambda s: re.sub(r'\s*<ssd:Connection [^>]*endConnector="v_beam_RL_3" />',
                                                          "", s))},
                         r"1 coupling connection\(s\) missing or miswired, e.g. mbej.v_beam_RL_3 -> vehicle.v_beam_RL_3"),
    "other model": ({"resources/mbej.fmu": lambda data: VEHICLE_FMU_BYTES[0]},
                    r"components are vehicle, vehicle; expected one vehicle and one mbej"),
    "other interface": ({"resources/mbej.fmu": _model_description_edit(lambda s: s.replace(
        'name="y_beam_RL_3"', 'name="y_beam_RL_3x"'))}, r"variable 'y_beam_RL_3' is missing"),
    "no co-simulation": ({"resources/vehicle.fmu": _model_description_edit(lambda s: re.sub(
        r"<CoSimulation.*?(/>|</CoSimulation>)", "", s, flags=re.S))}, r"is not a co-simulation FMU"),
    "parameters disagree": ({SSD: edit_text(lambda s: s.replace(
        '<ssd:ParameterBinding source="resources/mbej.ssv" type="application/x-ssp-parameter-set" />\n'
        '        </ssd:ParameterBindings>\n      </ssd:Component>\n    </ssd:Elements>',
        '<ssd:ParameterBinding source="resources/mbej.ssv" type="application/x-ssp-parameter-set" />\n'
        '<ssd:ParameterBinding source="resources/gap.ssv" />\n'
        '        </ssd:ParameterBindings>\n      </ssd:Component>\n    </ssd:Elements>')),
        "resources/gap.ssv": b'<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
                             b'version="1.0" name="gap"><ssv:Parameters><ssv:Parameter name="B">'
                             b'<ssv:Real value="0.07"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'},
        r"parameter 'B' differs between the components: vehicle 0.06, mbej 0.07"),
    "stop time too short": ({SSD: edit_text(lambda s: re.sub(r'stopTime="[^"]+"', 'stopTime="0.2"', s))},
                            r"stopTime = 0.2 s ends before the rear tire has left the joint"),
    "value out of range": ({"resources/vehicle.ssv": edit_text(lambda s: re.sub(
        r'(name="x_LR"[^>]*>\s*<ssv:Real value=")[^"]+', r"\g<1>11.5", s))}, r"parameter wheel_x = 11.5 is out of range"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_check_ssp_rejects_bad_archives(archive, tmp_path, case, capsys):
    edits, message = BAD[case]
    with zipfile.ZipFile(archive) as zf:
        VEHICLE_FMU_BYTES[:] = [zf.read("resources/vehicle.fmu")]
    bad = rewrite(archive, tmp_path / "bad.ssp", edits)
    with pytest.raises(ssp.SspError, match=message):
        ssp.check_ssp(bad)
    # the CLI says the same and exits with status 2; the runner refuses it before loading anything
    assert main(["check-ssp", str(bad)]) == 2
    assert re.search(message, capsys.readouterr().err)
    assert main(["run-ssp", str(bad), "--stop", "0.001"]) == 2


def test_check_ssp_accepts_another_joint_model_with_our_interface(archive, tmp_path):
    """A user's own joint FMU (another model name) with our interface, in the component named mbej."""
    other = rewrite(archive, tmp_path / "other.ssp", {"resources/mbej.fmu": _model_description_edit(
        lambda s: s.replace('modelName="MbejJoint"', 'modelName="SomeoneElsesJoint"'))})
    system = ssp.check_ssp(other)
    assert system.by_role("mbej").md.modelName == "SomeoneElsesJoint"
    renamed = rewrite(other, tmp_path / "renamed.ssp", {SSD: edit_text(
        lambda s: s.replace('startElement="mbej"', 'startElement="joint"').replace('endElement="mbej"', 'endElement="joint"')
        .replace('<ssd:Component name="mbej"', '<ssd:Component name="joint"'))})
    with pytest.raises(ssp.SspError, match="model 'SomeoneElsesJoint', neither of ours"):
        ssp.check_ssp(renamed)


def test_check_ssp_rejects_what_is_not_an_archive(tmp_path):
    with pytest.raises(ssp.SspError, match="does not exist"):
        ssp.check_ssp(tmp_path / "nothing.ssp")
    (tmp_path / "text.ssp").write_text("hello")
    with pytest.raises(ssp.SspError, match="not a ZIP file"):
        ssp.check_ssp(tmp_path / "text.ssp")
    with zipfile.ZipFile(tmp_path / "empty.ssp", "w") as zf:
        zf.writestr("readme.txt", "no SSD")
    with pytest.raises(ssp.SspError, match="'SystemStructure.ssd' is not in the archive"):
        ssp.check_ssp(tmp_path / "empty.ssp")


@pytest.mark.slow
def test_cli_export_check_and_run(fmus, tmp_path, capsys):
    toml = tmp_path / "run.toml"
    toml.write_text("[run]\n" + "".join(f"{k} = {v}\n" for k, v in RUN.items()))
    out = tmp_path / "cli.ssp"
    fmu_dir = fmus["vehicle"].parent
    assert main(["export-ssp", "--out", str(out), "--scenario", str(toml), "--gap", "70", "--speed", "50",
                 "--fmu-dir", str(fmu_dir)]) == 0
    sc = ssp.scenario_from_ssp(ssp.check_ssp(out))
    assert sc == build_scenario({"run": RUN}, gap_mm=70, speed_kmh=50)
    assert main(["check-ssp", str(out)]) == 0
    assert "OK" in capsys.readouterr().out
    for tool in ("libcosim", "ecos", "fmpy"):
        assert main(["run-ssp", str(out), "--tool", tool, "--stop", "0.01", "--json"]) == 0
        assert '"steps": 50' in capsys.readouterr().out
    assert main(["export-ssp", "--out", str(out), "--dt", "5e-5", "--step", "1.2e-4", "--fmu-dir", str(fmu_dir)]) == 2
    assert "multiple of the internal step" in capsys.readouterr().err
