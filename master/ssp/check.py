"""Checking an SSP archive as a system of our two FMUs, and the scenario its parameters describe."""
from __future__ import annotations

import dataclasses

from mbej_fmu.params import MBEJParams
from vehicle_fmu.params import VehicleParams

from master.coupling.contract import expected_variables
from master.inputs.scenario import ParameterError, Scenario
from master.coupling.simulator import InterfaceError, check_interface
from master.ssp.common import JOINT, MODEL_NAMES, SHARED, VEHICLE, SspError, _unit_of, coupling_connections
from master.ssp.read import SspComponent, SspSystem, read_ssp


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
    pv = system.by_role(VEHICLE).effective_parameters()
    pj = system.by_role(JOINT).effective_parameters()
    for name in SHARED:
        if name in pv and name in pj and pv[name] != pj[name]:
            raise SspError(f"parameter {name!r} differs between the components: vehicle {pv[name]!r}, "
                           f"mbej {pj[name]!r}; both FMUs must see the same value")

    def pick(cls, values):
        return {f.name: values[f.name] for f in dataclasses.fields(cls) if f.name in values}

    # a foreign FMU may lack our parameters: the defaults stand in, and the system lists them
    from vehicle_fmu.params import RunParams
    from vehicle_fmu.params import OFFSETS, SurfaceParams
    rp, sp = RunParams(), SurfaceParams()
    run_defaults = {"v": rp.v, "x_LR": rp.x_LR, "belt": rp.belt, "patch_variable": rp.patch_variable, "dt": rp.dt,
                    "z_start": rp.z_start, "bridging": rp.bridging, "patch_supported": rp.patch_supported,
                    **{n: getattr(sp, n) for n in OFFSETS}}
    system.missing_parameters = sorted(
        [f"{VEHICLE}.{n}" for n in [f.name for f in dataclasses.fields(VehicleParams)] + list(run_defaults)
         if n not in pv]
        + [f"{JOINT}.{n}" for n in [f.name for f in dataclasses.fields(MBEJParams)] + ["x_monitor"] if n not in pj])
    pv = {**run_defaults, **pv}
    try:
        vehicle = VehicleParams(**pick(VehicleParams, pv))
        joint = MBEJParams(**pick(MBEJParams, pj))
        speed = _round12(pv["v"] * 3.6)
        sc = Scenario(vehicle=vehicle, joint=joint, speed_kmh=speed, wheel_x=pv["x_LR"], belt=bool(pv["belt"]),
                      patch="variable" if pv["patch_variable"] else "static", dt=pv["dt"], d_in=-pv["z_start"],
                      x_monitor=pj.get("x_monitor"), bridging=pv["bridging"],
                      patch_length="supported" if pv["patch_supported"] else "geometric",
                      **{n: pv[n] for n in OFFSETS})
        if system.stop_time is not None:
            d_out = _round12(system.stop_time * sc.v - sc.d_in - sc.W - sc.wheelbase)
            if not d_out >= sc.vehicle.r0:
                need = (sc.d_in + sc.W + sc.vehicle.r0 + sc.wheelbase) / sc.v
                raise SspError(f"{system.path.name}: DefaultExperiment stopTime = {system.stop_time!r} s ends "
                               f"before the rear tire has left the joint (W = {sc.W:g} m at B = {sc.joint.B:g} m); "
                               f"it must be >= {need:.6g} s")
            sc = dataclasses.replace(sc, d_out=d_out)
        if sc.x_monitor == sc.wheel_x:
            sc = dataclasses.replace(sc, x_monitor=None)
        derived = dataclasses.replace(sc, dt=None)  # dt as the default road resolution dz gives it?
        if abs(derived.internal_step_within(system.step or sc.dt) / sc.dt - 1) < 1e-12:
            sc = derived
        return sc
    except SspError:
        raise
    except ParameterError as exc:
        raise SspError(f"{system.path.name}: {exc}") from None


def _warnings(system: SspSystem):
    """What importers may trip over although the archive is valid SSP: a parameter set naming
    variables its component lacks (SSP says a component ignores them; OMSimulator stops applying
    the set at the first one, so the component runs with its defaults), and an OMSimulator step
    that is not the OSP one."""
    out = []
    for comp in system.components.values():
        variables = comp.variables
        for binding, names in comp.bound.items():
            lacking = sorted(n for n in names if n not in variables)
            if lacking:
                what = f"parameter set {binding!r}" if binding else "an inline parameter set"
                shown = ", ".join(lacking[:6]) + (", ..." if len(lacking) > 6 else "")
                out.append(f"component {comp.name!r}: {what} names {len(lacking)} variable(s) its FMU "
                           f"{comp.md.modelName} lacks ({shown}); "
                           f"OMSimulator stops applying a set at the first such name, so the component keeps its "
                           f"defaults there: bind each component a set of its own names (mbej-cosim export-ssp does)")
    if system.oms_step is not None and system.step is not None and system.oms_step != system.step:
        out.append(f"the OMSimulator annotation's step (oms:FixedStepMaster stepSize = {system.oms_step!r} s) is not "
                   f"the OSP one (osp:FixedStepAlgorithm baseStepSize = {system.step!r} s): the tools would run "
                   f"different steps")
    return out


def check_ssp(path):
    """Validate an SSP archive as a system of our two FMUs; returns the `SspSystem`.

    Checks, each failure an `SspError` naming the part: the archive and SSD parse, every
    referenced FMU and parameter set is in the archive, each FMU is one of ours and offers the
    interface our master expects (`master.coupling.simulator.check_interface`), every connection joins an
    existing output to an existing input of equal units (read from the model descriptions; a
    unit declared on an SSD connector must match the FMU's too), every coupling input of ours is
    connected from its partner, the shared parameters agree and all values are in range.  What
    another importer may trip over is listed in ``system.warnings`` (:func:`_warnings`).
    """
    system = read_ssp(path)
    if len(system.components) != 2:
        raise SspError(f"{system.path.name}: {len(system.components)} components "
                       f"({', '.join(system.components) or 'none'}); expected 2 (vehicle and mbej)")
    for comp in system.components.values():
        comp.role = _role(comp)
    roles = sorted(c.role for c in system.components.values())
    if roles != sorted(MODEL_NAMES):
        raise SspError(f"{system.path.name}: components are {', '.join(roles)}; expected one vehicle and one mbej")
    for comp in system.components.values():
        try:
            _, comp.missing = check_interface(comp.md, expected_variables(comp.role),
                                              f"component {comp.name!r} ({comp.source})")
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
    system.warnings = _warnings(system)
    return system
