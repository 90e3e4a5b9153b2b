"""The FMUs in hosts without Python (issue 20): the cost of an FMI call, the joint's
initialisation and a crossing's stepping in a C host against a Python host, and the exported
basic crossing in ecos (its executable and its Python API) against our master.

    python benchmarks/bench_hosts.py [--repeats 5] [--compare DIR] [--blas-threads N] [--skip-ecos] [--out DIR]

1. ``tests/c_host/host.c`` (compiled here) and its fmpy twin (tests/test_c_host.py run as a
   script) run the same config: 7 x 1000 ``fmi2GetReal`` of 20 joint outputs, then the basic
   crossing (2 838 Jacobi steps of 2e-4 s); threadpoolctl hidden from the host's Python by a path
   shim and no BLAS thread count in the environment (the FMUs ship threadpoolctl; the fmpy
   host's BLAS runs 2 threads outside the FMUs' calls).  ``--compare DIR``: the same for the FMUs
   in DIR (e.g. built at an earlier commit), in the same run.
2. The basic crossing exported as SSP, run by ecos's executable (``run-ssp --tool ecos-cli``:
   stepping time from ecos's own log), by ecos's Python API and by libcosim in this process,
   against our master's co-simulation of the same FMUs (the PythonFMU vehicle and joint; jacobi,
   extrapolation 1, every step exchanged as the other hosts do: ``--step-far 0``; the loop's
   wall time), interleaved.

Every figure is the median over the repeats, printed beside the master's (or fmpy's) median of
the same run: the machine's load drifts (2 cores shared), so compare within one run only.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STEP = 2e-4  # communication step [s]


def _twin():
    """tests/test_c_host.py as a module: its config writer and fmpy twin of the C host."""
    spec = importlib.util.spec_from_file_location("c_host_twin", ROOT / "tests" / "test_c_host.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _numbers(stdout):
    return {m[1]: float(m[2]) for m in re.finditer(r"^(\w+) ([-+.\deE]+)$", stdout, re.M)}


def _host_runs(fmus, out, repeats, label, blas_threads=None):
    """Median per-call cost, joint initialisation and stepping, C host and fmpy, for ``fmus``."""
    from fmpy import read_model_description
    twin = _twin()
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    exe = out / "host"
    if not exe.exists():
        subprocess.run([cc, "-O2", "-o", str(exe), str(ROOT / "tests" / "c_host" / "host.c"), "-ldl"], check=True)
    slug = re.sub(r"\W+", "_", label)   # the host's config is split at spaces
    unzipped = {}
    for k, p in fmus.items():
        unzipped[k] = out / f"{slug}_{k}"
        shutil.rmtree(unzipped[k], ignore_errors=True)
        with zipfile.ZipFile(p) as z:
            z.extractall(unzipped[k])
    shim = out / "shim" / "threadpoolctl"
    shim.mkdir(parents=True, exist_ok=True)
    (shim / "__init__.py").write_text("raise ModuleNotFoundError(\"No module named 'threadpoolctl'\", "
                                      "name='threadpoolctl')\n")
    from vehicle_fmu.params import RunParams
    from vehicle_fmu.interface import STOP_TIME
    cfg = out / f"{slug}.cfg"
    twin.write_config(cfg, fmus, unzipped, step=STEP, stop=STOP_TIME, z_start=RunParams().z_start)
    md = read_model_description(str(fmus["mbej"]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vrs = [vr[f"y_beam_{w}_{i}"] for w in twin.WHEELS for i in range(1, 6)]
    with cfg.open("a") as fh:
        fh.write(f"bench 1 1000 7 20 {' '.join(map(str, vrs))}\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "MBEJ_LIBPYTHON",
                                                            "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    if blas_threads:
        env["OPENBLAS_NUM_THREADS"] = str(blas_threads)
    rows = {"C host": [], "fmpy": []}
    for _ in range(repeats):
        for name, cmd, path in (("C host", [str(exe)], str(out / "shim")),
                                ("fmpy", [sys.executable, twin.__file__], f"{out / 'shim'}{os.pathsep}{ROOT}")):
            run = subprocess.run([*cmd, str(cfg), str(out / "res.txt")], capture_output=True, text=True,
                                 env=dict(env, PYTHONPATH=path), timeout=900)
            if run.returncode != 0:
                raise RuntimeError(f"{label} {name} failed:\n{run.stderr[-3000:]}")
            got = _numbers(run.stdout)
            calls = [v for k, v in got.items() if k.startswith("bench_getreal_")]
            rows[name].append((statistics.median(calls), got["time_initialise"], got["time_loop"],
                               got["time_loop"] / got["steps"]))
    medians = {}
    for name, vals in rows.items():
        call, init, loop, per = (statistics.median(v[i] for v in vals) for i in range(4))
        medians[name] = call
        print(f"{label:10s} {name:7s} fmi2GetReal(20) {call * 1e6:6.2f} us   initialisation {init:6.2f} s   "
              f"crossing {loop:6.2f} s ({per * 1e3:.3f} ms/step)")
    # issue 20's bound, measured here (tests/test_loader.py checks the calls work, not their cost: a
    # duration compared in a test failed on a loaded machine)
    over = (medians["C host"] - medians["fmpy"]) * 1e6
    print(f"{label:10s} a call from the C host costs {over:+.2f} us against fmpy's (issue 20's bound: at most "
          f"+3 us): {'within' if over <= 3.0 else 'ABOVE'} it")


def _ecos_vs_master(fmus, out, repeats):
    from master import ssp
    from master.engines.cosim import CoSimulation, CosimOptions
    from master.inputs.scenario import build_scenario
    sc = build_scenario()
    archive = ssp.export_ssp(sc, out / "basic.ssp", step=STEP, fmu_paths=fmus)
    _, n = ssp.run._grid(ssp.check_ssp(archive), None, None)
    times = {"master (jacobi, extrapolation 1)": [], "ecos executable": [], "ecos Python API": [], "libcosim": []}
    for _ in range(repeats):
        h = CoSimulation(CosimOptions(step_far=0), fmus).run(sc)  # every step exchanged, as the other hosts do
        times["master (jacobi, extrapolation 1)"].append(h.wall_time)
        times["ecos executable"].append(ssp.run_ecos_cli(archive).timings["steps_s"])
        times["ecos Python API"].append(ssp.run_ecos(archive).timings["steps_s"])
        times["libcosim"].append(ssp.run_libcosim(archive).timings["steps_s"])
    ref = statistics.median(times["master (jacobi, extrapolation 1)"])
    print(f"\nbasic crossing, {n} steps of {STEP:g} s: stepping time, median of {repeats}")
    for name, vals in times.items():
        m = statistics.median(vals)
        print(f"{name:34s} {m:6.2f} s  {1e3 * m / n:6.3f} ms/step  {m / ref:5.2f} x master   "
              f"(runs: {', '.join(f'{v:.2f}' for v in vals)})")
    ratios = [e / m for e, m in zip(times["ecos executable"], times["master (jacobi, extrapolation 1)"])]
    print(f"ecos executable / master, per interleaved pair: median {statistics.median(ratios):.2f} "
          f"({', '.join(f'{r:.2f}' for r in ratios)})")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--compare", metavar="DIR", help="also measure the FMUs in DIR (vehicle.fmu, mbej.fmu)")
    ap.add_argument("--out", default=None, help="work folder (default: a temporary one)")
    ap.add_argument("--skip-ecos", action="store_true", help="only the C host against fmpy")
    ap.add_argument("--blas-threads", type=int, metavar="N",
                    help="OPENBLAS_NUM_THREADS for the C host and fmpy (default: unset; the C host's loader then "
                         "starts its interpreter with 1, fmpy's BLAS runs one per core)")
    args = ap.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="bench_hosts_"))
    out.mkdir(parents=True, exist_ok=True)
    from fmu_build import build_fmus
    fmus = build_fmus(out / "fmus")
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    print(f"load average {load:.2f} at the start; {args.repeats} repeats")
    _host_runs(fmus, out, args.repeats, "this build", args.blas_threads)
    if args.compare:
        other = {k: Path(args.compare) / f"{k}.fmu" for k in ("vehicle", "mbej")}
        _host_runs(other, out, args.repeats, Path(args.compare).name, args.blas_threads)
    if not args.skip_ecos:
        _ecos_vs_master(fmus, out, args.repeats)
    print(f"\n{time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
