"""Cost of the MBEJ modal stepper, and (with --study) the cut-off and mesh studies of mbej_fmu/README.md.

    python benchmarks/bench_mbej.py               # the stepper's calls, numpy and compiled
    python benchmarks/bench_mbej.py --startup     # + start-up without and with the basis on disk
    python benchmarks/bench_mbej.py --monolithic  # + the monolithic engine's step, numpy / compiled joint
    python benchmarks/bench_mbej.py --study       # + peak change versus f_cut and versus mesh (~1 min)

Timing is the median over repeats of the mean cost of one call in a loop of calls, the two
implementations interleaved repeat by repeat, beside a reference measured in the same run (a
numpy (45, 610) real matrix-vector product: the size of the output rows), since this machine's
speed drifts between moments.  BLAS runs on one thread (as in the engines and the FMUs).
Start-up runs fresh processes: "cold" with an empty basis cache folder, "warm" with the folder
the cold run filled.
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

import numpy as np
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mbej_fmu import kernel  # noqa: E402
from mbej_fmu.model import MBEJModel, modal_stepper  # noqa: E402
from mbej_fmu.params import N_CB, MBEJParams  # noqa: E402
from mbej_fmu.testloads import RL, RR, run_patch_crossing  # noqa: E402

X_WHEELS = np.array([5.93, 7.93, 6.0, 7.86])  # FL, FR, RL, RR for x_LR = 6 m [m]
X_MON = 6.0  # monitor under the left-rear path [m]


def _mean_call_cost(fn, n_calls):
    t0 = time.perf_counter()
    for _ in range(n_calls):
        fn()
    return (time.perf_counter() - t0) / n_calls


def _median_costs(fns, n_calls, repeats):
    """{name: median over repeats of the mean cost of one call [us]}, the names interleaved per repeat."""
    costs = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            costs[k].append(_mean_call_cost(fn, n_calls) * 1e6)
    return {k: statistics.median(v) for k, v in costs.items()}


def _reference():
    a, z = np.random.default_rng(0).normal(size=(45, 610)), np.random.default_rng(1).normal(size=610)
    return lambda: a @ z


def timing(dt=5e-5, n_comm=20, repeats=15, n_calls=2000):
    p = MBEJParams()
    model = MBEJModel(p)
    impls = ["python"] + (["c"] if kernel.status()["available"] else [])
    print(f"default mesh n_el_cb={p.n_el_cb}, n_el_xb={p.n_el_xb}: ndof = {model.ndof}; compiled kernel: "
          f"{kernel.status()['path'] or kernel.status()['reason']}")
    F_all = np.random.default_rng(0).uniform(0, 5e4, size=(4, N_CB))   # every wheel on every beam
    F_two = np.zeros((4, N_CB))
    F_two[RL, 2], F_two[RR, 3] = 5e4, 4e4                                 # the rear axle on one CB each
    F_none = np.zeros((4, N_CB))                                         # the vehicle on a deck
    steppers = {i: modal_stepper(model, dt, X_WHEELS, X_MON, impl=i) for i in impls}
    s0 = steppers["python"]
    print(f"f_cut = {s0.f_cut:g} Hz: {s0.n_modes} modes, method {s0.method}, cond(V) = {s0.cond_V:.1e}")
    fns = {"reference (45, 610) @ (610,)": _reference()}
    for i, s in steppers.items():
        s.step_n(F_two, n_comm)   # fill the cache for n_comm
        fns.update({
            (i, "step(F), 20 forces"): (lambda s=s: s.step(F_all)),
            (i, "step(F), 2 forces"): (lambda s=s: s.step(F_two)),
            (i, "step(F), no force"): (lambda s=s: s.step(F_none)),
            (i, "step(F) + read y, ydot, y_mon"): (lambda s=s: (s.step(F_two), s.y, s.ydot, s.y_monitor)),
            (i, "step(F) + weld stresses"): (lambda s=s: (s.step(F_two), s.weld_stresses())),
            (i, f"step_n(F, {n_comm}) (cached) + read"): (lambda s=s: (s.step_n(F_two, n_comm), s.y, s.ydot,
                                                                       s.y_monitor)),
        })
    with threadpool_limits(limits=1):
        c = _median_costs(fns, n_calls, repeats)
    ref = c.pop("reference (45, 610) @ (610,)")
    print(f"median of {repeats} x {n_calls} calls [us]; reference (45, 610) @ (610,) in numpy: {ref:.2f} us")
    names = list(dict.fromkeys(k for _, k in c))
    print(f"  {'call':38s}" + "".join(f"{i:>10s}" for i in impls) + ("   numpy / c" if len(impls) > 1 else ""))
    for k in names:
        row = [c[(i, k)] for i in impls]
        ratio = f"   {row[0] / row[1]:9.2f}" if len(row) > 1 else ""
        print(f"  {k:38s}" + "".join(f"{v:10.2f}" for v in row) + ratio)
    return c, ref


_STARTUP_STEPPER = """
import json, sys, time
sys.path.insert(0, {root!r})
t0 = time.perf_counter()
from threadpoolctl import threadpool_limits
threadpool_limits(1)
from mbej_fmu.model import MBEJModel, modal_stepper
model = MBEJModel()
t1 = time.perf_counter()
modal_stepper(model, 5e-5, [5.93, 7.93, 6.0, 7.86], 6.0)
t2 = time.perf_counter()
print(json.dumps({{"import_and_model_s": t1 - t0, "stepper_s": t2 - t1}}))
"""

_STARTUP_FMU = """
import json, sys, time
from threadpoolctl import threadpool_limits
threadpool_limits(1)
from fmpy.fmi2 import FMU2Slave
t0 = time.perf_counter()
f = FMU2Slave(guid={guid!r}, unzipDirectory={unzipped!r}, modelIdentifier={ident!r}, instanceName="joint")
f.instantiate()
f.setupExperiment(startTime=0.0)
f.enterInitializationMode()
f.exitInitializationMode()
t1 = time.perf_counter()
f.terminate()
f.freeInstance()
print(json.dumps({{"fmu_init_s": t1 - t0}}))
"""


def _fresh(script, folder):
    env = dict(os.environ, MBEJ_BASIS_CACHE=str(folder), OPENBLAS_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True)
    return json.loads(r.stdout.splitlines()[-1])


def startup(repeats=5):
    """Fresh processes building the default stepper / initialising the joint FMU, each first with an
    empty basis cache folder (cold), then with the folder it filled (warm)."""
    from fmpy import extract, read_model_description

    from fmu_build import build_fmus
    with tempfile.TemporaryDirectory(prefix="mbej_bench_") as tmp:
        fmu = build_fmus(Path(tmp) / "fmus", only=["mbej"])["mbej"]
        md = read_model_description(str(fmu))
        fmu_script = _STARTUP_FMU.format(guid=md.guid, unzipped=str(extract(str(fmu), f"{tmp}/x")),
                                         ident=md.coSimulation.modelIdentifier)
        res = {k: [] for k in ("stepper cold", "stepper warm", "FMU cold", "FMU warm")}
        for r in range(repeats):
            for what, script, key in (("stepper", _STARTUP_STEPPER.format(root=str(ROOT)), "stepper_s"),
                                      ("FMU", fmu_script, "fmu_init_s")):
                folder = Path(tmp) / f"cache_{what}_{r}"
                res[f"{what} cold"].append(_fresh(script, folder)[key])
                res[f"{what} warm"].append(_fresh(script, folder)[key])
    med = {k: statistics.median(v) for k, v in res.items()}
    print(f"\nstart-up in a fresh process, median of {repeats} (cold: empty basis cache; warm: the file the cold "
          f"run wrote):")
    print(f"  modal_stepper(...) construction: cold {med['stepper cold']:.3f} s, warm {med['stepper warm']:.3f} s "
          f"({med['stepper cold'] / med['stepper warm']:.0f}x)")
    print(f"  joint FMU instantiate .. exitInitializationMode: cold {med['FMU cold']:.3f} s, warm "
          f"{med['FMU warm']:.3f} s ({med['FMU cold'] / med['FMU warm']:.1f}x)")
    return med


def monolithic(repeats=7):
    """Per internal step of the basic crossing: the monolithic engine with the numpy joint, with the
    compiled joint, and with a joint that costs nothing (the rest of the loop), interleaved."""
    import master.engines.monolithic as mono
    from master.inputs.scenario import build_scenario

    class Free:
        """A joint that costs nothing (its outputs stay 0): what the rest of the loop costs.  It has
        what `master.engines.inprocess.JointSimulator` uses of a stepper (the wheel paths, steps of one or
        many internal steps)."""
        y, ydot, y_monitor = np.zeros((4, N_CB)), np.zeros((4, N_CB)), np.zeros(N_CB)

        def __init__(self, sc):
            self.dt, self.x_wheels = sc.internal_step, np.asarray(sc.x_wheels, float)

        def set_wheel_paths(self, x):
            self.x_wheels = x

        def reset(self):
            pass

        def step(self, F):
            pass

        def step_n(self, F, n):
            pass

        def step_h(self, F, h):
            pass

    sc = build_scenario()
    stepper = mono.joint_stepper
    labels = ["python"] + (["c"] if kernel.status()["available"] else []) + ["free"]

    def run(label):
        mono._STEPPER_CACHE.clear()
        mono.joint_stepper = (lambda sc_: Free(sc_)) if label == "free" else stepper
        kernel.set_default(None if label == "free" else label)
        if label != "free":
            stepper(sc)   # built outside the timing (the basis is cached anyway)
        try:
            t0 = time.perf_counter()
            mono.Monolithic(step_far=0).run(sc)  # every internal step a point: per internal step
            return (time.perf_counter() - t0) / sc.n_steps * 1e6
        finally:
            mono.joint_stepper = stepper
            kernel.set_default(None)

    res = {k: [] for k in labels}
    for _ in range(repeats):
        for k in labels:
            res[k].append(run(k))
    med = {k: statistics.median(v) for k, v in res.items()}
    print(f"\nmonolithic basic crossing, {sc.n_steps} internal steps, per step [us] (median of {repeats}): "
          + ", ".join(f"{'numpy' if k == 'python' else k} joint {v:.2f}" for k, v in med.items()))
    shares = [f"{'numpy' if k == 'python' else k} {med[k] - med['free']:.2f} us" for k in labels if k != "free"]
    print("  the joint's share (minus the free joint): " + ", ".join(shares))
    return med


def _peaks(model, f_cut, dt=2e-5, static_correction=False):
    s = modal_stepper(model, dt, X_WHEELS, X_MON, f_cut=f_cut, static_correction=static_correction)
    _, Y, Ym = run_patch_crossing(s, model.p)
    return s.n_modes, Y[:, [RL, RR]].min(axis=0), Ym.min(axis=0)


def study():
    """Largest change of the per-CB peak displacements under RL, RR and at the monitor."""
    print("\nrear-axle patch crossing at 60 km/h, 56.4 kN per wheel, modal step 2e-5 s")
    model = MBEJModel(MBEJParams())
    _, ref, ref_m = _peaks(model, np.inf)
    print("reference: every mode of the default mesh; peak y under RL [mm]:",
          np.round(ref[0] * 1e3, 4))
    for f_cut in (1000, 2000, 3000, 4000, 5000, 8000):
        for corr in (False, True):
            n, pk, pm = _peaks(model, f_cut, static_correction=corr)
            print(f"  f_cut {f_cut:5d} Hz, {n:4d} modes, static correction {'on ' if corr else 'off'}: "
                  f"max peak change {np.max(np.abs(pk / ref - 1)):.2e} (wheels), "
                  f"{np.max(np.abs(pm / ref_m - 1)):.2e} (monitor)")
    print("mesh (f_cut 8000 Hz + static correction, i.e. converged in the basis):")
    base = None
    for n_cb, n_xb in ((4, 2), (8, 2), (8, 4), (16, 4)):
        m = MBEJModel(MBEJParams(n_el_cb=n_cb, n_el_xb=n_xb))
        _, pk, _ = _peaks(m, 8000.0, static_correction=True)
        if base is None:
            fine = MBEJModel(MBEJParams(n_el_cb=32, n_el_xb=4))
            _, base, _ = _peaks(fine, 8000.0, static_correction=True)
        print(f"  n_el_cb {n_cb:2d}, n_el_xb {n_xb}: ndof {m.ndof:5d}, peak change vs "
              f"n_el_cb 32 / n_el_xb 4: {np.max(np.abs(pk / base - 1)):.2e}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--startup", action="store_true", help="also time start-up without and with the basis on disk")
    ap.add_argument("--monolithic", action="store_true", help="also time the monolithic engine's step")
    ap.add_argument("--study", action="store_true", help="also run the f_cut and mesh studies")
    args = ap.parse_args()
    timing()
    if args.startup:
        startup()
    if args.monolithic:
        monolithic()
    if args.study:
        study()
