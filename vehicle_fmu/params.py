"""Parameters of the vehicle, of the joint surface it rolls over, and of a run (SI units).

Defaults are the estimates of MODEL.md §7; every one can be replaced.  Each dataclass is
frozen and ``validate()`` raises ``ValueError`` naming the parameter and its allowed range.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

G = 9.81  # gravitational acceleration [m/s^2]
WHEELS = ("FL", "FR", "RL", "RR")  # wheel order used in every array of shape (4, ...)
N_CB = 5  # number of centre beams of the joint [-]


def _positive(obj, names):
    for name in names:
        value = getattr(obj, name)
        if not value > 0:
            raise ValueError(f"parameter {name} = {value!r} is out of range: it must be > 0")


@dataclass(frozen=True)
class VehicleParams:
    """The 7-DOF two-axle truck and its flexible-roller tires (MODEL.md §2, §3, §7)."""

    m_C: float = 15600.0     # sprung mass [kg]
    I_theta: float = 8.5e4   # pitch inertia [kg m^2]
    I_phi: float = 1.6e4     # roll inertia [kg m^2]
    m_w1: float = 350.0      # unsprung mass per front wheel [kg]
    m_w2: float = 850.0      # unsprung mass per rear side (twin tire) [kg]
    l1: float = 2.95         # CG to front axle [m]
    l2: float = 1.75         # CG to rear axle [m]
    b1: float = 1.00         # half track, front [m]
    b2: float = 0.93         # half track, rear [m]
    k_s1: float = 3.0e5      # suspension stiffness per front side [N/m]
    k_s2: float = 9.0e5      # suspension stiffness per rear side [N/m]
    c_s1: float = 1.0e4      # suspension damping per front side [N s/m]
    c_s2: float = 2.0e4      # suspension damping per rear side [N s/m]
    K_T1: float = 1.0e6      # lumped tire radial stiffness per front side [N/m]
    K_T2: float = 2.0e6      # lumped tire radial stiffness per rear side [N/m]
    C_T1: float = 2.0e3      # lumped tire damping per front side [N s/m]
    C_T2: float = 4.0e3      # lumped tire damping per rear side [N s/m]
    r0: float = 0.5425       # free tire radius [m]
    a_s: float = 0.11        # static footprint half-length [m]

    def validate(self):
        _positive(self, [f.name for f in fields(self) if f.name not in ("c_s1", "c_s2", "C_T1", "C_T2")])
        for name in ("c_s1", "c_s2", "C_T1", "C_T2"):
            if getattr(self, name) < 0:
                raise ValueError(f"parameter {name} = {getattr(self, name)!r} is out of range: it must be >= 0")
        if not self.a_s < self.r0:
            raise ValueError(f"parameter a_s = {self.a_s!r} is out of range: it must be < r0 = {self.r0!r}")
        return self


@dataclass(frozen=True)
class SurfaceParams:
    """Geometry of the joint surface along the driving direction z (MODEL.md §1)."""

    B: float = 0.060    # gap width [m]
    BZ: float = 0.080   # centre-beam top width [m]
    HZ: float = 0.120   # centre-beam height (depth of the gaps) [m]

    def validate(self):
        _positive(self, ["B", "BZ", "HZ"])
        return self

    @property
    def W(self):
        """Joint width 6 B + 5 BZ [m]."""
        return (N_CB + 1) * self.B + N_CB * self.BZ

    def cb_tops(self):
        """List of (z_start, z_end) of the centre-beam tops i = 1..5 [m]."""
        return [(i * self.B + (i - 1) * self.BZ, i * (self.B + self.BZ)) for i in range(1, N_CB + 1)]

    def z_axes(self):
        """Axis positions z_i = i B + (i - 1/2) BZ of the centre beams [m]."""
        return [i * self.B + (i - 0.5) * self.BZ for i in range(1, N_CB + 1)]


@dataclass(frozen=True)
class RunParams:
    """Scenario of one crossing as the vehicle sees it (MODEL.md §2, §6)."""

    v: float = 60.0 / 3.6        # driving speed [m/s] (0 = parked)
    z_start: float = -1.0        # front-axle position at t = 0 [m]
    x_LR: float = 6.0            # lateral path of the left-rear wheel [m]
    belt: bool = True            # belt rigid displacement on (True) or off [-]
    patch_variable: bool = True  # distributed tread stiffness follows the patch (True) or is frozen at static [-]
    dt: float = 5e-5             # internal (Zhai) time step [s]

    def validate(self):
        if not self.v >= 0:
            raise ValueError(f"parameter v = {self.v!r} is out of range: it must be >= 0 m/s")
        if not (0 < self.dt <= 1e-3):
            raise ValueError(f"parameter dt = {self.dt!r} is out of range: it must be in (0, 1e-3] s")
        return self
