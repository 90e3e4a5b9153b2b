"""The FMI interface of the MBEJ FMU, declared once (see ``cosim_common.fmi_table``).

The same table registers the variables (``mbej_fmu/slave.py``), writes the
"## FMI interface" section of ``mbej_fmu/README.md`` and drives the tests that every Real
has a unit and every variable a description.  Names match the vehicle FMU's where the two
are connected (``F_<W>_<i>``, ``x_<W>``, ``y_beam_<W>_<i>``, ``v_beam_<W>_<i>``).
"""
from __future__ import annotations

from cosim_common.fmi_table import STATUS_NOTES, Interface, Var, dataclass_rows, family

from .params import N_CB, MBEJParams

WHEELS = ("FL", "FR", "RL", "RR")  # wheel order of every (4, ...) array [-]
N_XB_OUT = 10  # crossbeams whose bearing forces are outputs (docs/model.md §1) [-]
CB = range(1, N_CB + 1)

# Wheel paths of the default vehicle (vehicle_fmu defaults: x_LR = 6.0 m, b1 = 1.00 m,
# b2 = 0.93 m, centreline x_c = x_LR + b2), so that the FMU alone runs the basic case [m].
X_WHEELS_START = {"FL": 5.93, "FR": 7.93, "RL": 6.0, "RR": 7.86}

# Default experiment: the basic crossing at 60 km/h, front axle from z = -1 m until the
# rear axle is 3 m past the joint exit W = 0.76 m: (1 + 0.76 + 3 + l1 + l2 = 4.70) / v [s].
STOP_TIME = 0.5676
STEP = 2e-4  # communication step of the default experiment (4 internal steps; the coupled system's) [s]


def _wheel(W):
    return WHEELS.index(W) if isinstance(W, str) else W


ROWS = [
    # inputs
    *family("F_<W>_<i>", "input", "N", "contact force of wheel <W> on CB <i> (downward, >= 0)",
            lambda W, i: ("F", W, i), start=0.0, W=WHEELS, i=CB),
    *[Var(f"x_{W}", "input", "continuous", "Real", "m", X_WHEELS_START[W],
          f"lateral path of wheel {W} (where its loads act and y_beam/v_beam are read)",
          ("x", k), group="x_<W>",
          group_description="lateral path of wheel <W> (where its loads act and y_beam/v_beam are read)")
      for k, W in enumerate(WHEELS)],
    # outputs
    *family("y_beam_<W>_<i>", "output", "m", "displacement of CB <i> under wheel <W> (up +)",
            lambda W, i: ("y", W, i), depends_on=lambda W, i: (f"x_{W}",),
            depends_text="`x_<W>`", W=WHEELS, i=CB),
    *family("v_beam_<W>_<i>", "output", "m/s", "velocity of CB <i> under wheel <W> (up +)",
            lambda W, i: ("ydot", W, i), depends_on=lambda W, i: (f"x_{W}",),
            depends_text="`x_<W>`", W=WHEELS, i=CB),
    *family("y_mon_<i>", "output", "m", "displacement of CB <i> at the monitor point x_monitor (up +)",
            lambda i: ("y_mon", i), i=CB),
    *family("F_H_<j>_<i>", "output", "N",
            "force of the sliding bearing XB <j> - CB <i> on the CB (up +, > 0 in compression; "
            "0 for crossbeams beyond n_xb)", lambda j, i: ("F_H", j, i), j=range(1, N_XB_OUT + 1), i=CB),
    *family("F_box_<j>_<h>", "output", "N",
            "force of box bearing <h> on XB <j> (up +, > 0 in compression; 0 for crossbeams beyond n_xb)",
            lambda j, h: ("F_box", j, h), j=range(1, N_XB_OUT + 1), h=(1, 2)),
    *family("M_<j>_<i>", "output", "N.m",
            "bending moment of CB <i> over XB <j> (sagging +: tension at the CB bottom, the weld "
            "side; 0 for crossbeams beyond n_xb)", lambda j, i: ("M", j, i),
            depends_on=lambda j, i: tuple(f"x_{W}" for W in WHEELS), depends_text="`x_<W>` (all)",
            j=range(1, N_XB_OUT + 1), i=CB),
    *family("sigma_<j>_<i>", "output", "Pa",
            "nominal stress at the weld of CB <i> to XB <j>: M / W - F_H / A_weld (tension +; "
            "W = W_Z or 2 I_Z / HZ, the F_H term only if A_weld > 0; 0 for crossbeams beyond n_xb)",
            lambda j, i: ("sigma", j, i),
            depends_on=lambda j, i: tuple(f"x_{W}" for W in WHEELS), depends_text="`x_<W>` (all)",
            j=range(1, N_XB_OUT + 1), i=CB),
    # parameters
    *dataclass_rows(MBEJParams),
    Var("x_monitor", "parameter", "fixed", "Real", "m", 6.0,
        "lateral monitor position of the CB displacements y_mon_<i> (default: the left-rear "
        "wheel path, mid-span between XB 5 and 6)", (None, "x_monitor")),
    Var("dt", "parameter", "fixed", "Real", "s", 5e-5,
        "internal step of the exact modal stepper (any communication step is taken: steps of dt and a shorter last one)",
        (None, "dt")),
]

INTERFACE = Interface(
    ROWS, model_name="MbejJoint",
    description="modular bridge expansion joint: 5 centre beams on crossbeams and bearings, "
                "reduced modal model stepped exactly under wheel loads held over each step",
    default_experiment=(0.0, STOP_TIME, STEP),
    legend="`<W>`: wheel FL, FR, RL, RR; `<i>`: centre beam (CB) 1..5; `<j>`: crossbeam (XB) "
           "1..10; `<h>`: box bearing 1 (z = -c_box), 2 (z = W + c_box).",
    notes="""\
The wheel forces are held constant over a communication step (the modal stepper is exact
for that).  No output depends directly on the forces; `y_beam_<W>_<i>` and `v_beam_<W>_<i>`
are read at the wheel path `x_<W>` and follow a new path at once.  The start values of
`x_<W>` are the default vehicle's wheel paths.  `B`, `BZ`, `HZ` must equal the vehicle
FMU's.  `F_H_<j>_<i>`, `F_box_<j>_<h>`, `M_<j>_<i>` and `sigma_<j>_<i>` are computed only
when a getReal asks for one of them (once per communication point); `M` and `sigma` use the
force held over the last step for the static share of the truncated modes and for wheels
inside an element next to a bearing (section "Fatigue stresses" of mbej_fmu/README.md): that force is
the FMU's state, not its current input, so they do not feed through from `F_<W>_<i>`, but it
is placed at the current wheel paths, so they follow a new `x_<W>` at once.
""" + STATUS_NOTES)
