"""Wall time of a basic-condition crossing: monolithic, its 10 km/h reference, and co-simulated.

    python benchmarks/bench_crossing.py [--repeats 5] [--skip-reference]

Prints medians of the repeats (wall time [s]) and, for the co-simulation, the master's own
overhead per communication step: total wall time minus the time spent inside the FMU calls
(doStep, setReal, getReal, state calls), divided by the number of steps.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mbej_build import build_fmus  # noqa: E402
from master.cosim import CoSimulation, CosimOptions  # noqa: E402
from master.monolithic import Monolithic, joint_stepper  # noqa: E402
from master.scenario import build_scenario  # noqa: E402
from master.simulator import FMUSimulator as Simulator  # noqa: E402


class _Timed:
    """Accumulates the time spent inside the FMU calls: ``Simulator._call`` (fmpy's wrapped calls)
    and the raw C functions the exchange calls use (``Simulator._raw``)."""

    total = 0.0

    @classmethod
    def install(cls):
        original = Simulator._call
        original_inst = Simulator.instantiate

        def timed(self, what, fn, *args):
            t0 = time.perf_counter()
            try:
                return original(self, what, fn, *args)
            finally:
                cls.total += time.perf_counter() - t0

        def instantiate(self, *a, **k):  # initialisation is timed apart from the loop
            original_inst(self, *a, **k)

            def timed_raw(fn):
                def call(*args):
                    t0 = time.perf_counter()
                    try:
                        return fn(*args)
                    finally:
                        cls.total += time.perf_counter() - t0
                return call

            self._raw = {name: timed_raw(fn) for name, fn in self._raw.items()}
            cls.total = 0.0

        Simulator._call = timed
        Simulator.instantiate = instantiate


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--skip-reference", action="store_true")
    args = ap.parse_args()
    sc = build_scenario()
    joint_stepper(sc)  # build the modal basis once (cached), as any repeated use would
    paths = build_fmus("fmus")
    print(f"basic crossing: {sc.n_steps} internal steps of {sc.internal_step:g} s over {sc.stop_time:.4f} s")
    m, mt = median_time(lambda: Monolithic().run(sc), args.repeats)
    print(f"monolithic crossing            median {m:7.3f} s   runs {[round(t, 3) for t in mt]}")
    if not args.skip_reference:
        ref = sc.at_reference_speed()
        joint_stepper(ref)
        r, rt = median_time(lambda: Monolithic().run(ref), args.repeats)
        print(f"monolithic 10 km/h reference   median {r:7.3f} s   runs {[round(t, 3) for t in rt]}")
    _Timed.install()
    for opts in (CosimOptions(), CosimOptions(step=1e-4), CosimOptions(step_far=1e-3)):
        walls, overheads, inits, steps = [], [], [], 0
        for _ in range(args.repeats):
            run = CoSimulation(opts, paths).run(sc)
            assert run.error is None, run.error
            walls.append(run.wall_time)
            inits.append(run.info["init_time_s"])
            overheads.append((run.wall_time - _Timed.total) / run.steps)
            steps = run.steps
        w = statistics.median(walls)
        label = f"co-sim jacobi h={opts.step:g}" + (f" far={opts.step_far:g}" if opts.step_far else "")
        print(f"{label:<31}median {w:7.3f} s   {w / m:5.2f} x monolithic   {steps} steps   master overhead "
              f"{statistics.median(overheads) * 1e6:6.1f} us/step   (+{statistics.median(inits):.2f} s to "
              f"load and initialise the FMUs)")


if __name__ == "__main__":
    main()
