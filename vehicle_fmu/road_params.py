"""The road of a vehicle's road parameters (`vehicle_fmu.params.RoadParams`, the FMUs' ``road_*``;
issue 28): the `cosim_common.road.RoadSpec` they stand for, its profile, and the checks that involve
the vehicle's other parameters.  Apart from params.py, which must import without numpy (the build's
bare environment reads it), and imported when the package is (in an FMU the package's folder may be
gone by the time a vehicle is made: nothing here is imported late).  The C twin is
``vehicle_fmu/c/road_params.c`` with the checks in ``setup.c``."""
from __future__ import annotations

from cosim_common.parameters import ParameterError, require
from cosim_common.road import MAX_NODES, RoadSpec, generate, make_grid

from .params import NRAMP_MAX, ROAD_CLASSES, RoadParams, RunParams, SurfaceParams, VehicleParams


def road_spec(road: RoadParams) -> RoadSpec:
    """The `cosim_common.road.RoadSpec` of the road parameters."""
    profile = ROAD_CLASSES[int(road.road_class)]
    return RoadSpec(profile=profile, Gd_n0=float(road.road_Gd_n0) if profile == "custom" else None,
                    waviness=road.road_waviness, seed=int(road.road_seed), length_before=road.road_length_before,
                    length_after=road.road_length_after, n_min=road.road_n_min, n_max=road.road_n_max,
                    n_harmonics=int(road.road_n_harmonics), taper=road.road_taper,
                    dx=road.road_dx if road.road_dx > 0 else None)


def road_profile(road: RoadParams, W):
    """The `cosim_common.road.RoadProfile` of the road parameters around a joint of width W [m]
    (None on a flat road)."""
    return generate(road_spec(road), W) if road.rough else None


def check_road_fits(vp: VehicleParams, sp: SurfaceParams, rp: RunParams, road: RoadParams):
    """A rough road fits the vehicle and the run (also in vehicle_setup, vehicle_fmu/c/setup.c, in
    the same order with the same messages): the front axle starts before the rough stretch, and the
    profile's grid is no finer than a tire's patch can hold (`NRAMP_MAX` pieces) nor larger than
    `cosim_common.road`'s largest.  Raises ParameterError naming the road parameter."""
    if not road.rough:
        return
    require(road.road_length_before <= -rp.z_start, "road_length_before", road.road_length_before,
            f"<= -z_start = {-rp.z_start!r} m on a rough road (the front axle starts before the rough stretch, in "
            f"static equilibrium on flat ground)")
    spec = road_spec(road)
    dx, dx_min = spec.dx, 2.0 * vp.r0 / (NRAMP_MAX - 4)
    if dx >= dx_min:   # the spacing asked for first: a fine one would make a grid too large to make
        try:
            dx = make_grid(sp.W, spec.dx, spec.length_before, spec.length_after).dx
        except ParameterError:
            require(False, "road_dx", road.road_dx, f"large enough for at most {MAX_NODES} grid nodes over the rough "
                    f"stretches and the joint")
    require(dx >= dx_min, "road_dx", road.road_dx, f"such that the profile's grid spacing ({dx!r} m) is >= 2 r0 / "
            f"{NRAMP_MAX - 4} = {dx_min!r} m (at most {NRAMP_MAX} road pieces under a tire)")
