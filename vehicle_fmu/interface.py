"""The FMI interface of the vehicle FMU, declared once (see ``cosim_common.fmi_table``).

The same table registers the variables (``vehicle_fmu/slave.py``), writes the
"## FMI interface" section of ``vehicle_fmu/README.md`` and drives the tests that every Real
has a unit and every variable a description.  Names match the MBEJ FMU's where the two are
connected (``F_<W>_<i>``, ``x_<W>``, ``y_beam_<W>_<i>``, ``v_beam_<W>_<i>``).
"""
from __future__ import annotations

from cosim_common.fmi_table import STATUS_NOTES, Interface, Var, dataclass_rows, family

from .params import N_CB, WHEELS, RoadParams, RunParams, SurfaceParams, VehicleParams

CB = range(1, N_CB + 1)
_RP, _VP, _SP = RunParams(), VehicleParams(), SurfaceParams()

# Default experiment: the basic crossing, front axle from z_start until the rear axle is
# 3 m past the joint exit W: (-z_start + W + 3 + l1 + l2) / v = 0.5676 s at 60 km/h.
STOP_TIME = round((-_RP.z_start + _SP.W + 3.0 + _VP.l1 + _VP.l2) / _RP.v, 4)
STEP = 2e-4  # communication step of the default experiment (4 internal steps; the coupled system's) [s]


def _beam_inputs(W, **_):
    """The inputs that feed through to the contact quantities of wheel W."""
    return tuple(f"{q}_{W}_{k}" for q in ("y_beam", "v_beam") for k in CB)


_DEP = "`y_beam_<W>_*`, `v_beam_<W>_*` (same `<W>`)"

ROWS = [
    # inputs
    *family("y_beam_<W>_<i>", "input", "m",
            "displacement of CB <i> under wheel <W> (up +; extrapolated with v_beam over a step)",
            lambda W, i: ("y_beam", W, i), start=0.0, W=WHEELS, i=CB),
    *family("v_beam_<W>_<i>", "input", "m/s", "velocity of CB <i> under wheel <W> (up +)",
            lambda W, i: ("v_beam", W, i), start=0.0, W=WHEELS, i=CB),
    # outputs
    *family("F_<W>_<i>", "output", "N", "contact force of wheel <W> on CB <i> (pressing down, >= 0)",
            lambda W, i: ("F_beam", W, i), depends_on=_beam_inputs, depends_text=_DEP,
            W=WHEELS, i=CB),
    *family("F_<W>", "output", "N", "total contact force of tire <W> (beams and decks)",
            lambda W: ("F_tire", W), depends_on=_beam_inputs, depends_text=_DEP, W=WHEELS),
    Var("z_front", "output", "continuous", "Real", "m", None,
        "front-axle position along the driving direction (joint from 0 to W)", ("z_front",)),
    Var("z_rear", "output", "continuous", "Real", "m", None,
        "rear-axle position along the driving direction", ("z_rear",)),
    *family("x_<W>", "output", "m", "lateral path of wheel <W>", lambda W: ("x_wheels", W),
            W=WHEELS),
    Var("y_C", "output", "continuous", "Real", "m", None,
        "body bounce from static equilibrium (up +)", ("y_C",)),
    Var("theta_C", "output", "continuous", "Real", "rad", None, "body pitch (nose up +)",
        ("theta_C",)),
    Var("phi_C", "output", "continuous", "Real", "rad", None, "body roll (left side up +)",
        ("phi_C",)),
    *family("y_w_<W>", "output", "m", "displacement of wheel <W> from static equilibrium (up +)",
            lambda W: ("y_w", W), W=WHEELS),
    *family("acc_w_<W>", "output", "m/s2", "acceleration of wheel <W> (up +)",
            lambda W: ("acc_w", W), depends_on=_beam_inputs, depends_text=_DEP, W=WHEELS),
    *family("a_<W>", "output", "m", "contact-patch half-length of tire <W>",
            lambda W: ("a_patch", W), depends_on=_beam_inputs, depends_text=_DEP, W=WHEELS),
    *family("f_b_<W>", "output", "m", "belt rigid displacement of tire <W>",
            lambda W: ("f_b", W), depends_on=_beam_inputs, depends_text=_DEP, W=WHEELS),
    # parameters
    *dataclass_rows(VehicleParams),
    *dataclass_rows(SurfaceParams),
    *dataclass_rows(RunParams),
    # calculated parameters (last: the value references above stay those of earlier builds)
    *family("F_static_<W>", "calculatedParameter", "N",
            "static load of tire <W> on flat rigid ground (from the mass and axle parameters)",
            lambda W: ("F_static", W), variability="fixed", W=WHEELS),
    # the road (issue 28; after the rows of earlier builds, whose value references stay)
    *dataclass_rows(RoadParams),
]

INTERFACE = Interface(
    ROWS, model_name="MbejVehicle",
    description="7-DOF two-axle truck on flexible-roller tires crossing the joint surface at "
                "constant speed (Zhai integration); contact forces feed through from the beam inputs",
    default_experiment=(0.0, STOP_TIME, STEP),
    legend="`<W>`: wheel FL, FR, RL, RR; `<i>`: centre beam (CB) 1..5.",
    notes="""\
Direct feedthrough: the contact quantities of wheel `<W>` depend on that wheel's beam inputs
at the same instant, so a master can evaluate MBEJ outputs -> vehicle inputs -> vehicle
outputs -> MBEJ inputs at each communication point.  Writing beam inputs re-evaluates the
contact at the current time (lazily, at the next getReal or doStep); over a step the beam
displacement is extrapolated as `y_beam + v_beam (t - t_set)`, and a step without new inputs
continues that extrapolation.  The surface parameters `B`, `BZ`, `HZ` must equal the MBEJ
FMU's.

The road (`road_*`): `road_class` 0 is flat (the default); 1..5 an ISO 8608 class A..E, 6 a custom
one of PSD `road_Gd_n0`, generated from `road_seed` (SplitMix64: the same profile on every platform
and in both implementations), rough over `road_length_before` before the joint and
`road_length_after` after it, zero over the joint and at its edges; both wheel tracks follow it.
The front axle must start before it (`z_start <= -road_length_before`).
""" + STATUS_NOTES)
