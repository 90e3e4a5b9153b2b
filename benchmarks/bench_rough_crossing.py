"""A crossing on a rough approach against the flat one (issue 28's ≤ 1.3× target), both engines.

    PYTHONPATH=. python benchmarks/bench_rough_crossing.py [--repeats 5] [--engines monolithic cosim]

The basic crossing with the vehicle starting 20 m before the joint (``d_in`` = 20 m, the class's
default ``length_before``) on a flat road and on a class B road (seed 0), each engine's default
settings (far steps on), timed as ``Engine.run(scenario)`` in this process after one warm-up run (the
FMUs' files built, the joint's basis cached): the median of ``--repeats`` runs, alternating the
cases, and the ratio rough / flat.  ``rough, tires quiet everywhere`` takes far steps only where
every tire is within 1e-4 of its static load, as before the far-step rule knew the rough road's
tire window (`Scenario.tire_window`): the same run with the window taken off the far-step limits.
The reference workload (benchmarks/reference_workload.py) is measured first and last.
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.reference_workload import workload  # noqa: E402
from master.inputs.scenario import build_scenario  # noqa: E402

D_IN = 20.0


def _engines(names):
    out = {}
    if "monolithic" in names:
        from master.engines.monolithic import Monolithic
        out["monolithic"] = Monolithic()
    if "cosim" in names:
        from master.engines.cosim import CoSimulation, CosimOptions
        from master.run.fmus import fmu_paths
        out["cosim"] = CoSimulation(CosimOptions(), fmu_paths(str(Path(__file__).resolve().parents[1] / "fmus")))
    return out


def _no_window(sc):
    """The far-step limits without the tire window (the rule before it): patched into both engines."""
    import master.engines.far_steps as fs
    limits = fs.far_step_limits(sc)
    return dataclasses.replace(limits, tire_window=None)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--engines", nargs="+", default=["monolithic", "cosim"], choices=["monolithic", "cosim"])
    args = ap.parse_args(argv)
    print(f"reference workload {workload():.3f} s (first)")
    flat = build_scenario({"run": {"d_in": D_IN}})
    rough = build_scenario({"run": {"d_in": D_IN}, "road": {"profile": "B", "seed": 0}})
    import master.engines.cosim as cosim_mod
    import master.engines.monolithic as mono_mod
    original = {m: m.far_step_limits for m in (cosim_mod, mono_mod)}
    for name, engine in _engines(args.engines).items():
        cases = {"flat": (flat, False), "rough": (rough, False), "rough, tires quiet everywhere": (rough, True)}
        times = {k: [] for k in cases}
        steps = {}
        for rep in range(args.repeats + 1):
            for key, (sc, old_rule) in cases.items():
                for m in original:
                    m.far_step_limits = _no_window if old_rule else original[m]
                t = time.perf_counter()
                h = engine.run(sc)
                dt = time.perf_counter() - t
                assert h.error is None, h.error
                steps[key] = h.steps
                if rep:   # the first round warms up
                    times[key].append(dt)
        for m in original:
            m.far_step_limits = original[m]
        base = statistics.median(times["flat"])
        print(f"\n{name}: median of {args.repeats} runs [s], steps, ratio to flat")
        for key, ts in times.items():
            med = statistics.median(ts)
            print(f"  {key:32s} {med:7.3f}  {steps[key]:6d}  {med / base:5.2f}x")
    print(f"\nreference workload {workload():.3f} s (last)")


if __name__ == "__main__":
    main()
