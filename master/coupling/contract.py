"""The contract between the master and the two FMUs: which variables are exchanged, by name.

Everything here is derived from the FMUs' interface tables (``vehicle_fmu.interface``,
``mbej_fmu.interface``): a *signal* is one family of rows with the same source, e.g. the
vehicle's ``F_beam`` = the 20 outputs ``F_<W>_<i>`` of shape (4, 5).  A `Layout` lists signals;
a `SignalBuffer` object holds their values in one flat buffer (the one an FMI get/set call fills)
and gives named, shaped views of it: ``vehicle_out["F_tire"]`` is the (4,) view of the
outputs ``F_FL .. F_RR``.  No position in a buffer is written by hand anywhere.

Couplings (both names are the same on each side; equal units, checked from the model
descriptions):

    joint  ``y`` (y_beam_<W>_<i>), ``ydot`` (v_beam_<W>_<i>)  ->  vehicle ``y_beam``, ``v_beam``
    vehicle ``F_beam`` (F_<W>_<i>)                              ->  joint ``F``
    vehicle ``x_wheels`` (x_<W>)                                ->  joint ``x`` (once, after initialisation)

The vehicle's contact outputs feed through from its beam inputs; the joint's outputs do not
depend on its forces.  The signals the master only records (wheel motion, axle positions,
monitor deflections) and the vehicle's static tire loads ``F_static`` (calculated
parameters ``F_static_<W>``, read once after initialisation) are *optional*: a foreign FMU without
them still couples, and the run reports them as missing (a vehicle without ``F_static_<W>`` is
taken to start, as ours does, in static equilibrium on the flat approach deck: its tire forces at
t = 0 are the static loads).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mbej_fmu import interface as joint_table
from vehicle_fmu import interface as vehicle_table
from vehicle_fmu.params import N_CB, WHEELS, RoadParams  # noqa: F401  (N_CB, WHEELS: the exchanged arrays' layout)

ROAD_PARAMETERS = tuple(f.name for f in dataclasses.fields(RoadParams))  # a generated road's, on the vehicle FMU

VEHICLE_TABLE = vehicle_table.INTERFACE
JOINT_TABLE = joint_table.INTERFACE


@dataclass(frozen=True)
class Signal:
    """One family of variables with a common source: ``key``, the variable names (table order)
    and the shape of the array they form."""

    key: str
    names: tuple
    shape: tuple
    unit: str

    @property
    def size(self):
        return len(self.names)


def table_signal(table, causality, key):
    """The `Signal` of source ``key`` among the rows of ``table`` with this causality."""
    rows = [r for r in table.rows if r.causality == causality and r.source[0] == key]
    if not rows:
        raise KeyError(f"{table.model_name} has no {causality} source {key!r}")
    index = [r.source[1:] for r in rows]
    shape = tuple(int(max(i[d] for i in index)) + 1 for d in range(len(index[0])))
    order = sorted(range(len(rows)), key=lambda k: np.ravel_multi_index(index[k], shape) if shape else 0)
    if shape and [np.ravel_multi_index(index[k], shape) for k in order] != list(range(len(rows))):
        raise ValueError(f"{table.model_name}: source {key!r} does not fill an array of shape {shape}")
    units = {r.unit for r in rows}
    if len(units) != 1:
        raise ValueError(f"{table.model_name}: source {key!r} mixes units {sorted(map(str, units))}")
    return Signal(key, tuple(rows[k].name for k in order), shape, units.pop())


@dataclass(frozen=True)
class Layout:
    """An ordered list of signals: the variables of one get or set call."""

    signals: tuple

    @property
    def names(self):
        return [n for s in self.signals for n in s.names]

    @property
    def keys(self):
        return [s.key for s in self.signals]

    def __getitem__(self, key):
        return next(s for s in self.signals if s.key == key)

    def only(self, keys):
        """The layout of the signals named in ``keys`` (order kept)."""
        return Layout(tuple(s for s in self.signals if s.key in keys))


class SignalBuffer:
    """Values of a `Layout` in one flat buffer, with a shaped view per signal.

    Parameters
    ----------
    layout : Layout
    values : ndarray, optional
        The flat buffer (e.g. a numpy view of a ctypes array); zeros if not given.
    """

    def __init__(self, layout: Layout, values=None):
        n = sum(s.size for s in layout.signals)
        self.layout = layout
        self.values = np.zeros(n) if values is None else values
        if self.values.shape != (n,):
            raise ValueError(f"buffer of shape {self.values.shape} for {n} values")
        self._views = {}
        start = 0
        for s in layout.signals:
            self._views[s.key] = self.values[start:start + s.size].reshape(s.shape)
            start += s.size

    def __getitem__(self, key):
        """The view of signal ``key`` (shape of the signal; a 0-d array for a scalar)."""
        return self._views[key]

    def __contains__(self, key):
        return key in self._views

    def keys(self):
        return self._views.keys()


def _layout(table, causality, keys):
    return Layout(tuple(table_signal(table, causality, k) for k in keys))


# what is exchanged: the couplings (required) and what the master records (optional)
VEHICLE_IN = _layout(VEHICLE_TABLE, "input", ("y_beam", "v_beam"))
VEHICLE_OUT = _layout(VEHICLE_TABLE, "output", ("F_beam", "F_tire", "y_w", "acc_w", "a_patch", "z_front", "z_rear"))
VEHICLE_PATHS = _layout(VEHICLE_TABLE, "output", ("x_wheels",))
VEHICLE_STATIC = _layout(VEHICLE_TABLE, "calculatedParameter", ("F_static",))  # static tire loads, once
JOINT_IN = _layout(JOINT_TABLE, "input", ("F",))
JOINT_PATHS = _layout(JOINT_TABLE, "input", ("x",))
JOINT_OUT = _layout(JOINT_TABLE, "output", ("y", "ydot", "y_mon"))
JOINT_SIGMA = _layout(JOINT_TABLE, "output", ("sigma",))  # weld stresses, read for fatigue only

# what the master cannot couple or judge without: the couplings, and the vehicle's tire forces, which mu
# (the first result of every run) and the far steps' quiet-tire test read (issue 29: a vehicle without
# F_FL ran to exit 0 with mu n/a and nothing said; now refused at open, naming it)
REQUIRED = {"vehicle": {"y_beam", "v_beam", "F_beam", "x_wheels", "F_tire"}, "mbej": {"F", "x", "y", "ydot"}}

# the couplings join equal names
assert VEHICLE_IN["y_beam"].names == JOINT_OUT["y"].names
assert VEHICLE_IN["v_beam"].names == JOINT_OUT["ydot"].names
assert VEHICLE_OUT["F_beam"].names == JOINT_IN["F"].names
assert VEHICLE_PATHS["x_wheels"].names == JOINT_PATHS["x"].names


def coupling_pairs():
    """Every coupling as (from FMU, variable, to FMU, variable): 40 beam values into the vehicle,
    20 forces and 4 wheel paths into the joint."""
    pairs = [("mbej", n, "vehicle", n) for key in ("y", "ydot") for n in JOINT_OUT[key].names]
    pairs += [("vehicle", n, "mbej", n) for n in VEHICLE_OUT["F_beam"].names + VEHICLE_PATHS["x_wheels"].names]
    return pairs


def expected_variables(role):
    """name -> (causality, unit, required) of every variable the master exchanges with an FMU."""
    if role == "vehicle":
        groups = (("input", VEHICLE_IN), ("output", VEHICLE_OUT), ("output", VEHICLE_PATHS),
                  ("calculatedParameter", VEHICLE_STATIC))
    else:
        groups = (("input", JOINT_IN), ("input", JOINT_PATHS), ("output", JOINT_OUT), ("output", JOINT_SIGMA))
    out = {}
    for causality, layout in groups:
        for s in layout.signals:
            for n in s.names:
                out[n] = (causality, s.unit, s.key in REQUIRED[role])
    return out


# ---------------------------------------------------------------------------- parameters
def vehicle_parameters(sc, speed_kmh=None, dt=None):
    """FMU parameters of the vehicle for a scenario (name -> SI value); ``dt``: the internal step
    (default the scenario's).  A generated rough road adds its `ROAD_PARAMETERS` (a flat road sets
    none: the FMU's default is flat, and a foreign FMU without them still runs it)."""
    p = dataclasses.asdict(sc.vehicle)
    p.update(dataclasses.asdict(sc.surface))
    p.update(dataclasses.asdict(sc.run_params(speed_kmh, dt)))
    if sc.road.rough and sc.road.file is None:
        p.update(road_parameters(sc.road.spec))
    return p


def road_parameters(spec):
    """The vehicle FMU's `ROAD_PARAMETERS` for a generated road (a `cosim_common.road.RoadSpec`):
    name -> value; ParameterError naming the FMU's parameter where its range is narrower."""
    return dataclasses.asdict(RoadParams.of_spec(spec))


def missing_road_parameters(sc, names):
    """The `ROAD_PARAMETERS` a vehicle FMU with variables ``names`` lacks for the scenario's road ([]
    on a flat road: it needs none)."""
    if not sc.road.rough:
        return []
    return [n for n in ROAD_PARAMETERS if n not in names]


def joint_parameters(sc, dt=None):
    """FMU parameters of the MBEJ for a scenario (name -> SI value); ``dt`` as above."""
    p = dataclasses.asdict(sc.joint)
    p.update(x_monitor=sc.monitor, dt=sc.internal_step if dt is None else dt)
    return p


SHARED_PARAMETERS = ("B", "BZ", "HZ", "dt")  # both FMUs have them; they must agree
