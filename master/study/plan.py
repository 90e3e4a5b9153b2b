"""Planning a study: parameters, the studies of docs/model.md §6, grids and the scenario of a point.

Parameters are given in the command line's units (speed km/h, gap mm, k1 kN/mm, position 1..8);
``vehicle.<field>`` and ``joint.<field>`` name any field of VehicleParams / MBEJParams in SI.
"""
from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

from mbej_fmu.params import MBEJParams
from vehicle_fmu.params import VehicleParams

from master.inputs.road import KEYS as ROAD_KEYS
from master.inputs.scenario import ScenarioError, ScenarioInput

# name -> (ScenarioInput option, unit shown in tables and plots)
PARAMETERS = {
    "speed": ("speed_kmh", "km/h"),
    "gap": ("gap_mm", "mm"),
    "k1": ("k1_kN_per_mm", "kN/mm"),
    "position": ("position", "-"),
    "wheel_x": ("wheel_x", "m"),
    "belt": ("belt", "on/off"),
    "patch": ("patch", "variable/static"),
    "dz": ("dz", "m"),
    "dt": ("dt", "s"),
    "d_in": ("d_in", "m"),
    "d_out": ("d_out", "m"),
    "x_monitor": ("x_monitor", "m"),
    "ref_speed_kmh": ("ref_speed_kmh", "km/h"),
    "reference": ("reference", "run/static"),
    "bridging": ("bridging", "-"),
    "patch_length": ("patch_length", "geometric/supported"),
    **{f"dh_{i}": (f"dh_{i}_mm", "mm") for i in range(1, 6)},
    "exit_step": ("exit_step_mm", "mm"),
}

STUDIES = {  # docs/model.md §6: each varies one parameter from the basic conditions
    "positions": ("position", list(range(1, 9))),
    "speed": ("speed", list(range(10, 121, 10))),
    "gap": ("gap", list(range(20, 81, 10))),
    "k1": ("k1", list(range(20, 161, 20))),
}


def check_param_name(name):
    """``name`` if it is a study parameter, else ScenarioError listing the allowed names."""
    if name in PARAMETERS:
        return name
    table, _, fld = name.partition(".")
    if table == "road" and fld:
        if fld in ROAD_KEYS:
            return name
        raise ScenarioError(f"unknown study parameter {name!r}: [road] has {', '.join(ROAD_KEYS)}")
    if table in ("vehicle", "joint") and fld:
        cls = VehicleParams if table == "vehicle" else MBEJParams
        names = [f.name for f in dataclasses.fields(cls)]
        if fld in names:
            return name
        raise ScenarioError(f"unknown study parameter {name!r}: [{table}] has {', '.join(names)}")
    raise ScenarioError(f"unknown study parameter {name!r}; allowed: {', '.join(PARAMETERS)}, "
                        f"vehicle.<field>, joint.<field> (SI), road.<key>")


def parse_value(text):
    """A value as given on the command line: int if an integer literal, else float, else the string."""
    if isinstance(text, (int, float)):
        return text
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


TEXT_PARAMETERS = ("belt", "patch", "reference", "patch_length", "road.profile", "road.file")  # the others: numbers


def check_values(name, values):
    """The values of a swept parameter have its type: words for `TEXT_PARAMETERS`, numbers for
    the others (``x_monitor`` also "none"); ScenarioError (exit 2) naming the parameter and the
    value otherwise.  A number out of range is a point that fails, with its message, not an error
    of the command line."""
    for v in values:
        if name in TEXT_PARAMETERS:
            ok = isinstance(v, str)
        else:
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool)) or (
                name == "x_monitor" and isinstance(v, str) and v.lower() == "none")
        if not ok:
            raise ScenarioError(f"--values for {name}: {v!r} is not " + ("a word (see the parameter's choices)"
                                if name in TEXT_PARAMETERS else "a number"))
    return tuple(values)


def unit(name):
    return PARAMETERS[name][1] if name in PARAMETERS else "SI"


@dataclass(frozen=True)
class StudySpec:
    """One study: a name and a grid of parameters (the cartesian product of the axes)."""

    name: str
    axes: tuple  # ((parameter name, (value, ...)), ...), first axis outermost

    @property
    def size(self):
        """Points of the grid (the product of the axes' lengths), without making them."""
        n = 1
        for _, values in self.axes:
            n *= len(values)
        return n

    def grid(self):
        names = [a[0] for a in self.axes]
        for combo in itertools.product(*(a[1] for a in self.axes)):
            yield dict(zip(names, combo))


def study_specs(study=None, values=None, grid=()):
    """The StudySpecs of a request.

    Parameters
    ----------
    study : str or None
        A study of `STUDIES`, or "all" (the four of docs/model.md §6 with their values).
    values : list or None
        Values replacing the single study's.
    grid : sequence of (name, values)
        Further parameters swept as a grid (cartesian product, the first outermost).
    """
    grid = list(grid or [])
    if study == "all":
        if grid or values is not None:
            raise ScenarioError("study all runs the four studies of docs/model.md §6 with their values; "
                                "--values and --param need a single study")
        return [StudySpec(n, ((p, tuple(v)),)) for n, (p, v) in STUDIES.items()]
    axes = []
    if study is not None:
        p, default = STUDIES[study]
        axes.append((p, check_values(p, default if values is None else [parse_value(v) for v in values])))
    elif values is not None:
        raise ScenarioError("--values must follow a study name or --param NAME")
    for name, vals in grid:
        check_param_name(name)
        if vals is None:
            raise ScenarioError(f"--param {name} needs --values V [V ...] after it")
        axes.append((name, check_values(name, [parse_value(v) for v in vals])))
    if not axes:
        raise ScenarioError("give a study (positions, speed, gap, k1, all) or --param NAME --values ...")
    names = [a[0] for a in axes]
    if len(set(names)) != len(names):
        raise ScenarioError(f"parameter swept twice: {names}")
    label = study if (study is not None and len(axes) == 1) else "*".join(names)
    return [StudySpec(label, tuple(axes))]


def point_input(base: ScenarioInput, params) -> ScenarioInput:
    """The scenario input of one point: the base input with the point's values."""
    run, tables = {}, {"vehicle": {}, "joint": {}, "road": {}}
    for name, value in params.items():
        if name in PARAMETERS:
            run[PARAMETERS[name][0]] = value
        else:
            table, _, fld = name.partition(".")
            tables[table][fld] = value
    return base.with_values(run=run, **tables)


def roughness_specs(samples, values=None, grid=()):
    """The roughness study (issue 28): the --param axes given, then ``road.seed`` 0 .. samples-1 (the
    innermost axis: one profile per seed of the base scenario's class)."""
    from cosim_common.parameters import integer

    integer("samples", samples, 1)
    if values is not None:
        raise ScenarioError("study roughness takes --samples N, not --values (give --param NAME --values ... "
                            "for a grid of other parameters)")
    axes = [ax for spec in (study_specs(None, None, grid) if grid else []) for ax in spec.axes]
    if any(name == "road.seed" for name, _ in axes):
        raise ScenarioError("study roughness sweeps road.seed itself (--samples): do not give --param road.seed")
    return [StudySpec("roughness", (*axes, ("road.seed", tuple(range(samples)))))]


def roughness_input(base: ScenarioInput, road_class=None) -> ScenarioInput:
    """The base input of a roughness study: its [road] of ``road_class`` (else the scenario's rough
    profile, else class B), and, unless the scenario gives d_in, the vehicle starting where the rough
    stretch starts (d_in = length_before)."""
    from cosim_common.road import RoadSpec

    given = base.tables.get("road", {})
    if "file" in given:
        raise ScenarioError("study roughness draws profiles of a class; the scenario's [road] file is one measured "
                            "profile (run it with mbej-cosim run)")
    road = {}
    if road_class is not None:
        road = {"profile": road_class}
    elif given.get("profile", "flat") == "flat":
        road = {"profile": "B"}
    run = {}
    if base.tables.get("run", {}).get("d_in") is None and base.options.get("d_in") is None:
        run["d_in"] = float(base.tables.get("road", {}).get("length_before", RoadSpec().length_before))
    return base.with_values(run=run, road=road)
