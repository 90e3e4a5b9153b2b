"""The native joint FMU against the PythonFMU one (issue 25): a step in a C host, the start-up, and the
basic crossing in our master.

    python benchmarks/bench_native_joint.py [--repeats 5] [--fmu-dir fmus]

1. C host: ``tests/c_host/pair_host.c`` (compiled here) couples the vehicle and the joint of the short
   crossing of tests/test_native_joint.py (gap 80 mm, 90 km/h, d_in 0.6 m, d_out 0.8 m: 1 396 steps of
   2e-4 s, 4 internal steps each), libcosim's scheme, one value per call; "joint_exchange_us" is the
   median, over the steps with a wheel force on the joint, of the joint's part of a step: its 24 inputs
   set, its fmi2DoStep, its 41 outputs read.  With the native joint and with the PythonFMU joint (its
   C-host loader loads libpython), the native vehicle in both; median over the repeats.
2. Start-up: fmi2Instantiate + fmi2SetupExperiment + Initialization Mode of each joint FMU in fmpy,
   at the defaults, median of the repeats (the PythonFMU joint in a fresh interpreter each time: the
   first instance pays its imports; the native one in this process, a fresh instance each time).
3. The basic crossing in our master (``CoSimulation`` with the default options, no reference run):
   the native vehicle with the native joint and with the PythonFMU joint, in turn in each repeat;
   the time loop (``History.wall_time``) and the FMUs' start-up (``init_time_s``), medians.

Reference workload (printed first and last): 200 products of 300x300 matrices on one thread, so
that each absolute figure can be set beside the machine's speed at that moment.
"""
from __future__ import annotations

import argparse
import json
import os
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
sys.path.insert(0, str(ROOT / "tests"))

from reference_workload import workload  # noqa: E402  (benchmarks/, this script's folder)


def c_host(fmu_dir, work, repeats):
    from fmpy import extract, read_model_description

    from master.cli import main, make_parser, scenario_input
    from test_native_joint_hosts import _host_args, _setup_file, _values
    cc = shutil.which("cc") or shutil.which("gcc")
    exe = work / "pair_host"
    subprocess.run([cc, "-std=c99", "-O2", "-o", str(exe), str(ROOT / "tests" / "c_host" / "pair_host.c"), "-ldl"],
                   check=True)
    toml = work / "run.toml"
    toml.write_text("[run]\nd_in = 0.6\nd_out = 0.8\n")
    args = ["--scenario", str(toml), "--gap", "80", "--speed", "90"]
    sc = scenario_input(make_parser().parse_args(["run", *args])).build()
    out = {}
    for label, joint in (("native", []), ("pythonfmu", ["--joint-fmu", str(Path(fmu_dir) / "mbej.fmu")])):
        archive = work / f"{label}.ssp"
        assert main(["export-ssp", "--out", str(archive), *args, "--fmu-dir", str(fmu_dir), *joint]) == 0
        fmus = {}
        with zipfile.ZipFile(archive) as z:
            for name in (n for n in z.namelist() if n.endswith(".fmu")):
                path = work / f"{label}-{Path(name).name}"
                path.write_bytes(z.read(name))
                md = read_model_description(str(path))
                role = "vehicle" if "Vehicle" in md.coSimulation.modelIdentifier else "mbej"
                fmus[role] = (md, Path(extract(str(path), str(work / f"{label}-{role}"))))
        _setup_file(sc, fmus, work / "setup.txt")
        times = []
        for _ in range(repeats):
            run = subprocess.run([str(exe), *_host_args(fmus, "linux64", ".so", lambda p: p.as_uri()),
                                  str(work / "setup.txt"), repr(sc.stop_time), "0.0002"], capture_output=True, text=True)
            if run.returncode:
                raise RuntimeError(run.stderr)
            times.append(_values(run.stdout)["joint_exchange_us"])
        out[label] = statistics.median(times)
    return out


_STARTUP = r"""
import sys, time
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path); d = extract(path)
t = time.perf_counter()
f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="j")
f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
print(time.perf_counter() - t)
"""


def startup(path, repeats):
    return statistics.median(float(subprocess.run([sys.executable, "-c", _STARTUP, str(path)], capture_output=True,
                                                  text=True, check=True).stdout) for _ in range(repeats))


def crossing(fmus, repeats):
    from master.cli import make_parser, scenario_input
    from master.engines.cosim import CoSimulation, CosimOptions
    sc = scenario_input(make_parser().parse_args(["run"])).build()
    rows = {k: [] for k in fmus}
    for _ in range(repeats):
        for label, pair in fmus.items():
            h = CoSimulation(CosimOptions(), pair).run(sc)
            assert h.error is None, h.error
            rows[label].append((h.wall_time, h.info["init_time_s"]))
    return {k: (statistics.median(r[0] for r in v), statistics.median(r[1] for r in v)) for k, v in rows.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--fmu-dir", default="fmus")
    args = ap.parse_args()
    from fmu_build import build_fmus
    from fmu_build.native_models import JOINT, build_native_fmus
    print(f"reference workload: {workload():.3f} s")
    py_joint = build_fmus(args.fmu_dir, only=["mbej"])["mbej"]
    vehicle = build_native_fmus(args.fmu_dir, host_only=True)["vehicle-native"]
    joint = build_native_fmus(args.fmu_dir, model=JOINT)["mbej-native"]
    with tempfile.TemporaryDirectory() as tmp:
        host = c_host(args.fmu_dir, Path(tmp), args.repeats)
    print(f"C host, the joint's part of a step over the joint (24 inputs set, doStep, 41 outputs read, one value "
          f"per call): native {host['native']:.1f} us, PythonFMU {host['pythonfmu']:.1f} us "
          f"({host['pythonfmu'] / host['native']:.1f}x)")
    s_nat, s_py = startup(joint, args.repeats), startup(py_joint, args.repeats)
    print(f"start-up (instantiate + initialise, fmpy, fresh process): native {s_nat * 1e3:.0f} ms, PythonFMU "
          f"{s_py * 1e3:.0f} ms")
    res = crossing({"native": {"vehicle": vehicle, "mbej": joint}, "pythonfmu": {"vehicle": vehicle, "mbej": py_joint}},
                   args.repeats)
    (ln, sn), (lp, sp) = res["native"], res["pythonfmu"]
    print(f"basic crossing in our master (native vehicle): native joint loop {ln:.3f} s + start-up {sn:.3f} s = "
          f"{ln + sn:.3f} s; PythonFMU joint {lp:.3f} s + {sp:.3f} s = {lp + sp:.3f} s; ratio "
          f"{(ln + sn) / (lp + sp):.2f} (loop alone {ln / lp:.2f})")
    print(f"reference workload: {workload():.3f} s")
    print(json.dumps({"c_host_us": host, "startup_s": {"native": s_nat, "pythonfmu": s_py},
                      "crossing_s": res}))


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    main()
