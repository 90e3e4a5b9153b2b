"""The modal basis of the joint: the expensive part of a `stepper.ModalStepper` (plain numpy/scipy).

The undamped modes below f_cut, the reduced damping and the eigen-decomposition of the reduced
state matrix, the weld rows on the modes: about a second at the defaults, and a function of the
joint's parameters only.  :func:`modal_basis` computes each once per process and keeps it
(read-only), and keeps it on disk for the next process (``basis_cache.py``).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from cosim_common.blas_threads import single_blas_thread
from cosim_common.parameters import one_of, require

from . import basis_cache

COND_MAX = 1e8     # largest cond(V) accepted by method="auto" for the diagonal form [-]
_BASES = {}        # (MBEJParams, f_cut, method) -> the modal basis (see modal_basis)
_BASES_MAX = 4     # bases kept per process
BASIS_CACHE_ENV = basis_cache.ENV


def modal_basis(model, f_cut, method="auto"):
    """The modal basis of ``model`` below ``f_cut`` [Hz] (``np.inf``: every mode) for ``method``
    ("auto", "diag", "dense"), a read-only dict shared by every stepper of these parameters.

    Keys: ``w2`` (m,) [rad^2/s^2], ``phi`` (ndof, m) mass-normalised modes, ``Cr`` (m, m) reduced
    damping [1/s], ``A`` (2m, 2m) reduced state matrix, ``method`` ("diag" or "dense", what "auto"
    chose), ``cond_V``; for "diag" ``lam`` (m',) the kept eigenvalues, ``Vz`` (2m, m'),
    ``Vinv_f``, ``Vinv_q`` (m', m); ``weld_full`` (2 n_xb N_CB, ndof) and ``weld_modal``
    (2 n_xb N_CB, m) the weld rows on the DOFs and on the modes.

    Computed once per process and parameter set (an FMU instantiated again, a study's next
    crossing, the static reference), and once per machine: the computed arrays are kept on disk
    and read back bit for bit by later processes (``basis_cache.py``; ``$MBEJ_BASIS_CACHE=off``
    turns that off).  Always on one BLAS thread, so the bits do not depend on the caller's thread
    setting (with two threads they differ).
    """
    key = (model.p, float(f_cut), method)
    b = _BASES.get(key)
    if b is not None:
        return b
    one_of("method", method, ("auto", "diag", "dense"))
    path = basis_cache.path_of(key)
    b = basis_cache.load(path, key) if path is not None else None
    if b is None:
        with single_blas_thread():
            b = _solve(model, f_cut, method)
        if path is not None:
            basis_cache.save(path, key, b)
    return _keep(key, _complete(model, b))


def _solve(model, f_cut, method):
    """The computed part of a basis (what the cache stores): eigen-solutions and products."""
    if np.isfinite(f_cut):
        w2, phi = sla.eigh(model.K, model.M, subset_by_value=[-np.inf, (2 * np.pi * f_cut) ** 2])
    else:
        w2, phi = sla.eigh(model.K, model.M)
    require(len(w2) > 0, "f_cut", f_cut, "above the first natural frequency (no mode below it)", "")
    m = len(w2)
    Cr = phi.T @ model.C @ phi
    b = {"w2": w2, "phi": phi, "Cr": Cr, "method": method, "cond_V": float("nan")}
    if method in ("auto", "diag"):
        lam, V = sla.eig(_state_matrix(w2, Cr))
        b["cond_V"] = float(np.linalg.cond(V))
        b["method"] = "dense" if (method == "auto" and not b["cond_V"] < COND_MAX) else "diag"
        if b["method"] == "diag":
            Vinv = np.linalg.inv(V)
            # keep one eigenvalue of each conjugate pair (and every real one); z = Re(Vk @ eta)
            real = np.abs(lam.imag) <= 1e-12 * np.abs(lam)
            keep = real | (lam.imag > 0)
            weight = np.where(real[keep], 1.0, 2.0)
            b.update(lam=lam[keep], Vz=V[:, keep] * weight, Vinv_f=Vinv[keep][:, m:], Vinv_q=Vinv[keep][:, :m])
    b["weld_modal"] = _weld_full(model) @ phi
    return b


def _state_matrix(w2, Cr):
    """``A = [[0, I], [-Omega^2, -C_r]]`` (2m, 2m): copies and negations of w2 and Cr, exact."""
    m = len(w2)
    return np.block([[np.zeros((m, m)), np.eye(m)], [-np.diag(w2), -Cr]])


def _weld_full(model):
    """The weld rows on the DOFs: moment rows, then bearing-elongation rows (model numbers, exact)."""
    return np.vstack([model.weld_moment_rows(), model.bearing_compression_rows()])


def _complete(model, b):
    """The basis of the computed part ``b`` with what follows from it exactly (A, weld_full): the
    same bits whether ``b`` was computed or read from a file."""
    return {**b, "A": _state_matrix(b["w2"], b["Cr"]), "weld_full": _weld_full(model)}


def _keep(key, b):
    for v in b.values():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    if len(_BASES) >= _BASES_MAX:
        _BASES.pop(next(iter(_BASES)))
    _BASES[key] = b
    return b
