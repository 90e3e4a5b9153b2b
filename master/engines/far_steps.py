"""What the far-step rule (`master.coupling.crossing.FarSteps`) needs of a crossing, from its scenario:
the engines hand it to the loop, which reads no scenario setting to choose its step."""
from __future__ import annotations

from master.coupling.crossing import FarStepLimits
from master.inputs.scenario import Scenario


def far_step_limits(sc: Scenario) -> FarStepLimits:
    """The `FarStepLimits` of ``sc``: a patch's reach (1.5 a_s + 5 cm, the patch half-length under the
    largest dynamic load and a margin), the drive, the joint's width and half the S-N cut-off of its
    fatigue settings, and the axle positions where a tire's peak counts (a rough road's)."""
    return FarStepLimits(reach=1.5 * sc.vehicle.a_s + 0.05, v=sc.v, W=sc.W, z_start=sc.run_params().z_start,
                         wheelbase=sc.wheelbase, sigma_limit=0.5 * sc.fatigue.sn_limits()[2],
                         tire_window=sc.tire_window)
