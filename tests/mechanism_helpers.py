"""What test_mechanisms.py and test_mechanisms_surface.py share."""
import importlib.util
import math
from pathlib import Path

import numpy as np

from mbej_fmu.params import MBEJParams
from vehicle_fmu.model import static_tire_loads
from vehicle_fmu.params import N_CB, SurfaceParams, VehicleParams
from vehicle_fmu.tire import FlexibleRollerTire

REF = Path(__file__).parent / "data" / "mech_reference"
VP, SP, JP = VehicleParams(), SurfaceParams(), MBEJParams()
F_S = static_tire_loads(VP)


def _reference_module():
    spec = importlib.util.spec_from_file_location("make_reference", REF / "make_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _tire(w=2, belt=True, pv=True, bw=0.0, sup=False):
    K_T = VP.K_T1 if w < 2 else VP.K_T2
    C_T = VP.C_T1 if w < 2 else VP.C_T2
    return FlexibleRollerTire(F_S[w], K_T, C_T, VP.r0, VP.a_s, belt, pv, bw, sup)


# a deck, a gap, a lowered moving CB top, a gap, a raised CB top moving the other way, a gap and a
# higher deck (patch coordinates [m], elevation [m], velocity [m/s]): sloped, moving virtual surfaces
R0 = VP.r0
SEGS = [(-R0, -0.08, 0.0, 0.0, -1), (-0.02, 0.06, -0.002, 0.05, 0), (0.12, 0.20, 0.003, -0.1, 1),
        (0.26, R0, 0.001, 0.0, -1)]
GAPS = [(-0.08, -0.02, -0.08, -0.02, 0.0, 0.0, -0.002, 0.05), (0.06, 0.12, 0.06, 0.12, -0.002, 0.05, 0.003, -0.1),
        (0.20, 0.26, 0.20, 0.26, 0.003, -0.1, 0.001, 0.0)]
STATES = ((-0.004, -0.2), (-0.002, 0.3))  # (y_w [m], ydot_w [m/s]): patch ends set by Delta = 0, or by the damper
COMBOS = [(pv, sup, bw) for pv in (True, False) for sup in (False, True) for bw in (0.0, 0.4, 1.0)]


def _closed(tire, y_w, ydot_w, segs=SEGS, gaps=GAPS, f_b=None):
    """Closed-form tread force at a given belt displacement: (F, dF, seg forces, seg derivatives,
    gap shares, gap share derivatives, f, a)."""
    f_b = tire.f_b_static if f_b is None else f_b
    out, dout = [0.0] * len(segs), [0.0] * len(segs)
    gout, dgout = [[0.0, 0.0] for _ in gaps], [[0.0, 0.0] for _ in gaps]
    F, dF, f, a = tire._tread_force(tire.y_Ts - y_w - f_b, ydot_w, segs, out, dout, gaps, gout, dgout)
    return F, dF, out, dout, gout, dgout, f, a


def _sweep_static(veh, w, zs):
    """Tire w held at its static height (y_w = 0), at rest, on the rigid joint, at positions zs."""
    F = np.empty(len(zs))
    Fb = np.empty((len(zs), N_CB))
    for k, z in enumerate(zs):
        F[k], Fb[k], _, _ = veh.tire_contact(w, z, 0.0)
    return F, Fb


def _edges(sp):
    tops = sp.cb_tops()
    return [0.0] + [e for t in tops for e in t] + [sp.W]


def _near_edges(sp, w):
    """Wheel positions within 0.05 mm (steps of 0.01 mm) of those where a support edge lies under the
    wheel centre or under an end of the static loaded patch: where a jump in F would show."""
    f_s = _tire(w).f_static
    rho = math.sqrt(f_s * (2 * VP.r0 - f_s))
    centres = [e + s for e in _edges(sp) for s in (0.0, -rho, rho)]
    return np.array(sorted(c + k * 1e-5 for c in centres for k in range(-5, 6)))
