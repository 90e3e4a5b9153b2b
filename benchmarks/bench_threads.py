"""The joint FMU's cost per step in a host whose BLAS runs several threads, against one thread.

A plain fmpy host (no master): instantiate the joint FMU with its default parameters, then per
communication step of 2e-4 s (4 internal steps) set the 20 wheel forces of a moving load, doStep,
read the outputs: the 40 beam outputs (``--outputs beam``, what a coupling needs) or all of them
(``--outputs all``, the default: what a host recording every output does, e.g. libcosim's
last-value observer; the bearing forces, weld moments and stresses are then computed every step,
with products large enough for OpenBLAS to thread).  The same loop runs with the host's BLAS limited to one thread
(``threadpool_limits(1)``, what ``OPENBLAS_NUM_THREADS=1`` gives) and unlimited (the host's
default, one thread per core), in ``--repeat`` adjacent pairs (the load of a shared machine
drifts between pairs more than within one); reported: the median cost per step of each, and
the median of the pairs' ratios.  BLAS threads cost most when other processes load the cores
(they then wait for each other): report the load average with the figures.
The FMU limits its own BLAS threads inside its calls (``cosim_common/blas_threads.py``), so the
two should agree; ``--fmu`` runs an older build for comparison.  Also the per-call cost of the
limit itself and of the alternatives (``threadpool_limits`` as a context, a reused
``ThreadpoolController.limit``).

    PYTHONPATH=$PWD python benchmarks/bench_threads.py [--steps 200] [--repeat 11] [--outputs all|beam] [--fmu OLD.fmu]

Do not set OPENBLAS_NUM_THREADS / OMP_NUM_THREADS for this (the point is a host that did not).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np
import scipy.linalg  # noqa: F401  (the BLAS of scipy loaded too, as in any host with scipy)
from threadpoolctl import ThreadpoolController, threadpool_info, threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

H = 2e-4  # communication step [s]


def blas_threads():
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def moving_load(n):
    """Wheel forces (4, 5) [N] at step n: each axle crosses CB 1..5 at 60 km/h."""
    F = np.zeros((4, 5))
    z = -0.1 + 16.67 * n * H
    tops = np.array([(i * 0.06 + (i - 1) * 0.08, i * 0.14) for i in range(1, 6)])
    for w, zw in enumerate((z, z, z - 0.3, z - 0.3)):
        on = (zw > tops[:, 0] - 0.1) & (zw < tops[:, 1] + 0.1)
        F[w, on] = 3e4 if w < 2 else 5.6e4
    return F


class Joint:
    def __init__(self, path, name, outputs):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        wheels = ("FL", "FR", "RL", "RR")
        self.fin = [vr[f"F_{w}_{i}"] for w in wheels for i in range(1, 6)]
        self.out = ([vr[f"{q}_{w}_{i}"] for q in ("y_beam", "v_beam") for w in wheels for i in range(1, 6)]
                    if outputs == "beam" else [v.valueReference for v in md.modelVariables if v.causality == "output"])
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), tempfile.mkdtemp()),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.n = 0

    def run(self, steps):
        """Seconds per step over ``steps`` steps."""
        import time
        loads = [list(moving_load(self.n + k).ravel()) for k in range(steps)]
        t = time.perf_counter()
        for k in range(steps):
            self.fmu.setReal(self.fin, loads[k])
            self.fmu.doStep(self.n * H, H)
            self.fmu.getReal(self.out)
            self.n += 1
        return (time.perf_counter() - t) / steps

    def free(self):
        self.fmu.freeInstance()


def guard_costs():
    """Per-call cost [us] of the FMU's limit and of its alternatives, with the host unlimited."""
    from cosim_common.blas_threads import single_blas_thread
    out = {}
    g = single_blas_thread()

    def guard():
        with g:
            pass
    out["single_blas_thread (the FMU's)"] = timeit.timeit(guard, number=20000) / 20000 * 1e6

    def ctx():
        with threadpool_limits(limits=1, user_api="blas"):
            pass
    out["threadpool_limits context"] = timeit.timeit(ctx, number=100) / 100 * 1e6
    ctl = ThreadpoolController()

    def reused():
        with ctl.limit(limits=1, user_api="blas"):
            pass
    out["ThreadpoolController.limit, controller reused"] = timeit.timeit(reused, number=2000) / 2000 * 1e6
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200, help="steps per measurement (default 200)")
    ap.add_argument("--repeat", type=int, default=11, help="pairs of measurements (default 11)")
    ap.add_argument("--outputs", choices=("all", "beam"), default="all", help="outputs read per step")
    ap.add_argument("--fmu", type=Path, help="a joint FMU to measure instead of a fresh build")
    args = ap.parse_args(argv)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        if os.environ.get(var):
            print(f"warning: {var}={os.environ[var]} is set: the host's BLAS is limited anyway")
    if args.fmu is None:
        from fmu_build import build_fmus
        path = build_fmus(Path(tempfile.mkdtemp()), only=("mbej",))["mbej"]
    else:
        path = args.fmu
    default = blas_threads()
    print(f"FMU {path}, outputs read: {args.outputs}\nhost BLAS threads by default: {default}; "
          f"load average {os.getloadavg()}")
    with threadpool_limits(limits=1):
        joint = Joint(path, "bench", args.outputs)   # the eigen-solution with one thread in either case
    joint.run(100)                          # warm-up
    times = {"host limited to 1 thread": [], "host unlimited": []}
    for _ in range(args.repeat):
        with threadpool_limits(limits=1):
            times["host limited to 1 thread"].append(joint.run(args.steps))
        assert blas_threads() == default
        times["host unlimited"].append(joint.run(args.steps))
    joint.free()
    med = {k: statistics.median(v) for k, v in times.items()}
    for k, v in times.items():
        print(f"{k:28s} {med[k] * 1e3:7.3f} ms per step (runs: {', '.join(f'{x * 1e3:.3f}' for x in v)})")
    ratios = [u / lim for u, lim in zip(times["host unlimited"], times["host limited to 1 thread"])]
    ratio = statistics.median(ratios)
    print(f"unlimited / limited: median of the pairs {ratio:.2f}x (pairs {min(ratios):.2f}..{max(ratios):.2f}), "
          f"of the medians {med['host unlimited'] / med['host limited to 1 thread']:.2f}x")
    print("cost of limiting BLAS threads per call, host unlimited:")
    for k, v in guard_costs().items():
        print(f"  {k:48s} {v:8.2f} us")
    print(f"load average after: {os.getloadavg()}")
    return ratio


if __name__ == "__main__":
    main()
