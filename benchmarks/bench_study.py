"""Wall time of ``mbej-cosim study all`` (the four studies of docs/model.md §6 with their references)
per number of local workers, and the speed-up over one worker.

    python benchmarks/bench_study.py [--workers 1 2] [--repeats 3] [--monolithic] [--step-far S] [--keep DIR]

Each configuration runs the whole study from scratch (a new output folder, the FMUs the study uses
built beforehand: the native vehicle and the joint) as a user runs it: ``python -m master.cli study
all ...`` in a fresh process (the benchmark's own process, warm from the configuration before, made
the later ones look cheaper), the configurations interleaved, ``--repeats`` times.  Prints per
worker count the median wall time and each repeat's, crossings computed, the sum of the crossings'
own wall times (the serial work), the parallel efficiency and the speed-up of the medians over one
worker (give 1 first: ``--workers 1 2``), and at the end the largest difference in mu and IM
between the worker counts (must be 0: same numbers).  A fixed numpy workload measured before each
repeat is printed as the reference (this machine's speed drifts 2x between moments), and with it
the machine's own two-process ceiling: the same workload four times in one process against twice in
each of two processes started together (`reference_workload.ceiling`).  A speed-up is read against that ceiling of
the same moment: work that shares nothing cannot go faster on two workers than it.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from reference_workload import ceiling, workload  # noqa: E402

from master.run.fmus import fmu_paths  # noqa: E402

ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def run(workers, extra, out):
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "master.cli", "study", "all", "--workers", str(workers), "--out",
                           str(out), "--json", "--no-progress", *extra], capture_output=True, text=True, env=ENV,
                          cwd=ROOT)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"study all --workers {workers} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    res = json.loads(done.stdout)
    runs = [json.loads(line) for line in (Path(out) / "runs.jsonl").read_text().splitlines()]
    return done.returncode, wall, res, runs


def main_bench():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--monolithic", action="store_true")
    ap.add_argument("--step-far", type=float, help="far step [s] (default: the command's, 4e-3; 0: none)")
    ap.add_argument("--keep", metavar="DIR", help="keep the outputs (DIR/w<N>r<K>)")
    a = ap.parse_args()
    extra = ["--monolithic"] if a.monolithic else []
    if a.step_far is not None:
        extra += ["--step-far", str(a.step_far)]
    if not a.monolithic:
        fmu_paths("fmus")
    engine = ("monolithic" if a.monolithic else "co-simulation") + (f", step_far {a.step_far:g} s"
                                                                    if a.step_far is not None else "")
    print(f"study all ({engine}), {a.repeats} repeats, fresh processes, interleaved")
    base = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="bench_study_"))
    walls = {w: [] for w in a.workers}
    serial = {w: [] for w in a.workers}
    refs, ceilings, results, computed = [], [], {}, {}
    for k in range(a.repeats):
        refs.append(workload())
        ceilings.append(ceiling())
        for w in a.workers:
            rc, wall, res, runs = run(w, extra, base / f"w{w}r{k}")
            walls[w].append(wall)
            serial[w].append(sum(r["wall_time_s"] for r in runs))
            results[w] = res["points"]
            computed[w] = res["runs"]["computed"]
    t1 = statistics.median(walls[1]) if 1 in walls else None
    for w in a.workers:
        wall = statistics.median(walls[w])
        work = statistics.median(serial[w])
        speedup = f", speed-up {t1 / wall:.2f}x over 1 worker" if t1 and w != 1 else ""
        print(f"  {w} worker(s): median {wall:5.1f} s wall {[round(x, 1) for x in walls[w]]}, "
              f"{len(results[w])} points, {computed[w]} crossings, {work:.1f} s of crossing time "
              f"(efficiency {work / (w * wall):.0%}){speedup}")
    print(f"  reference: numpy workload median {statistics.median(refs):.3f} s {[round(x, 3) for x in refs]}")
    print(f"  this machine's two-process ceiling (the workload in 2 processes against 1): median "
          f"{statistics.median(ceilings):.2f}x {[round(x, 2) for x in ceilings]}")
    if len(results) > 1:
        ref = results[a.workers[0]]
        diff = 0.0
        for pts in results.values():
            for p, q in zip(ref, pts):
                if p["status"] == "ok" == q["status"]:
                    diff = max(diff, max(abs(p["mu"][k] - q["mu"][k]) for k in p["mu"]),
                               max(abs(x - y) for ev in ("front", "rear") for x, y in zip(p["IM"][ev], q["IM"][ev])))
        print(f"  largest mu/IM difference between worker counts: {diff:.1e}")
    print(f"  outputs in {base}")


if __name__ == "__main__":
    main_bench()
