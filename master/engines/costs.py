"""What the run plan (`master.run.plan`) needs to know of the physics to estimate a run's cost before it
runs: whether the compiled vehicle kernel runs here, and how fast the vehicle's motion dies down (the
far steps' timeline).  Here, beside the engines that run the physics, so that the planner imports none."""
from __future__ import annotations

from master.inputs.scenario import Scenario


def c_time_loop():
    """Whether a monolithic run here takes the C time loop (`master.engines.pair_loop`: both kernels and
    the loop's library load, and no variable asks for the Python loop)."""
    from master.engines import pair_loop
    from mbej_fmu import kernel as joint_kernel
    from vehicle_fmu import kernel as vehicle_kernel
    try:
        return (pair_loop.select() == "c" and vehicle_kernel.select() == "c" and joint_kernel.select() == "c")
    except (RuntimeError, ValueError):  # a kernel asked for and missing, a bad variable: said when it runs
        return False


def c_cosim_loop():
    """Whether a co-simulation's jacobi runs here take the C time loop (`master.engines.fmi_loop`: its
    library loads and ``$MBEJ_COSIM_LOOP`` does not ask for the Python loop)."""
    from master.engines import fmi_loop
    try:
        return fmi_loop.requested() != "python" and fmi_loop.status()["available"]
    except ValueError:  # a bad variable: said when it runs
        return False


def compiled_kernel():
    """Whether the vehicle's compiled kernel runs here (a monolithic run's cost depends on it)."""
    from vehicle_fmu.validity import compiled_kernel as available
    return available()


_DECAY = {}  # VehicleParams, belt, patch -> the slowest decay rate of the vehicle's modes [1/s]


def slowest_decay(sc: Scenario):
    """The slowest decay rate of the vehicle's modes [1/s] (cached per vehicle, belt and patch; 0 where it
    cannot be had: the scenario is refused elsewhere, with its reason)."""
    from vehicle_fmu.validity import slowest_decay_rate

    key = (sc.vehicle, sc.belt, sc.patch)
    if key not in _DECAY:
        if len(_DECAY) > 64:
            _DECAY.clear()
        try:
            _DECAY[key] = slowest_decay_rate(sc.vehicle, sc.belt, sc.patch == "variable")
        except (ArithmeticError, ValueError):  # refused elsewhere, with its reason
            _DECAY[key] = 0.0
    return _DECAY[key]
