"""Build-time side of the FMI interface tables (not shipped in the FMUs).

From an ``cosim_common.fmi_table.Interface``: the README section "## FMI interface"
(:func:`readme_section`, kept in each package README by ``python -m fmu_build --readme``
and checked by a test), the post-processing of pythonfmu's ``modelDescription.xml``
(:func:`postprocess_fmu`): units, ``ModelStructure`` dependencies, ``generationTool``, state
capabilities, the default experiment's communication step; and the whole ``modelDescription.xml``
of a native FMU, FMI 2.0 or 3.0 (:func:`native_model_description`), with the pythonfmu FMU's
variables, value references (row indices), units, start values, causalities, descriptions and
dependencies.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from cosim_common.fmi_table import UNITS


# The communication step of the coupled system [s]: the step an exported SSD gives by default
# (master.ssp.export_ssp, mbej-cosim export-ssp --step) and our master's (CosimOptions.step); the
# model descriptions' DefaultExperiment says it too, so that a tool reading an FMU's default sees
# the step the system is run with (tests/test_ssp_hosts.py checks that they agree).
SYSTEM_STEP = 2e-4


def default_experiment(iface):
    """(start, stop, step) [s] the model description's DefaultExperiment says: the interface
    table's start and stop, the system's communication step `SYSTEM_STEP`."""
    t0, t1, _ = iface.default_experiment
    return t0, t1, SYSTEM_STEP


def readme_section(iface):
    """Markdown text of the README section "## FMI interface" (generated, do not edit)."""
    t0, t1, h = default_experiment(iface)  # what the model description says
    lines = [
        "## FMI interface",
        "",
        "<!-- generated from the interface table by INTERFACE.readme_section(); do not edit -->",
        "",
        f"FMU `{iface.model_name}` (FMI 2.0 co-simulation, pythonfmu): {iface.description}",
        f"Default experiment: start {t0:g} s, stop {t1:g} s, communication step {h:g} s.",
        iface.legend,
        "",
        "| name | causality | variability | type | unit | start | description | feeds through from |",
        "|---|---|---|---|---|---|---|---|",
    ]
    seen = set()
    for r in iface.rows:
        if r.group is not None:
            if r.group in seen:
                continue
            seen.add(r.group)
            members = [q for q in iface.rows if q.group == r.group]
            name, desc = r.group, r.group_description
            starts = {q.start for q in members}
            start = (_fmt(r.start) if len(starts) == 1
                     else ", ".join(_fmt(q.start) for q in members))
            dep = r.group_depends or ""
            name = f"`{name}` ({len(members)})"
        else:
            name, desc, start = f"`{r.name}`", r.description, _fmt(r.start)
            dep = ", ".join(f"`{d}`" for d in r.depends_on)
        lines.append(f"| {name} | {r.causality} | {r.variability} | {r.type} | "
                     f"{r.unit or ''} | {start} | {desc} | {dep} |")
    if iface.notes:
        lines += ["", iface.notes.strip()]
    return "\n".join(lines) + "\n"

def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    return f"{v:.10g}"


def replace_section(text, section, heading="## FMI interface"):
    """``text`` with the Markdown section starting at ``heading`` replaced by (or, if absent,
    appended as) ``section``; the section ends at the next heading of the same level."""
    lines = text.splitlines(keepends=True)
    start = next((k for k, l in enumerate(lines) if l.rstrip() == heading), None)
    if start is None:
        sep = "" if not text or text.endswith("\n\n") else ("\n" if text.endswith("\n") else "\n\n")
        return text + sep + section
    end = next((k for k in range(start + 1, len(lines)) if lines[k].startswith("## ")), len(lines))
    tail = "".join(lines[end:])
    return "".join(lines[:start]) + section + ("\n" + tail if tail else "")


def extract_section(text, heading="## FMI interface"):
    """The Markdown section starting at ``heading`` (up to the next ``## `` heading), or None."""
    lines = text.splitlines(keepends=True)
    start = next((k for k, l in enumerate(lines) if l.rstrip() == heading), None)
    if start is None:
        return None
    end = next((k for k in range(start + 1, len(lines)) if lines[k].startswith("## ")), len(lines))
    return "".join(lines[start:end]).rstrip("\n") + "\n"




def unit_definitions(iface):
    """``<UnitDefinitions>`` with the SI base-unit exponents of every unit the table uses."""
    used = sorted({r.unit for r in iface.rows if r.unit}, key=list(UNITS).index)
    units = ET.Element("UnitDefinitions")
    for u in used:
        el = ET.SubElement(units, "Unit", name=u)
        ET.SubElement(el, "BaseUnit", {k: str(v) for k, v in UNITS[u].items()})
    return units


def model_structure(iface, ref, fmi_version):
    """``<ModelStructure>``: every output with its direct dependencies on inputs at a communication
    point (``dependencies=""``: none), and every output and calculated parameter as an initial unknown
    with its dependencies on the knowns of Initialization Mode (FMI 2.0 §2.2.8: the inputs it feeds
    through from and every exact parameter, since the model is built from all of them: an importer
    that plans its initialisation, OMSimulator, then sees no algebraic loop).  ``ref``: name -> the
    number the version refers to a variable by (FMI 2.0: its 1-based index in ModelVariables; FMI
    3.0: its value reference); both lists are sorted by it."""
    ms = ET.Element("ModelStructure")
    key = "index" if fmi_version == 2 else "valueReference"
    exact = {ref[r.name] for r in iface.params}
    out_parent = ET.SubElement(ms, "Outputs") if fmi_version == 2 else ms
    for r in iface.outputs:
        attrs = {key: str(ref[r.name]), "dependencies": " ".join(str(k) for k in sorted(ref[d] for d in r.depends_on))}
        if r.depends_on:
            attrs["dependenciesKind"] = " ".join("dependent" for _ in r.depends_on)
        ET.SubElement(out_parent, "Unknown" if fmi_version == 2 else "Output", attrs)
    init_parent = ET.SubElement(ms, "InitialUnknowns") if fmi_version == 2 else ms
    for r in sorted(iface.outputs + iface.calculated, key=lambda r: ref[r.name]):
        deps = " ".join(map(str, sorted({ref[d] for d in r.depends_on} | exact)))
        ET.SubElement(init_parent, "Unknown" if fmi_version == 2 else "InitialUnknown",
                      {key: str(ref[r.name]), "dependencies": deps})
    return ms


LOG_CATEGORIES = (("logStatusWarning", "fmiWarning"), ("logStatusDiscard", "fmiDiscard"),
                  ("logStatusError", "fmiError"), ("logStatusFatal", "fmiFatal"), ("logAll", "every"))


def _start_text(r):
    if r.type == "Boolean":
        return "true" if r.start else "false"
    if r.type == "Integer":
        return str(int(r.start))
    return repr(float(r.start))


def native_model_description(iface, fmi_version, model_name, model_identifier, token, generation_tool):
    """``modelDescription.xml`` (bytes) of a native co-simulation FMU of the interface table ``iface``.

    Value reference = row index (as pythonfmu numbers them), so the native FMU and the pythonfmu one
    can replace each other without changing a connection; descriptions carry the unit as pythonfmu
    writes them.  Start values are written exactly (``repr``; pythonfmu rounds to 16 digits).  FMI 3.0
    adds the independent variable ``time`` (required there) with the next free value reference."""
    t0, t1, h = default_experiment(iface)
    v2 = fmi_version == 2
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0" if v2 else "3.0", "modelName": model_name,
        ("guid" if v2 else "instantiationToken"): token, "description": iface.description,
        "generationTool": generation_tool, "variableNamingConvention": "structured"})
    if v2:
        root.set("numberOfEventIndicators", "0")
        cs = {"modelIdentifier": model_identifier, "needsExecutionTool": "false",
              "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
              "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
              "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "false",
              "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
              "providesDirectionalDerivative": "false"}
    else:
        cs = {"modelIdentifier": model_identifier, "needsExecutionTool": "false",
              "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
              "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
              "providesAdjointDerivatives": "false", "providesPerElementDependencies": "false",
              "canHandleVariableCommunicationStepSize": "true", "maxOutputDerivativeOrder": "0",
              "providesIntermediateUpdate": "false", "mightReturnEarlyFromDoStep": "false",
              "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
              "providesEvaluateDiscreteStates": "false"}
    ET.SubElement(root, "CoSimulation", cs)
    root.append(unit_definitions(iface))
    cats = ET.SubElement(root, "LogCategories")
    for name, what in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", name=name,
                      description=f"Log messages with {what} status." if what != "every" else "Log all messages.")
    ET.SubElement(root, "DefaultExperiment", startTime=repr(float(t0)), stopTime=repr(float(t1)),
                  stepSize=repr(float(h)))
    mv = ET.SubElement(root, "ModelVariables")
    ref = {}
    for vr, r in enumerate(iface.rows):
        desc = f"{r.description} [{r.unit}]" if r.unit else r.description
        attrs = {"name": r.name, "valueReference": str(vr), "description": desc, "causality": r.causality,
                 "variability": r.variability}
        if r.causality == "parameter":
            attrs["initial"] = "exact"
        elif r.causality in ("output", "calculatedParameter"):
            attrs["initial"] = "calculated"
        typ = {"Real": "Float64", "Integer": "Int32"}.get(r.type, r.type) if not v2 else r.type
        if v2:
            sv = ET.SubElement(mv, "ScalarVariable", attrs)
            el = ET.SubElement(sv, r.type)
            if r.start is not None:
                el.set("start", _start_text(r))
            if r.unit:
                el.set("unit", r.unit)
            ref[r.name] = vr + 1  # FMI 2.0 ModelStructure refers to the 1-based index
        else:
            if r.start is not None:
                attrs["start"] = _start_text(r)
            if r.unit:
                attrs["unit"] = r.unit
            ET.SubElement(mv, typ, attrs)
            ref[r.name] = vr
    if not v2:
        ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(iface.rows)),
                                      "causality": "independent", "variability": "continuous",
                                      "description": "simulation time [s]"})
    root.append(model_structure(iface, ref, fmi_version))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def postprocess_model_description(xml_bytes, iface, generation_tool):
    """Return modelDescription.xml with units, ModelStructure and tool information added.

    * ``<UnitDefinitions>`` with the SI base-unit exponents of every unit used, and
      ``unit=`` on every Real;
    * ``description`` on every variable (checked: pythonfmu writes it from the table);
    * ``generationTool``; ``canGetAndSetFMUstate`` / ``canSerializeFMUstate`` true;
    * ``DefaultExperiment``: the step `SYSTEM_STEP` (:func:`default_experiment`);
    * ``ModelStructure`` (`model_structure`): every output with its direct dependencies on inputs
      (``dependencies=""`` = none), and every output and calculated parameter as an initial unknown
      with its dependencies on the inputs and the exact parameters.
    """
    root = ET.fromstring(xml_bytes)
    root.set("generationTool", generation_tool)
    cs = root.find("CoSimulation")
    cs.set("canGetAndSetFMUstate", "true")
    cs.set("canSerializeFMUstate", "true")

    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    root.insert(list(root).index(cs) + 1, unit_definitions(iface))

    index, exact = {}, []
    for k, sv in enumerate(root.find("ModelVariables").findall("ScalarVariable"), start=1):
        if sv.get("initial") == "exact":
            exact.append(k)   # a known of Initialization Mode (FMI 2.0 §2.2.8), as the inputs are
        name = sv.get("name")
        r = iface.by_name.get(name)
        if r is None:
            raise ValueError(f"modelDescription variable {name} is not in the interface table")
        if not sv.get("description"):
            raise ValueError(f"{name} has no description")
        index[name] = k
        if r.type == "Real":
            sv.find("Real").set("unit", r.unit)
    missing = set(iface.by_name) - set(index)
    if missing:
        raise ValueError(f"variables missing from modelDescription: {sorted(missing)}")

    old = root.find("ModelStructure")
    pos = list(root).index(old)
    root.remove(old)
    if exact != sorted(index[r.name] for r in iface.params):
        raise ValueError("the variables with initial=\"exact\" are not the table's parameters")
    root.insert(pos, model_structure(iface, index, 2))

    de = root.find("DefaultExperiment")
    if de is None:
        raise ValueError("modelDescription.xml has no DefaultExperiment (pythonfmu writes one from the table)")
    t0, t1, h = default_experiment(iface)
    de.set("startTime", repr(float(t0)))
    de.set("stopTime", repr(float(t1)))
    de.set("stepSize", repr(float(h)))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def postprocess_fmu(src, dest, iface, generation_tool):
    """Copy the FMU archive ``src`` to ``dest`` with its modelDescription.xml post-processed."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = postprocess_model_description(data, iface, generation_tool)
            zout.writestr(item, data)
    return Path(dest)
