"""The monolithic engine's time loop: the C loop (master/engines/pair_loop.py, issue 26) against the
Python loop, per internal step over the joint, in one run.

    python benchmarks/bench_monolithic.py [--repeats 7]

Two workloads at the basic conditions, each run by both loops alternately, ``--repeats`` times (at
least 5), with the fixed numpy reference (200 products of two 300 x 300 matrices on one thread)
measured between the repeats, as docs/performance.md does:

* **over the joint**: the front axle from d_in = r0 before the joint to r0 past its exit, no far
  steps: at every internal step the front tires see the joint's segments (their contact is the
  costliest there) and the joint moves; the loop's wall time per internal step [us]; then the same
  recording the weld stresses (the crossing of `run`, whose fatigue is on by default);
* **the basic crossing** as `run` takes it without fatigue (defaults: far steps on): the loop's wall
  time [s] and per step taken [us].

The loop's wall time is the History's (the time loop alone: not the vehicle's set-up nor the joint's
reset).  Both loops give the same history to the bit (checked here on every repeat).  The machine is
shared: the load average is printed first and last, and the ratio of the two loops (measured
alternately, under the same load) is the figure to compare across runs.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from reference_workload import workload as reference_workload  # noqa: E402  (benchmarks/: this script's folder)
from master.coupling.history import CHANNELS  # noqa: E402
from master.engines import pair_loop  # noqa: E402
from master.engines.monolithic import Monolithic, joint_stepper  # noqa: E402
from master.inputs.scenario import build_scenario  # noqa: E402

REFS = []


def workload():
    REFS.append(reference_workload())


def same(a, b):
    return a.steps == b.steps and all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("t", *CHANNELS)) \
        and (a.sigma is None) == (b.sigma is None) and (a.sigma is None or np.array_equal(a.sigma, b.sigma))


def measure(sc, n_steps, repeats, **engine):
    """{loop: [loop wall times]} and the steps of each run, both loops alternately."""
    times = {"c": [], "python": []}
    steps = None
    for _ in range(repeats):
        workload()
        runs = {}
        for loop in times:
            h = Monolithic(time_loop=loop, **engine).run(sc, n_steps=n_steps)
            assert h.ok and h.info["time_loop"] == loop, (h.error, h.info)
            times[loop].append(h.wall_time)
            runs[loop] = h
        assert same(runs["c"], runs["python"]), "the two loops' histories differ"
        steps = runs["c"].steps
    return times, steps


def report(label, times, steps, per="internal step"):
    c, py = statistics.median(times["c"]), statistics.median(times["python"])
    print(f"{label}: {steps} steps")
    print(f"  C loop      median {c:8.4f} s  {c / steps * 1e6:6.2f} us per {per}  (min {min(times['c']):.4f}, "
          f"max {max(times['c']):.4f})")
    print(f"  Python loop median {py:8.4f} s  {py / steps * 1e6:6.2f} us per {per}  (min {min(times['python']):.4f}, "
          f"max {max(times['python']):.4f})")
    print(f"  Python / C  {py / c:6.2f}x")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    if args.repeats < 5:
        ap.error("--repeats must be at least 5 (medians of 5 and more)")
    threadpool_limits(1)
    if not pair_loop.status()["available"]:
        sys.exit(f"the C time loop is unavailable: {pair_loop.status()['reason']}")
    print(f"load average {os.getloadavg()[0]:.2f} (2 cores; the other work on the machine slows both loops)")
    base = build_scenario()
    r0 = base.vehicle.r0
    joint = replace(base, d_in=r0)
    n_joint = math.ceil((base.W + 2 * r0) / base.v / base.internal_step)
    joint_stepper(base)  # the modal basis once (cached), as any repeated use has it
    report(f"over the joint (front axle from {r0} m before the joint to {r0} m past it, no far steps)",
           *measure(joint, n_joint, args.repeats, step_far=0))
    report("the same, recording the weld stresses", *measure(joint, n_joint, args.repeats, step_far=0,
                                                               weld_stresses=True))
    report("basic crossing (far steps, no fatigue)", *measure(base, None, args.repeats), per="step taken")
    print(f"reference: numpy workload (200 products of 300 x 300, one thread) median {statistics.median(REFS):.3f} s "
          f"(min {min(REFS):.3f}, max {max(REFS):.3f})")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
