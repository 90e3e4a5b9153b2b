"""Per-call cost of the two FMUs in fmpy against the same physics called directly.

For each FMU: one ``doStep`` of h = 1e-4 s (2 internal steps of 5e-5 s), setting its
coupling inputs, getting its coupling outputs (vehicle: 40 beam inputs in, 20 contact forces
+ 4 wheel paths out; MBEJ: 20 forces + 4 paths in, 40 beam displacements/velocities out),
and the whole coupling cycle set + doStep + get; the direct column calls the physics
(``Vehicle.set_beam`` + ``advance(2)`` + read, ``ModalStepper.step_n`` + read).  The vehicle
is timed while its front axle crosses the joint (the contact is costliest there): every
repeat restores the state saved at z_F = 0 (FMU state / physics ``get_state``).

    python benchmarks/bench_fmu.py [--repeats 7] [--calls 200]

Prints the median over the repeats of the mean time per call [µs].
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from fmu_build import build_fmus  # noqa: E402
from mbej_fmu import interface as mbej_if  # noqa: E402
from mbej_fmu.model import MBEJModel, modal_stepper  # noqa: E402
from mbej_fmu.params import MBEJParams  # noqa: E402
from vehicle_fmu import interface as veh_if  # noqa: E402
from vehicle_fmu.model import Vehicle  # noqa: E402
from vehicle_fmu.params import RunParams, SurfaceParams, VehicleParams  # noqa: E402

H = 1e-4  # communication step [s]


def open_fmu(path, tmp):
    md = read_model_description(str(path))
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), tmp),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    return f, {v.name: v.valueReference for v in md.modelVariables}


def per_call(fn, calls, repeats, before=None):
    """Median over ``repeats`` of the mean wall time of ``fn(k)``, k = 0..calls-1 [µs]."""
    times = []
    for _ in range(repeats):
        if before:
            before()
        t0 = time.perf_counter()
        for k in range(calls):
            fn(k)
        times.append((time.perf_counter() - t0) / calls * 1e6)
    return float(np.median(times))


def bench_vehicle(path, tmp, calls, repeats):
    f, vr = open_fmu(path, tmp)
    ins = [vr[r.name] for r in veh_if.INTERFACE.inputs]
    outs = [vr[f"F_{w}_{i}"] for w in veh_if.WHEELS for i in range(1, 6)] + \
           [vr[f"x_{w}"] for w in veh_if.WHEELS]
    veh = Vehicle(VehicleParams(), SurfaceParams(), RunParams())
    veh.reset()
    n0 = round(-RunParams().z_start / RunParams().v / H)   # front axle at the joint entry
    zero = [0.0] * 40
    for n in range(n0):
        f.setReal(ins, zero)
        f.doStep(n * H, H)
    veh.set_beam(np.zeros((4, 5)), np.zeros((4, 5)))
    veh.advance(2 * n0)
    s_fmu, s_phys = f.getFMUstate(), veh.get_state()
    beam = [1e-4] * 40
    yb, vb = np.full((4, 5), 1e-4), np.full((4, 5), 1e-4)
    t = {"n": n0}

    def restore():
        f.setFMUstate(s_fmu)
        veh.set_state(s_phys)
        t["n"] = n0

    def fmu_step(k):
        f.doStep((n0 + k) * H, H)

    def fmu_cycle(k):
        f.setReal(ins, beam)
        f.doStep((n0 + k) * H, H)
        f.getReal(outs)

    def phys_step(k):
        veh.advance(2)

    def phys_cycle(k):
        veh.set_beam(yb, vb)
        veh.advance(2)
        veh.evaluate().F_beam.copy()
        veh.x_wheels.copy()

    res = {
        "doStep": (per_call(fmu_step, calls, repeats, restore), per_call(phys_step, calls, repeats, restore)),
        "set 40 inputs": (per_call(lambda k: f.setReal(ins, beam), calls, repeats),
                          per_call(lambda k: veh.set_beam(yb, vb), calls, repeats)),
        "get 24 outputs": (per_call(lambda k: f.getReal(outs), calls, repeats),
                           per_call(lambda k: (veh.evaluate().F_beam.copy(), veh.x_wheels.copy()), calls, repeats)),
        "set + doStep + get": (per_call(fmu_cycle, calls, repeats, restore),
                               per_call(phys_cycle, calls, repeats, restore)),
    }
    f.freeFMUstate(s_fmu)
    f.terminate()
    f.freeInstance()
    return res


def bench_mbej(path, tmp, calls, repeats):
    f, vr = open_fmu(path, tmp)
    ins = [vr[r.name] for r in mbej_if.INTERFACE.inputs]          # 20 forces + 4 paths
    outs = [vr[f"{q}_{w}_{i}"] for q in ("y_beam", "v_beam") for w in mbej_if.WHEELS
            for i in range(1, 6)]
    x = [mbej_if.X_WHEELS_START[w] for w in mbej_if.WHEELS]
    st = modal_stepper(MBEJModel(MBEJParams()), 5e-5, x, 6.0)
    st.reset()
    F = np.full((4, 5), 1e4)
    values = list(F.ravel()) + x
    t = {"n": 0}

    def fmu_step(k):
        f.doStep(t["n"] * H, H)
        t["n"] += 1

    def fmu_cycle(k):
        f.setReal(ins, values)
        fmu_step(k)
        f.getReal(outs)

    def phys_cycle(k):
        st.set_wheel_paths(x) if not np.array_equal(x, st.x_wheels) else None
        st.step_n(F, 2)
        st.y.copy()
        st.ydot.copy()

    res = {
        "doStep": (per_call(fmu_step, calls, repeats), per_call(lambda k: st.step_n(F, 2), calls, repeats)),
        "set 24 inputs": (per_call(lambda k: f.setReal(ins, values), calls, repeats),
                          per_call(lambda k: np.asarray(values[:20]).reshape(4, 5), calls, repeats)),
        "get 40 outputs": (per_call(lambda k: f.getReal(outs), calls, repeats),
                           per_call(lambda k: (st.y.copy(), st.ydot.copy()), calls, repeats)),
        "set + doStep + get": (per_call(fmu_cycle, calls, repeats), per_call(phys_cycle, calls, repeats)),
    }
    f.terminate()
    f.freeInstance()
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--calls", type=int, default=200)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        paths = build_fmus(Path(tmp) / "fmus")
        rows = [("vehicle", bench_vehicle(paths["vehicle"], str(Path(tmp) / "v"), args.calls, args.repeats)),
                ("mbej", bench_mbej(paths["mbej"], str(Path(tmp) / "m"), args.calls, args.repeats))]
    print(f"median of {args.repeats} repeats x {args.calls} calls; h = {H} s = 2 internal steps")
    print("| FMU | call | FMU (fmpy) µs | physics direct µs | overhead µs |")
    print("|---|---|---|---|---|")
    for name, res in rows:
        for call, (t_fmu, t_dir) in res.items():
            print(f"| {name} | {call} | {t_fmu:.1f} | {t_dir:.1f} | {t_fmu - t_dir:+.1f} |")


if __name__ == "__main__":
    main()
