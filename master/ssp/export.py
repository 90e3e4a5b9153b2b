"""Export: the two FMUs and a scenario as an SSP 1.0 archive (``mbej-cosim export-ssp``)."""
from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from master.coupling.contract import expected_variables
from master.inputs.scenario import Scenario
from master.coupling.simulator import InterfaceError, check_interface
from master.ssp.common import (JOINT, OMS_ANNOTATION, OMS_MASTER, OMS_TOLERANCE, OSP_ANNOTATION, PARAMETER_SET,
                     RESULT_OUTPUTS, SSV_PATHS, VEHICLE, SspError, _format_value, _q, _unit_of, _units_element,
                     _xml_bytes, component_parameters, coupling_connections, xs_decimal)


def export_ssp(sc: Scenario, out, fmu_paths, step=2e-4, name="mbej_crossing"):
    """Write the system for scenario ``sc`` as an SSP 1.0 archive.

    Each component is bound its own parameter set (`SSV_PATHS`), holding only the names its FMU
    has; the shared ones (``B``, ``BZ``, ``HZ``, ``dt``) are in both, with one value.  The step is
    written twice, for the two kinds of importer: as the OSP ``FixedStepAlgorithm`` of the
    DefaultExperiment (libcosim, ecos) and as OMSimulator's fixed-step master in the system's
    ``org.openmodelica`` annotation (``oms:SimulationInformation/oms:FixedStepMaster``, read by its
    ``Model::getSystemType`` and ``SystemWC::importFromSSD_SimulationInformation``).

    Parameters
    ----------
    sc : Scenario
    out : str or Path
        The ``.ssp`` file to write.
    step : float
        Communication step [s]; an integer multiple of ``sc.dt``.
    fmu_paths : dict
        ``{"vehicle": Path, "mbej": Path}``: the FMU files to ship.

    Returns
    -------
    Path
    """
    from fmpy import read_model_description

    dt = sc.internal_step_within(step)
    sources = {VEHICLE: Path(fmu_paths["vehicle"]), JOINT: Path(fmu_paths["mbej"])}
    mds = {c: read_model_description(str(p), validate=False) for c, p in sources.items()}
    expected = {VEHICLE: expected_variables(VEHICLE), JOINT: expected_variables(JOINT)}
    for c, md in mds.items():
        try:
            check_interface(md, expected[c], c)
        except InterfaceError as exc:
            raise SspError(f"cannot export: {exc}") from None
    unit_defs = {}
    for md in mds.values():
        for u in md.unitDefinitions:
            unit_defs.setdefault(u.name, u.baseUnit)

    # ------------------------------------------------------------------ SSV, one per component
    sets = {}
    for c, params in component_parameters(sc, dt=dt).items():
        variables = {v.name: v for v in mds[c].modelVariables}
        lacking = sorted(set(params) - set(variables))
        if lacking:  # pragma: no cover - check_interface found every parameter of ours above
            raise SspError(f"cannot export: FMU {sources[c]} has no parameter {', '.join(lacking)}")
        ps = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=PARAMETER_SET)
        ps.set("description", f"{c}: crossing at {sc.speed_kmh:g} km/h, gap B = {sc.joint.B * 1e3:g} mm, "
                              f"left-rear wheel path x = {sc.wheel_x:g} m (SI units; the names of {c} only)")
        plist = ET.SubElement(ps, _q("ssv", "Parameters"))
        ssv_units = set()
        for pname, value in params.items():
            v = variables[pname]
            p = ET.SubElement(plist, _q("ssv", "Parameter"), name=pname)
            if v.description:
                p.set("description", v.description)
            el = ET.SubElement(p, _q("ssv", v.type), value=_format_value(v.type, value))
            unit = _unit_of(v)
            if v.type == "Real" and unit:
                el.set("unit", unit)
                ssv_units.add(unit)
        _units_element(ps, _q("ssv", "Units"), ssv_units, unit_defs)
        sets[c] = ps

    # ------------------------------------------------------------------ SSD
    ssd = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=name)
    ssd.set("generationTool", "mbej-cosim (master/ssp.py)")
    system = ET.SubElement(ssd, _q("ssd", "System"), name="crossing",
                           description="2-axle truck crossing a modular bridge expansion joint")
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    ssd_units = set()
    coupled_in = {c: set() for c in sources}
    coupled_out = {c: set() for c in sources}
    for s_el, s_con, e_el, e_con in coupling_connections():
        coupled_out[s_el].add(s_con)
        coupled_in[e_el].add(e_con)
    for c, md in mds.items():
        comp = ET.SubElement(elements, _q("ssd", "Component"), name=c, source=f"resources/{sources[c].name}",
                             type="application/x-fmu-sharedlibrary", implementation="CoSimulation")
        comp.set("description", md.description or md.modelName)
        cons = ET.SubElement(comp, _q("ssd", "Connectors"))
        wanted = coupled_in[c] | coupled_out[c] | set(RESULT_OUTPUTS[c])
        for v in md.modelVariables:
            if v.name in wanted and v.causality in ("input", "output"):
                con = ET.SubElement(cons, _q("ssd", "Connector"), name=v.name, kind=v.causality)
                if v.description:
                    con.set("description", v.description)
                real = ET.SubElement(con, _q("ssc", "Real"))
                unit = _unit_of(v)
                if unit:
                    real.set("unit", unit)
                    ssd_units.add(unit)
        binds = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
        ET.SubElement(binds, _q("ssd", "ParameterBinding"), source=SSV_PATHS[c],
                      type="application/x-ssp-parameter-set")
    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for s_el, s_con, e_el, e_con in coupling_connections():
        ET.SubElement(conns, _q("ssd", "Connection"), startElement=s_el, startConnector=s_con,
                      endElement=e_el, endConnector=e_con)
    # OMSimulator: a weakly coupled (co-simulation) system with its fixed-step master; it reads only the
    # first ssc:Annotation of the system's ssd:Annotations, so this is the only one there
    oms = ET.SubElement(ET.SubElement(system, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        type=OMS_ANNOTATION)
    info = ET.SubElement(ET.SubElement(oms, _q("oms", "Annotations")), _q("oms", "SimulationInformation"))
    ET.SubElement(info, _q("oms", "FixedStepMaster"), description=OMS_MASTER, stepSize=xs_decimal(step),
                  relativeTolerance=xs_decimal(OMS_TOLERANCE))
    _units_element(ssd, _q("ssd", "Units"), ssd_units, unit_defs)
    exp = ET.SubElement(ssd, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(sc.stop_time))
    ann = ET.SubElement(ET.SubElement(exp, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        type=OSP_ANNOTATION)
    ET.SubElement(ET.SubElement(ann, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                  baseStepSize=repr(float(step)))

    out = Path(out)
    if out.parent != Path(""):
        out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", _xml_bytes(ssd))
            for c, ps in sets.items():
                zf.writestr(SSV_PATHS[c], _xml_bytes(ps))
            for c, path in sources.items():
                zf.write(path, f"resources/{path.name}")
        tmp.replace(out)
    except OSError as exc:  # a full disk, a folder gone: nothing half-written left, the file named
        tmp.unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror or str(exc), str(out)) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out
