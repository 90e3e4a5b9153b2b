"""The modal basis's eigen-solutions (mbej_fmu/basis.py) against the plain ones they replace: the
undamped modes against ``scipy.linalg.eigh(K, M)``, cond(V) and V^-1 from V's real form against
the complex ones, the basis solved per symmetry class against the whole problem solved at once."""
import numpy as np
import pytest
import scipy.linalg as sla

from mbej_fmu import basis
from mbej_fmu.assembly import MBEJModel
from mbej_fmu.params import MBEJParams


@pytest.fixture(scope="module")
def coarse():
    return MBEJModel(MBEJParams(n_el_cb=2, n_el_xb=1))


@pytest.fixture(scope="module")
def uneven():
    """Crossbeams placed unevenly along the CBs: only the mirror across the joint is a symmetry."""
    return MBEJModel(MBEJParams(n_el_cb=2, n_el_xb=1, x_xb1=0.5))


def _whole(model, f_cut, monkeypatch, method="auto"):
    """`basis._solve` with every DOF in one class (no symmetry used)."""
    with monkeypatch.context() as mp:
        mp.setattr(basis, "_symmetry_classes", lambda model: [(None, model.K, model.M, model.C)])
        return basis._solve(model, f_cut, method)


def _response(b, t):
    """The displacement of every DOF at t after a unit impulse on each (ndof, ndof): what the
    stepper's diagonal form computes, free of the modes' signs, order and degenerate rotations."""
    m = len(b["w2"])
    return b["phi"] @ np.real(b["Vz"][:m] * np.exp(b["lam"] * t) @ b["Vinv_f"]) @ b["phi"].T


@pytest.mark.parametrize("f_cut", [4000.0, np.inf])
def test_modes_are_those_of_eigh(coarse, f_cut):
    K, M = coarse.K, coarse.M
    w2, phi = basis._modes(K, M, f_cut)
    subset = {} if f_cut == np.inf else {"subset_by_value": [-np.inf, (2 * np.pi * f_cut) ** 2]}
    ref = sla.eigh(K, M, eigvals_only=True, **subset)
    assert len(w2) == len(ref) and np.all(np.diff(w2) >= 0)
    # eigh's bisection stops at eps times the largest eigenvalue: the lowest w2 ~1e-9 relative
    np.testing.assert_allclose(w2, ref, rtol=2e-8)
    np.testing.assert_allclose(phi.T @ M @ phi, np.eye(len(w2)), rtol=0, atol=1e-12)
    assert np.abs(K @ phi - M @ phi * w2).max() < 1e-13 * np.abs(K).max()


def test_modes_of_a_band_wider_than_the_mesh():
    """A mass matrix of any bandwidth (the band is found from its nonzeros), a dense one too."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((30, 30))
    M = a @ a.T + 30 * np.eye(30)
    K = np.diag(np.arange(1.0, 31.0))
    w2, phi = basis._modes(K, M, np.inf)
    np.testing.assert_allclose(w2, sla.eigh(K, M, eigvals_only=True), rtol=1e-12)
    np.testing.assert_allclose(phi.T @ M @ phi, np.eye(30), atol=1e-12)


@pytest.mark.parametrize("n", [40, 41])
def test_cond_and_inverse_from_the_real_form(n):
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n))
    lam, V = sla.eig(A)
    R, pair = basis._real_form(lam, V)
    assert pair is not None and np.isrealobj(R) and len(pair) > 0
    assert np.array_equal(R[:, pair] + 1j * R[:, pair + 1], V[:, pair])   # V's bits
    s = basis._singular_values(R, pair)
    np.testing.assert_allclose(s[0] / s[-1], np.linalg.cond(V), rtol=1e-12)
    np.testing.assert_allclose(basis._inverse_of_real_form(R, pair), np.linalg.inv(V), rtol=0,
                               atol=1e-12 * np.abs(np.linalg.inv(V)).max())


def test_real_eigenvalues_only():
    lam, V = sla.eig(np.diag([1.0, 2.0, 3.0]) + np.triu(np.ones((3, 3)), 1))
    R, pair = basis._real_form(lam, V)
    assert pair is not None and len(pair) == 0
    np.testing.assert_allclose(basis._inverse_of_real_form(R, pair), np.linalg.inv(V), atol=1e-14)


def _Q(model, cls):
    """A class's basis as a dense matrix (ndof, n_c)."""
    col, coef = cls
    Q = np.zeros((model.ndof, col.max() + 1))
    Q[np.arange(model.ndof), col] = coef
    return Q


def test_symmetry_classes(coarse, uneven):
    classes = basis._symmetry_classes(coarse)
    assert len(classes) == 4 and sum(len(c[1]) for c in classes) == coarse.ndof
    Qs = [_Q(coarse, c[0]) for c in classes]
    Q = np.hstack(Qs)
    np.testing.assert_allclose(Q.T @ Q, np.eye(coarse.ndof), atol=1e-15)     # orthonormal, complete
    for k, a in enumerate((coarse.K, coarse.M, coarse.C)):
        for (_, *projected), Qc in zip(classes, Qs):
            np.testing.assert_allclose(projected[k], Qc.T @ a @ Qc, rtol=0, atol=1e-14 * np.abs(a).max())
        between = Q.T @ a @ Q
        start = 0
        for Qc in Qs:                                                     # nothing between classes
            between[start:start + Qc.shape[1], start:start + Qc.shape[1]] = 0
            start += Qc.shape[1]
        assert np.abs(between).max() < 1e-13 * np.abs(a).max()
    assert len(basis._symmetry_classes(uneven)) == 2                      # across the joint only
    broken = MBEJModel(MBEJParams(n_el_cb=2, n_el_xb=1))
    d = broken.cb_dof(2, 0)                                  # CB 3 at x = 0: mirrored along the joint only
    broken.K[d, d] *= 1 + 1e-9
    assert len(basis._symmetry_classes(broken)) == 2
    d = broken.xb_dof(0, 0)                                  # XB 1's box at z_01: mirrored across the joint
    broken.C[d, d] += 1.0
    assert basis._symmetry_classes(broken)[0][0] is None


@pytest.mark.parametrize("which", ["coarse", "uneven"])
def test_classes_solve_the_whole_problem(which, request, monkeypatch):
    model = request.getfixturevalue(which)
    f_cut = model.p.f_cut
    b, w = basis._solve(model, f_cut, "auto"), _whole(model, f_cut, monkeypatch)
    assert b["method"] == w["method"] == "diag"
    np.testing.assert_allclose(b["w2"], w["w2"], rtol=2e-8)
    np.testing.assert_allclose(b["cond_V"], w["cond_V"], rtol=1e-6)
    for t in (1e-4, 1e-3):
        r, rw = _response(b, t), _response(w, t)
        assert np.abs(r - rw).max() < 1e-9 * np.abs(rw).max()
    flex = b["phi"] / b["w2"] @ b["phi"].T
    flex_w = w["phi"] / w["w2"] @ w["phi"].T
    assert np.abs(flex - flex_w).max() < 1e-8 * np.abs(flex_w).max()
    np.testing.assert_allclose(b["weld_modal"], basis._weld_full(model) @ b["phi"])
    # each mode in one class: C_r is zero between modes of different classes, exactly
    Q = [_Q(model, c[0]) for c in basis._symmetry_classes(model)]
    label = np.argmax([np.linalg.norm(q.T @ b["phi"], axis=0) for q in Q], axis=0)
    assert np.all(b["Cr"][label[:, None] != label[None, :]] == 0)
    assert len(set(label)) == len(Q)


def test_classes_without_modes_below_the_cut(coarse, monkeypatch):
    """f_cut just above the first natural frequency: one mode, in one class; the others have none.
    The mode is 0.07 % below the next (another class's): in the whole solution round-off mixes the
    two by ~eps times the largest eigenvalue over their gap, ~1e-8, hence the tolerance."""
    f_cut = float(coarse.natural_frequencies(1)[0]) * (1 + 1e-6)
    b, w = basis._solve(coarse, f_cut, "auto"), _whole(coarse, f_cut, monkeypatch)
    assert len(b["w2"]) == len(w["w2"]) == 1 and b["method"] == "diag" and b["Vz"].shape == (2, 1)
    np.testing.assert_allclose(b["w2"], w["w2"], rtol=1e-9)
    np.testing.assert_allclose(_response(b, 1e-3), _response(w, 1e-3), rtol=0,
                               atol=1e-7 * np.abs(_response(w, 1e-3)).max())


def test_every_mode_with_the_classes(coarse, monkeypatch):
    b, w = basis._solve(coarse, np.inf, "dense"), _whole(coarse, np.inf, monkeypatch, "dense")
    assert len(b["w2"]) == coarse.ndof and b["method"] == "dense" and np.isnan(b["cond_V"])
    np.testing.assert_allclose(b["w2"], w["w2"], rtol=2e-8)
