"""``run --dry-run``'s estimates against what the runs then take (issue 17.5: within 1.5x).

For each case (the basic crossing, a 500 m run-out, a 5 km/h crossing against the static
reference, as no reference run may be faster than the crossing; co-simulated and monolithic)
it asks the dry run for its plan (``--dry-run --json``: expected wall time of the runs and peak
memory), then runs the command itself (``run --json --out``) in a fresh process while sampling
every 10 ms the resident memory of its whole process tree (the command, its reference-run and plot
workers), and prints the estimate, the measured figure and their ratio.  The wall time compared is
the runs' (crossing, static reference, reference run: what the plan estimates), not the Python
start-up or the outputs.  A reference measured in the same run (``python -c "import numpy"``) is
printed beside it: this machine's speed drifts 2x between moments.

    python benchmarks/bench_estimates.py [--cases basic long slow] [--engines cosim monolithic] [--fmu-dir DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
CASES = {"basic": [], "long": ["--scenario", "{long}"], "slow": ["--speed", "5", "--reference", "static"]}
LONG = "[run]\nd_out = 500.0\n"


def tree_rss(root_pid):
    """Resident memory [bytes] of ``root_pid`` and all its descendants (from /proc)."""
    parents, rss = {}, {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            parents[int(entry.name)] = int(fields[1])
            rss[int(entry.name)] = int(fields[21]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            continue
    total, todo = 0, [root_pid]
    while todo:
        pid = todo.pop()
        total += rss.get(pid, 0)
        todo.extend(p for p, pp in parents.items() if pp == pid)
    return total


def measured(argv):
    """(wall time of the command [s], its summary, peak memory of its process tree [bytes])."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    peak = 0
    while proc.poll() is None:
        peak = max(peak, tree_rss(proc.pid))
        time.sleep(0.01)
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, argv))} failed ({proc.returncode}):\n{err[-2000:]}")
    return wall, json.loads(out), peak


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--engines", nargs="+", default=["cosim", "monolithic"], choices=["cosim", "monolithic"])
    ap.add_argument("--fmu-dir", default=str(ROOT / "fmus"))
    args = ap.parse_args()
    cli = [sys.executable, "-m", "master.cli", "run"]
    print(f"load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        long = Path(tmp) / "long.toml"
        long.write_text(LONG)
        for case in args.cases:
            for engine in args.engines:
                extra = [a.format(long=long) for a in CASES[case]] + (["--monolithic"] if engine == "monolithic"
                                                                      else ["--fmu-dir", args.fmu_dir])
                out = str(Path(tmp) / f"{case}-{engine}")  # the dry run too: the plot worker is a process of the plan
                plan = json.loads(subprocess.run([*cli, *extra, "--dry-run", "--json", "--out", out], env=ENV,
                                                 capture_output=True, text=True, check=True).stdout)["plan"]
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-c", "import numpy"], env=ENV, check=True)
                ref = time.perf_counter() - t0
                wall, summary, peak = measured([*cli, *extra, "--json", "--out", out])
                runs = sum(summary["timings"][k]["total_s"] for k in ("crossing", "static_reference", "reference")
                           if k in summary["timings"])
                est_t, est_m = plan["expected_wall_time_s"], plan["expected_peak_memory_bytes"]
                print(f"{case:6s} {engine:10s} runs {runs:6.2f} s, estimate {est_t:6.2f} s ({est_t / runs:4.2f}x); "
                      f"peak memory {peak / 2**20:6.0f} MiB, estimate {est_m / 2**20:6.0f} MiB ({est_m / peak:4.2f}x); "
                      f"command {wall:5.2f} s; python -c 'import numpy' {ref:.3f} s")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
