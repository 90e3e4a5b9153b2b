"""What two processes that share nothing get from this machine's two CPUs: the ceiling of any
speed-up on 2 workers (issue 26 asks `study all` for 1.85x).

    python benchmarks/bench_parallel_ceiling.py [--repeats 5]

The crossings of ``study all --monolithic`` (its 54, as the study plans them) are first run once
in this process, so that everything they need is built and in memory (joint models, bases,
steppers: nothing left to import, read or assemble).  Then, per repeat and interleaved:

* **crossings**: all of them in this process (t1), against all of them in each of two processes
  forked from it and started together (t2): the ceiling is 2 t1 / t2, the same work on each CPU, so
  neither waits for the other (no scheduling, no imbalance, no IPC, no start-up);
* **workload**: the reference workload's ceiling measured the same way (benchmarks/reference_workload.py
  ``ceiling``: BLAS on one thread, 4 times against 2 times in each of two processes), as
  bench_study.py prints it.

Prints each repeat and the medians.  A study's speed-up cannot pass the crossings' ceiling of the
same moment: its crossings are most of its work.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from reference_workload import ceiling  # noqa: E402


def _crossings():
    """The (scenario, engine spec, fmus) of each crossing of ``study all --monolithic``, all run once here."""
    import master.cli as cli
    from master import study
    from master.cli.options import monolithic_step_far, scenario_input
    from master.study import execute, executors

    tasks = []

    class Recording(executors.SerialExecutor):
        def submit(self, fn, *a, priority=0, key=None):
            tasks.append(a)
            return super().submit(fn, *a)

    args = cli.make_parser().parse_args(["study", "all", "--monolithic"])
    spec, _ = execute.engine_spec(True, fatigue=args.fatigue, step_far=monolithic_step_far(args.step_far))
    execute.run_study(study.study_specs("all", args.values, ()), scenario_input(args), spec, None, Recording(),
                      progress=False)
    return tasks


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _two(fn):
    """Wall time of ``fn`` run in each of two processes forked now (started together)."""
    t0 = time.perf_counter()
    pids = []
    for _ in range(2):
        pid = os.fork()
        if pid == 0:
            try:
                fn()
            finally:
                os._exit(0)
        pids.append(pid)
    for pid in pids:
        os.waitpid(pid, 0)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    if not hasattr(os, "fork"):
        raise SystemExit("this benchmark forks its processes (Linux, macOS)")
    from master.process import side
    from master.study.execute import compute_crossing

    with side.one_blas_thread():
        t0 = time.perf_counter()
        tasks = _crossings()
        print(f"{len(tasks)} crossings of study all --monolithic, first run {time.perf_counter() - t0:.2f} s "
              f"(models, bases, steppers built)")

        def crossings():
            for task in tasks:
                compute_crossing(*task)

        ceil = {"crossings": [], "workload": []}
        for k in range(a.repeats):
            t1 = _timed(crossings)
            t2 = _two(crossings)
            ceil["crossings"].append(2 * t1 / t2)
            ceil["workload"].append(ceiling())
            print(f"  repeat {k + 1}: crossings {t1:.2f} s in one process, {t2:.2f} s for twice the work in two: "
                  f"{2 * t1 / t2:.2f}x; workload {ceil['workload'][-1]:.2f}x", flush=True)
    for name, xs in ceil.items():
        print(f"  {name}: median ceiling {statistics.median(xs):.2f}x {[round(x, 2) for x in xs]}")


if __name__ == "__main__":
    main()
