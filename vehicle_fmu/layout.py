"""The vehicle's one array of doubles: parameters, constants, state and results, by name.

Both implementations keep a vehicle in one such array (`vehicle_fmu.state.VehicleState` holds the
named views): the Python reference writes its results into it, the C model
(``vehicle_fmu/c/``) reads and writes nothing else, and the native FMU's variables are
offsets into it.  The layout is declared here once; ``vehicle_fmu/kernel_build.py`` generates the
C enum from it (``V_<NAME>``, ``T_<NAME>``, ``P_<name>``), and the loader checks that a library's
layout is this one.

Blocks, in order: the parameter vector (`vehicle_fmu.params.PARAMETERS`), the constants the
setup derives from it (steps, tires, surface segments, static loads, matrices), then from
``NSTEPS`` on what `Vehicle.get_state` copies: the state, the results of the last evaluation and
the details of the last error.  No numpy here: the build imports it in a bare environment.
"""
from __future__ import annotations

from .params import N_CB, NRAMP_MAX, PARAMETERS

LAYOUT_VERSION = 4
N_DOF = 7        # vehicle degrees of freedom [-]
NSEG_MAX = 7     # surface segments under a tire: approach deck, 5 centre-beam tops, exit deck
# NRAMP_MAX: sloped road pieces under a tire (vehicle_fmu/params.py, where the road's checks need it)
ROAD_LEVELS = 6  # a road's range-maximum tables (the highest grid value under a tire): 2^6 points a look-up
N_PARAMS = len(PARAMETERS)

# one tire's calibrated constants (FlexibleRollerTire's attributes): the contact reads the first ten
TIRE_FIELDS = (
    ("R0", "r0"), ("KTR", "K_tr"), ("CT", "C_T"), ("KB", "k_b"), ("BW", "bridging"), ("AST", "a_static"),
    ("YTS", "y_Ts"), ("BELT", "belt"), ("PV", "patch_variable"), ("SUP", "patch_supported"),
    ("FS", "F_static"), ("KT", "K_T"), ("FBS", "f_b_static"), ("FST", "f_static"),
)
TIRE_N = len(TIRE_FIELDS)

BLOCKS = (
    # name, size, meaning
    ("VERSION", 1, "layout version"),
    ("PARAMS", N_PARAMS, "the parameters (the order of PARAMETERS in vehicle_fmu/params.py; Booleans 0 / 1)"),
    # constants, from the parameters (vehicle_setup / vehicle_fmu.assembly)
    ("DT", 1, "internal step [s]"),
    ("ZSTART", 1, "front-axle position at t = 0 [m]"),
    ("SPEED", 1, "driving speed [m/s]"),
    ("WHEELBASE", 1, "l1 + l2 [m]"),
    ("R0", 1, "free tire radius [m]"),
    ("NSEG", 1, "number of surface segments"),
    ("USE_GAPS", 1, "1 if the tires need the gaps (bridging > 0 or the supported patch)"),
    ("TIRES", 4 * TIRE_N, "the four tires' constants (TIRE_FIELDS)"),
    ("SEGS", 4 * NSEG_MAX, "segments along z: (lo, hi, beam index or -1 for a deck, height offset) [m]"),
    ("FSTATIC", 4, "static tire loads [N]"),
    ("XWHEELS", 4, "lateral wheel paths [m]"),
    ("MDIAG", N_DOF, "diag(M)"),
    ("MINV", N_DOF, "1 / diag(M)"),
    ("CMAT", N_DOF * N_DOF, "C, row-major"),
    ("KMAT", N_DOF * N_DOF, "K, row-major"),
    ("TMAT", 4 * N_DOF, "suspension strokes u = T X, row-major"),
    # state: get_state / set_state copy everything from here on
    ("NSTEPS", 1, "internal steps of dt since reset"),
    ("FIRST", 1, "1 before the first step (Zhai psi = phi = 0)"),
    ("STALE", 1, "1 if the contact is out of date"),
    ("TSET", 1, "time the beam inputs were set [s]"),
    ("TPART", 2, "compensated sum (s, c) of the steps not of length dt [s] (cosim_common/clock.py)"),
    ("HPREV", 1, "length of the last step if it was not dt, else 0 [s]"),
    ("X", N_DOF, "DOF displacements [m, rad]"),
    ("VEL", N_DOF, "DOF velocities"),
    ("ACC", N_DOF, "DOF accelerations of the last evaluation"),
    ("APREV", N_DOF, "accelerations of the step before"),
    ("FB", 4, "belt displacement of each tire [m]"),
    ("FBH", 4 * 3, "each tire's belt displacement at the last three steps taken, the newest first (4 x 3) [m]"),
    ("NFBH", 1, "how many of them there are (0 to 3)"),
    ("FBNOW", 1, "1 if FB is of the current time (the contact was evaluated since the last step)"),
    ("BY", 4 * N_CB, "beam displacement under each wheel (4 x 5) [m]"),
    ("BV", 4 * N_CB, "beam velocity under each wheel (4 x 5) [m/s]"),
    # results of the last evaluation
    ("FBEAM", 4 * N_CB, "force of each wheel on each centre beam (4 x 5) [N]"),
    ("FTIRE", 4, "total force of each tire [N]"),
    ("APATCH", 4, "patch half-length of each tire [m]"),
    ("ZAXLES", 2, "front and rear axle positions of the last evaluation [m]"),
    # the last error
    ("ERR_TIRE", 1, "tire of the last contact error"),
    ("ERR_T", 1, "its time [s]"),
    ("ERR_LO", 1, "belt bracket low end [m]"),
    ("ERR_HI", 1, "belt bracket high end [m]"),
)

OFFSET = {}
SIZE = 0
for _name, _n, _ in BLOCKS:
    OFFSET[_name] = SIZE
    SIZE += _n
LENGTH = {name: n for name, n, _ in BLOCKS}
STATE_START = OFFSET["NSTEPS"]  # a saved state is the array from here to the end
TIRE = {name: k for k, (name, _) in enumerate(TIRE_FIELDS)}
PARAM = {f.name: k for k, (_, f) in enumerate(PARAMETERS)}

# where the interface table's sources (vehicle_fmu/interface.py) live in the array
_SOURCES = {
    "y_beam": ("BY", N_CB), "v_beam": ("BV", N_CB), "F_beam": ("FBEAM", N_CB), "F_tire": ("FTIRE", 1),
    "x_wheels": ("XWHEELS", 1), "a_patch": ("APATCH", 1), "f_b": ("FB", 1), "F_static": ("FSTATIC", 1),
}
_SCALARS = {"z_front": OFFSET["ZAXLES"], "z_rear": OFFSET["ZAXLES"] + 1, "y_C": OFFSET["X"],
            "theta_C": OFFSET["X"] + 1, "phi_C": OFFSET["X"] + 2}


def offset_of(source):
    """Offset in the array of an interface row's ``source`` tuple (``("F_beam", w, i)``,
    ``("y_w", w)``, ``("VehicleParams", "m_C")``, ...)."""
    name, *index = source
    if name in _SCALARS and not index:
        return _SCALARS[name]
    if name == "y_w":
        return OFFSET["X"] + 3 + index[0]
    if name == "acc_w":
        return OFFSET["ACC"] + 3 + index[0]
    if name in _SOURCES:
        block, stride = _SOURCES[name]
        return OFFSET[block] + (index[0] * stride + index[1] if stride > 1 else index[0])
    if len(index) == 1 and index[0] in PARAM:
        return OFFSET["PARAMS"] + PARAM[index[0]]
    raise KeyError(f"no place in the vehicle array for source {source!r}")


def layout_text():
    """The layout as the C library reports it (``vk_layout()``): ``version=.. size=.. NAME=offset ...``."""
    items = [f"version={LAYOUT_VERSION}", f"size={SIZE}", f"tire_n={TIRE_N}", f"nseg_max={NSEG_MAX}", f"nramp_max={NRAMP_MAX}",
             f"n_cb={N_CB}", f"n_params={N_PARAMS}"]
    items += [f"T_{name}={k}" for k, (name, _) in enumerate(TIRE_FIELDS)]
    items += [f"{name}={OFFSET[name]}" for name, _, _ in BLOCKS]
    return " ".join(items)
