"""The cost of a joint's modal basis (`mbej_fmu.basis._solve`, what a basis-cache miss pays) part by
part: the current code against the one before it was made cheaper (`old_solve` below, kept verbatim
from commit 7cc43b0 with timers added), in one run.

    PYTHONPATH=$PWD python benchmarks/bench_basis.py [--repeats 7] [--set I_Z=1.34e-5 ...] [--f-cut 4000]

Each repeat computes the basis of one design (the defaults, or ``--set`` joint parameters) three
ways in turn, all on one BLAS thread (as `basis.modal_basis` does): the old code; the current
code's steps in ``_solve``'s order, timed one by one, with all DOFs in one class ("one class": what
a joint without a mirror symmetry costs, the cheaper solvers alone) and with the joint's symmetry
classes ("new"); then ``basis._solve`` whole.  Reported: the median of each part over the repeats.
The rows are the same steps, not the same calls: "modes" is ``eigh(K, M, subset_by_value)``
against `basis._modes` per class, "cond(V)" and "inv(V)" the complex ones against the real-form
ones (`basis._real_form`), "classes" finding the symmetries and projecting K, M, C onto the
classes (new only).  A check beside them: the number of modes, the method, cond(V) and w2 of old
and new (relative differences).

Reference workload (printed first and last): 200 products of 300x300 matrices on one thread
(``benchmarks/reference_workload.py``), so that each absolute figure can be set beside the
machine's speed at that moment.  Fit 5 of docs/calibration.md computed 210 bases on 2 workers: the
last line puts the medians on that scale (210 x t / 2).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.reference_workload import workload  # noqa: E402
from cosim_common.blas_threads import single_blas_thread  # noqa: E402
from mbej_fmu import basis  # noqa: E402
from mbej_fmu.assembly import MBEJModel  # noqa: E402
from mbej_fmu.params import MBEJParams  # noqa: E402

FIT5_BASES = 210  # distinct joint designs of fit 5 (docs/calibration.md) [-]
FIT5_WORKERS = 2


class Clock:
    """Seconds per named part, accumulated."""

    def __init__(self):
        self.parts = {}
        self._t = time.perf_counter()

    def lap(self, name):
        t = time.perf_counter()
        self.parts[name] = self.parts.get(name, 0.0) + t - self._t
        self._t = t


def old_solve(model, f_cut, method, clock):
    """`basis._solve` as of commit 7cc43b0, with ``clock.lap`` after each part."""
    if np.isfinite(f_cut):
        w2, phi = sla.eigh(model.K, model.M, subset_by_value=[-np.inf, (2 * np.pi * f_cut) ** 2])
    else:
        w2, phi = sla.eigh(model.K, model.M)
    clock.lap("modes")
    m = len(w2)
    Cr = phi.T @ model.C @ phi
    clock.lap("C_r")
    b = {"w2": w2, "phi": phi, "Cr": Cr, "method": method, "cond_V": float("nan")}
    if method in ("auto", "diag"):
        lam, V = sla.eig(basis._state_matrix(w2, Cr))
        clock.lap("eig(A)")
        b["cond_V"] = float(np.linalg.cond(V))
        clock.lap("cond(V)")
        b["method"] = "dense" if (method == "auto" and not b["cond_V"] < basis.COND_MAX) else "diag"
        if b["method"] == "diag":
            Vinv = np.linalg.inv(V)
            clock.lap("inv(V)")
            real = np.abs(lam.imag) <= 1e-12 * np.abs(lam)
            keep = real | (lam.imag > 0)
            weight = np.where(real[keep], 1.0, 2.0)
            b.update(lam=lam[keep], Vz=V[:, keep] * weight, Vinv_f=Vinv[keep][:, m:], Vinv_q=Vinv[keep][:, :m])
    b["weld_modal"] = basis._weld_full(model) @ phi
    clock.lap("rest")
    return b


def new_parts(model, f_cut, clock, symmetry=True):
    """The current `basis._solve`'s steps (method "auto"), with ``clock.lap`` after each part;
    ``symmetry=False``: all DOFs in one class, as for a joint without a mirror symmetry."""
    sym = basis._symmetry_classes(model) if symmetry else [(None, model.K, model.M, model.C)]
    clock.lap("classes")
    classes = []
    for cls, K, M, C in sym:
        w2, y = basis._modes(K, M, f_cut)
        phi = basis._in_dofs(cls, y)
        clock.lap("modes")
        classes.append((w2, phi, basis._reduced(C, y)))
        clock.lap("C_r")
    w2, places, phi, _ = basis._put_together(classes, model.ndof)
    m = len(w2)
    clock.lap("rest")
    eigs = [(i, *basis._eig(w2_c, Cr_c)) for (w2_c, _, Cr_c), i in zip(classes, places) if len(i)]
    clock.lap("eig(A)")
    s = [basis._singular_values(R, pair) for _, _, _, R, pair in eigs]
    cond = float(max(v[0] for v in s) / min(v[-1] for v in s))
    clock.lap("cond(V)")
    lam, V, Vinv = basis._assembled(m, eigs)
    clock.lap("inv(V)")
    real = np.abs(lam.imag) <= 1e-12 * np.abs(lam)
    keep = real | (lam.imag > 0)
    weight = np.where(real[keep], 1.0, 2.0)
    _ = V[:, keep] * weight, Vinv[keep][:, m:], Vinv[keep][:, :m]
    _ = basis._weld_full(model) @ phi
    clock.lap("rest")
    return cond


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="repeats (default 7)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a joint parameter other than its default (repeatable)")
    ap.add_argument("--f-cut", type=float, default=None, help="modal cut-off [Hz] (default: the design's)")
    args = ap.parse_args(argv)
    changes = {}
    for item in args.set:
        name, value = item.split("=", 1)
        changes[name] = int(value) if name.startswith("n_") else float(value)
    p = MBEJParams().replace(**changes)
    model = MBEJModel(p)
    f_cut = p.f_cut if args.f_cut is None else args.f_cut
    ref = [workload()]
    print(f"reference workload (200 products of 300 x 300, one thread): {ref[0]:.3f} s")
    runs = {"old": [], "one class": [], "new": []}
    whole = []
    with single_blas_thread():
        for _ in range(args.repeats):
            c = Clock()
            b_old = old_solve(model, f_cut, "auto", c)
            runs["old"].append(c.parts)
            for name, symmetry in (("one class", False), ("new", True)):
                c = Clock()
                new_parts(model, f_cut, c, symmetry)
                runs[name].append(c.parts)
            t = time.perf_counter()
            b_new = basis._solve(model, f_cut, "auto")
            whole.append(time.perf_counter() - t)
    ref.append(workload())
    m = len(b_new["w2"])
    design = ", ".join(f"{k}={v!r}" for k, v in changes.items()) or "defaults"
    sizes = [len(c[1]) for c in basis._symmetry_classes(model)]
    print(f"design: {design} ({model.ndof} DOF in {len(sizes)} symmetry classes of {sizes}), f_cut {f_cut:g} Hz: "
          f"{m} modes (old {len(b_old['w2'])}), method {b_new['method']} (old {b_old['method']})")
    print(f"cond(V) {b_new['cond_V']:.4e} (old {b_old['cond_V']:.4e}, relative difference "
          f"{abs(b_new['cond_V'] / b_old['cond_V'] - 1):.1e})", end="")
    if len(b_old["w2"]) == m:
        print(f"; w2: largest relative difference {np.abs(b_new['w2'] / b_old['w2'] - 1).max():.1e} "
              "(the old bisection's tolerance: basis._modes)", end="")
    print()
    print(f"medians of {args.repeats} repeats [ms] (one class: the new code without the symmetry classes, "
          "as for a joint without a mirror symmetry)")
    print(f"  {'part':10s} " + " ".join(f"{name:>9s}" for name in runs) + f" {'new/old':>8s}")
    names = ["classes", "modes", "C_r", "eig(A)", "cond(V)", "inv(V)", "rest"]
    med = {name: [statistics.median(r.get(part, 0.0) for r in runs[name]) * 1e3 for part in names] for name in runs}
    for k, part in enumerate(names):
        row = [med[name][k] for name in runs]
        ratio = f"{row[-1] / row[0]:8.2f}" if row[0] > 0 else f"{'':8s}"
        print(f"  {part:10s} " + " ".join(f"{v:9.1f}" for v in row) + f" {ratio}")
    sums = {name: statistics.median(sum(r.values()) for r in runs[name]) for name in runs}
    tw = statistics.median(whole)
    print(f"  {'sum':10s} " + " ".join(f"{sums[name] * 1e3:9.1f}" for name in runs)
          + f" {sums['new'] / sums['old']:8.2f}")
    print(f"  {'_solve':10s} {'':9s} {'':9s} {tw * 1e3:9.1f} {tw / sums['old']:8.2f}   (basis._solve whole)")
    scale = FIT5_BASES / FIT5_WORKERS
    print(f"fit 5's {FIT5_BASES} bases on {FIT5_WORKERS} workers at this design's cost: old {scale * sums['old']:.0f} s, "
          f"one class {scale * sums['one class']:.0f} s, new {scale * tw:.0f} s")
    print(f"reference workload: {ref[0]:.3f} s before, {ref[1]:.3f} s after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
