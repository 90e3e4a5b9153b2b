"""The modal basis of the joint: the expensive part of a `stepper.ModalStepper` (plain numpy/scipy).

The undamped modes below f_cut, the reduced damping and the eigen-decomposition of the reduced
state matrix, the weld rows on the modes: about a second at the defaults, and a function of the
joint's parameters only.  :func:`modal_basis` computes each once per process and keeps it
(read-only), and keeps it on disk for the next process (``basis_cache.py``).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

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
    w2, phi = _modes(model.K, model.M, f_cut)
    require(len(w2) > 0, "f_cut", f_cut, "above the first natural frequency (no mode below it)", "")
    m = len(w2)
    Cr = _reduced(model.C, phi)
    b = {"w2": w2, "phi": phi, "Cr": Cr, "method": method, "cond_V": float("nan")}
    if method in ("auto", "diag"):
        lam, V = sla.eig(_state_matrix(w2, Cr), check_finite=False, overwrite_a=True)
        R, pair = _real_form(lam, V)
        b["cond_V"] = _cond_of_real_form(R, pair)
        b["method"] = "dense" if (method == "auto" and not b["cond_V"] < COND_MAX) else "diag"
        if b["method"] == "diag":
            Vinv = _inverse_of_real_form(R, pair)
            # keep one eigenvalue of each conjugate pair (and every real one); z = Re(Vk @ eta)
            real = np.abs(lam.imag) <= 1e-12 * np.abs(lam)
            keep = real | (lam.imag > 0)
            weight = np.where(real[keep], 1.0, 2.0)
            b.update(lam=lam[keep], Vz=V[:, keep] * weight, Vinv_f=Vinv[keep][:, m:], Vinv_q=Vinv[keep][:, :m])
    b["weld_modal"] = _weld_full(model) @ phi
    return b


def _modes(K, M, f_cut):
    """The undamped modes below ``f_cut`` (all of them for ``np.inf``): ``w2`` (m,) ascending and
    ``phi`` (ndof, m) mass-normalised, the solutions of ``K phi = M phi w2``.

    The steps of ``scipy.linalg.eigh(K, M, subset_by_value=...)`` (LAPACK dsygvx: Cholesky of M,
    reduction to ``L^-1 K L^-T``, tridiagonal form, bisection and inverse iteration for the modes
    below the cut, back-transformation), each done the cheaper way this problem allows:

    * M is the consistent mass of beams, banded (bandwidth 3: a node's two DOFs beside its
      neighbours'), so its Cholesky factor L is banded too and ``L^-1 K L^-T`` costs two banded
      triangular solves (pbtrf, tbtrs), not a dense n^3 reduction (potrf, sygst); ``phi = L^-T y``
      one more.
    * The tridiagonal problem is solved whole by divide and conquer (stevd: every eigenvalue and
      vector of the tridiagonal matrix, cheap) and cut at f_cut; only the kept vectors are
      transformed back (ormqr on the reflectors of sytrd, as ormtr does).  Inverse iteration on the
      305 modes of the defaults cost more than all of that, and bisection stops at an absolute
      tolerance of the machine's precision times the largest eigenvalue (~2e12 rad^2/s^2, the
      rotations' modes): the lowest modes' w2 were ~2e-9 off (relative), divide and conquer's ~7e-11
      (against the same problem reduced with the Cholesky factor of K, whose error is relative to the
      lowest eigenvalue instead).

    The same modes to round-off, a mode to its sign (and to a rotation inside a degenerate pair,
    which the reduced model does not see); benchmarks/bench_basis.py measures the parts.
    """
    n = len(M)
    L, info = lapack.dpbtrf(_lower_band(M), lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"the mass matrix is not positive definite (pbtrf info {info})")
    X, info = lapack.dtbtrs(L, K, uplo="L")                        # L^-1 K
    _check(info, "tbtrs")
    Kt, info = lapack.dtbtrs(L, X.T, uplo="L", overwrite_b=1)      # L^-1 (L^-1 K)^T = L^-1 K L^-T
    _check(info, "tbtrs")
    lwork, info = lapack.dsytrd_lwork(n, lower=1)
    _check(info, "sytrd_lwork")
    c, d, e, tau, info = lapack.dsytrd(Kt, lower=1, lwork=int(lwork), overwrite_a=1)  # Kt = Q T Q^T
    _check(info, "sytrd")
    w2, Z, info = lapack.dstevd(d, e, overwrite_d=1, overwrite_e=1)                   # T = Z w2 Z^T
    _check(info, "stevd")
    m = int(np.count_nonzero(w2 <= (2 * np.pi * f_cut) ** 2)) if np.isfinite(f_cut) else n
    w2, y = w2[:m], np.asfortranarray(Z[:, :m])
    if m == 0:
        return w2, y
    if n > 1:  # y = Q z: Q's reflectors act on rows 1.. (sytrd's lower form; LAPACK's ormtr)
        reflectors = c[1:, :n - 1]
        _, work, info = lapack.dormqr("L", "N", reflectors, tau, y[1:], -1)
        _check(info, "ormqr lwork")
        y[1:], _, info = lapack.dormqr("L", "N", reflectors, tau, y[1:], int(work[0]), overwrite_c=1)
        _check(info, "ormqr")
    phi, info = lapack.dtbtrs(L, y, uplo="L", trans="T", overwrite_b=1)   # L^-T y
    _check(info, "tbtrs")
    return w2, phi


def _check(info, what):
    if info != 0:
        raise np.linalg.LinAlgError(f"LAPACK {what} failed (info {info})")


def _lower_band(M):
    """The lower band of the symmetric ``M`` in LAPACK's storage: ``ab[d, j] = M[j + d, j]``."""
    n = len(M)
    rows, cols = np.nonzero(M)
    kd = int((rows - cols).max(initial=0))
    ab = np.zeros((kd + 1, n))
    for d in range(kd + 1):
        ab[d, :n - d] = np.diagonal(M, -d)
    return ab


def _reduced(C, phi):
    """``phi.T @ C @ phi`` over the DOFs that C touches: the bearings' dashpots (120 of the 1070 at
    the defaults) unless the steel's modal damping fills it.  The same sum without its zero terms."""
    dofs = np.flatnonzero(np.any(C != 0, axis=0) | np.any(C != 0, axis=1))
    p = phi[dofs]
    return p.T @ C[np.ix_(dofs, dofs)] @ p


def _real_form(lam, V):
    """``V`` as LAPACK's real geev computed it: ``R`` (2m, 2m) real and ``pair``, the first columns
    of its conjugate pairs.  ``scipy.linalg.eig`` makes ``V[:, k] = R[:, k] + 1j R[:, k + 1]`` and
    ``V[:, k + 1]`` its conjugate from geev's real columns ``(Re v, Im v)``, so R holds V's bits.
    ``pair`` is None if V is not laid out that way (then R is V, complex, and used as it is).

    With a pair's two columns of R scaled by sqrt(2), ``Rs = V U`` for the unitary U that is
    ``[[1, -1j], [1, 1j]] / sqrt(2)`` on each pair (1 on a real eigenvalue): V's singular values are
    Rs's and ``V^-1 = U Rs^-1``, computed in real arithmetic, a quarter of the complex flops
    (benchmarks/bench_basis.py: cond(V) and inv(V) each ~3x cheaper)."""
    pair = np.flatnonzero(lam.imag > 0)
    laid_out = (not len(pair) or pair[-1] + 1 < len(lam)) and 2 * len(pair) == np.count_nonzero(lam.imag)
    if not (laid_out and np.array_equal(lam[pair + 1], lam[pair].conj())
            and np.array_equal(V[:, pair + 1], V[:, pair].conj())):
        return V, None
    R = V.real.copy()
    R[:, pair + 1] = V[:, pair].imag
    return R, pair


def _cond_of_real_form(R, pair):
    """``np.linalg.cond(V)`` (2-norm: the ratio of V's extreme singular values) from V's real form
    (`_real_form`): the singular values of ``Rs = V U``."""
    if pair is None:
        return float(np.linalg.cond(R))
    Rs = R.copy()
    Rs[:, np.concatenate([pair, pair + 1])] *= np.sqrt(2.0)
    s = sla.svd(Rs, compute_uv=False, overwrite_a=True, check_finite=False)
    with np.errstate(divide="ignore"):
        return float(s[0] / s[-1])


def _inverse_of_real_form(R, pair):
    """``V^-1`` (2m, 2m) complex from V's real form (`_real_form`): ``V^-1 = U Rs^-1 = T R^-1`` with
    ``T = [[1, -1j], [1, 1j]] / 2`` on each pair, i.e. a pair's rows are ``(r_k -+ 1j r_{k+1}) / 2``
    from R^-1's rows r."""
    if pair is None:
        return np.linalg.inv(R)
    Ri = sla.inv(R, check_finite=False)
    Vinv = Ri.astype(complex)
    Vinv[pair] = (Ri[pair] - 1j * Ri[pair + 1]) / 2
    Vinv[pair + 1] = Vinv[pair].conj()
    return Vinv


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
