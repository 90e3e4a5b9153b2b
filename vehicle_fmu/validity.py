"""Checks that need the vehicle's physics, for a master to refuse a scenario before any FMU loads.

The parameter dataclasses (`params`) check each value on its own; what only the physics can tell
is here: whether the tires can be calibrated for their static loads (`calibrated_tires`), the
spectral radius of the Zhai update at a step (`zhai_radius`), the lateral wheel paths of a
vehicle (`wheel_paths`), and for the master's estimates the slowest decay of the vehicle's free
vibration (`slowest_decay_rate`) and whether the compiled kernel runs (`compiled_kernel`).  The master imports this module and `params`, never the physics modules
themselves (docs/decisions.md, "What the master knows of the FMUs").
"""
from __future__ import annotations

from .model import static_tire_loads, vehicle_matrices
from .model import wheel_paths as _wheel_paths
from .tire import FlexibleRollerTire


def compiled_kernel():
    """Whether the vehicle physics of this process runs on the compiled kernel (a master's cost
    estimate: the pure-Python vehicle costs ~70 us more per internal step)."""
    from . import kernel
    try:
        return bool(kernel.status()["available"]) and kernel.requested() != "python"
    except (OSError, RuntimeError, ValueError):  # an estimate only: a bad $MBEJ_VEHICLE_KERNEL is refused elsewhere
        return False


def wheel_paths(vp, x_LR):
    """Lateral paths x of FL, FR, RL, RR [m] of a vehicle whose left-rear wheel runs at ``x_LR``."""
    return _wheel_paths(vp, x_LR)


def static_loads(vp):
    """Static tire loads F_Ts of FL, FR, RL, RR [N]."""
    return static_tire_loads(vp)


def calibrated_tires(vp, belt, patch_variable):
    """The four calibrated tires (FL, FR, RL, RR; the two sides of an axle alike), calibrated by the
    vehicle's own implementation (the C model where the compiled kernel loads: no scipy to import;
    the Python reference elsewhere, bit for bit the same constants); raises what the calibration
    raises (ValueError, ArithmeticError), with ``.axle_index`` set to the front (0) or rear (2) tire
    that failed."""
    from . import kernel

    if kernel.select() == "c":
        from .model import Vehicle
        from .params import RunParams, SurfaceParams
        try:
            return tuple(Vehicle(vp, SurfaceParams(), RunParams(belt=belt, patch_variable=patch_variable)).tires)
        except (ArithmeticError, ValueError):
            pass  # the Python calibration below says which tire, with the same message
    F = static_tire_loads(vp)
    K_T = (vp.K_T1, vp.K_T1, vp.K_T2, vp.K_T2)
    C_T = (vp.C_T1, vp.C_T1, vp.C_T2, vp.C_T2)
    tires = []
    for w in (0, 2):
        try:
            tires.append(FlexibleRollerTire(F[w], K_T[w], C_T[w], vp.r0, vp.a_s, belt, patch_variable))
        except (ArithmeticError, ValueError) as exc:
            exc.axle_index = w
            raise
    return tires[0], tires[0], tires[1], tires[1]


def zhai_radius(vp, tires, step, margin):
    """Spectral radius of the vehicle's Zhai update at ``step`` [s] with the tires' lumped stiffness
    (the larger of K_tr and K_T) times ``margin`` and their damping on the wheel DOFs."""
    import numpy as np

    from cosim_common.zhai import spectral_radius

    M, C, K, _ = vehicle_matrices(vp)
    for w, tire in enumerate(tires):
        K[3 + w, 3 + w] += margin * max(tire.K_tr, tire.K_T)
        C[3 + w, 3 + w] += tire.C_T
    with np.errstate(all="ignore"):
        return spectral_radius(M, C, K, step)


def slowest_decay_rate(vp, belt, patch_variable):
    """The slowest decay rate [1/s] of the vehicle's free vibration on flat ground: the smallest
    -Re(lambda) of its linear system (the body, the axles and the tires, each tire its flat-ground
    stiffness K_T and damping, C_T in series with the belt: C_T (1 - K_T / k_b))."""
    import numpy as np

    M, C, K, _ = vehicle_matrices(vp)
    for w, tire in enumerate(calibrated_tires(vp, belt, patch_variable)):
        K[3 + w, 3 + w] += tire.K_T
        C[3 + w, 3 + w] += tire.C_T * (1.0 - tire.K_T / tire.k_b if tire.belt else 1.0)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    return float(-np.linalg.eigvals(A).real.max())
