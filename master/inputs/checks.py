"""The checks a scenario is held to beyond each value's own range: the numerics and the physics a
finite value can still break (a communication step too long for the joint, a joint model that
cannot be assembled or solved, tires that cannot be calibrated, an unstable Zhai step).  Each
raises `ScenarioError` or `ParameterError` naming the parameter; `master.inputs.scenario` runs them when
a `Scenario` is made."""
from __future__ import annotations

import functools
import math
from dataclasses import fields, replace

from cosim_common.parameters import ParameterError, in_range, require
from mbej_fmu.params import MBEJParams
from vehicle_fmu import validity
from vehicle_fmu.params import N_CB, VehicleParams

# Plausibility limits: values a number check lets through but the physics or the machine cannot take.
MIN_EXCHANGES = 50  # exchanges of the coupling while a tire patch is on the joint (see exchanges_on_joint)
BEARING_RATIO_MAX = 1e10  # bearing stiffness / beam element stiffness, either way round (see check_joint)
GEOMETRY_MAX = 1.0  # largest gap B, CB top width BZ and CB height HZ [m] (an MBEJ's are 20-200 mm)
TIRE_LOAD_MAX = 1e6  # largest static tire load [N] (100 t; the heaviest mining-truck tires carry about 60 t)
ZHAI_MARGIN = 2.0  # the vehicle must be stable at the internal step with twice its tires' lumped stiffness
MAX_JOINT_DOF = 4000  # degrees of freedom of the joint model (dense eigen-solution; default 1070)
GEOMETRY_MIN = 1e-3  # smallest B, BZ, HZ [m]: below the road's resolution (dz = 0.83 mm), never seen by a tire
                     # (BZ = 1e-300 ran to the end with every IM null)
# Physical ranges of the magnitudes a number check lets through but the model cannot take (issue 29:
# k_s1 = 1e308 overflowed the vehicle's matrices, L_Z = 1e308 the mesh, rhoA_Z = 1e308 ran to IM -0.976)
MASS_MAX = 1e6  # m_C, m_w1, m_w2 [kg]: the heaviest haul trucks weigh 6e5 kg in all
STIFFNESS_MAX = 1e10  # k_s1, k_s2, K_T1, K_T2 [N/m]: 100 x the joint's stiffest bearing (k2 = 1e8), 5000 x a tire
DAMPING_MAX = 2e8  # c_s1, c_s2, C_T1, C_T2 [N s/m]: the critical damping 2 sqrt(k m) of MASS_MAX on STIFFNESS_MAX
E_RANGE = (1e8, 1.2e12)  # Young's modulus [Pa]: from structural polymers (0.1 GPa) to diamond (1.2 TPa)
DENSITY_MAX = 22600.0  # [kg/m3]: osmium, the densest element; a beam's rho A is at most this over GEOMETRY_MAX^2
DENSITY_MIN = 100.0  # [kg/m3]: the lightest structural materials (foams, balsa); rho A at least this over
                     # GEOMETRY_MIN^2 (rhoA_Z = 1e-300 was refused as a damping c1 too large, naming c1)
L_Z_MAX = 100.0  # CB length [m]: a centre beam spans the carriageway; the widest road decks are about 60 m
C_BOX_MAX = 10.0  # box bearings outside the joint edges [m] (0.2 m by default): beside the joint, not beyond
W_Z_DEPTH = (1.0, 100.0)  # W_Z in [I_Z / HZ, 100 I_Z / HZ]: the bottom fibre lies within the depth HZ of the
                          # neutral axis (W_Z = I_Z / c, c <= HZ) and not closer than HZ / 100
A_WELD_RANGE = (1e-6, 1.0)  # [m2]: from a square millimetre to GEOMETRY_MAX^2
_RATIO_TOL = 1e-9  # relative tolerance of "a step is an integer multiple of another" [-]


class ScenarioError(ParameterError):
    """Bad scenario input that is not a value out of range: an unknown key or table, a file that
    cannot be read, options that exclude each other (the message says which)."""

    def __init__(self, message):
        ValueError.__init__(self, message)
        self.name, self.value, self.rule, self.kind = None, None, message, None

    def __reduce__(self):
        return type(self), (self.rule,)


def steps_per(step, base, name, base_name):
    """The integer n with step = n * base (within 1e-9 relative), or ParameterError naming ``name``."""
    ratio = step / base if (isinstance(step, (int, float)) and math.isfinite(step) and step > 0) else float("nan")
    n = round(ratio) if math.isfinite(ratio) else 0
    require(n >= 1 and abs(ratio - n) < _RATIO_TOL * ratio, name, step,
            f"a positive integer multiple of {base_name} = {base!r} s", "")
    return n


def exchanges_on_joint(sc, step, speed_kmh=None):
    """Exchanges of a coupling with step ``step`` [s] while a tire patch is on the joint at
    ``speed_kmh`` (default the scenario's): (W + 2 a_s) / (v step)."""
    v = (sc.speed_kmh if speed_kmh is None else speed_kmh) / 3.6
    return (sc.W + 2 * sc.vehicle.a_s) / (v * step)


def check_exchanges(sc, step, name, speed_kmh=None, value=None, minimum=MIN_EXCHANGES):
    """ParameterError naming ``name`` unless a coupling that exchanges every ``step`` [s] does so
    at least ``minimum`` times while a tire patch is on the joint.

    Measured (co-simulation, basic crossing, 60 and 120 km/h, against the 2e-4 s step): at 59
    exchanges mu is within 2e-4 and the peak deflections within 1 % (IM within 0.01); at 29 the
    deflections are 4-5 % off, at 15 up to 25 %, and at one exchange mu comes out 0.04 instead of
    0.29.  The internal step of the monolithic run is held to the same rule."""
    kmh = sc.speed_kmh if speed_kmh is None else speed_kmh
    n = exchanges_on_joint(sc, step, kmh)
    if not (math.isfinite(n) and n >= minimum * (1 - 1e-9)):
        v = kmh / 3.6
        t_on = (sc.W + 2 * sc.vehicle.a_s) / v
        limit = t_on / minimum
        what = (f"<= {limit:.4g} s" if name.lstrip("-") in ("step", "dt") else
                f"such that the step {step:.4g} s is <= {limit:.4g} s")
        raise ParameterError(name, step if value is None else value,
                             f"{what}: at {kmh:g} km/h a tire patch (2 a_s = {2 * sc.vehicle.a_s:g} m) is on the "
                             f"joint (W = {sc.W:.4g} m) for (W + 2 a_s) / v = {t_on:.4g} s, and the coupling needs "
                             f">= {minimum} exchanges in that time (this step gives {n:.3g})")


def joint_dof(p: MBEJParams):
    """Degrees of freedom of the assembled joint model (the mesh of mbej_fmu.model.MBEJModel); an
    interval of more elements than the whole mesh may have counts as MAX_JOINT_DOF + 1 elements
    (a tiny s_xb gave an infinite count, which no integer holds)."""
    x_j = [p.x_xb1 + j * p.s_xb for j in range(p.n_xb)]
    bp = sorted(set([0.0, *x_j, p.L_Z]))
    n_cb = 1
    for a, b in zip(bp[:-1], bp[1:]):
        r = (b - a) / p.s_xb * p.n_el_cb
        n_cb += max(1, math.ceil(round(r, 9))) if math.isfinite(r) and r <= MAX_JOINT_DOF else MAX_JOINT_DOF + 1
    n_xb = 1 + (N_CB + 1) * p.n_el_xb
    return N_CB * 2 * n_cb + p.n_xb * 2 * n_xb


def check_vehicle(vp: VehicleParams):
    """The vehicle's masses, inertias, stiffnesses and dampings within physical ranges (the constants
    above); the inertias at most those of a body whose whole mass lies a wheelbase (a track) from its
    centre of gravity, m_C (l1 + l2)^2 and m_C (b1 + b2)^2 (the defaults are 25 % and 28 % of them)."""
    for name in ("m_C", "m_w1", "m_w2"):
        in_range(name, getattr(vp, name), 0.0, MASS_MAX, "kg", lo_open=True)
    for name, reach, what in (("I_theta", vp.l1 + vp.l2, "(l1 + l2)"), ("I_phi", vp.b1 + vp.b2, "(b1 + b2)")):
        hi = vp.m_C * reach ** 2
        require(getattr(vp, name) <= hi, name, getattr(vp, name),
                f"<= m_C {what}^2 = {hi:.4g} kg m2 (the whole sprung mass at that distance from its centre of "
                f"gravity)")
    for name in ("k_s1", "k_s2", "K_T1", "K_T2"):
        in_range(name, getattr(vp, name), 0.0, STIFFNESS_MAX, "N/m", lo_open=True)
    for name in ("c_s1", "c_s2", "C_T1", "C_T2"):
        in_range(name, getattr(vp, name), 0.0, DAMPING_MAX, "N.s/m")


def check_joint_ranges(p: MBEJParams):
    """The joint's section, material and geometry within physical ranges (the constants above)."""
    for name in ("B", "BZ", "HZ"):
        in_range(name, getattr(p, name), GEOMETRY_MIN, GEOMETRY_MAX, "m")
    in_range("E", p.E, *E_RANGE, "Pa")
    in_range("L_Z", p.L_Z, 0.0, L_Z_MAX, "m", lo_open=True)
    in_range("c_box", p.c_box, 0.0, C_BOX_MAX, "m")
    for name in ("rhoA_Z", "rhoA_H"):  # the lightest material in the smallest section .. the densest in the largest
        in_range(name, getattr(p, name), DENSITY_MIN * GEOMETRY_MIN ** 2, DENSITY_MAX * GEOMETRY_MAX ** 2, "kg/m")
    for name in ("I_Z", "I_H"):  # a solid square section of side GEOMETRY_MAX
        in_range(name, getattr(p, name), 0.0, GEOMETRY_MAX ** 4 / 12, "m4", lo_open=True)
    if p.W_Z != 0:
        lo, hi = (k * p.I_Z / p.HZ for k in W_Z_DEPTH)
        require(lo <= p.W_Z <= hi, "W_Z", p.W_Z, f"0 (2 I_Z / HZ) or in [I_Z / HZ, 100 I_Z / HZ] = [{lo:.4g}, "
                f"{hi:.4g}] m3: the weld's fibre lies within HZ = {p.HZ:g} m of the neutral axis, not closer "
                f"than HZ/100")
    if p.A_weld != 0:
        in_range("A_weld", p.A_weld, *A_WELD_RANGE, "m2 (or 0: no bearing-force term)")


def check_joint(p: MBEJParams):
    """The joint model can be assembled and solved: a bounded size (MAX_JOINT_DOF) and bearings
    whose stiffness keeps digits of the beams' own stiffness and the other way round.

    The assembled stiffness adds k1 (k2) to the diagonal of a beam's element stiffness, at most
    12 E I / l^3 for elements of length l: a ratio beyond 1e10 either way leaves fewer than 6 of
    the 16 digits of the smaller one (k1 = 1e30 N/m left none: the Cholesky factorisation failed
    in the FMU).  The defaults have k1 / (12 E I_Z / l^3) = 0.016, k2 / (12 E I_H / l^3) = 0.005."""
    check_joint_ranges(p)
    n = joint_dof(p)
    require(n <= MAX_JOINT_DOF, "joint mesh", f"{n:.3g} DOF", f"at most {MAX_JOINT_DOF} degrees of freedom (the dense "
            f"eigen-solution grows as DOF^3; from L_Z = {p.L_Z!r} m, s_xb = {p.s_xb!r} m, n_xb = {p.n_xb}, "
            f"n_el_cb = {p.n_el_cb}, n_el_xb = {p.n_el_xb}; default 1070)")
    # the crossbeams next to the CB ends: an interval between a beam end and XB 1 (or the last XB) makes its
    # own elements, of its length when it is short (x_xb1 = 1e-300 gave a 1e-300 m element, 12 E I / l^3
    # infinite and a NaN basis); at most 1e3 times shorter than the mesh's own elements, whose stiffness it
    # then exceeds 1e9 times (9 of the 16 digits of the assembly left), or none (x_xb1 = 0)
    l_el = p.s_xb / p.n_el_cb
    x_last = p.x_xb1 + (p.n_xb - 1) * p.s_xb
    for a, b, where in ((0.0, p.x_xb1, "between the CB end x = 0 and XB 1"),
                        (x_last, p.L_Z, f"between XB {p.n_xb} at x = {x_last:.6g} m and the CB end x = L_Z")):
        gap = b - a
        n_el = max(1, math.ceil(round(gap / p.s_xb * p.n_el_cb, 9))) if gap > 0 else 0
        require(gap <= 0.0 or gap / n_el >= 1e-3 * l_el, "x_xb1", p.x_xb1,
                f"such that the stretch {where} is 0 or makes elements at least 1e-3 of the mesh's "
                f"(s_xb / n_el_cb = {l_el:.4g} m): it is {gap:.4g} m")
    # the elements a bearing's node belongs to: (label, length, E I, rho A)
    cb = ("CB element (12 E I_Z / l^3, l = s_xb / n_el_cb", p.s_xb / p.n_el_cb, p.E * p.I_Z, p.rhoA_Z)
    xb_in = ("XB element (12 E I_H / l^3, l = (B + BZ) / n_el_xb", (p.B + p.BZ) / p.n_el_xb, p.E * p.I_H, p.rhoA_H)
    xb_end = ("XB end element (12 E I_H / l^3, l = (c_box + B + BZ / 2) / n_el_xb",
              (p.c_box + p.B + p.BZ / 2) / p.n_el_xb, p.E * p.I_H, p.rhoA_H)
    R = BEARING_RATIO_MAX
    for k_name, c_name, elements in (("k1", "c1", (cb, xb_in, xb_end)), ("k2", "c2", (xb_end,))):
        k, c = getattr(p, k_name), getattr(p, c_name)
        for label, l, EI, rhoA in elements:
            kb = 12 * EI / l ** 3
            cc = 2 * math.sqrt(kb * rhoA * l)  # critical damping of the element's mass on its stiffness
            require(kb / R <= k <= kb * R, k_name, k,
                    f"within a factor {R:g} of the stiffness of a {label} = {l:.3g} m) = {kb:.3g} N/m, so that the "
                    f"assembled matrices keep digits of both: [{kb / R:.3g}, {kb * R:.3g}] N/m")
            require(c <= cc * R, c_name, c,
                    f"<= {R:g} x the critical damping 2 sqrt(k m) = {cc:.3g} N s/m of a {label} = {l:.3g} m, m = rho A "
                    f"l): beyond, the joint's modal stepper loses its digits (c1 = 1e20 N s/m gave non-finite forces, "
                    f"1e15 ran)")


@functools.lru_cache(maxsize=64)
def _tires(vp: VehicleParams, belt, patch_variable):
    F = validity.static_loads(vp)
    for w, axle in ((0, "front"), (2, "rear")):
        require(F[w] <= TIRE_LOAD_MAX, "static tire load", float(F[w]),
                f"<= {TIRE_LOAD_MAX:g} N per tire (the {axle} tires' load from m_C, m_w1, m_w2, l1, l2; a tire "
                f"carrying more than 100 t is no truck tire)", "N")
    try:
        return validity.calibrated_tires(vp, belt, patch_variable)
    except (ArithmeticError, ValueError) as exc:
        w = getattr(exc, "axle_index", 0)
        K_T = vp.K_T1 if w == 0 else vp.K_T2
        axle = "front" if w == 0 else "rear"
        raise ScenarioError(
            f"[vehicle]: the {axle} tires cannot be calibrated for their static load F_Ts = {F[w]:.4g} N "
            f"(from m_C, m_w{1 if w == 0 else 2}, l1, l2) with K_T{1 if w == 0 else 2} = {K_T:.4g} N/m, "
            f"r0 = {vp.r0:g} m, a_s = {vp.a_s:g} m: {exc}") from None


def check_tires(vp, belt, patch_variable):
    """The tires can be calibrated for their static loads, and are compressed by less than half
    their radius under them (a tire at K_T1 = 1e-3 N/m calibrates, then sinks 3e7 m: the first
    step's contact failed with a math domain error)."""
    tires = _tires(vp, belt, patch_variable)
    for w, (axle, k) in ((0, ("front", "1")), (2, ("rear", "2"))):
        y = tires[w].y_Ts
        require(y < 0.5 * vp.r0, f"K_T{k}", getattr(vp, f"K_T{k}"),
                f"such that the {axle} tires' static compression F_Ts / K_T{k} (here {y:.4g} m) is below half "
                f"the free radius r0 / 2 = {0.5 * vp.r0:g} m")
    return tires


def check_surface(vp, joint, belt, patch_variable, offsets):
    """The joint's surface is one the tire model describes (docs/model.md §3):

    * a gap the tire bridges geometrically: its sag into the gap, r0 - sqrt(r0^2 - (B/2)^2), less
      than the gap's depth HZ (beyond, the free tire would reach the gap's bottom, which the model
      does not have: --gap 999 gave mu 6-8 and 0.44 m deflections);
    * height offsets (dh_1..dh_5, exit_step) smaller than the tires' static compression y_Ts: a
      higher step lifts a tire off the lower surface entirely, and the model's contact (vertical
      forces only) cannot climb it (--exit-step 119 mm gave mu 3.4; --dh -119 x 5 IM exactly -1)."""
    r0, B, HZ = vp.r0, joint.B, joint.HZ
    B_max = 2.0 * math.sqrt(HZ * (2.0 * r0 - HZ)) if HZ < r0 else 2.0 * r0
    require(B < B_max, "B", B, f"< {B_max:.4g} m: the gap a tire of radius r0 = {r0:g} m bridges without its sag "
            f"into the gap reaching the gap's depth HZ = {HZ:g} m")
    tires = _tires(vp, belt, patch_variable)
    y_min = min(t.y_Ts for t in tires)
    for name, value in offsets.items():
        require(abs(value) < y_min, name, value, f"of magnitude < {y_min:.4g} m, the tires' smallest static "
                f"compression y_Ts: a higher step lifts a tire off the lower surface, a contact the model (vertical "
                f"forces only) cannot describe")


@functools.lru_cache(maxsize=256)
def _zhai_radius(vp: VehicleParams, belt, patch_variable, step):
    return validity.zhai_radius(vp, _tires(vp, belt, patch_variable), step, ZHAI_MARGIN)


def check_zhai(vp, belt, patch_variable, step, name, value, kmh):
    """The vehicle's Zhai integrator is stable at the internal step (docs/model.md §5): the
    spectral radius of its update, with the tires' lumped stiffness doubled (the tangent stiffness
    grows with the patch under dynamic load) and their damping, at most 1.  With the defaults it
    is 1 - 1e-6 at every speed (omega_max dt = 0.034 at 10 km/h, the limit is 2); tiny masses,
    huge stiffnesses or dampings break it (m_w1 = 1e-6 kg, k_s1 = 1e15 N/m, c_s1 = 1e15 N s/m
    gave non-finite contact forces after one step)."""
    rho = _zhai_radius(vp, belt, patch_variable, float(step))
    if not (rho <= 1.0 + 1e-6):
        default = VehicleParams()
        culprits = []  # the parameters whose default value alone makes the step stable
        for f in fields(VehicleParams):
            if getattr(vp, f.name) == getattr(default, f.name):
                continue
            try:
                trial = replace(vp, **{f.name: getattr(default, f.name)})
                if _zhai_radius(trial, belt, patch_variable, float(step)) <= 1.0 + 1e-6:
                    culprits.append(f"{f.name} = {getattr(vp, f.name)!r}")
            except (ArithmeticError, ValueError):
                continue
        which = (f"[vehicle] {', '.join(culprits)} (stable with the default)" if culprits else
                 "the [vehicle] masses (m_C, I_theta, I_phi, m_w1, m_w2), stiffnesses (k_s1, k_s2, K_T1, K_T2) and "
                 "dampings (c_s1, c_s2, C_T1, C_T2)")
        raise ScenarioError(f"the vehicle's Zhai integrator is unstable at the internal step {step:.4g} s ({name} = "
                            f"{value!r}, {kmh:g} km/h): the spectral radius of its update is {rho:.4g} > 1, its "
                            f"stiffest or most damped mode is too fast for the step; check {which}, or lower {name}")
