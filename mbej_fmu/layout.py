"""The native joint's one array of doubles: parameters, inputs, outputs and state, by name.

The native joint FMU (``mbej_fmu/c/joint.c`` behind the generic FMI layer of ``fmu_build/fmi/``)
keeps everything an FMU state must hold in this array: its variables are offsets into it, and an
FMU state is a copy of it.  What the model derives from it and from its basis (the output rows and
force gains for the current wheel paths, the transitions) lives beside it and is remade when the
array says other paths, steps or monitor point (``joint.c``: the key of the derived rows).

Blocks, in order: the parameters (the interface table's order), the inputs, the outputs, then from
``BASIS_ID`` on the state.  ``native_build.py`` generates the C enum (``J_<NAME>``) from it.
No numpy here: the build imports it in a bare environment.
"""
from __future__ import annotations

from .interface import INTERFACE, N_XB_OUT, WHEELS
from .params import N_CB

LAYOUT_VERSION = 1
MAX_STATE = 4096  # doubles of the modal state at most: 2048 complex coordinates (an FMU's basis is checked) [-]
N_WHEELS = len(WHEELS)
N_F = N_WHEELS * N_CB  # wheel forces [w, i] [-]
PARAMETERS = tuple(r.name for r in INTERFACE.params)
LAZY = ("F_H", "F_box", "M", "sigma")  # outputs computed only when a get asks for one (the PythonFMU joint's too)

BLOCKS = (
    # name, size, meaning
    ("VERSION", 1, "layout version"),
    ("PARAMS", len(PARAMETERS), "the parameters, in the interface table's order (n_xb, n_el_cb, n_el_xb as doubles)"),
    ("F", N_F, "input: wheel forces [w, i] held over the next step (downward) [N]"),
    ("X", N_WHEELS, "input: lateral wheel paths [m]"),
    ("Y", N_F, "output: CB displacement under each wheel [w, i] [m]"),
    ("YDOT", N_F, "output: CB velocity under each wheel [w, i] [m/s]"),
    ("YMON", N_CB, "output: CB displacements at the monitor point [m]"),
    ("FH", N_XB_OUT * N_CB, "output (lazy): sliding-bearing forces [j, i] [N]"),
    ("FBOX", N_XB_OUT * 2, "output (lazy): box-bearing forces [j, h] [N]"),
    ("M", N_XB_OUT * N_CB, "output (lazy): weld moments [j, i] [N m]"),
    ("SIGMA", N_XB_OUT * N_CB, "output (lazy): weld stresses [j, i] [Pa]"),
    # state: an FMU state copies everything (the core copies the whole array); these are the model's
    ("BASIS_ID", 1, "the basis the state belongs to: the CRC-32 of its file"),
    ("NSTEPS", 1, "internal steps of dt since reset"),
    ("TPART", 2, "compensated sum (s, c) of the steps not of length dt [s] (cosim_common/clock.py)"),
    ("XAPP", N_WHEELS, "the wheel paths the state's loads and outputs are placed at [m]"),
    ("FLAST", N_F, "the wheel forces held over the last step [w, i] [N]"),
    ("NZ", 1, "doubles of the modal state"),
    ("Z", MAX_STATE, "the modal state: complex coordinates as (re, im) pairs"),
)

OFFSET = {}
_o = 0
for _name, _size, _ in BLOCKS:
    OFFSET[_name] = _o
    _o += _size
SIZE = _o
PARAM = {name: k for k, name in enumerate(PARAMETERS)}

# interface sources -> (block, stride of the first index)
_SOURCES = {"F": ("F", N_CB), "y": ("Y", N_CB), "ydot": ("YDOT", N_CB), "F_H": ("FH", N_CB),
            "F_box": ("FBOX", 2), "M": ("M", N_CB), "sigma": ("SIGMA", N_CB)}


def _wheel(W):
    return WHEELS.index(W) if isinstance(W, str) else int(W)


def offset_of(source):
    """Offset in the array of an interface row's ``source`` tuple (``("F", "FL", 1)``, ``("x", 0)``,
    ``("MBEJParams", "k1")``, ``(None, "dt")``)."""
    name, *index = source
    if name in ("MBEJParams", None) and len(index) == 1 and index[0] in PARAM:
        return OFFSET["PARAMS"] + PARAM[index[0]]
    if name == "x":
        return OFFSET["X"] + index[0]
    if name == "y_mon":
        return OFFSET["YMON"] + index[0]
    if name in _SOURCES:   # (0-based indices: wheel or XB, then CB or box bearing)
        block, stride = _SOURCES[name]
        return OFFSET[block] + _wheel(index[0]) * stride + index[1]
    raise KeyError(f"no place in the joint array for source {source!r}")


# the native joint's lazy groups (bits): a get of one output computes its group only, the weld stresses
# (and moments) from the kernel's weld rows, the bearing forces from the modal coordinates (~6x the work:
# a crossing recording the stresses paid for both)
LAZY_GROUP = {"M": 1, "sigma": 1, "F_H": 2, "F_box": 2}


def is_lazy(source):
    """The lazy group (a bit, `LAZY_GROUP`) of the output of this source if it is computed only when a get
    asks for one of its group, else 0."""
    return LAZY_GROUP.get(source[0], 0) if source[0] in LAZY else 0
