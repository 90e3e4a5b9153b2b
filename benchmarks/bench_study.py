"""Wall time of ``mbej-cosim study all`` (the four studies of docs/model.md §6 with their references)
per number of local workers, and the speed-up over one worker.

    python benchmarks/bench_study.py [--workers 1 2] [--monolithic] [--step-far S] [--keep DIR]

Each configuration runs the whole study from scratch (a new output folder, the FMUs the study uses
built beforehand: the native vehicle and the joint) through ``master.cli.main``.  Prints one line
per worker count: wall time, crossings computed, the sum of the crossings' own wall times (the
serial work), the parallel efficiency and the speed-up over one worker (give 1 first: ``--workers
1 2``), and at the end the largest difference in mu and IM between the worker counts (must be 0:
same numbers).  A fixed numpy workload measured before each configuration is printed as the
reference (this machine's speed drifts 2x between moments).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference_workload import workload  # noqa: E402

from master.cli import main  # noqa: E402
from master.run.fmus import fmu_paths  # noqa: E402


def run(workers, extra, out):
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        rc = main(["study", "all", "--workers", str(workers), "--out", str(out), "--json", "--no-progress",
                   *extra])
    wall = time.perf_counter() - t0
    res = json.loads(buf.getvalue())
    runs = [json.loads(line) for line in (Path(out) / "runs.jsonl").read_text().splitlines()]
    return rc, wall, res, runs


def main_bench():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--monolithic", action="store_true")
    ap.add_argument("--step-far", type=float, help="far step [s] (default: the command's, 4e-3; 0: none)")
    ap.add_argument("--keep", metavar="DIR", help="keep the outputs (DIR/w<N>)")
    a = ap.parse_args()
    extra = ["--monolithic"] if a.monolithic else []
    if a.step_far is not None:
        extra += ["--step-far", str(a.step_far)]
    if not a.monolithic:
        fmu_paths("fmus")
    engine = ("monolithic" if a.monolithic else "co-simulation") + (f", step_far {a.step_far:g} s"
                                                                    if a.step_far is not None else "")
    print(f"study all ({engine})")
    base = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="bench_study_"))
    results = {}
    t1 = None
    for w in a.workers:
        ref = workload()
        rc, wall, res, runs = run(w, extra, base / f"w{w}")
        serial = sum(r["wall_time_s"] for r in runs)
        n_ok = sum(p["status"] == "ok" for p in res["points"])
        t1 = wall if w == 1 else t1
        speedup = f", speed-up {t1 / wall:.2f}x over 1 worker" if t1 and w != 1 else ""
        print(f"  {w} worker(s): {wall:7.1f} s wall, {len(res['points'])} points ({n_ok} ok), "
              f"{res['runs']['computed']} crossings, {serial:.1f} s of crossing time "
              f"(efficiency {serial / (w * wall):.0%}){speedup}   rc={rc}; reference workload {ref:.3f} s")
        results[w] = res["points"]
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
