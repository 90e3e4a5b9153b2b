"""The two FMUs as an SSP 1.0 system: ``mbej-cosim export-ssp | check-ssp | run-ssp``.

An exported archive holds

    SystemStructure.ssd     components ``vehicle`` and ``mbej``, every coupling connection, a
                            DefaultExperiment (start 0, stop = the crossing's stop time, the
                            communication step as an OSP ``FixedStepAlgorithm`` annotation)
    resources/vehicle.fmu   MbejVehicle
    resources/mbej.fmu      MbejJoint
    resources/scenario.ssv  the scenario's parameters, one set bound to *both* components

The parameter set uses the FMUs' bare variable names (SI units).  The two FMUs share the names
of the quantities they must agree on (``B``, ``BZ``, ``HZ``, ``dt``), so each appears once in the
set and cannot differ between them; every other name exists in one FMU only, and SSP says a
component ignores the names it does not have (libcosim logs each one at warning level).

Couplings (``master.cosim``): vehicle ``y_beam_<W>_<i>``, ``v_beam_<W>_<i>`` <- mbej outputs of the
same name; mbej ``F_<W>_<i>``, ``x_<W>`` <- vehicle outputs of the same name.  The vehicle's contact
forces feed through from its beam inputs; the joint's outputs do not depend on its forces (only on
``x_<W>``), so a plain Jacobi master with held inputs (libcosim's fixed-step algorithm, fmpy's SSP
runner) has no algebraic loop to solve.

`check_ssp` validates an archive against the FMUs' model descriptions and against the interface
our master expects; `run_libcosim` and `run_fmpy` run one and return the recorded outputs.
"""
from __future__ import annotations

import dataclasses
import math
import posixpath
import shutil
import tempfile
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from .cosim import BEAM_NAMES, FORCE_NAMES, PATH_NAMES, expected_joint, expected_vehicle, joint_parameters, \
    vehicle_parameters
from .scenario import Scenario, ScenarioError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

VEHICLE, JOINT = "vehicle", "mbej"          # component names in an exported SSD
MODEL_NAMES = {VEHICLE: "MbejVehicle", JOINT: "MbejJoint"}
SHARED = ("B", "BZ", "HZ", "dt")            # parameters both FMUs have; they must agree
SSV_PATH = "resources/scenario.ssv"
# outputs exposed as SSD connectors besides the couplings (what a user plots); the lazily computed
# bearing forces of the joint are left out so that a runner reading every connector stays cheap
RESULT_OUTPUTS = {
    VEHICLE: [f"F_{w}" for w in ("FL", "FR", "RL", "RR")] + ["z_front", "z_rear"]
             + [f"{q}_{w}" for q in ("y_w", "acc_w", "a") for w in ("FL", "FR", "RL", "RR")],
    JOINT: [f"y_mon_{i}" for i in range(1, 6)],
}


class SspError(ScenarioError):
    """An SSP archive is malformed or does not describe our system (the message names the part)."""


class SspRunError(RuntimeError):
    """A tool failed while running an SSP archive."""


def coupling_connections():
    """Every coupling of the system: (start element, start connector, end element, end connector)."""
    return ([(JOINT, n, VEHICLE, n) for n in BEAM_NAMES]
            + [(VEHICLE, n, JOINT, n) for n in FORCE_NAMES + PATH_NAMES])


def scenario_parameters(sc: Scenario):
    """One parameter set for both FMUs: name -> value (SI); the shared names must agree."""
    pv, pj = vehicle_parameters(sc), joint_parameters(sc)
    for name in set(pv) & set(pj):
        if pv[name] != pj[name]:  # pragma: no cover - vehicle_parameters/joint_parameters guarantee it
            raise ScenarioError(f"parameter {name} differs between vehicle ({pv[name]!r}) and joint ({pj[name]!r})")
    return {**pv, **pj}


# ---------------------------------------------------------------------------------------- helpers
def _unit_of(v):
    """Unit of a model-description variable (its own or its declared type's), or None."""
    if v.unit is not None:
        return v.unit
    return v.declaredType.unit if v.declaredType is not None else None


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def _format_value(typ, value):
    if typ == "Real":
        return repr(float(value))
    if typ == "Integer":
        return str(int(value))
    if typ == "Boolean":
        return "true" if value else "false"
    raise SspError(f"parameter type {typ} is not supported")


def _parse_value(typ, text, where):
    try:
        if typ == "Real":
            return float(text)
        if typ == "Integer":
            return int(text)
        if typ == "Boolean":
            if text.strip().lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return text.strip().lower() in ("true", "1")
        return text
    except (TypeError, ValueError):
        raise SspError(f"{where}: value {text!r} is not a valid {typ}") from None


def _units_element(parent, tag, units, unit_defs):
    """Append ``<tag>`` with one ssc:Unit per name used (base units from the FMUs' UnitDefinitions)."""
    if not units:
        return
    el = ET.SubElement(parent, tag)
    for name in sorted(units):
        u = ET.SubElement(el, _q("ssc", "Unit"), name=name)
        bu = ET.SubElement(u, _q("ssc", "BaseUnit"))
        base = unit_defs.get(name)
        if base is not None:
            for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                if getattr(base, k, 0):
                    bu.set(k, str(getattr(base, k)))
            if getattr(base, "factor", 1.0) != 1.0:
                bu.set("factor", repr(base.factor))
            if getattr(base, "offset", 0.0) != 0.0:
                bu.set("offset", repr(base.offset))


def _xml_bytes(root):
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# ---------------------------------------------------------------------------------------- export
def export_ssp(sc: Scenario, out, step=2e-4, fmu_dir="fmus", fmu_paths=None, name="mbej_crossing"):
    """Write the system for scenario ``sc`` as an SSP 1.0 archive.

    Parameters
    ----------
    sc : Scenario
    out : str or Path
        The ``.ssp`` file to write.
    step : float
        Communication step [s] of the OSP FixedStepAlgorithm annotation; an integer multiple of
        ``sc.dt``.
    fmu_dir : str or Path
        Where the FMUs are built (only if stale) when ``fmu_paths`` is not given.
    fmu_paths : dict, optional
        ``{"vehicle": Path, "mbej": Path}`` to ship instead.

    Returns
    -------
    Path
    """
    from fmpy import read_model_description

    sc.validate()
    ratio = step / sc.dt
    if not (step > 0 and abs(ratio - round(ratio)) < 1e-9 * ratio and round(ratio) >= 1):
        raise ScenarioError(f"parameter step = {step!r} s is out of range: it must be a positive integer "
                            f"multiple of the internal step dt = {sc.dt!r} s")
    if fmu_paths is None:
        from .build import build_fmus
        fmu_paths = build_fmus(fmu_dir)
    sources = {VEHICLE: Path(fmu_paths["vehicle"]), JOINT: Path(fmu_paths["mbej"])}
    mds = {c: read_model_description(str(p), validate=False) for c, p in sources.items()}
    expected = {VEHICLE: expected_vehicle(sc), JOINT: expected_joint(sc)}
    from .simulator import InterfaceError, check_interface
    for c, md in mds.items():
        try:
            check_interface(md, expected[c], c)
        except InterfaceError as exc:
            raise SspError(f"cannot export: {exc}") from None
    unit_defs = {}
    for md in mds.values():
        for u in md.unitDefinitions:
            unit_defs.setdefault(u.name, u.baseUnit)

    params = scenario_parameters(sc)
    # ------------------------------------------------------------------ SSV
    ps = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name="scenario")
    ps.set("description", f"crossing at {sc.speed_kmh:g} km/h, gap B = {sc.joint.B * 1e3:g} mm, "
                          f"left-rear wheel path x = {sc.wheel_x:g} m (SI units; bound to both components)")
    plist = ET.SubElement(ps, _q("ssv", "Parameters"))
    ssv_units = set()
    for pname, value in params.items():
        v = next(v for md in mds.values() for v in md.modelVariables if v.name == pname)
        p = ET.SubElement(plist, _q("ssv", "Parameter"), name=pname)
        if v.description:
            p.set("description", v.description)
        el = ET.SubElement(p, _q("ssv", v.type), value=_format_value(v.type, value))
        unit = _unit_of(v)
        if v.type == "Real" and unit:
            el.set("unit", unit)
            ssv_units.add(unit)
    _units_element(ps, _q("ssv", "Units"), ssv_units, unit_defs)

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
        ET.SubElement(binds, _q("ssd", "ParameterBinding"), source=SSV_PATH,
                      type="application/x-ssp-parameter-set")
    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for s_el, s_con, e_el, e_con in coupling_connections():
        ET.SubElement(conns, _q("ssd", "Connection"), startElement=s_el, startConnector=s_con,
                      endElement=e_el, endConnector=e_con)
    _units_element(ssd, _q("ssd", "Units"), ssd_units, unit_defs)
    exp = ET.SubElement(ssd, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(sc.stop_time))
    ann = ET.SubElement(ET.SubElement(exp, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        type="com.opensimulationplatform")
    ET.SubElement(ET.SubElement(ann, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                  baseStepSize=repr(float(step)))

    out = Path(out)
    if out.parent != Path(""):
        out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", _xml_bytes(ssd))
        zf.writestr(SSV_PATH, _xml_bytes(ps))
        for c, path in sources.items():
            zf.write(path, f"resources/{path.name}")
    tmp.replace(out)
    return out


# ---------------------------------------------------------------------------------------- read
@dataclass
class SspComponent:
    """One component of an SSD, with its FMU's model description and its bound parameters."""

    name: str
    source: str                                   # archive path of the FMU
    connectors: dict                              # name -> (kind, unit or None) as declared in the SSD
    bindings: list                                # archive paths of the bound SSV files ("" = inline)
    parameters: dict = field(default_factory=dict)  # bound name -> (type, text) (later bindings win)
    md: object = None                             # fmpy ModelDescription
    role: str | None = None                       # "vehicle" | "mbej" once checked

    @property
    def variables(self):
        return {v.name: v for v in self.md.modelVariables}

    def effective_parameters(self):
        """Value of every FMU parameter the bindings set or the FMU starts with (name -> value)."""
        out = {}
        for name, v in self.variables.items():
            if v.causality != "parameter":
                continue
            if name in self.parameters:
                typ, text = self.parameters[name]
                out[name] = _parse_value(v.type, text, f"component {self.name!r}: parameter {name!r}")
            elif v.start is not None:
                out[name] = _parse_value(v.type, v.start, f"component {self.name!r}: start of {name!r}")
        return out


@dataclass
class SspSystem:
    """What an SSP archive describes."""

    path: Path
    name: str
    components: dict                 # name -> SspComponent (document order)
    connections: list                # (start element, start connector, end element, end connector)
    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None        # OSP FixedStepAlgorithm baseStepSize [s], if given

    def by_role(self, role):
        for c in self.components.values():
            if c.role == role:
                return c
        raise SspError(f"{self.path}: no {role} component")


def _read_xml(zf, member, what):
    try:
        with zf.open(member) as fh:
            return ET.parse(fh).getroot()
    except KeyError:
        raise SspError(f"{what} {member!r} is not in the archive") from None
    except ET.ParseError as exc:
        raise SspError(f"{what} {member!r} is not well-formed XML: {exc}") from None


def _parameter_set(root, where):
    if root.tag != _q("ssv", "ParameterSet"):
        raise SspError(f"{where}: root element is {root.tag!r}, not ssv:ParameterSet")
    out = {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        pname = p.get("name")
        for typ in ("Real", "Integer", "Boolean", "String"):
            el = p.find(f"ssv:{typ}", NS)
            if el is not None:
                out[pname] = (typ, el.get("value"))
                break
        else:
            raise SspError(f"{where}: parameter {pname!r} has no Real/Integer/Boolean/String value")
    return out


def read_ssp(path):
    """Parse an SSP archive and the model descriptions of the FMUs it references.

    Raises `SspError` if the file is not an SSP archive, the SSD is missing or malformed, a
    referenced FMU or parameter file is not in the archive, or an FMU has no readable model
    description.
    """
    from fmpy import read_model_description

    path = Path(path)
    if not path.is_file():
        raise SspError(f"SSP file {str(path)!r} does not exist")
    if not zipfile.is_zipfile(path):
        raise SspError(f"{path} is not an SSP archive (not a ZIP file)")
    tmp = Path(tempfile.mkdtemp(prefix="mbej-ssp-"))
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            root = _read_xml(zf, "SystemStructure.ssd", "system structure")
            if root.tag != _q("ssd", "SystemStructureDescription"):
                raise SspError(f"{path}: SystemStructure.ssd has root {root.tag!r}, not ssd:SystemStructureDescription")
            sysel = root.find("ssd:System", NS)
            if sysel is None:
                raise SspError(f"{path}: SystemStructure.ssd has no ssd:System")
            components = {}
            for c in sysel.findall("ssd:Elements/ssd:Component", NS):
                cname, source = c.get("name"), c.get("source")
                if not cname or not source:
                    raise SspError(f"{path}: a component has no name or no source")
                member = posixpath.normpath(source)
                connectors = {}
                for con in c.findall("ssd:Connectors/ssd:Connector", NS):
                    typ = next((t for t in con if t.tag.startswith(f"{{{NS['ssc']}}}")), None)
                    connectors[con.get("name")] = (con.get("kind"), typ.get("unit") if typ is not None else None)
                comp = SspComponent(cname, member, connectors, [])
                for b in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                    src = b.get("source")
                    if src is not None:
                        where = f"component {cname!r}: parameter set {src!r}"
                        comp.bindings.append(posixpath.normpath(src))
                        comp.parameters.update(_parameter_set(_read_xml(zf, posixpath.normpath(src),
                                                                        f"component {cname!r}: parameter set"), where))
                    else:
                        comp.bindings.append("")
                        for inline in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
                            comp.parameters.update(_parameter_set(inline, f"component {cname!r}: inline parameters"))
                if member not in names:
                    raise SspError(f"component {cname!r}: FMU {source!r} is not in the archive {path.name} "
                                   f"(it holds: {', '.join(sorted(n for n in names if n.endswith('.fmu'))) or 'no FMU'})")
                fmu_file = tmp / f"{cname}.fmu"
                with zf.open(member) as src_fh, fmu_file.open("wb") as dst:
                    shutil.copyfileobj(src_fh, dst)
                try:
                    comp.md = read_model_description(str(fmu_file), validate=False)
                except Exception as exc:  # noqa: BLE001 - fmpy raises plain exceptions for bad FMUs
                    raise SspError(f"component {cname!r}: {source!r} is not a readable FMU: {exc}") from None
                components[cname] = comp
            connections = []
            for con in sysel.findall("ssd:Connections/ssd:Connection", NS):
                connections.append((con.get("startElement"), con.get("startConnector"),
                                    con.get("endElement"), con.get("endConnector")))
            system = SspSystem(path, root.get("name", ""), components, connections)
            exp = root.find("ssd:DefaultExperiment", NS)
            if exp is not None:
                system.start_time = float(exp.get("startTime", 0.0))
                if exp.get("stopTime") is not None:
                    system.stop_time = float(exp.get("stopTime"))
                alg = exp.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
                if alg is not None and alg.get("baseStepSize") is not None:
                    system.step = float(alg.get("baseStepSize"))
            return system
    except zipfile.BadZipFile as exc:
        raise SspError(f"{path} is not a valid SSP archive: {exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# ---------------------------------------------------------------------------------------- check
def _role(comp: SspComponent):
    for role, model in MODEL_NAMES.items():
        if comp.md.modelName == model:
            return role
    if comp.name in MODEL_NAMES:
        return comp.name
    raise SspError(f"component {comp.name!r}: FMU {comp.source!r} is model {comp.md.modelName!r}, neither of "
                   f"ours ({', '.join(MODEL_NAMES.values())})")


def _round12(x):
    """x to 12 significant digits: undoes the round-off of km/h -> m/s -> km/h and of d_out."""
    return float(f"{x:.12g}")


def scenario_from_ssp(system: SspSystem):
    """The Scenario the archive's parameters describe (validated; d_out from the stop time)."""
    from mbej_fmu.params import MBEJParams
    from vehicle_fmu.params import VehicleParams

    pv = system.by_role(VEHICLE).effective_parameters()
    pj = system.by_role(JOINT).effective_parameters()
    for name in SHARED:
        if name in pv and name in pj and pv[name] != pj[name]:
            raise SspError(f"parameter {name!r} differs between the components: vehicle {pv[name]!r}, "
                           f"mbej {pj[name]!r}; both FMUs must see the same value")

    def pick(cls, values):
        return {f.name: values[f.name] for f in dataclasses.fields(cls) if f.name in values}

    try:
        vehicle = VehicleParams(**pick(VehicleParams, pv))
        joint = MBEJParams(**pick(MBEJParams, pj))
        speed = _round12(pv["v"] * 3.6)
        sc = Scenario(vehicle=vehicle, joint=joint, speed_kmh=speed, wheel_x=pv["x_LR"], belt=bool(pv["belt"]),
                      patch="variable" if pv["patch_variable"] else "static", dt=pv["dt"], d_in=-pv["z_start"],
                      x_monitor=pj["x_monitor"])
    except KeyError as exc:
        raise SspError(f"parameter {exc.args[0]!r} has neither a bound value nor a start value") from None
    if system.stop_time is not None:
        d_out = _round12(system.stop_time * sc.v - sc.d_in - sc.W - sc.wheelbase)
        if not d_out >= sc.vehicle.r0:
            need = (sc.d_in + sc.W + sc.vehicle.r0 + sc.wheelbase) / sc.v
            raise SspError(f"{system.path.name}: DefaultExperiment stopTime = {system.stop_time!r} s ends before "
                           f"the rear tire has left the joint (W = {sc.W:g} m at B = {sc.joint.B:g} m); "
                           f"it must be >= {need:.6g} s")
        sc = dataclasses.replace(sc, d_out=d_out)
    if sc.x_monitor == sc.wheel_x:
        sc = dataclasses.replace(sc, x_monitor=None)
    try:
        return sc.validate()
    except ScenarioError as exc:
        raise SspError(f"{system.path.name}: {exc}") from None


def check_ssp(path):
    """Validate an SSP archive as a system of our two FMUs; returns the `SspSystem`.

    Checks, each failure an `SspError` naming the part: the archive and SSD parse, every
    referenced FMU and parameter set is in the archive, each FMU is one of ours and offers the
    interface our master expects (`master.simulator.check_interface`), every connection joins an
    existing output to an existing input of equal units (read from the model descriptions; a
    unit declared on an SSD connector must match the FMU's too), every coupling input of ours is
    connected from its partner, the shared parameters agree and all values are in range.
    """
    from .simulator import InterfaceError, check_interface

    system = read_ssp(path)
    if len(system.components) != 2:
        raise SspError(f"{system.path.name}: {len(system.components)} components "
                       f"({', '.join(system.components) or 'none'}); expected 2 (vehicle and mbej)")
    for comp in system.components.values():
        comp.role = _role(comp)
    roles = sorted(c.role for c in system.components.values())
    if roles != sorted(MODEL_NAMES):
        raise SspError(f"{system.path.name}: components are {', '.join(roles)}; expected one vehicle and one mbej")
    sc0 = Scenario()
    for comp in system.components.values():
        expected = expected_vehicle(sc0) if comp.role == VEHICLE else expected_joint(sc0)
        try:
            check_interface(comp.md, expected, f"component {comp.name!r} ({comp.source})")
        except InterfaceError as exc:
            raise SspError(str(exc)) from None
    # connections
    seen_inputs = {}
    for s_el, s_con, e_el, e_con in system.connections:
        label = f"connection {s_el}.{s_con} -> {e_el}.{e_con}"
        ends = []
        for el, con, causality in ((s_el, s_con, "output"), (e_el, e_con, "input")):
            comp = system.components.get(el)
            if comp is None:
                raise SspError(f"{label}: no component named {el!r}")
            v = comp.variables.get(con)
            if v is None:
                raise SspError(f"{label}: FMU {comp.md.modelName} ({comp.name}) has no variable {con!r}")
            if v.causality != causality:
                raise SspError(f"{label}: {el}.{con} has causality {v.causality!r}, a connection "
                               f"{'starts at an output' if causality == 'output' else 'ends at an input'}")
            if con not in comp.connectors:
                raise SspError(f"{label}: component {el!r} declares no connector {con!r} in the SSD")
            declared = comp.connectors[con][1]
            if declared is not None and declared != _unit_of(v):
                raise SspError(f"{label}: connector {el}.{con} is declared in unit {declared!r}, "
                               f"the FMU's variable is in {_unit_of(v)!r}")
            ends.append(_unit_of(v))
        if ends[0] != ends[1]:
            raise SspError(f"{label}: units differ: {s_el}.{s_con} is in {ends[0]!r}, {e_el}.{e_con} in "
                           f"{ends[1]!r} (our FMUs exchange SI values: connect equal units)")
        if (e_el, e_con) in seen_inputs:
            raise SspError(f"{label}: input {e_el}.{e_con} is already connected from {seen_inputs[(e_el, e_con)]}")
        seen_inputs[(e_el, e_con)] = f"{s_el}.{s_con}"
    names = {c.role: c.name for c in system.components.values()}
    missing = []
    for s_role, s_con, e_role, e_con in coupling_connections():
        got = seen_inputs.get((names[e_role], e_con))
        if got != f"{names[s_role]}.{s_con}":
            missing.append(f"{names[s_role]}.{s_con} -> {names[e_role]}.{e_con}")
    if missing:
        raise SspError(f"{system.path.name}: {len(missing)} coupling connection(s) missing or miswired, e.g. "
                       f"{', '.join(missing[:3])}")
    scenario_from_ssp(system)
    return system


# ---------------------------------------------------------------------------------------- run
@dataclass
class SspResult:
    """Recorded outputs of a run: t (n,), and name -> (n,) per recorded variable."""

    tool: str
    t: np.ndarray
    values: dict
    wall_time: float

    def peaks(self):
        """Peak tire forces (FL, FR, RL, RR) [N] and peak centre-beam deflections (CB 1..5, down +) [m]."""
        F = np.array([self.values[f"{VEHICLE}.F_{w}"] for w in ("FL", "FR", "RL", "RR")])
        y = np.array([self.values[f"{JOINT}.y_mon_{i}"] for i in range(1, 6)])
        return {"F_tire_max": F.max(axis=1), "deflection_max": (-y).max(axis=1)}


def _recorded(system):
    v, j = system.by_role(VEHICLE), system.by_role(JOINT)
    return [(v.name, n, f"{VEHICLE}.{n}") for n in RESULT_OUTPUTS[VEHICLE]] + \
           [(j.name, n, f"{JOINT}.{n}") for n in RESULT_OUTPUTS[JOINT]]


def _grid(system, step, stop):
    step = system.step if step is None else step
    stop = system.stop_time if stop is None else stop
    if step is None or stop is None:
        raise SspError(f"{system.path.name}: give the communication step and stop time "
                       "(the SSD's DefaultExperiment has none)")
    if not (step > 0 and stop > 0):
        raise SspError(f"step = {step!r} s and stop = {stop!r} s must be > 0")
    step_ns = int(round(step * 1e9))
    n = int(math.ceil(stop / step - 1e-9))
    return step_ns, n


def run_libcosim(path, step=None, stop=None, check=True):
    """Run an SSP archive in libcosim (fixed-step Jacobi, inputs held); record every step.

    ``step`` [s] (rounded to whole ns) and ``stop`` [s] default to the SSD's DefaultExperiment;
    the run takes ceil(stop / step) steps.
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    system = check_ssp(path) if check else read_ssp(path)
    step_ns, n = _grid(system, step, stop)
    log_output_level(CosimLogLevel.ERROR)  # the shared parameter set's names unknown to a component
    try:
        ex = CosimExecution.from_ssp_file(str(Path(path).resolve()), step_size=step_ns)
    except AssertionError:
        from libcosimpy._internal import get_last_error_message
        raise SspRunError(f"libcosim could not load {path}: {get_last_error_message()}") from None
    # a time-series observer exposes only the variables it records (a last-value observer reads
    # every output at every step, also the joint's bearing forces that are computed on request)
    obs = CosimObserver.create_time_series(buffer_size=n + 16)
    ex.add_observer(obs)
    index = {info.name.decode(): info.index for info in ex.slave_infos()}
    refs = {}
    recorded = _recorded(system)
    for slave, var, _ in recorded:
        if slave not in refs:
            refs[slave] = {v.name.decode(): v.reference for v in ex.slave_variables(index[slave])}
        obs.start_time_series(index[slave], refs[slave][var], CosimVariableType.REAL)
    t0 = time.perf_counter()
    if not ex.step(n):
        from libcosimpy._internal import get_last_error_message
        raise SspRunError(f"libcosim failed before t = {n * step_ns * 1e-9:g} s: {get_last_error_message()}")
    wall = time.perf_counter() - t0
    ex.stop()
    rec = np.empty((n, len(recorded)))
    for k, (slave, var, _) in enumerate(recorded):
        times, steps, samples = obs.time_series_real_samples(index[slave], refs[slave][var], from_step=1,
                                                            sample_count=n)
        if len(samples) != n or steps[0] != 1 or steps[-1] != n:
            raise SspRunError(f"libcosim recorded {len(samples)} samples of {slave}.{var}, expected {n}")
        rec[:, k] = samples
    t = np.arange(1, n + 1) * (step_ns * 1e-9)
    return SspResult("libcosim", t, {key: rec[:, k] for k, (_, _, key) in enumerate(_recorded(system))}, wall)


def fmpy_parameter_set(system: SspSystem):
    """The archive's bound parameters as the `fmpy.ssp.ssd.ParameterSet` that `simulate_ssp` wants.

    fmpy's runner does not apply the SSD's ParameterBindings itself: it takes one set with
    hierarchical names (``vehicle.B``).  Names a component does not have are dropped (SSP ignores
    them; fmpy would fail on them), and Boolean values become 1.0/0.0 (fmpy 0.3.32 tests
    ``value != 0.0``, which makes the text "false" true).
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet

    params = []
    for comp in system.components.values():
        variables = comp.variables
        for name, (typ, text) in comp.parameters.items():
            v = variables.get(name)
            if v is None or v.causality not in ("parameter", "input"):
                continue
            value = _parse_value(v.type, text, f"component {comp.name!r}: parameter {name!r}")
            if v.type == "Boolean":
                value = 1.0 if value else 0.0
            params.append(Parameter(name=f"{comp.name}.{name}", type=v.type, value=value))
    return ParameterSet(name="scenario", parameters=params)


def run_fmpy(path, step=None, stop=None, check=True):
    """Run an SSP archive with ``fmpy.ssp.simulation.simulate_ssp`` (Jacobi, inputs held).

    fmpy starts every connector at 0.0 instead of the FMUs' start values: over the first step the
    joint sees wheel paths x_<W> = 0 and zero forces and the vehicle zero beam inputs.  Both
    FMUs start at rest and the tires start on the approach deck (the scenario requires d_in >= r0),
    so the joint's state stays exactly zero over that step whatever x it is given, and from the
    second step on every input is the partner's real output.  fmpy's clock is a running sum
    (``time += step``), so the times passed to doStep drift from n h by round-off (1e-14 s here;
    the FMUs accept a communication point within a relative 1e-9 of their own).  The returned
    times are the ends of the steps (fmpy labels each row with the step's start).
    """
    from fmpy.ssp.simulation import simulate_ssp

    system = check_ssp(path) if check else read_ssp(path)
    step_ns, n = _grid(system, step, stop)
    h = step_ns * 1e-9
    for slave, var, _ in _recorded(system):  # fmpy records connectors only
        if var not in system.components[slave].connectors:
            raise SspError(f"{system.path.name}: component {slave!r} declares no connector {var!r}; fmpy's runner "
                           f"records only connectors (declare {', '.join(RESULT_OUTPUTS[system.components[slave].role])})")
    t0 = time.perf_counter()
    try:
        res = simulate_ssp(str(path), start_time=0.0, stop_time=(n - 0.5) * h, step_size=h,
                           parameter_set=fmpy_parameter_set(system))
    except Exception as exc:  # noqa: BLE001 - fmpy raises plain exceptions
        raise SspRunError(f"fmpy's SSP runner failed on {path}: {exc}") from None
    wall = time.perf_counter() - t0
    values = {key: np.asarray(res[f"{slave}.{var}"], float) for slave, var, key in _recorded(system)}
    return SspResult("fmpy", np.asarray(res["time"], float) + h, values, wall)


RUNNERS = {"libcosim": run_libcosim, "fmpy": run_fmpy}


# ---------------------------------------------------------------------------------------- CLI
def cmd_export(args):
    sc = _scenario(args)
    out = export_ssp(sc, args.out, step=args.step, fmu_dir=args.fmu_dir)
    print(f"wrote {out}: vehicle + mbej, {len(coupling_connections())} connections, parameter set "
          f"{SSV_PATH}, stop time {sc.stop_time:.6g} s, communication step {args.step:g} s")
    return 0


def _scenario(args):
    from .cli import scenario_from_args
    return scenario_from_args(args)


def cmd_check(args):
    system = check_ssp(args.file)
    sc = scenario_from_ssp(system)
    comps = ", ".join(f"{c.name} = {c.md.modelName} ({c.source})" for c in system.components.values())
    print(f"{args.file}: OK: {comps}; {len(system.connections)} connections, all couplings connected, units agree")
    print(f"scenario: {sc.speed_kmh:g} km/h, gap {sc.joint.B * 1e3:g} mm, k1 {sc.joint.k1 / 1e6:g} kN/mm, "
          f"left-rear wheel path x = {sc.wheel_x:g} m; stop {system.stop_time} s, step {system.step} s")
    return 0


def cmd_run(args):
    import json

    try:
        res = RUNNERS[args.tool](args.file, step=args.step, stop=args.stop)
    except SspRunError as exc:
        import sys
        print(f"mbej-cosim: error: {exc}", file=sys.stderr)
        return 1
    pk = res.peaks()
    summary = {"tool": res.tool, "steps": len(res.t), "stop_time": float(res.t[-1]), "wall_time_s": res.wall_time,
               "F_tire_max_N": dict(zip(("FL", "FR", "RL", "RR"), map(float, pk["F_tire_max"]))),
               "deflection_max_m": {f"CB{i}": float(d) for i, d in enumerate(pk["deflection_max"], 1)}}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{res.tool}: {summary['steps']} steps to t = {summary['stop_time']:.6g} s in {res.wall_time:.2f} s")
        print("peak tire force [kN]:      " + "  ".join(f"{k} {v / 1e3:8.3f}" for k, v in summary["F_tire_max_N"].items()))
        print("peak CB deflection [mm]:   " + "  ".join(f"{k} {v * 1e3:7.4f}" for k, v in summary["deflection_max_m"].items()))
    return 0


def add_parser(sub):
    from .cli import add_scenario_options

    p = sub.add_parser("export-ssp", help="write the two FMUs and the scenario as an SSP 1.0 archive")
    add_scenario_options(p)
    p.add_argument("--out", required=True, metavar="FILE", help="the .ssp archive to write")
    p.add_argument("--step", type=float, default=2e-4, metavar="S",
                   help="communication step written for libcosim (OSP annotation) [s] (default 2e-4)")
    p.add_argument("--fmu-dir", dest="fmu_dir", default="fmus", metavar="DIR", help="where the FMUs are built")
    p.set_defaults(handler=cmd_export)

    c = sub.add_parser("check-ssp", help="validate an SSP archive of the vehicle and MBEJ FMUs")
    c.add_argument("file", metavar="FILE")
    c.set_defaults(handler=cmd_check)

    r = sub.add_parser("run-ssp", help="check an SSP archive, run it in libcosim or fmpy, print the peaks")
    r.add_argument("file", metavar="FILE")
    r.add_argument("--tool", choices=list(RUNNERS), default="libcosim", help="which tool runs it (default libcosim)")
    r.add_argument("--step", type=float, metavar="S", help="communication step [s] (default: the SSD's)")
    r.add_argument("--stop", type=float, metavar="S", help="stop time [s] (default: the SSD's)")
    r.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    r.set_defaults(handler=cmd_run)
