"""The modal basis of the joint: the expensive part of a `stepper.ModalStepper` (plain numpy/scipy).

The undamped modes below f_cut, the reduced damping and the eigen-decomposition of the reduced
state matrix, the weld rows on the modes: ~0.1 s at the defaults (solved per symmetry class of the
joint, `_solve`; 0.87 s as one problem with scipy's drivers: benchmarks/bench_basis.py), and a
function of the joint's parameters only.  :func:`modal_basis` computes each once per process and keeps it
(read-only), and keeps it on disk for the next process (``basis_cache.py``).
"""
from __future__ import annotations

import numpy as np

from cosim_common.blas_threads import single_blas_thread
from cosim_common.parameters import one_of, require

from . import basis_cache

COND_MAX = 1e8     # largest cond(V) accepted by method="auto" for the diagonal form [-]
# largest asymmetry of M, C and K under a mirror taken for round-off (_symmetry_classes), relative to the
# matrix's largest entry: a symmetric joint's K and M are mirror images to their mesh's round-off
# (measured <= 6e-15), its C to the round-off of the full eigen-solution of the steel's damping (<=
# 4e-12 with zeta_s > 0; the dashpots alone: 0); a crossbeam moved by a micrometre is ~1e-6 [-]
SYMMETRY_RTOL = (1e-13, 1e-13, 1e-10)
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


def static_flexibility(model, x_out, x_in):
    """The full FE model's static flexibility between CB positions, ``R(x_out) K^-1 R(x_in)^T``
    ((N_CB p_out, N_CB p_in) [m/N]: the deflection of each CB at x_out under a unit upward force on
    each CB at x_in, `MBEJModel.influence`'s row order), kept on disk beside the bases (`basis_cache`,
    kind "flex", the same key with the positions): the static reference's check of the modal
    truncation at the monitor point.  Its one solve with ``K`` is scipy's Cholesky; read back, a
    warm run's command needs no scipy.linalg (0.16 s of import).  The same bits either way."""
    x_out = tuple(float(x) for x in np.atleast_1d(x_out))
    x_in = tuple(float(x) for x in np.atleast_1d(x_in))
    key = (model.p, 0.0, f"static_flexibility x_out={x_out!r} x_in={x_in!r}")
    path = basis_cache.path_of(key, "flex")
    got = basis_cache.load(path, key) if path is not None else None
    if got is not None:
        return got["G"]
    with single_blas_thread():
        G = model.influence(np.array(x_out)) @ model.static_solve_columns(np.array(x_in))
    if path is not None:
        basis_cache.save(path, key, {"G": G})
    return G


def _put_together(classes, ndof):
    """The whole joint's modes from its symmetry classes' (w2, phi, C_r): (w2 (m,) ascending, the place in
    them of each class's modes, phi (ndof, m), C_r (m, m); the class's own arrays where there is one)."""
    w2 = np.concatenate([c[0] for c in classes])
    m = len(w2)
    order = np.argsort(w2, kind="stable")
    at = np.empty(m, dtype=np.intp)
    at[order] = np.arange(m)                       # the place in the basis of each class's modes
    ends = np.cumsum([len(c[0]) for c in classes])
    places = [at[e - len(c[0]):e] for c, e in zip(classes, ends)]
    if len(classes) == 1:
        return w2[order], places, classes[0][1], classes[0][2]
    phi = np.empty((ndof, m))
    Cr = np.zeros((m, m))
    for (_, phi_c, Cr_c), i in zip(classes, places):
        phi[:, i] = phi_c
        Cr[np.ix_(i, i)] = Cr_c
    return w2[order], places, phi, Cr


def _solve(model, f_cut, method):
    """The computed part of a basis (what the cache stores): eigen-solutions and products.

    Solved per symmetry class of the joint (`_symmetry_classes`): the modes of a mirror-symmetric
    joint are symmetric or antisymmetric under each mirror and its damping couples no two classes,
    so the undamped modes, C_r and the eigen-decomposition of the state matrix fall apart into one
    problem per class, each a fraction of the whole (at the defaults 4 classes of 308, 227, 308 and
    227 DOFs, 90, 65, 87 and 63 of the 305 modes: an eigen-solution costs n^3, so ~1/14 of the whole
    one's flops).  The basis is the whole problem's to round-off, its modes in ascending order as
    before; ``Cr`` and V hold exact zeros between classes where the whole solution has round-off,
    and the kept eigenvalues ``lam`` (with ``Vz``, ``Vinv_f``, ``Vinv_q``) come class by class.
    Without a symmetry (crossbeams placed unevenly along the CBs: still the mirror across the
    joint) or with none, fewer and larger classes, down to the DOFs themselves.
    """
    classes = []    # per class: w2 (m_c,) ascending, phi (ndof, m_c), Cr (m_c, m_c)
    for cls, K, M, C in _symmetry_classes(model):
        w2, y = _modes(K, M, f_cut)
        classes.append((w2, _in_dofs(cls, y), _reduced(C, y)))
    w2, places, phi, Cr = _put_together(classes, model.ndof)
    require(len(w2) > 0, "f_cut", f_cut, "above the first natural frequency (no mode below it)", "")
    m = len(w2)
    b = {"w2": w2, "phi": phi, "Cr": Cr, "method": method, "cond_V": float("nan")}
    if method in ("auto", "diag"):
        # the state matrix of each class (in its own mode order), its eigenvalues, V in real form
        eigs = [(i, *_eig(w2_c, Cr_c)) for (w2_c, _, Cr_c), i in zip(classes, places) if len(i)]
        s = [_singular_values(R, pair) for _, _, _, R, pair in eigs]
        with np.errstate(divide="ignore"):   # V of all classes is block-diagonal: its singular values are theirs
            b["cond_V"] = float(max(v[0] for v in s) / min(v[-1] for v in s))
        b["method"] = "dense" if (method == "auto" and not b["cond_V"] < COND_MAX) else "diag"
        if b["method"] == "diag":
            lam, V, Vinv = _assembled(m, eigs)
            # keep one eigenvalue of each conjugate pair (and every real one); z = Re(Vk @ eta)
            real = np.abs(lam.imag) <= 1e-12 * np.abs(lam)
            keep = real | (lam.imag > 0)
            weight = np.where(real[keep], 1.0, 2.0)
            b.update(lam=lam[keep], Vz=V[:, keep] * weight, Vinv_f=Vinv[keep][:, m:], Vinv_q=Vinv[keep][:, :m])
    b["weld_modal"] = _weld_full(model) @ phi
    return b


def _symmetry_classes(model):
    """The joint's symmetry classes: ``[(basis, K_c, M_c, C_c)]`` with ``A_c = Q^T A Q`` (n_c x n_c)
    for the class's orthonormal basis Q (ndof x n_c) of displacements, given as ``(col, coef)``
    (ndof,): DOF d is ``coef[d]`` in column ``col[d]`` of Q (`_in_dofs`); or ``[(None, K, M, C)]``
    (one class: the DOFs themselves) for a joint without a mirror symmetry.

    A mirror of the mesh (`MBEJModel.mirrors`, a signed permutation P of the DOFs) is a symmetry
    when it maps M, C and K onto themselves: ``P A P^T = A`` to round-off (`SYMMETRY_RTOL`, of A's
    largest entry).  The mirrors commute and are their own inverses, so k symmetries make a group
    of 2^k elements and 2^k classes, the displacements that each symmetry maps onto +-themselves.
    A DOF and its images are an orbit; a class's Q has a column for each orbit on which it is not
    zero, the orbit's first DOF's unit vector projected onto the class, normalised (entries
    +-1/sqrt(2), +-1/2 or 1): each DOF is in one column of each class at most, and the columns
    follow the DOFs' order, so a class's mass matrix stays banded (bandwidth 3).  An invariant A
    has ``Q_c^T A Q_d = 0`` between classes.  The products are sums over A's nonzeros (banded
    beams and the bearings: ~6000 of 1.1 million at the defaults).
    """
    n = model.ndof
    mats = [_nonzeros(a) for a in (model.K, model.M, model.C)]
    group = [(np.arange(n), np.ones(n), 0)]        # elements: (perm, sign, which symmetries, as bits)
    k = 0
    for perm, sign in model.mirrors().values():
        if all(_invariant(perm, sign, *a, rtol) for a, rtol in zip(mats, SYMMETRY_RTOL)) and all(
                np.array_equal(perm[p], p[perm]) and np.array_equal(sign[p] * s, s[perm] * sign) for p, s, _ in group):
            group += [(perm[p], s * sign[p], bits | 1 << k) for p, s, bits in group]   # it, after each element
            k += 1
    if len(group) == 1:
        return [(None, model.K, model.M, model.C)]
    first = np.unique(np.min([p for p, _, _ in group], axis=0))    # the first DOF of each orbit
    orbit = np.empty(n, dtype=np.intp)
    for p, _, _ in group:
        orbit[p[first]] = np.arange(len(first))
    classes = []
    for c in range(len(group)):                    # class c: symmetry i maps it onto (-1)^(bit i of c)
        raw = np.zeros(n)                          # sum over the group of character x image of e_first
        for p, s, bits in group:
            np.add.at(raw, p[first], (-1.0) ** bin(bits & c).count("1") * s[first])
        norm = np.sqrt(np.bincount(orbit, raw * raw, minlength=len(first)))
        on = norm > 0
        col = np.maximum(np.cumsum(on) - 1, 0)[orbit]   # (a DOF off the class: coef 0, any column)
        coef = np.divide(raw, norm[orbit], out=np.zeros(n), where=on[orbit])
        m_c = int(on.sum())
        projected = [np.bincount(col[r] * m_c + col[cc], coef[r] * coef[cc] * v, minlength=m_c * m_c).reshape(m_c, m_c)
                     for _, r, cc, v, _ in mats]
        classes.append(((col, coef), *projected))
    assert sum(len(cl[1]) for cl in classes) == n
    return classes


def _in_dofs(cls, y):
    """``Q y`` (ndof, k): the class's displacements ``y`` (n_c, k) on the DOFs (`_symmetry_classes`)."""
    if cls is None:
        return y
    col, coef = cls
    return coef[:, None] * y[col]


def _nonzeros(a):
    """(a, rows, cols, values, largest magnitude) of the nonzeros of the square ``a``."""
    at = np.flatnonzero(a != 0)
    rows = at // len(a)
    return a, rows, at - rows * len(a), a.ravel()[at], max(a.max(initial=0.0), -a.min(initial=0.0))


def _invariant(perm, sign, a, rows, cols, values, scale, rtol):
    """Whether the signed permutation (perm, sign) maps ``a`` (of these nonzeros) onto itself to
    ``rtol * scale``: ``a[perm[r], perm[c]] = sign[r] sign[c] a[r, c]``.  The nonzeros are enough
    for an involution (a zero mapped onto a nonzero is that nonzero mapped onto the zero)."""
    return bool(np.all(np.abs(a[perm[rows], perm[cols]] - sign[rows] * sign[cols] * values) <= rtol * scale))


def _eig(w2, Cr):
    """Eigenvalues, V and V's real form (`_real_form`) of the state matrix of (w2, Cr)."""
    import scipy.linalg as sla
    lam, V = sla.eig(_state_matrix(w2, Cr), check_finite=False, overwrite_a=True)
    return (lam, V, *_real_form(lam, V))


def _assembled(m, eigs):
    """The eigenvalues (2m,), V and V^-1 (2m, 2m) of the whole state matrix from those of its
    classes, ``eigs`` [(places of the class's modes in the basis, lam, V, R, pair)]: each class's
    eigenvectors on its own modal displacements and velocities, zero elsewhere."""
    if len(eigs) == 1 and np.array_equal(eigs[0][0], np.arange(m)):
        _, lam, V, R, pair = eigs[0]
        return lam, V, _inverse_of_real_form(R, pair)
    V = np.zeros((2 * m, 2 * m), complex)
    Vinv = np.zeros((2 * m, 2 * m), complex)
    start = 0
    for i, lam_c, V_c, R, pair in eigs:
        rows, cols = np.concatenate([i, m + i]), np.arange(start, start + len(lam_c))
        V[np.ix_(rows, cols)] = V_c
        Vinv[np.ix_(cols, rows)] = _inverse_of_real_form(R, pair)
        start += len(lam_c)
    return np.concatenate([e[1] for e in eigs]), V, Vinv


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
      rotations' modes): eigh's lowest w2 were up to 2e-9 off (relative; 1e-8 with 7 crossbeams),
      these are a few 1e-10 off, the median mode 1e-13 instead of 2e-12 (against the Rayleigh
      quotients of the modes in extended precision).

    The same modes to round-off, a mode to its sign (and to a rotation inside a degenerate pair,
    which the reduced model does not see); benchmarks/bench_basis.py measures the parts.
    """
    from scipy.linalg import lapack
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


def _singular_values(R, pair):
    """V's singular values, descending, from its real form (`_real_form`): those of ``Rs = V U``
    (``np.linalg.cond(V)`` is the first over the last)."""
    import scipy.linalg as sla
    if pair is None:
        return np.linalg.svd(R, compute_uv=False)
    Rs = R.copy()
    Rs[:, np.concatenate([pair, pair + 1])] *= np.sqrt(2.0)
    return sla.svd(Rs, compute_uv=False, overwrite_a=True, check_finite=False)


def _inverse_of_real_form(R, pair):
    """``V^-1`` (2m, 2m) complex from V's real form (`_real_form`): ``V^-1 = U Rs^-1 = T R^-1`` with
    ``T = [[1, -1j], [1, 1j]] / 2`` on each pair, i.e. a pair's rows are ``(r_k -+ 1j r_{k+1}) / 2``
    from R^-1's rows r."""
    import scipy.linalg as sla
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
