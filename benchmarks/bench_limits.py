"""The per-point and per-step costs behind master/run/plan.py's expected wall times (`COSTS`).

Monolithic: the basic crossing without far steps (a point per internal step) and a crossing
with a 50 m approach (far steps over most of it: few points, the same internal steps per second)
give the cost of a point and of an internal step (two equations, two unknowns), with and without
the weld stresses.  Co-simulated (the default FMUs: the native vehicle, the PythonFMU joint):
the basic crossing without far steps at communication steps of 5e-5, 2e-4 and 1e-3 s (1, 4 and
20 internal steps each), a least-squares fit of wall time = exchanges x c_exchange + internal
steps x c_internal.  The set-up (monolithic: the physics; co-simulated: loading, instantiating and
initialising both FMUs) is each run's own figure, the basis cache warm.  Each figure is the median
of ``--repeats`` runs; a fixed numpy workload measured between them is printed as the reference
(this machine's speed drifts 2x between moments); the constants in use are printed beside.

    python benchmarks/bench_limits.py [--repeats 3] [--fmu-dir fmus]
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference_workload import workload  # noqa: E402

from master.run.fmus import fmu_paths  # noqa: E402
from master.engines.cosim import CoSimulation, CosimOptions  # noqa: E402
from master.run.plan import COSTS  # noqa: E402
from master.engines.monolithic import Monolithic  # noqa: E402
from master.inputs.scenario import build_scenario  # noqa: E402


def median_run(make, sc, repeats, refs):
    runs = []
    for _ in range(repeats):
        refs.append(workload())
        runs.append(make().run(sc))
    h = runs[0]
    return h, statistics.median(r.wall_time for r in runs), statistics.median(
        r.info.get("setup_time_s", r.info.get("init_time_s", math.nan)) for r in runs)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--fmu-dir", default="fmus")
    args = ap.parse_args()
    from threadpoolctl import threadpool_limits
    threadpool_limits(1)
    print(f"load average {os.getloadavg()[0]:.2f}")
    refs = []
    basic, approach = build_scenario(), build_scenario(d_in=50.0)
    warm = Monolithic().run(basic, n_steps=10)  # the first in this process: the physics set up (basis from the cache)
    print(f"monolithic set-up, the first in a process: {warm.info['setup_time_s']:.3f} s "
          f"(in use {COSTS['monolithic_setup']} s)")
    for fatigue, key in ((False, "monolithic_point"), (True, "monolithic_point_fatigue")):
        rows = []
        for sc, far in ((basic, 0), (approach, None)):
            h, wall, setup = median_run(lambda f=far: Monolithic(weld_stresses=fatigue, step_far=f), sc, args.repeats,
                                        refs)
            n_int = math.ceil(sc.stop_time / sc.internal_step - 1e-9)
            rows.append((h.steps, n_int, wall))
            print(f"monolithic, fatigue {fatigue}, {'no far steps' if far == 0 else '50 m approach, far steps'}: "
                  f"{h.steps} points, {n_int} internal steps, {wall:.3f} s")
        c_p, c_i = np.linalg.solve(np.array([[r[0], r[1]] for r in rows], float), np.array([r[2] for r in rows]))
        print(f"  {c_p * 1e6:.1f} us per point (in use {COSTS[key] * 1e6:.1f}), {c_i * 1e6:.2f} us per internal step "
              f"(in use {COSTS['monolithic_internal'] * 1e6:.2f})")
    fmus = fmu_paths(args.fmu_dir)
    first = CoSimulation(CosimOptions(), fmus).run(build_scenario(d_out=0.6))
    print(f"co-simulation start-up, the first in a process (loading, instantiating, initialising both FMUs): "
          f"{first.info['init_time_s']:.3f} s (in use {COSTS['cosim_setup']} s)")
    for fatigue, key in ((False, "cosim_exchange"), (True, "cosim_exchange_fatigue")):
        rows = []
        for step in (5e-5, 2e-4, 1e-3):
            h, wall, setup = median_run(lambda s=step: CoSimulation(CosimOptions(step=s, step_far=0), fmus,
                                                                    weld_stresses=fatigue), basic, args.repeats, refs)
            n_int = round(basic.stop_time / h.info["internal_step"])
            rows.append((h.steps, n_int, wall))
            print(f"co-simulation, step {step:g} s, fatigue {fatigue}: {h.steps} exchanges, {n_int} internal steps, "
                  f"{wall:.3f} s, FMU start-up {setup:.3f} s (again in the process)")
        A = np.array([[r[0], r[1]] for r in rows], float)
        c_ex, c_int = np.linalg.lstsq(A, np.array([r[2] for r in rows]), rcond=None)[0]
        print(f"  fit: {c_ex * 1e6:.0f} us per exchange (in use {COSTS[key] * 1e6:.0f}), {c_int * 1e6:.2f} us per "
              f"internal step (in use {COSTS['cosim_internal'] * 1e6:.2f})")
    print(f"reference: numpy workload (200 products of 300 x 300 on one thread) median {statistics.median(refs):.3f} s "
          f"(min {min(refs):.3f}, max {max(refs):.3f}); load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
