"""The per-step costs behind master/limits.py's expected wall times.

Runs the basic crossing monolithic (with and without the weld stresses, after one warm-up run
that assembles the joint model) and co-simulated at communication steps of 5e-5, 2e-4 and 1e-3 s
(1, 4 and 20 internal steps each), and fits wall time = exchanges x c_exchange + internal steps x
c_internal to the co-simulated runs; prints the numbers next to the constants in use.  The load
average is printed before and after: on a loaded machine every figure is an upper bound.

    PYTHONPATH=. python benchmarks/bench_limits.py [--fmu-dir fmus]
"""
import argparse
import os
import time

import numpy as np

from master.cosim import CoSimulation, CosimOptions
from mbej_build import build_fmus
from master.limits import COSTS
from master.monolithic import Monolithic
from master.scenario import build_scenario


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu-dir", default="fmus")
    args = ap.parse_args()
    print("load average", os.getloadavg())
    sc = build_scenario()
    t0 = time.perf_counter()
    Monolithic().run(sc, n_steps=10)
    print(f"monolithic setup (joint model assembly and eigen-solution): {time.perf_counter() - t0:.2f} s "
          f"(in use {COSTS['monolithic_setup']} s)")
    for fatigue, key in ((False, "monolithic_step"), (True, "monolithic_step_fatigue")):
        h = Monolithic(weld_stresses=fatigue).run(sc)
        print(f"monolithic, fatigue {fatigue}: {h.wall_time / h.steps * 1e6:.1f} us per internal step "
              f"(in use {COSTS[key] * 1e6:.1f})")
    fmus = build_fmus(args.fmu_dir)
    for fatigue, key in ((False, "cosim_exchange"), (True, "cosim_exchange_fatigue")):
        rows = []
        for step in (5e-5, 2e-4, 1e-3):
            h = CoSimulation(CosimOptions(step=step), fmus, weld_stresses=fatigue).run(sc)
            n_int = round(sc.stop_time / h.info["internal_step"])
            rows.append((h.steps, n_int, h.wall_time))
            print(f"co-simulation, step {step:g} s, fatigue {fatigue}: {h.steps} exchanges, {n_int} internal steps, "
                  f"{h.wall_time:.2f} s, FMU start-up {h.info['init_time_s']:.2f} s (in use {COSTS['cosim_setup']} s)")
        A = np.array([[r[0], r[1]] for r in rows], float)
        c_ex, c_int = np.linalg.lstsq(A, np.array([r[2] for r in rows]), rcond=None)[0]
        print(f"  fit: {c_ex * 1e6:.0f} us per exchange (in use {COSTS[key] * 1e6:.0f}), {c_int * 1e6:.2f} us per "
              f"internal step (in use {COSTS['cosim_internal'] * 1e6:.2f})")
    print("load average", os.getloadavg())


if __name__ == "__main__":
    main()
