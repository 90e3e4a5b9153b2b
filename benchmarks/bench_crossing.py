"""Wall time of a basic-condition crossing's time loop: monolithic (with the default far steps and
without), its 10 km/h reference, and co-simulated as `mbej-cosim run` does it (both native FMUs;
default options, then without far steps), each through the C time loop (`master.engines.fmi_loop`, the run's default) and through the
Python loop, and with the PythonFMU vehicle.

    python benchmarks/bench_crossing.py [--repeats 5] [--skip-reference]

Prints medians of the repeats (wall time [s], steps taken, per internal step [us]) and, for the
co-simulation's Python loop, the master's own overhead per communication step: the loop's wall time minus the
time spent inside the FMU calls (doStep, setReal, getReal, state calls), divided by the steps.
A fixed numpy workload measured between the repeats is printed as the reference (this machine's
speed drifts 2x between moments).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from reference_workload import workload as reference_workload  # noqa: E402  (benchmarks/: this script's folder)
from master.run.fmus import fmu_paths  # noqa: E402
from master.engines.cosim import CoSimulation, CosimOptions  # noqa: E402
from fmu_build import build_fmus  # noqa: E402
from master.engines.monolithic import Monolithic, joint_stepper  # noqa: E402
from master.inputs.scenario import build_scenario  # noqa: E402
from master.coupling.simulator import FMUSimulator as Simulator  # noqa: E402


class _Timed:
    """Accumulates the time spent inside the FMU calls: ``Simulator._call`` (fmpy's wrapped calls)
    and the raw C functions the exchange calls use (``Simulator._raw``)."""

    total = 0.0
    active = False  # wrap the raw calls of the instances made while true (the Python loop's runs)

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
            if not cls.active:  # (the C loop calls the FMUs' functions themselves: not wrapped)
                return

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


REFS = []


def workload():
    REFS.append(reference_workload())


def median_time(fn, repeats):
    """(median loop wall time, all of them, the last result) of ``fn()`` (a History)."""
    times, h = [], None
    for _ in range(repeats):
        workload()
        h = fn()
        assert h.error is None, h.error
        times.append(h.wall_time)
    return statistics.median(times), times, h


def main():
    from threadpoolctl import threadpool_limits
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--skip-reference", action="store_true")
    args = ap.parse_args()
    threadpool_limits(1)
    sc = build_scenario()
    joint_stepper(sc)  # build the modal basis once (cached), as any repeated use would
    print(f"basic crossing: {sc.n_steps} internal steps of {sc.internal_step:g} s over {sc.stop_time:.4f} s")
    m = None
    for label, eng in (("monolithic (far steps)", Monolithic()), ("monolithic, no far steps", Monolithic(step_far=0))):
        w, ws, h = median_time(lambda e=eng: e.run(sc), args.repeats)
        m = m or w
        print(f"{label:<34}median {w:7.3f} s   {h.steps:6d} steps   {w / sc.n_steps * 1e6:5.1f} us per internal step")
    if not args.skip_reference:
        ref = sc.at_reference_speed()
        joint_stepper(ref)
        w, _, h = median_time(lambda: Monolithic(tire_peaks=False).run(ref), args.repeats)
        print(f"{'monolithic 10 km/h reference':<34}median {w:7.3f} s   {h.steps:6d} steps")
    _Timed.install()
    native = fmu_paths("fmus")
    python = dict(native, vehicle=build_fmus("fmus", only=["vehicle"])["vehicle"])
    for label, opts, paths, loop in (("co-sim (run's defaults), C loop", CosimOptions(), native, "c"),
                                     ("co-sim (run's defaults), Python", CosimOptions(), native, "python"),
                                     ("co-sim, no far steps, C loop", CosimOptions(step_far=0), native, "c"),
                                     ("co-sim, no far steps, Python", CosimOptions(step_far=0), native, "python"),
                                     ("co-sim, PythonFMU vehicle, C loop", CosimOptions(), python, "c")):
        walls, overheads, inits, steps = [], [], [], 0
        _Timed.active = loop == "python"
        for _ in range(args.repeats):
            workload()
            run = CoSimulation(opts, paths, time_loop=loop).run(sc)
            assert run.error is None, run.error
            assert run.info["time_loop"] == loop, run.info["time_loop"]
            walls.append(run.wall_time)
            inits.append(run.info["init_time_s"])
            overheads.append((run.wall_time - _Timed.total) / run.steps)
            steps = run.steps
        w = statistics.median(walls)
        extra = (f"   master overhead {statistics.median(overheads) * 1e6:5.1f} us/step" if loop == "python" else "")
        print(f"{label:<38}median {w:7.3f} s   {steps:6d} steps   {w / m:5.2f} x monolithic{extra}   "
              f"(+{statistics.median(inits):.2f} s to load and initialise the FMUs)")
    print(f"reference: numpy workload (200 products of 300 x 300, one thread) median {statistics.median(REFS):.3f} s "
          f"(min {min(REFS):.3f}, max {max(REFS):.3f})")


if __name__ == "__main__":
    main()
