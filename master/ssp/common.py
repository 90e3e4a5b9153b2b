"""Names, errors and the parameter sets of an SSP system of our two FMUs."""
from __future__ import annotations

from decimal import Decimal
from xml.etree import ElementTree as ET

from master.coupling.contract import JOINT_OUT, SHARED_PARAMETERS, VEHICLE_OUT, coupling_pairs, joint_parameters, vehicle_parameters
from master.inputs.scenario import Scenario, ScenarioError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    # OMSimulator's annotations (the namespace its exporter declares, src/OMSimulatorLib/Snapshot.cpp); its
    # importer matches the prefixed names "ssc:Annotation", "oms:Annotations", ... literally (pugixml), so
    # the prefixes must be exactly these
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

VEHICLE, JOINT = "vehicle", "mbej"          # component names in an exported SSD
MODEL_NAMES = {VEHICLE: "MbejVehicle", JOINT: "MbejJoint"}
SHARED = SHARED_PARAMETERS                  # parameters both FMUs have; they must agree
# one parameter set per component, holding only that component's names (OMSimulator stops applying a
# set at the first name its component lacks); every set is named PARAMETER_SET, because ecos applies
# the sets of one name to all components (ecos simulate --parameterSet scenario)
SSV_PATHS = {VEHICLE: "resources/vehicle.ssv", JOINT: "resources/mbej.ssv"}
PARAMETER_SET = "scenario"
OSP_ANNOTATION = "com.opensimulationplatform"  # libcosim, ecos: osp:FixedStepAlgorithm baseStepSize
OMS_ANNOTATION = "org.openmodelica"            # OMSimulator: system type and master (Model::getSystemType)
OMS_MASTER = "oms-ma"                          # OMSimulator's fixed-step master (SystemWC::setSolverMethod)
OMS_TOLERANCE = 1e-4                           # oms:FixedStepMaster relativeTolerance (required; unused by it)
# outputs exposed as SSD connectors besides the couplings (what a user plots); the lazily computed
# bearing forces of the joint are left out so that a runner reading every connector stays cheap
RESULT_OUTPUTS = {
    VEHICLE: [n for s in VEHICLE_OUT.signals if s.key != "F_beam" for n in s.names],
    JOINT: JOINT_OUT["y_mon"].names,
}


class SspError(ScenarioError):
    """An SSP archive is malformed or does not describe our system (the message names the part)."""


class SspRunError(RuntimeError):
    """A tool failed while running an SSP archive."""


def coupling_connections():
    """Every coupling of the system: (start element, start connector, end element, end connector)."""
    return coupling_pairs()


def component_parameters(sc: Scenario, dt=None):
    """Each component's parameters for scenario ``sc``: {component: {name: value (SI)}}, the
    names each FMU has; the shared names (`SHARED`) agree.  ``dt``: the internal step (default the
    scenario's)."""
    pv, pj = vehicle_parameters(sc, dt=dt), joint_parameters(sc, dt=dt)
    for name in set(pv) & set(pj):
        if pv[name] != pj[name]:  # pragma: no cover - vehicle_parameters/joint_parameters guarantee it
            raise ScenarioError(f"parameter {name} differs between vehicle ({pv[name]!r}) and joint ({pj[name]!r})")
    return {VEHICLE: pv, JOINT: pj}


def scenario_parameters(sc: Scenario, dt=None):
    """Both FMUs' parameters in one mapping: name -> value (SI) (`component_parameters` merged)."""
    parts = component_parameters(sc, dt)
    return {**parts[VEHICLE], **parts[JOINT]}


def xs_decimal(value):
    """``value`` as an xs:decimal literal (no exponent: "0.0002", not "2e-04"), exactly as repr has it."""
    return format(Decimal(repr(float(value))), "f")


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
