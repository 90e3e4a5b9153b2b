"""What a user waits for: ``mbej-cosim run --out DIR`` (the basic crossing, its references, the
files) and ``study all``, end to end in fresh processes, warm and cold.

* warm: the FMUs built and the joint's modal basis in the cache (a second run of the same joint);
* cold: the FMUs built, the basis cache empty ($MBEJ_BASIS_CACHE pointing at an empty folder);
* warm, one process: as warm, with no second process (`side.spare_core` answering no, as
  on a busy machine): the A/B of the reference run and the plots beside the crossing.

Each figure is a median over ``--repeats`` runs, printed beside a reference measured in the same
run, interleaved with them (this machine's speed drifts 2x between moments): ``python -c
"import numpy"`` (the interpreter's own start-up) and a fixed numpy workload (200 products of two
300 x 300 matrices on one thread).  The command's own parts (its summary's ``timings``) are printed
too.

    python benchmarks/bench_run.py [--repeats 5] [--study] [--fmu-dir fmus]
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
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), OPENBLAS_NUM_THREADS="1")
WORKLOAD = ("import numpy as np, time; a = np.random.default_rng(0).random((300, 300)); t = time.perf_counter()\n"
            "for _ in range(200): a @ a\nprint(time.perf_counter() - t)")


def timed(argv, env=ENV):
    t0 = time.perf_counter()
    run = subprocess.run(argv, env=env, capture_output=True, text=True)
    if run.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, argv))} failed ({run.returncode}):\n{run.stderr[-2000:]}")
    return time.perf_counter() - t0, run.stdout


ONE_PROCESS = ("import sys; import master.process.side as s; s.spare_core = lambda: False; "
               "from master.cli import main; sys.exit(main(sys.argv[1:]))")


def run_once(fmu_dir, out, env, one_process=False):
    command = [sys.executable, "-c", ONE_PROCESS] if one_process else [sys.executable, "-m", "master.cli"]
    wall, _ = timed([*command, "run", "--fmu-dir", fmu_dir, "--out", out], env)
    summary = json.loads((Path(out) / "summary.json").read_text())
    return wall, {k: v["total_s"] for k, v in summary["timings"].items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--fmu-dir", default=str(ROOT / "fmus"))
    ap.add_argument("--study", action="store_true", help="also study all on 2 workers (co-simulated and monolithic)")
    args = ap.parse_args()
    timed([sys.executable, "-m", "master.cli", "build", "--fmu-dir", args.fmu_dir])
    timed([sys.executable, "-m", "master.cli", "run", "--fmu-dir", args.fmu_dir])  # the default cache filled
    rows = {"python -c 'import numpy'": [], "numpy workload": [], "run, warm": [], "run, cold": [],
            "run, warm, one process": []}
    parts = {"run, warm": [], "run, cold": [], "run, warm, one process": []}
    studies = {"study all (co-simulated)": [], "study all --monolithic": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            rows["python -c 'import numpy'"].append(timed([sys.executable, "-c", "import numpy"])[0])
            rows["numpy workload"].append(float(timed([sys.executable, "-c", WORKLOAD])[1]))
            wall, p = run_once(args.fmu_dir, Path(tmp) / f"w{k}", ENV)
            rows["run, warm"].append(wall)
            parts["run, warm"].append(p)
            cold = Path(tmp) / f"cache{k}"
            cold.mkdir()
            wall, p = run_once(args.fmu_dir, Path(tmp) / f"c{k}", dict(ENV, MBEJ_BASIS_CACHE=str(cold)))
            rows["run, cold"].append(wall)
            parts["run, cold"].append(p)
            wall, p = run_once(args.fmu_dir, Path(tmp) / f"s{k}", ENV, one_process=True)
            rows["run, warm, one process"].append(wall)
            parts["run, warm, one process"].append(p)
            if args.study:
                for name, extra in (("study all (co-simulated)", []), ("study all --monolithic", ["--monolithic"])):
                    studies[name].append(timed([sys.executable, "-m", "master.cli", "study", "all", "--workers", "2",
                                                "--no-plots", "--no-progress", "--fmu-dir", args.fmu_dir, *extra])[0])
    print(f"medians of {args.repeats} interleaved repeats (load {os.getloadavg()[0]:.2f} at the end)")
    for name, values in {**rows, **{k: v for k, v in studies.items() if v}}.items():
        print(f"  {name:32s} {statistics.median(values):7.3f} s   (min {min(values):.3f}, max {max(values):.3f})")
    for name, ps in parts.items():
        keys = ps[0].keys()
        print(f"  {name} parts: " + ", ".join(f"{k} {statistics.median(p[k] for p in ps):.2f} s" for k in keys))


if __name__ == "__main__":
    main()
