"""Reading an SSP archive: its system structure, parameter sets and the FMUs' model descriptions."""
from __future__ import annotations

import posixpath
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

from master.process import tempdirs
from master.inputs.files import MAX_ARCHIVE_BYTES, InputFileError, check_input_file, check_members
from master.ssp.common import NS, OMS_ANNOTATION, SspError, _parse_value, _q


@dataclass
class SspComponent:
    """One component of an SSD, with its FMU's model description and its bound parameters."""

    name: str
    source: str                                   # archive path of the FMU
    connectors: dict                              # name -> (kind, unit or None) as declared in the SSD
    bindings: list                                # archive paths of the bound SSV files ("" = inline)
    parameters: dict = field(default_factory=dict)  # bound name -> (type, text) (later bindings win)
    bound: dict = field(default_factory=dict)     # binding (as in `bindings`) -> the names it sets
    md: object = None                             # fmpy ModelDescription
    role: str | None = None                       # "vehicle" | "mbej" once checked
    missing: list = field(default_factory=list)   # exchanged variables the FMU lacks (optional ones)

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
    oms_step: float | None = None    # OMSimulator's oms:FixedStepMaster stepSize [s], if given
    missing_parameters: list = field(default_factory=list)  # scenario parameters no component has
    warnings: list = field(default_factory=list)  # what check_ssp found importers may trip over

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


def _time(el, attr, default=None):
    """A time attribute of the SSD [s] as a float; SspError naming it if it is not a number."""
    text = el.get(attr, default)
    try:
        return float(text)
    except (TypeError, ValueError):
        raise SspError(f"SystemStructure.ssd: {attr}={text!r} is not a number (a time in seconds)") from None


def _oms_step(system_element):
    """The stepSize of OMSimulator's fixed-step master in the system's annotations, or None: where
    OMSimulator looks (the first ssc:Annotation of the system's ssd:Annotations, of type
    org.openmodelica, oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster)."""
    first = system_element.find("ssd:Annotations/ssc:Annotation", NS)
    if first is None or first.get("type") != OMS_ANNOTATION:
        return None
    master = first.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
    if master is None or master.get("stepSize") is None:
        return None
    try:
        return float(master.get("stepSize"))
    except ValueError:
        raise SspError(f"oms:FixedStepMaster stepSize {master.get('stepSize')!r} is not a number") from None


def read_ssp(path):
    """Parse an SSP archive and the model descriptions of the FMUs it references.

    Raises `SspError` if the file is not an SSP archive, the SSD is missing or malformed, a
    referenced FMU or parameter file is not in the archive, or an FMU has no readable model
    description, the path is no regular file of bounded size, or the archive or an FMU in it has a
    member an unpacker could write outside its folder (`master.inputs.files`).
    """
    from fmpy import read_model_description

    path = Path(path)
    # a regular file of bounded size (a FIFO would block, /dev/zero never end), no member a runner's
    # unpacker could write outside its folder: checked here, before any tool sees the archive
    try:
        check_input_file(path, "SSP file", MAX_ARCHIVE_BYTES, "an .ssp archive")
    except InputFileError as exc:
        raise SspError(str(exc)) from None
    if not zipfile.is_zipfile(path):
        raise SspError(f"{path} is not an SSP archive (not a ZIP file)")
    tmp = Path(tempdirs.mkdtemp(prefix="mbej-ssp-"))
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(check_members(zf, f"SSP file {str(path)!r}"))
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
                        binding = posixpath.normpath(src)
                        values = _parameter_set(_read_xml(zf, binding, f"component {cname!r}: parameter set"), where)
                    else:
                        binding, values = "", {}
                        for inline in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
                            values.update(_parameter_set(inline, f"component {cname!r}: inline parameters"))
                    comp.bindings.append(binding)
                    comp.bound.setdefault(binding, set()).update(values)
                    comp.parameters.update(values)
                if member not in names:
                    raise SspError(f"component {cname!r}: FMU {source!r} is not in the archive {path.name} "
                                   f"(it holds: {', '.join(sorted(n for n in names if n.endswith('.fmu'))) or 'no FMU'})")
                fmu_file = tmp / f"{cname}.fmu"
                with zf.open(member) as src_fh, fmu_file.open("wb") as dst:
                    shutil.copyfileobj(src_fh, dst)
                try:  # the tools unpack the FMUs inside too
                    with zipfile.ZipFile(fmu_file) as inner:
                        check_members(inner, f"SSP file {str(path)!r}: component {cname!r}: FMU {source!r}")
                except zipfile.BadZipFile:
                    raise SspError(f"component {cname!r}: {source!r} is not a readable FMU: "
                                   f"not a zip archive") from None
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
            system.oms_step = _oms_step(sysel)
            exp = root.find("ssd:DefaultExperiment", NS)
            if exp is not None:
                system.start_time = _time(exp, "startTime", "0.0")
                if exp.get("stopTime") is not None:
                    system.stop_time = _time(exp, "stopTime")
                alg = exp.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
                if alg is not None and alg.get("baseStepSize") is not None:
                    system.step = _time(alg, "baseStepSize")
            return system
    except zipfile.BadZipFile as exc:
        raise SspError(f"{path} is not a valid SSP archive: {exc}") from None
    except InputFileError as exc:  # an unsafe member (check_members)
        raise SspError(str(exc)) from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
