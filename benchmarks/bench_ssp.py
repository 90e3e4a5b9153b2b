"""Wall time of one crossing: our master (jacobi, no extrapolation, every step exchanged: no far
steps) against the exported SSP in libcosim and in fmpy's SSP runner, same FMUs, same 2e-4 s
communication step.

    python benchmarks/bench_ssp.py [--repeat N] [--out DIR]

Prints one line per runner: best wall time of N [s], per communication step [ms], and the
largest relative difference of the peaks (tire forces, CB deflections) from our master.  The
machine's load matters (2 cores shared): compare lines of one run, not across runs.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from master import ssp
from fmu_build import build_fmus
from master.engines.cosim import CoSimulation, CosimOptions
from master.inputs.scenario import build_scenario

STEP = 2e-4  # communication step [s]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--out", default=None, help="folder for the FMUs and the archive (default: a temporary one)")
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_ssp_"))
    fmus = build_fmus(out / "fmus")
    sc = build_scenario()
    archive = ssp.export_ssp(sc, out / "crossing.ssp", step=STEP, fmu_paths=fmus)
    n = int(np.ceil(sc.stop_time / STEP - 1e-9))

    def ours():
        t0 = time.perf_counter()
        h = CoSimulation(CosimOptions(algorithm="jacobi", step=STEP, extrapolation=0, step_far=0), fmus).run(sc)
        wall = time.perf_counter() - t0
        return wall, {"F_tire_max": h.F_tire.max(0), "deflection_max": (-h.y_mon).max(0)}

    def tool(name):
        def run():
            t0 = time.perf_counter()
            r = ssp.RUNNERS[name](archive)
            return time.perf_counter() - t0, r.peak_values()
        return run

    ref = None
    print(f"basic crossing, {n} steps of {STEP:g} s")
    for label, fn in (("master jacobi", ours), ("libcosim", tool("libcosim")), ("fmpy simulate_ssp", tool("fmpy"))):
        walls = []
        for _ in range(args.repeat):
            wall, peaks = fn()
            walls.append(wall)
        ref = ref or peaks
        diff = max(float(np.abs(peaks[k] / ref[k] - 1).max()) for k in ref)
        print(f"{label:18s} {min(walls):7.2f} s  {1e3 * min(walls) / n:6.2f} ms/step  peaks vs master {diff:.1e}")


if __name__ == "__main__":
    main()
