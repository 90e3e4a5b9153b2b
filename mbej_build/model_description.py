"""Build-time side of the FMI interface tables (not shipped in the FMUs).

From an ``mbej_common.fmi_table.Interface``: the README section "## FMI interface"
(:func:`readme_section`, kept in each package README by ``python -m mbej_build --readme``
and checked by a test) and the post-processing of pythonfmu's ``modelDescription.xml``
(:func:`postprocess_fmu`): units, ``ModelStructure`` dependencies, ``generationTool``, state
capabilities, the default experiment's communication step.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from mbej_common.fmi_table import UNITS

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
    t0, t1, h = iface.default_experiment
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




def postprocess_model_description(xml_bytes, iface, generation_tool):
    """Return modelDescription.xml with units, ModelStructure and tool information added.

    * ``<UnitDefinitions>`` with the SI base-unit exponents of every unit used, and
      ``unit=`` on every Real;
    * ``description`` on every variable (checked: pythonfmu writes it from the table);
    * ``generationTool``; ``canGetAndSetFMUstate`` / ``canSerializeFMUstate`` true;
    * ``ModelStructure``: every output with its direct dependencies on inputs at a communication
      point (``dependencies=""`` = none; FMI 2.0 §2.2.8: the knowns there are the inputs), and every
      output and calculated parameter as an initial unknown with its dependencies on the knowns of
      Initialization Mode, the inputs and the variables with ``initial="exact"``: the inputs its
      output feeds through from, and every parameter (all are exact, and the model is built from
      all of them when an output is first read), so an importer sees that the vehicle's contact
      quantities depend on its beam inputs there too and nothing of the joint on its forces;
    * ``DefaultExperiment``: the step `SYSTEM_STEP` (:func:`default_experiment`).
    """
    root = ET.fromstring(xml_bytes)
    root.set("generationTool", generation_tool)
    cs = root.find("CoSimulation")
    cs.set("canGetAndSetFMUstate", "true")
    cs.set("canSerializeFMUstate", "true")

    used = sorted({r.unit for r in iface.rows if r.unit}, key=list(UNITS).index)
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    units = ET.Element("UnitDefinitions")
    for u in used:
        el = ET.SubElement(units, "Unit", name=u)
        ET.SubElement(el, "BaseUnit", {k: str(v) for k, v in UNITS[u].items()})
    root.insert(list(root).index(cs) + 1, units)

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
    ms = ET.Element("ModelStructure")
    outs = ET.SubElement(ms, "Outputs")
    for r in iface.outputs:
        attrs = {"index": str(index[r.name]),
                 "dependencies": " ".join(str(k) for k in sorted(index[d] for d in r.depends_on))}
        if r.depends_on:
            attrs["dependenciesKind"] = " ".join("dependent" for _ in r.depends_on)
        ET.SubElement(outs, "Unknown", attrs)
    init = ET.SubElement(ms, "InitialUnknowns")  # outputs and calculated parameters, by index (FMI 2.0 §2.2.8)
    if exact != sorted(index[r.name] for r in iface.params):
        raise ValueError("the variables with initial=\"exact\" are not the table's parameters")
    for r in sorted(iface.outputs + iface.calculated, key=lambda r: index[r.name]):
        deps = sorted({index[d] for d in r.depends_on} | set(exact))   # ordered by index (FMI 2.0)
        ET.SubElement(init, "Unknown", {"index": str(index[r.name]), "dependencies": " ".join(map(str, deps))})
    root.insert(pos, ms)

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
