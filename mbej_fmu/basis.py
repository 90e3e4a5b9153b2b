"""The modal basis of the joint: the expensive part of a `stepper.ModalStepper` (plain numpy/scipy).

The undamped modes below f_cut, the reduced state matrix and its eigen-decomposition, the weld rows
on the modes: about a second at the defaults, and a function of the joint's parameters only.  So
:func:`modal_basis` computes each once per process and keeps it (read-only), and
``basis_cache.py`` shares it between processes through files.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from mbej_common.parameters import one_of, require

from . import basis_cache

COND_MAX = 1e8     # largest cond(V) accepted by method="auto" for the diagonal form [-]
_BASES = {}        # (MBEJParams, f_cut, method) -> the modal basis (see modal_basis)
_BASES_MAX = 4     # bases kept per process
BASIS_CACHE_ENV = basis_cache.ENV


def modal_basis(model, f_cut, method="auto"):
    """The expensive part of a `ModalStepper`: the undamped modes below ``f_cut``, the reduced
    state matrix and its eigen-decomposition, the weld rows on the modes (about a second at the
    defaults).  They depend on the joint's parameters only, so they are computed once per process
    and parameter set (an FMU instantiated again, a study's next crossing, the static reference)
    and shared read-only.  With $MBEJ_BASIS_CACHE naming a folder (a study's pool sets one for its
    workers) processes share them through files there: loaded bit for bit as computed."""
    key = (model.p, float(f_cut), method)
    b = _BASES.get(key)
    if b is not None:
        return b
    path = basis_cache.path_of(key)
    b = basis_cache.load(path) if path is not None else None
    if b is not None:
        return _keep(key, b)
    if np.isfinite(f_cut):
        w2, phi = sla.eigh(model.K, model.M, subset_by_value=[-np.inf, (2 * np.pi * f_cut) ** 2])
    else:
        w2, phi = sla.eigh(model.K, model.M)
    require(len(w2) > 0, "f_cut", f_cut, "above the first natural frequency (no mode below it)", "")
    m = len(w2)
    Cr = phi.T @ model.C @ phi
    A = np.block([[np.zeros((m, m)), np.eye(m)], [-np.diag(w2), -Cr]])
    one_of("method", method, ("auto", "diag", "dense"))
    b = {"w2": w2, "phi": phi, "A": A, "method": method, "cond_V": float("nan")}
    if method in ("auto", "diag"):
        lam, V = sla.eig(A)
        b["cond_V"] = float(np.linalg.cond(V))
        b["method"] = "dense" if (method == "auto" and not b["cond_V"] < COND_MAX) else "diag"
        if b["method"] == "diag":
            Vinv = np.linalg.inv(V)
            # keep one eigenvalue of each conjugate pair (and every real one); z = Re(Vk @ eta)
            real = np.abs(lam.imag) <= 1e-12 * np.abs(lam)
            keep = real | (lam.imag > 0)
            weight = np.where(real[keep], 1.0, 2.0)
            b.update(lam=lam[keep], Vz=V[:, keep] * weight, Vinv_f=Vinv[keep][:, m:], Vinv_q=Vinv[keep][:, :m])
    b["weld_full"] = np.vstack([model.weld_moment_rows(), model.bearing_compression_rows()])
    b["weld_modal"] = b["weld_full"] @ phi
    if path is not None:
        basis_cache.save(path, b)
    return _keep(key, b)


def _keep(key, b):
    for v in b.values():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    if len(_BASES) >= _BASES_MAX:
        _BASES.pop(next(iter(_BASES)))
    _BASES[key] = b
    return b
