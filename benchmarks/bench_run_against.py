"""A warm ``mbej-cosim run --out DIR`` of this source tree against another one, interleaved in one run
(this machine's speed drifts 2x between moments: the ratio is the figure to compare).

    git worktree add --detach /tmp/old 00782c7      # e.g. the sources of the day issue 26 was written
    (cd /tmp/old && PYTHONPATH=. python -m vehicle_fmu.kernel_build && PYTHONPATH=. python -m mbej_fmu.kernel_build)
    python benchmarks/bench_run_against.py --other /tmp/old [--repeats 5]

Each repeat runs, in fresh processes, the other tree and this one twice each: with a second process
granted (``side.spare_core`` answering yes: the plots, and the reference run where it pays, beside the
crossing) and as the command decides by itself; a fixed numpy workload (200 products of two 300 x 300
matrices on one thread) is measured before each repeat.  Prints the medians of the wall times and of
each part of the command's summary (``timings``).  Run each tree once before (its FMUs built, its
joint's basis cached): the figures are warm runs.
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
GRANTED = "import master.process.side as s; s.spare_core = lambda: True; "
RUN = "import sys; from master.cli import main; sys.exit(main(sys.argv[1:]))"
WORKLOAD = ("import numpy as np, time; a = np.random.default_rng(0).random((300, 300)); t = time.perf_counter()\n"
            "for _ in range(200): a @ a\nprint(time.perf_counter() - t)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other", required=True, help="the other source tree (its kernels built)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    other = str(Path(args.other).resolve())
    variants = {"other, second process granted": (other, GRANTED + RUN), "this, second process granted": (str(ROOT), GRANTED + RUN),
                "other, as it decides": (other, RUN), "this, as it decides": (str(ROOT), RUN)}
    walls = {k: [] for k in variants}
    parts = {k: [] for k in variants}
    refs = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            refs.append(float(subprocess.run([sys.executable, "-c", WORKLOAD], capture_output=True, text=True,
                                             env=dict(os.environ, OPENBLAS_NUM_THREADS="1"), check=True).stdout))
            for k, (tree, code) in variants.items():
                out = Path(tmp) / f"out{len(walls[k])}{abs(hash(k))}"
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-c", code, "run", "--out", str(out)], capture_output=True, check=True,
                               cwd=tree, env=dict(os.environ, PYTHONPATH=tree))
                walls[k].append(time.perf_counter() - t0)
                summary = json.loads((out / "summary.json").read_text())
                parts[k].append({p: v["total_s"] for p, v in summary["timings"].items()})
    for k in variants:
        med = {p: round(statistics.median(x[p] for x in parts[k]), 2) for p in parts[k][0]}
        print(f"{k:32s} median {statistics.median(walls[k]):.3f} s  {[round(x, 2) for x in walls[k]]}  {med}")
    print(f"reference: numpy workload median {statistics.median(refs):.3f} s {[round(x, 3) for x in refs]}; "
          f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
