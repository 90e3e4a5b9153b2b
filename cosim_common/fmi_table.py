"""An FMU's interface declared once, as a table: the schema the FMUs ship and run with.

One :class:`Interface` (a list of :class:`Var` rows) per FMU is the single declaration of its
variables.  From it come

* the pythonfmu registration and the slave's storage (``cosim_common.fmi_slave.TableSlave``),
* at build time only (``fmu_build/model_description.py``, not shipped in the FMUs): the README interface
  table and the post-processing of ``modelDescription.xml`` that pythonfmu 0.7 cannot express
  (units, ``ModelStructure`` dependencies, ``generationTool``, state capabilities).

Nothing in here knows about vehicles or joints.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from itertools import product

import numpy as np

# SI units used by the FMUs: FMI unit name -> exponents of the SI base units (FMI 2.0 §2.2.2).
UNITS = {
    "1": {},
    "m": {"m": 1},
    "m2": {"m": 2},
    "m3": {"m": 3},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m4": {"m": 4},
    "1/m": {"m": -1},
    "rad": {"rad": 1},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "kg": {"kg": 1},
    "kg/m": {"kg": 1, "m": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
}

_CAUSALITIES = ("parameter", "calculatedParameter", "input", "output")
_VARIABILITIES = ("fixed", "tunable", "continuous")
_TYPES = ("Real", "Integer", "Boolean")


@dataclass(frozen=True)
class Var:
    """One row of an interface table.

    Attributes
    ----------
    name : str
        FMI variable name (connected variables carry the same name in both FMUs).
    causality : {"parameter", "calculatedParameter", "input", "output"}
        A calculated parameter is fixed, computed from the parameters at initialisation (a
        quantity a master needs before the first step, such as the vehicle's static tire loads).
    variability : {"fixed", "tunable", "continuous"}
    type : {"Real", "Integer", "Boolean"}
    unit : str or None
        FMI unit name, a key of :data:`UNITS` (required for Real, None otherwise).
    start : float, int, bool or None
        Start value (None for outputs and calculated parameters: they are ``initial="calculated"``).
    description : str
    source : tuple
        Where the physics keeps the value.  Parameters: ``(dataclass_name, field)``, or
        ``(None, name)`` for a parameter the slave uses itself.  Inputs, outputs and calculated
        parameters:
        ``(array_name, *index)``, e.g. ``("F_beam", 0, 2)`` = element [0, 2] of the array the
        slave hands over as ``F_beam``.
    depends_on : tuple of str
        Outputs only: the inputs this output depends on directly (direct feedthrough).
    group, group_description, group_depends : str or None
        Pattern name (``F_<W>_<i>``), description and dependencies shared by a family of
        rows; the README shows one line per group.
    """

    name: str
    causality: str
    variability: str
    type: str
    unit: str | None
    start: object
    description: str
    source: tuple
    depends_on: tuple = ()
    group: str | None = None
    group_description: str | None = None
    group_depends: str | None = None

    def check(self):
        """Raise ``ValueError`` if the row is inconsistent."""
        if self.causality not in _CAUSALITIES:
            raise ValueError(f"{self.name}: causality {self.causality!r} not in {_CAUSALITIES}")
        if self.variability not in _VARIABILITIES:
            raise ValueError(f"{self.name}: variability {self.variability!r} not in {_VARIABILITIES}")
        if self.type not in _TYPES:
            raise ValueError(f"{self.name}: type {self.type!r} not in {_TYPES}")
        if self.type == "Real" and self.unit not in UNITS:
            raise ValueError(f"{self.name}: Real needs a unit from UNITS, got {self.unit!r}")
        if self.type != "Real" and self.unit is not None:
            raise ValueError(f"{self.name}: only Real variables carry a unit in FMI 2.0")
        if not self.description:
            raise ValueError(f"{self.name}: no description")
        if (self.causality in ("output", "calculatedParameter")) != (self.start is None):
            raise ValueError(f"{self.name}: outputs and calculated parameters (only) have no start value")
        if self.causality == "calculatedParameter" and self.variability != "fixed":
            raise ValueError(f"{self.name}: a calculated parameter is fixed")
        if self.depends_on and self.causality != "output":
            raise ValueError(f"{self.name}: only outputs have dependencies")
        return self


def family(pattern, causality, unit, description, source, *, variability="continuous",
           type="Real", start=None, depends_on=None, depends_text=None, **axes):
    """Rows for a family of variables, one per combination of the ``axes`` values.

    Parameters
    ----------
    pattern : str
        Name pattern with ``<axis>`` placeholders, e.g. ``"F_<W>_<i>"``.
    description : str
        Description with the same placeholders.
    source : callable
        ``source(**indices) -> tuple``: where the physics keeps this element; ``indices``
        maps each axis to the 0-based position of its value.
    depends_on : callable or None
        ``depends_on(**values) -> tuple of str``: the inputs an output feeds through from.
    depends_text : str or None
        The same dependencies written with placeholders, for the README.
    **axes : sequence
        Values of each placeholder, e.g. ``W=("FL", "FR"), i=range(1, 6)``.

    Returns
    -------
    list of Var
    """
    names = list(axes)
    rows = []
    for combo in product(*(list(enumerate(axes[a])) for a in names)):
        values = {a: str(v) for a, (_, v) in zip(names, combo)}
        indices = {a: k for a, (k, _) in zip(names, combo)}
        name, desc = pattern, description
        for a, v in values.items():
            name = name.replace(f"<{a}>", v)
            desc = desc.replace(f"<{a}>", v)
        rows.append(Var(name, causality, variability, type, unit, start, desc, source(**indices),
                        tuple(depends_on(**values)) if depends_on else (),
                        group=pattern, group_description=description, group_depends=depends_text))
    return rows


def dataclass_rows(cls, variability="fixed", skip=()):
    """Parameter rows for every field of a frozen dataclass.

    The start value is the field default, the type follows it (bool -> Boolean,
    int -> Integer, float -> Real), and unit and description come from the field's metadata
    (``cosim_common.parameters.parameter``), so the dataclass stays the only place where a
    parameter is declared.
    """
    rows = []
    for f in fields(cls):
        if f.name in skip:
            continue
        if "description" not in f.metadata:
            raise ValueError(f"{cls.__name__}.{f.name} is not declared with parameter(default, unit, "
                             f"description)")
        desc, unit, default = f.metadata["description"], f.metadata["unit"], f.default
        if isinstance(default, bool):
            typ, unit, start = "Boolean", None, bool(default)
        elif isinstance(default, int):
            typ, unit, start = "Integer", None, int(default)
        else:
            typ, start = "Real", float(default)
            if unit not in UNITS:
                raise ValueError(f"{cls.__name__}.{f.name}: unit {unit!r} is not in fmi_table.UNITS")
        rows.append(Var(f.name, "parameter", variability, typ, unit, start,
                        f"{desc} ({cls.__name__})", (cls.__name__, f.name)))
    return rows


STATUS_NOTES = """
Statuses: a parameter out of range is logged at error level by `fmi2ExitInitializationMode`
with the FMU's own message naming the parameter, and every later `fmi2DoStep` returns
fmi2Discard with that message (pythonfmu 0.7 cannot fail that call without an exception,
and an exception raised into pythonfmu damages the host interpreter; a host should check
the log after initialisation).  Outputs read in Initialization Mode are the initial ones
(the model is built from the parameters set so far, and again only if one changes).  Any
communication step h > 0 is taken: steps of `dt` and a shorter last one.  A `doStep` from
a time other than the FMU's own, a step that is not positive, or a step whose outputs would
be non-finite returns fmi2Discard with an error message in the log; the last finite outputs
stay visible and further steps are refused until an earlier FMU state is restored
(`fmi2SetFMUstate`, which copies the whole internal state).  Setting a parameter after
initialisation (all are fixed) or an output returns fmi2Error and changes nothing (with the
linux64 loader; without it the error is only logged).  Serialised states are numbers behind
a header (no pickle); a state of another build or model, or changed bytes, is refused by
`fmi2DeSerializeFMUstate` with fmi2Error and the reason."""


class Interface:
    """The interface table of one FMU.

    Parameters
    ----------
    rows : list of Var
    model_name : str
        FMU model name (the slave class name).
    description : str
        One-line description of the FMU.
    default_experiment : tuple (start, stop, step) [s]
    legend : str
        Meaning of the placeholders of the families (README).
    notes : str
        Further README text (Markdown) printed after the table: call order, statuses.
    """

    def __init__(self, rows, model_name, description, default_experiment, legend="", notes=""):
        self.legend = legend
        self.notes = notes
        self.rows = [r.check() for r in rows]
        self.model_name = model_name
        self.description = description
        self.default_experiment = default_experiment
        names = [r.name for r in self.rows]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"duplicate variable names: {sorted(dup)}")
        self.by_name = {r.name: r for r in self.rows}
        self.inputs = [r for r in self.rows if r.causality == "input"]
        self.outputs = [r for r in self.rows if r.causality == "output"]
        self.params = [r for r in self.rows if r.causality == "parameter"]
        self.calculated = [r for r in self.rows if r.causality == "calculatedParameter"]
        inputs = {r.name for r in self.inputs}
        for r in self.outputs:
            bad = set(r.depends_on) - inputs
            if bad:
                raise ValueError(f"{r.name} depends on unknown inputs {sorted(bad)}")
        self.input_start = np.array([r.start for r in self.inputs], float)
        self._in_plan = self._plan(self.inputs)
        self._out_plan = self._plan(self.outputs)
        self._calc_plan = self._plan(self.calculated)

    @staticmethod
    def _plan(rows):
        """Group rows by source: name -> (positions in the vector, index arrays or None, shape)."""
        groups = {}
        for k, r in enumerate(rows):
            pos, idx = groups.setdefault(r.source[0], ([], []))
            pos.append(k)
            idx.append(tuple(r.source[1:]))
        plan = {}
        for name, (pos, idx) in groups.items():
            if idx[0]:
                index = tuple(np.array(idx).T)
                shape = tuple(int(i.max()) + 1 for i in index)
                plan[name] = (np.array(pos), index, shape)
            else:
                plan[name] = (np.array(pos), None, ())
        return plan

    # --- moving values between the vectors and the physics' arrays ------------------------
    def unpack_inputs(self, u):
        """Input vector -> dict source name -> new array (shape from the table's indices) or float."""
        out = {}
        for name, (pos, index, shape) in self._in_plan.items():
            if index is None:
                out[name] = float(u[pos[0]])
            else:
                a = np.zeros(shape)
                a[index] = u[pos]
                out[name] = a
        return out

    def gather_outputs(self, sources, y=None):
        """dict source name -> array or float, as the physics holds them -> output vector.

        An array may be larger than the table's indices need (only those elements are read).
        With ``y`` given, only the outputs of the sources present are written into a copy of it.
        """
        return self._gather(self._out_plan, len(self.outputs), sources, y)

    def gather_calculated(self, sources, c=None):
        """The calculated parameters' vector from the sources, as `gather_outputs`."""
        return self._gather(self._calc_plan, len(self.calculated), sources, c)

    @staticmethod
    def _gather(plan, n, sources, y):
        y = np.empty(n) if y is None else np.array(y, float)
        for name, (pos, index, shape) in plan.items():
            if name not in sources:
                continue
            if index is None:
                y[pos[0]] = sources[name]
            else:
                y[pos] = np.asarray(sources[name], float)[index]
        return y

    def output_positions(self, source_names):
        """Positions in the output vector of the outputs read from these sources."""
        return np.sort(np.concatenate([self._out_plan[n][0] for n in source_names]))

    def parameters_of(self, cls, par):
        """The dataclass ``cls`` built from the parameter values ``par`` (not validated)."""
        kw = {r.source[1]: par[r.name] for r in self.params if r.source[0] == cls.__name__}
        return cls(**kw)

    # --- documentation --------------------------------------------------------------------
