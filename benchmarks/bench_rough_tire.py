"""The tire contact on a rough deck against a flat one, in the C model (issue 28, item 2).

    PYTHONPATH=. python benchmarks/bench_rough_tire.py [--repeats 7] [--steps 4000] [--crossing]

The vehicle alone, compiled, advancing ``--steps`` internal steps of 5e-5 s at 60 km/h inside the
kernel (``advance``: 4 tire contacts per step, no Python between them), the beams at rest, in three
placements (both axles on the approach deck, the front axle crossing the joint, the rear axle
crossing it) and on three roads: flat (no road), a rough road on the generator's grid (dx = 0.05 m)
and on a fine one (dx = 0.01 m, about 108 pieces under a tire).  Each case is repeated ``--repeats``
times, alternating; the script prints the median per contact [us] and the ratio to the flat road,
and the reference workload (benchmarks/reference_workload.py) measured in the same run, first and last.

``--crossing``: the whole basic crossing, monolithic (the C time loop: vehicle and joint kernels),
with every internal step taken (``step_far=0``) and with the default far steps, flat and on the
rough roads; the road is given to the engine's vehicle here by replacing
``master.engines.monolithic.make_vehicle`` (the scenario does not carry a road yet).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from benchmarks.reference_workload import workload  # noqa: E402
from vehicle_fmu.model import Vehicle  # noqa: E402
from vehicle_fmu.params import RunParams, SurfaceParams, VehicleParams  # noqa: E402

VP = VehicleParams()
SP = SurfaceParams()
PLACES = {"both axles on the deck": -3.0, "front axle over the joint": -0.55,
          "rear axle over the joint": -0.55 + VP.l1 + VP.l2}


def _road(dx):
    rng = np.random.default_rng(0)
    x0 = -12.0
    n = int((SP.W + 24.0) / dx)
    prof = np.cumsum(rng.normal(0.0, 1e-3, n)) * (dx / 0.05) ** 0.5 * 0.3
    return x0, dx, prof - prof.mean(), prof[::-1] - prof.mean()


ROADS = {"flat": None, "rough dx 0.05 m": _road(0.05), "rough dx 0.01 m": _road(0.01)}


def _time(veh, steps):
    veh.set_state(veh._start)
    t = time.perf_counter()
    veh.advance(steps)
    return (time.perf_counter() - t) / (4 * steps)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--crossing", action="store_true", help="the whole basic crossing too")
    args = ap.parse_args(argv)
    ref0 = workload()
    print(f"reference workload: {ref0:.3f} s")
    for place, z0 in PLACES.items():
        vehicles = {}
        for name, road in ROADS.items():
            veh = Vehicle(VP, SP, RunParams(v=60 / 3.6, dt=5e-5, z_start=z0), impl="c")
            if road is not None:
                veh.set_road(*road)
            veh.reset()
            veh._start = veh.get_state()
            vehicles[name] = veh
        times = {name: [] for name in ROADS}
        for _ in range(args.repeats):
            for name, veh in vehicles.items():
                times[name].append(_time(veh, args.steps))
        med = {name: statistics.median(v) for name, v in times.items()}
        print(f"{place}: " + ", ".join(f"{name} {1e6 * m:.3f} us/contact ({m / med['flat']:.2f}x)"
                                       for name, m in med.items()))
    if args.crossing:
        _crossings(args.repeats)
    ref1 = workload()
    print(f"reference workload: {ref1:.3f} s")


def _crossings(repeats):
    from master.engines import monolithic
    from master.inputs.scenario import build_scenario
    sc = build_scenario()
    monolithic.joint_stepper(sc)
    make = monolithic.make_vehicle
    for far in (0.0, None):
        eng = monolithic.Monolithic(step_far=far)
        walls = {name: [] for name in ROADS}
        steps = {}
        for _ in range(repeats):
            for name, road in ROADS.items():
                def make_vehicle(sc_, road=road):
                    veh = make(sc_)
                    if road is not None:
                        veh.set_road(*road)
                        veh.reset()
                    return veh
                monolithic.make_vehicle = make_vehicle
                try:
                    h = eng.run(sc)
                finally:
                    monolithic.make_vehicle = make
                assert h.error is None, h.error
                assert h.info["time_loop"] == "c"
                walls[name].append(h.wall_time)
                steps[name] = h.steps
        med = {name: statistics.median(v) for name, v in walls.items()}
        label = "every step" if far == 0.0 else "default far steps"
        print(f"basic crossing, monolithic C loop, {label}: " + ", ".join(
            f"{name} {m:.4f} s / {steps[name]} steps ({m / med['flat']:.2f}x)" for name, m in med.items()))


if __name__ == "__main__":
    main()
