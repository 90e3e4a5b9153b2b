"""What a vehicle is made of, from its parameters: static tire loads, the suspension matrices, the
wheel paths, the tires, the surface segments, and the check that needs the vehicle and the surface
together (docs/model.md §1-§3).

The Python reference of ``vehicle_setup`` in ``vehicle_fmu/c/setup.c`` (which the compiled
implementation and the native FMU run instead).  DOF order of the matrices: y_C, theta_C, phi_C,
y_w of FL, FR, RL, RR.
"""
from __future__ import annotations

import numpy as np

from cosim_common.parameters import require

from .layout import N_DOF
from .params import G, RunParams, SurfaceParams, VehicleParams
from .tire import FlexibleRollerTire

_INF = float("inf")


def static_tire_loads(vp: VehicleParams):
    """Static tire loads F_Ts of FL, FR, RL, RR [N] (docs/model.md §2)."""
    L = vp.l1 + vp.l2
    F1 = vp.m_C * G * vp.l2 / (2 * L) + vp.m_w1 * G
    F2 = vp.m_C * G * vp.l1 / (2 * L) + vp.m_w2 * G
    return np.array([F1, F1, F2, F2])


def vehicle_matrices(vp: VehicleParams):
    """Mass, damping and stiffness matrices of the 7-DOF vehicle.

    Returns
    -------
    M, C, K : ndarray, shape (7, 7)
        [kg, kg m^2], [N s/m ...], [N/m ...] in the DOF order of this module.
    T : ndarray, shape (4, 7)
        Suspension strokes u = T X of FL, FR, RL, RR [m].
    """
    arms = [vp.l1, vp.l1, -vp.l2, -vp.l2]          # lever a_k [m]
    sides = [1.0, -1.0, 1.0, -1.0]                  # s: +1 left, -1 right
    half = [vp.b1, vp.b1, vp.b2, vp.b2]             # half track b_k [m]
    T = np.zeros((4, N_DOF))
    for w in range(4):
        T[w, 0] = 1.0
        T[w, 1] = arms[w]
        T[w, 2] = sides[w] * half[w]
        T[w, 3 + w] = -1.0
    ks = np.diag([vp.k_s1, vp.k_s1, vp.k_s2, vp.k_s2])
    cs = np.diag([vp.c_s1, vp.c_s1, vp.c_s2, vp.c_s2])
    M = np.diag([vp.m_C, vp.I_theta, vp.I_phi, vp.m_w1, vp.m_w1, vp.m_w2, vp.m_w2])
    return M, T.T @ cs @ T, T.T @ ks @ T, T


def wheel_paths(vp: VehicleParams, x_LR: float):
    """Lateral paths x of FL, FR, RL, RR [m]: centreline x_c = x_LR + b2, left = x_c - b_k."""
    xc = x_LR + vp.b2
    return np.array([xc - vp.b1, xc + vp.b1, xc - vp.b2, xc + vp.b2])


def make_tires(vp: VehicleParams, rp: RunParams, F_static):
    """The four calibrated tires FL, FR, RL, RR (`FlexibleRollerTire`; raises if one cannot be calibrated)."""
    K_T = [vp.K_T1, vp.K_T1, vp.K_T2, vp.K_T2]
    C_T = [vp.C_T1, vp.C_T1, vp.C_T2, vp.C_T2]
    return [FlexibleRollerTire(F_static[w], K_T[w], C_T[w], vp.r0, vp.a_s, rp.belt, rp.patch_variable,
                               rp.bridging, rp.patch_supported) for w in range(4)]


def check_frozen_patch(vp: VehicleParams, sp: SurfaceParams, rp: RunParams):
    """With the frozen patch spread over its supported part, the patch [-a_s, a_s] must always keep
    some support: it must not fit into a gap (cross-field; also in ``vehicle_setup``)."""
    if rp.patch_supported and not rp.patch_variable and rp.bridging < 1.0:
        require(sp.B < 2.0 * vp.a_s, "B", sp.B,
                f"< 2 a_s = {2.0 * vp.a_s!r} m when the frozen patch is spread over its supported part "
                f"(patch_supported with patch_variable off and bridging < 1)")


def surface_segments(sp: SurfaceParams):
    """The supporting segments along z: (lo, hi, beam index or -1 for a deck, height offset [m]):
    the approach deck, the five centre-beam tops, the exit deck."""
    tops = sp.cb_tops()
    dh = sp.cb_offsets()
    return ([(-_INF, 0.0, -1, 0.0)] + [(lo, hi, i, dh[i]) for i, (lo, hi) in enumerate(tops)]
            + [(sp.W, _INF, -1, sp.exit_step)])


