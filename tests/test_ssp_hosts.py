"""The exported SSP as other importers read it (issue 20): OMSimulator (its importer's rules, from
its source: it cannot be installed here), ecos (its Python API and its executable, run here),
and the model descriptions' dependencies that both plan with.

Archive: ``mbej-cosim export-ssp --gap 80 --speed 90`` on the short crossing of tests/test_ssp.py
(d_in 0.6 m, d_out 0.8 m): 1 396 steps of 2e-4 s, both axles cross the joint.

Tolerances.  ecos and libcosim step the same plain Jacobi scheme (inputs held over a step) with
the same calls in the same order on the same FMUs, so they agree to round-off: measured, the
states bit for bit and the peak F_RL within 8e-15 relative (the feedthrough outputs ecos records
differ: `_agrees`); 1e-9 (of each column's largest magnitude) is the issue's bound.  ecos's
executable writes its CSV with 6 decimals (std::to_string): 5e-7 N on 7.6e4 N, inside that bound,
but 5e-7 m on a 1e-3 m deflection, so its displacements are compared to that resolution.  Our
master's ``--extrapolation 0`` run passes the joint the forces re-evaluated at t_n with its new
outputs (the vehicle's feedthrough), the tools the forces of the end of the vehicle's step: peak
F_RL 2e-6 apart (README); 1e-5.
"""
from __future__ import annotations

import graphlib
import json
import re
import zipfile

import numpy as np
import pytest
from lxml import etree

from master import ssp
from master.cli import main, make_parser, scenario_input
from master.engines.cosim import CoSimulation, CosimOptions
from fmu_build.model_description import SYSTEM_STEP

STEP = 2e-4
RUN = {"d_in": 0.6, "d_out": 0.8}
RL = 2                       # index of the left-rear tire in F_tire_max (FL, FR, RL, RR)
TOL_TOOLS = 1e-9             # ecos vs libcosim (see the module docstring)
TOL_MASTER = 1e-5            # ecos vs our master's extrapolation-0 run


@pytest.fixture(scope="module")
def scenario80(tmp_path_factory):
    toml = tmp_path_factory.mktemp("run") / "run.toml"
    toml.write_text("[run]\n" + "".join(f"{k} = {v}\n" for k, v in RUN.items()))
    args = ["--scenario", str(toml), "--gap", "80", "--speed", "90"]
    return args, scenario_input(make_parser().parse_args(["run", *args])).build()


@pytest.fixture(scope="module")
def archive80(fmus_built, scenario80, tmp_path_factory):
    args, _ = scenario80
    out = tmp_path_factory.mktemp("ssp") / "gap80.ssp"
    assert main(["export-ssp", "--out", str(out), *args, "--fmu-dir", str(fmus_built["vehicle"].parent)]) == 0
    return out


@pytest.fixture(scope="module")
def libcosim80(archive80):
    return ssp.run_libcosim(archive80)


def _mds(archive):
    """{component: fmpy ModelDescription} of the FMUs inside an archive."""
    return {c.name: c.md for c in ssp.read_ssp(archive).components.values()}


# ------------------------------------------------------------------------ parameter sets
def test_each_component_is_bound_a_set_of_only_names_it_has(archive80, scenario80, capsys):
    _, sc = scenario80
    mds = _mds(archive80)
    with zipfile.ZipFile(archive80) as z:
        root = etree.fromstring(z.read("SystemStructure.ssd"))
        ns = ssp.read.NS
        for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", ns):
            name = comp.get("name")
            variables = {v.name: v for v in mds[name].modelVariables}
            sources = [b.get("source") for b in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", ns)]
            assert sources == [ssp.SSV_PATHS[name]]
            ssv = etree.fromstring(z.read(sources[0]))
            assert ssv.get("name") == ssp.PARAMETER_SET       # one name for all: ecos applies sets by name
            names = [p.get("name") for p in ssv.iterfind("ssv:Parameters/ssv:Parameter", ns)]
            assert names and set(names) <= set(variables), sorted(set(names) - set(variables))
            assert all(variables[n].causality == "parameter" for n in names)
            assert set(names) == set(ssp.component_parameters(sc)[name])   # ... and all of the scenario's
    system = ssp.check_ssp(archive80)
    assert system.warnings == []
    for c in system.components.values():
        assert c.effective_parameters()["B"] == 0.08
    assert main(["check-ssp", str(archive80)]) == 0
    assert "warning" not in capsys.readouterr().err


def test_check_ssp_warns_about_a_set_naming_variables_its_component_lacks(archive80, tmp_path, capsys):
    """The archive as earlier exports made it: one set with both FMUs' names bound to both."""
    with zipfile.ZipFile(archive80) as z:
        members = {n: z.read(n) for n in z.namelist()}
    sets = [etree.fromstring(members[p]) for p in ssp.SSV_PATHS.values()]
    shared = sets[0]
    params = shared.find("ssv:Parameters", ssp.read.NS)
    have = {p.get("name") for p in params}
    for p in sets[1].find("ssv:Parameters", ssp.read.NS):
        if p.get("name") not in have:
            params.append(p)
    members["resources/scenario.ssv"] = etree.tostring(shared)
    ssd = members["SystemStructure.ssd"].decode()
    for path in ssp.SSV_PATHS.values():
        ssd = ssd.replace(f'source="{path}"', 'source="resources/scenario.ssv"')
    members["SystemStructure.ssd"] = ssd.encode()
    old = tmp_path / "shared.ssp"
    with zipfile.ZipFile(old, "w") as z:
        for n, data in members.items():
            if n not in ssp.SSV_PATHS.values():
                z.writestr(n, data)
    system = ssp.check_ssp(old)       # valid SSP: it checks, and the values reach both components
    assert [c.effective_parameters()["B"] for c in system.components.values()] == [0.08, 0.08]
    warned = {re.match(r"component '(\w+)'", w)[1]: w for w in system.warnings}
    assert set(warned) == {"vehicle", "mbej"}, system.warnings
    assert re.search(r"names \d+ variable\(s\) its FMU MbejVehicle(Native)? lacks \(.*\bE\b", warned["vehicle"])
    assert re.search(r"its FMU MbejJoint(Native)? lacks \(C_T1, ", warned["mbej"])   # a vehicle parameter
    assert main(["check-ssp", str(old)]) == 0
    err = capsys.readouterr().err
    assert err.count("mbej-cosim: warning: component") == 2 and "OMSimulator stops applying" in err


# ------------------------------------------------------------------------ OMSimulator's annotation
# schema/oms.xsd of OpenModelica/OMSimulator (commit 2940ef11, the schema its exporter names),
# the element the importer reads; transcribed, as OMSimulator cannot be installed here
OMS_XSD = b"""<?xml version="1.0" encoding="utf-8"?>
<xs:schema attributeFormDefault="unqualified" elementFormDefault="qualified" xmlns:xs="http://www.w3.org/2001/XMLSchema"
    targetNamespace="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd">
  <xs:element name="SimulationInformation">
    <xs:complexType>
      <xs:sequence minOccurs="0">
        <xs:element minOccurs="0" name="VariableStepSolver">
          <xs:complexType>
            <xs:attribute name="description" type="xs:string" use="required" />
            <xs:attribute name="relativeTolerance" type="xs:decimal" use="required" />
            <xs:attribute name="minimumStepSize" type="xs:decimal" use="required" />
            <xs:attribute name="maximumStepSize" type="xs:decimal" use="required" />
            <xs:attribute name="initialStepSize" type="xs:decimal" use="required" />
          </xs:complexType>
        </xs:element>
        <xs:element minOccurs="0" name="FixedStepMaster">
          <xs:complexType>
            <xs:attribute name="description" type="xs:string" use="required" />
            <xs:attribute name="stepSize" type="xs:decimal" use="required" />
            <xs:attribute name="relativeTolerance" type="xs:decimal" use="required" />
          </xs:complexType>
        </xs:element>
      </xs:sequence>
      <xs:attribute name="resultFile" type="xs:string" />
      <xs:attribute name="loggingInterval" type="xs:decimal" />
      <xs:attribute name="bufferSize" type="xs:int" />
      <xs:attribute name="signalFilter" type="xs:string" />
    </xs:complexType>
  </xs:element>
</xs:schema>"""
OMS_SOLVERS = ("oms-ma", "oms-mav", "oms-mav2")   # SystemWC::setSolverMethod; anything else: an error


def _raw(el):
    """The tag as written, prefix:name: what OMSimulator's pugixml compares."""
    local = etree.QName(el).localname
    return f"{el.prefix}:{local}" if el.prefix else local


def _child(el, raw):
    return next((c for c in el if isinstance(c.tag, str) and _raw(c) == raw), None)


def omsimulator_reads(ssd):
    """What OMSimulator 3.0 takes from the top system of SSD text ``ssd``: {"type", "solver", "step"},
    type None where it finds none (its CLI then stops: "[NewSystem] internal error").  Follows
    src/OMSimulatorLib: Model::getSystemType (an ssd:Annotations child of the ssd:System, its
    *first* ssc:Annotation, of type org.openmodelica, its oms:Annotations, an
    oms:SimulationInformation), Model::getSystemTypeHelper (a VariableStepSolver or FixedStepSolver
    description: strongly coupled; otherwise weakly coupled, "wc"), then
    SystemWC::importFromSSD_SimulationInformation (oms:FixedStepMaster: description = the solver,
    stepSize) and setSolverMethod (the solver must be one of OMS_SOLVERS).  The
    oms:SimulationInformation element must also be valid against OMS_XSD."""
    root = etree.fromstring(ssd)
    system = _child(root, "ssd:System")
    found = {"type": None, "solver": None, "step": None}
    if root.get("version") not in ("1.0", "2.0") or system is None:
        return found
    for el in system:
        if not isinstance(el.tag, str) or _raw(el) != "ssd:Annotations":
            continue
        ann = _child(el, "ssc:Annotation")
        if ann is None or ann.get("type") != "org.openmodelica":
            continue
        oms = _child(ann, "oms:Annotations")
        info = None if oms is None else _child(oms, "oms:SimulationInformation")
        if info is None:
            continue
        etree.XMLSchema(etree.fromstring(OMS_XSD)).assertValid(etree.fromstring(etree.tostring(info)))
        solvers = [c.get("description") for c in info if _raw(c) in ("oms:VariableStepSolver", "oms:FixedStepSolver")]
        found["type"] = "sc" if any(solvers) else "wc"
        master = _child(info, "oms:FixedStepMaster")
        if master is not None:
            found["solver"] = master.get("description")
            assert found["solver"] in OMS_SOLVERS, f"OMSimulator has no solver {found['solver']!r}"
            found["step"] = float(master.get("stepSize"))
    return found


def test_the_system_carries_omsimulators_fixed_step_master_as_its_importer_reads_it(archive80):
    from fmpy.ssp.ssd import read_ssd
    with zipfile.ZipFile(archive80) as z:
        text = z.read("SystemStructure.ssd")
    assert omsimulator_reads(text) == {"type": "wc", "solver": "oms-ma", "step": STEP}
    system = ssp.check_ssp(archive80)
    assert system.oms_step == system.step == STEP
    read_ssd(str(archive80), validate=True)          # still valid SSP 1.0 (fmpy: the SSP schemas)
    # the criterion can fail: OMSimulator reads only the first annotation, compares prefixed names
    # literally, and its schema wants a decimal without exponent
    osp_first = re.sub(rb'(<ssd:Annotations>\s*)(<ssc:Annotation type="org.openmodelica">)',
                       rb'\1<ssc:Annotation type="com.opensimulationplatform" />\2', text, count=1)
    assert osp_first != text and omsimulator_reads(osp_first)["type"] is None
    other_prefix = text.replace(b"xmlns:oms=", b"xmlns:om=").replace(b"<oms:", b"<om:").replace(b"</oms:", b"</om:")
    assert omsimulator_reads(other_prefix)["type"] is None
    with pytest.raises(etree.DocumentInvalid, match="stepSize"):
        omsimulator_reads(text.replace(b'stepSize="0.0002"', b'stepSize="2e-04"'))


# ------------------------------------------------------------------------ dependencies
def _known_in_initialization(md):
    return {v for v in md.modelVariables if v.causality == "input" or v.initial == "exact"}


def test_model_descriptions_declare_what_their_unknowns_depend_on(archive80):
    """FMI 2.0 §2.2.8: an output's dependencies at a communication point are inputs; an initial
    unknown's are the knowns of Initialization Mode, the inputs and the exact variables.  Ours:
    the vehicle's contact outputs on the beam inputs of their wheel, the joint's outputs on no
    force input (only its y/v_beam and moments on the wheel paths x_<W>), and every initial
    unknown also on every parameter (all exact; the model is built from all of them)."""
    mds = _mds(archive80)
    for name, md in mds.items():
        known = _known_in_initialization(md)
        # (fmpy gives inputs, which have no initial attribute, initial="exact": they are knowns anyway)
        exact = {v for v in md.modelVariables if v.initial == "exact" and v.causality != "input"}
        assert exact == {v for v in md.modelVariables if v.causality == "parameter"}
        outputs = {u.variable.name: set(u.dependencies) for u in md.outputs}
        assert md.initialUnknowns
        for u in md.initialUnknowns:
            assert u.dependencies is not None, u.variable.name     # declared, not "depends on all"
            assert set(u.dependencies) <= known, u.variable.name
            assert set(u.dependencies) == outputs.get(u.variable.name, set()) | exact, u.variable.name
        index = [md.modelVariables.index(u.variable) for u in md.initialUnknowns]
        assert index == sorted(index)
        assert float(md.defaultExperiment.stepSize) == STEP
    veh, joint = ({u.variable.name: {d.name for d in u.dependencies} for u in mds[c].initialUnknowns}
                  for c in ("vehicle", "mbej"))
    beams = {f"{q}_FL_{i}" for q in ("y_beam", "v_beam") for i in range(1, 6)}
    assert beams <= veh["F_FL_2"] and not beams & veh["y_C"]
    assert not any(d.startswith("F_") for deps in joint.values() for d in deps)
    assert "x_RL" in joint["y_beam_RL_3"]
    # the step agrees everywhere: FMUs, SSD, our master, the exporter's default
    assert ssp.check_ssp(archive80).step == SYSTEM_STEP == CosimOptions().step
    assert make_parser().parse_args(["export-ssp", "--out", "x.ssp"]).step == SYSTEM_STEP


def _loop(mds, connections, initial):
    """A cycle of the system's dependency graph (what OMSimulator calls an algebraic loop), or
    None: the FMUs' declared dependencies (at communication points, or in initialisation), and
    the SSD's connections, output -> input."""
    graph = {}
    for comp, md in mds.items():
        for u in (md.initialUnknowns if initial else md.outputs):
            graph.setdefault((comp, u.variable.name), set()).update((comp, d.name) for d in u.dependencies
                                                                   if d.causality == "input")
    for s_el, s_con, e_el, e_con in connections:
        graph.setdefault((e_el, e_con), set()).add((s_el, s_con))
    try:
        tuple(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        return exc.args[1]
    return None


def test_the_declared_dependencies_leave_no_algebraic_loop(archive80):
    system = ssp.check_ssp(archive80)
    mds = {c.name: c.md for c in system.components.values()}
    for initial in (False, True):
        assert _loop(mds, system.connections, initial) is None
    # the criterion can fail: the joint's y_beam_FL_1 declared to feed through from F_FL_1
    md = mds["mbej"]
    u = next(u for u in md.outputs if u.variable.name == "y_beam_FL_1")
    u.dependencies = list(u.dependencies) + [next(v for v in md.modelVariables if v.name == "F_FL_1")]
    assert _loop(mds, system.connections, False) is not None


# ------------------------------------------------------------------------ ecos
@pytest.fixture(scope="module")
def master80(scenario80, fmus_built):
    _, sc = scenario80
    h = CoSimulation(CosimOptions(algorithm="jacobi", step=STEP, extrapolation=0), fmus_built).run(sc)
    assert h.error is None
    return h.F_tire.max(axis=0)


def _feedthrough(archive):
    """Recorded keys ("vehicle.F_FL", ...) of outputs that declare a dependency on an input."""
    return {f"{c}.{u.variable.name}" for c, md in _mds(archive).items() for u in md.outputs if u.dependencies}


def _agrees(res, libcosim, master, feedthrough, resolution=0.0, parameters=True):
    """ecos against libcosim and our master.  ecos steps the FMUs exactly as libcosim does, but
    after passing the new inputs at a communication point it reads the outputs again
    (simulation.cpp, step: transferData, apply_sets, apply_gets), so the feedthrough outputs it
    records (the vehicle's contact quantities) are those at t_n with the joint's new state, what
    our master records, and libcosim's are those of the end of the vehicle's step; the states
    agree to round-off (measured: bit for bit), the peak F_RL too (8e-15 here)."""
    if parameters:
        assert {k: v for k, v in res.parameters.items() if k.endswith(".B")} == {"vehicle.B": 0.08, "mbej.B": 0.08}
    np.testing.assert_array_equal(res.t, libcosim.t)
    states = [k for k in libcosim.values if k not in feedthrough]
    assert len(states) >= 10 and "mbej.y_mon_3" in states and "vehicle.F_RL" not in states
    for key in states:
        want = libcosim.values[key]
        np.testing.assert_allclose(res.values[key], want, rtol=0, atol=TOL_TOOLS * np.abs(want).max() + resolution,
                                   err_msg=key)
    peak, ref = res.peak_values()["F_tire_max"][RL], libcosim.peak_values()["F_tire_max"][RL]
    assert abs(peak / ref - 1) <= TOL_TOOLS, (peak, ref)
    assert abs(peak / master[RL] - 1) <= TOL_MASTER, (peak, master[RL])
    assert abs(ref / master[RL] - 1) > 1e-8   # the tools do differ from our master (the criterion can fail)
    return peak


@pytest.mark.slow
def test_ecos_python_api_runs_the_archive_as_libcosim_does(archive80, libcosim80, master80):
    res = ssp.run_ecos(archive80)
    peak = _agrees(res, libcosim80, master80, _feedthrough(archive80))
    print(f"\necos (ecospy): peak F_RL {peak:.9g} N, libcosim {libcosim80.peak_values()['F_tire_max'][RL]:.9g} N, "
          f"master {master80[RL]:.9g} N; stepping {res.timings['steps_s']:.3f} s")


@pytest.mark.slow
def test_ecos_executable_runs_the_archive_as_libcosim_does(archive80, libcosim80, master80, capsys, monkeypatch):
    """ecos's own executable: a process without Python, where the FMUs' loader starts an
    interpreter; the crossing, then 12 steps that also record the parameters the components run
    with (recording them costs every step); then what run-ssp prints of a run (the runner
    replaced by its result)."""
    res = ssp.run_ecos_cli(archive80)
    assert res.resolution and res.timings["steps_s"] > 0 and res.parameters is None
    peak = _agrees(res, libcosim80, master80, _feedthrough(archive80), resolution=0.5e-6,   # the CSV's 6 decimals
                   parameters=False)
    short = ssp.run_ecos_cli(archive80, stop=12 * STEP, parameters=True)
    assert len(short.t) == 12 and {short.parameters[f"{c}.B"] for c in ("vehicle", "mbej")} == {0.08}
    res.parameters = short.parameters
    with capsys.disabled():
        print(f"\necos executable: peak F_RL {peak:.6f} N; stepping {res.timings['steps_s']:.3f} s "
              f"(the rest of its process {res.timings['load_s']:.2f} s)")
    monkeypatch.setitem(ssp.RUNNERS, "ecos-cli", lambda *a, **k: res)
    assert main(["run-ssp", str(archive80), "--tool", "ecos-cli", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["tool"] == "ecos-cli" and out["steps"] == len(libcosim80.t) and out["F_tire_max_N"]["RL"] == peak
    assert out["parameters"]["vehicle.B"] == out["parameters"]["mbej.B"] == 0.08
    assert main(["run-ssp", str(archive80), "--tool", "ecos-cli"]) == 0
    text = capsys.readouterr().out
    assert "vehicle.B = 0.08" in text and "mbej.B = 0.08" in text and "to 5e-07 (SI" in text
    monkeypatch.undo()
    # too short for the executable (it divides by n // 10): refused before it runs
    assert main(["run-ssp", str(archive80), "--tool", "ecos-cli", "--stop", "0.001"]) == 2
    assert "the ecos executable needs at least 10" in capsys.readouterr().err


def test_a_step_ecos_did_not_report_is_found_by_where_the_vehicle_is(scenario80, archive80):
    """ecos drops the FMUs' statuses: the runners check that the vehicle's front axle is at
    z_start + v t at every point (a failed step leaves the outputs where they were)."""
    _, sc = scenario80
    system = ssp.check_ssp(archive80)
    t = np.arange(1, 11) * STEP
    z = -sc.d_in + sc.v * t
    good = ssp.SspResult("ecos", t, {"vehicle.z_front": z}, 0.0)
    ssp.ecos._check_the_vehicle_moved(system, good, sc)
    stuck = ssp.SspResult("ecos", t, {"vehicle.z_front": np.where(t > 5 * STEP, z[4], z)}, 0.0)
    with pytest.raises(ssp.SspRunError, match=r"front axle is at z = .* at t = 0\.0012 s.*a step failed there"):
        ssp.ecos._check_the_vehicle_moved(system, stuck, sc)
