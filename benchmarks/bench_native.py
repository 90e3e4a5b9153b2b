"""The native vehicle FMU against the pythonfmu one (issue 19): one communication step in a C host,
and the basic crossing in our master against the monolithic run.

    python benchmarks/bench_native.py [--repeats 7] [--calls 2000] [--skip-crossing] [--cli]

1. A plain C host (``tests/c_host/native_host.c``, compiled here) runs each vehicle FMU alone to
   t = 0.0828 s (front axle over the middle of the joint, 60 km/h, inputs at 0: a rigid joint),
   then times ``--calls`` communication steps of 2e-4 s (4 internal steps of 5e-5 s), each from
   that state (``fmi2SetFMUstate`` before each): ``fmi2DoStep`` alone, and the exchange
   ``fmi2SetReal`` (40 beam inputs) + ``fmi2DoStep`` + ``fmi2GetReal`` (24 coupling outputs).  The
   pythonfmu FMU runs through its C-host loader (libpython loaded into the host).  Median of the
   calls, median over ``--repeats`` host runs.
2. The basic crossing (``build_scenario()``, no reference run): monolithic (``Monolithic().run``),
   and co-simulated with the default options (Jacobi, 2e-4 s, the pythonfmu joint FMU) with the
   pythonfmu vehicle, the native FMI 2.0 vehicle and the native FMI 3.0 vehicle (through
   ``master.coupling.fmus.open_simulator``); wall time of the time loop (``History.wall_time``, the
   FMUs' start-up apart), median of the repeats, each repeat running all four in turn, so the
   ratios come from the same moments of a machine whose speed drifts.
3. With ``--cli``: the commands themselves, ``python -m master.cli run --json --monolithic`` and
   ``... --vehicle-fmu fmus/vehicle-native.fmu`` (and ``fmus/vehicle.fmu``), in turn, each in a fresh
   process: the whole run (crossing, its 10 km/h reference, the static reference, the fatigue), the
   command's own wall time and its parts (``timings``).

The machine is shared: every absolute figure is printed beside the reference measured in the
same run (the monolithic run, the pythonfmu FMU).
"""
from __future__ import annotations

import argparse
import json
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fmpy import read_model_description  # noqa: E402

from fmu_build import build_fmus, build_native_fmus  # noqa: E402
from vehicle_fmu import interface as veh_if  # noqa: E402

H = 2e-4        # communication step [s]
T_JOINT = 0.0828  # front axle at z = 0.38 m, the middle of the 0.76 m joint, at 60 km/h [s]


def compile_host(tmp):
    cc = shutil.which("cc") or shutil.which("gcc")
    exe = Path(tmp) / "native_host"
    subprocess.run([cc, "-O2", "-o", str(exe), str(ROOT / "tests" / "c_host" / "native_host.c"), "-ldl"], check=True)
    return exe


def host_step(exe, fmu, tmp, calls):
    """(doStep µs, exchange µs) of one host run over the unpacked FMU."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = Path(tmp) / Path(fmu).stem
    if not d.exists():
        with zipfile.ZipFile(fmu) as z:
            z.extractall(d)
    lib = d / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    ins = [str(vr[r.name]) for r in veh_if.INTERFACE.inputs]
    outs = [str(vr[f"F_{w}_{i}"]) for w in veh_if.WHEELS for i in range(1, 6)] + \
           [str(vr[f"x_{w}"]) for w in veh_if.WHEELS]
    run = subprocess.run([str(exe), str(lib), md.guid, (d / "resources").as_uri(), repr(T_JOINT), repr(H),
                          str(Path(tmp) / "out.txt"), str(calls), *ins, "--", *outs],
                         capture_output=True, text=True, timeout=600)
    if run.returncode != 0:
        raise RuntimeError(f"host failed on {fmu}: {run.stderr[-2000:]}")
    got = {m[1]: float(m[2]) for m in re.finditer(r"^(\w+) ([-+.\deE]+)$", run.stdout, re.M)}
    return got["step_us"], got["exchange_us"]


def crossing_times(repeats):
    from master.engines.cosim import CoSimulation, CosimOptions
    from master.engines.monolithic import Monolithic, joint_stepper
    from master.inputs.scenario import build_scenario

    sc = build_scenario()
    joint_stepper(sc)  # the modal basis once (cached), as any repeated use would
    py = build_fmus(ROOT / "fmus")
    native = build_native_fmus(ROOT / "fmus")
    engines = {
        "monolithic": None,
        "co-sim, pythonfmu vehicle": {"vehicle": py["vehicle"], "mbej": py["mbej"]},
        "co-sim, native FMI 2.0 vehicle": {"vehicle": native["vehicle-native"], "mbej": py["mbej"]},
        "co-sim, native FMI 3.0 vehicle": {"vehicle": native["vehicle-native-fmi3"], "mbej": py["mbej"]},
    }
    walls = {k: [] for k in engines}
    peak = {}
    for _ in range(repeats):
        for name, fmus in engines.items():  # the engine opens an FMI 3.0 file with FMU3Simulator itself
            h = Monolithic().run(sc) if fmus is None else CoSimulation(CosimOptions(), fmus).run(sc)
            assert h.error is None, h.error
            walls[name].append(h.wall_time)  # the time loop (each engine's set-up apart)
            peak[name] = float(h.F_tire.max(axis=0)[2])
    return sc, walls, peak


def cli_times(repeats):
    """{label: [(total wall time, crossing part, reference-run part)]} of the run commands, the parts
    as the command counts them (`job.timings` ``total_s``: the reference run's is the wait for it
    where it ran in a second process beside the crossing)."""
    commands = {"monolithic": ["--monolithic"],
                "native FMI 2.0 vehicle": ["--vehicle-fmu", str(ROOT / "fmus" / "vehicle-native.fmu")],
                "pythonfmu vehicle": ["--vehicle-fmu", str(ROOT / "fmus" / "vehicle.fmu")]}
    out = {k: [] for k in commands}
    for _ in range(repeats):
        for label, extra in commands.items():
            run = subprocess.run([sys.executable, "-m", "master.cli", "run", "--json", *extra], cwd=ROOT,
                                 capture_output=True, text=True, timeout=900)
            if run.returncode != 0:
                raise RuntimeError(f"{label}: {run.stderr[-2000:]}")
            s = json.loads(run.stdout)
            t = s["timings"]
            out[label].append((s["wall_time_total_s"], t["crossing"]["total_s"], t["reference"]["total_s"]))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--skip-crossing", action="store_true")
    ap.add_argument("--cli", action="store_true", help="also time the run commands (fresh processes)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        exe = compile_host(tmp)
        py = build_fmus(ROOT / "fmus", only=("vehicle",))["vehicle"]
        native = build_native_fmus(ROOT / "fmus")["vehicle-native"]
        res = {"native": [], "pythonfmu": []}
        for _ in range(args.repeats):
            res["native"].append(host_step(exe, native, tmp, args.calls))
            res["pythonfmu"].append(host_step(exe, py, tmp, max(args.calls // 10, 50)))
        med = {k: (statistics.median(v[0] for v in r), statistics.median(v[1] for v in r)) for k, r in res.items()}
        print(f"C host, one communication step of {H:g} s (4 internal steps) with the front axle over the joint "
              f"(median of {args.calls} calls, median of {args.repeats} runs):")
        for k, (s, e) in med.items():
            print(f"  {k:<10} vehicle FMU: fmi2DoStep {s:8.2f} us   set 40 + doStep + get 24 {e:8.2f} us")
        print(f"  native / pythonfmu: doStep {med['native'][0] / med['pythonfmu'][0]:.4f}x, "
              f"exchange {med['native'][1] / med['pythonfmu'][1]:.4f}x")
    if args.skip_crossing:
        return
    sc, walls, peak = crossing_times(args.repeats)
    mono = statistics.median(walls["monolithic"])
    print(f"\nbasic crossing ({sc.n_steps} internal steps of {sc.internal_step:g} s over {sc.stop_time:.4f} s), "
          f"time loop, median of {args.repeats} (each repeat runs all four in turn):")
    for name, w in walls.items():
        m = statistics.median(w)
        print(f"  {name:<32} {m:7.3f} s   {m / mono:5.2f} x monolithic   peak F_RL {peak[name]:.6f} N   "
              f"runs {[round(x, 3) for x in w]}")
    print(json.dumps({k: statistics.median(v) for k, v in walls.items()}))
    if not args.cli:
        return
    cli = cli_times(args.repeats)
    ref = statistics.median(v[0] for v in cli["monolithic"])
    print(f"\npython -m master.cli run --json (the basic run: crossing, 10 km/h reference, static reference, "
          f"fatigue), median of {args.repeats}, in turn:")
    for label, v in cli.items():
        total = statistics.median(x[0] for x in v)
        print(f"  {label:<24} {total:6.2f} s   {total / ref:5.2f} x monolithic   (crossing "
              f"{statistics.median(x[1] for x in v):.2f} s, reference {statistics.median(x[2] for x in v):.2f} s)")


if __name__ == "__main__":
    main()
