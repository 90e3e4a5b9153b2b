"""Verification of the MBEJ physics (mbej_fmu.params, mbej_fmu.model) — docs/model.md §4, §5.

Each tolerance is justified in a one-line comment next to it.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from cosim_common.zhai import integrate_linear, spectral_radius
from mbej_fmu.model import MBEJModel, modal_stepper, rows_to_wi, wi_to_rows
from mbej_fmu.params import N_CB, MBEJParams
from mbej_fmu.testloads import RL, RR, patch_crossing_window, patch_forces, run_patch_crossing

X_WHEELS = np.array([5.93, 7.93, 6.0, 7.86])  # FL, FR, RL, RR paths for x_LR = 6 m (docs/model.md §7) [m]
P = 5.0e4  # test point load [N]


@pytest.fixture(scope="module")
def default_model():
    return MBEJModel(MBEJParams())


@pytest.fixture(scope="module")
def coarse_model():
    # small enough for dense Zhai integration of the full model at its stability limit
    return MBEJModel(MBEJParams(n_el_cb=2, n_el_xb=1))


def _point(i, n=1, w=0, F=P):
    """Load array (n, N_CB) with a downward F at position w on CB i (0-based)."""
    out = np.zeros((n, N_CB))
    out[w, i] = F
    return out


def _deflection(model, x, i=2):
    """Deflection of CB i at x under P on CB i at x [m]."""
    u = model.static_solve(_point(i), [x])
    return (model.influence([x]) @ u)[i]


# ----------------------------------------------------------------------------- 1. mesh
def test_mesh_convergence_static_and_frequencies(default_model):
    p = default_model.p
    fine = MBEJModel(p.replace(n_el_cb=2 * p.n_el_cb, n_el_xb=2 * p.n_el_xb))
    # mid-span (a node), over XB 5 (a node), and off-node points on CB 3 and CB 1
    for x, i in [(6.0, 2), (5.4, 2), (6.13, 2), (0.25, 0), (7.86, 4)]:
        a, b = _deflection(default_model, x, i), _deflection(fine, x, i)
        assert abs(a / b - 1) < 5e-3, (x, i, a, b)  # docs/model.md §4 criterion: 0.5 %
    fa, fb = default_model.natural_frequencies(5), fine.natural_frequencies(5)
    assert np.all(np.abs(fa / fb - 1) < 5e-3), (fa, fb)  # docs/model.md §4 criterion: 0.5 %
    # the criterion is not empty: the coarsest mesh is measurably off at an off-node point
    coarse = MBEJModel(p.replace(n_el_cb=1, n_el_xb=1))
    assert abs(_deflection(coarse, 6.13) / _deflection(fine, 6.13) - 1) > 1e-4


# ----------------------------------------------------------------------------- 2. exact cases
def test_two_crossbeams_closed_form():
    """CB simply supported on 2 XBs at its ends: every compliance in series has a closed form."""
    p = MBEJParams(n_xb=2, x_xb1=0.0, s_xb=12.0, n_el_cb=24, n_el_xb=2)
    model = MBEJModel(p)
    Lh = p.W + 2 * p.c_box  # XB length [m]
    z = p.z_axes() + p.c_box  # CB axes measured from XB end 1 [m]
    for i, x in [(2, 6.0), (1, 4.0), (4, 10.5)]:  # nodes of the 24-element mesh
        a, b = x, p.L_Z - x
        R = np.array([P * b / p.L_Z, P * a / p.L_Z])  # reactions at XB 1 (x=0) and XB 2 (x=L)
        ah, bh = z[i], Lh - z[i]
        # XB on end springs k2, load R at distance ah: bending + interpolated spring settlement
        c_xb = ah**2 * bh**2 / (3 * p.E * p.I_H * Lh) + (bh**2 + ah**2) / (Lh**2 * p.k2)
        s = R / p.k1 + R * c_xb  # settlement of the two CB supports [m]
        exact = -(P * a**2 * b**2 / (3 * p.E * p.I_Z * p.L_Z) + (b * s[0] + a * s[1]) / p.L_Z)
        got = _deflection(model, x, i)
        assert abs(got / exact - 1) < 1e-9, (i, x, got, exact)  # Hermite beams are nodally exact: round-off only


def _rigid_reference(p, i0, x0):
    """Independent 30-DOF model: rigid CBs (v, r) on k1 to rigid XBs (h, s) on k2; deflection at x0."""
    n_xb = p.n_xb
    nd = 2 * N_CB + 2 * n_xb
    K = np.zeros((nd, nd))
    xc, zc = p.L_Z / 2, p.W / 2
    for j, xj in enumerate(p.x_xb()):
        for i, zi in enumerate(p.z_axes()):
            a = np.zeros(nd)
            a[2 * i], a[2 * i + 1] = 1.0, xj - xc
            a[2 * N_CB + 2 * j], a[2 * N_CB + 2 * j + 1] = -1.0, -(zi - zc)
            K += p.k1 * np.outer(a, a)
        for z0 in p.z_box():
            a = np.zeros(nd)
            a[2 * N_CB + 2 * j], a[2 * N_CB + 2 * j + 1] = 1.0, z0 - zc
            K += p.k2 * np.outer(a, a)
    f = np.zeros(nd)
    f[2 * i0], f[2 * i0 + 1] = -P, -P * (x0 - xc)
    u = np.linalg.solve(K, f)
    return u[2 * i0] + u[2 * i0 + 1] * (x0 - xc)


def test_rigid_beam_limit_matches_independent_rigid_body_model():
    # a CB on k1 every 1.2 m is a beam on a foundation 0.54 m long in its own terms, so the
    # relative bending compliance is ~2.4e3 / scale (measured 2.4e-2 at 1e5): approach the limit
    errors = {}
    for scale in (1e6, 1e7):
        p = MBEJParams(I_Z=5.0e-6 * scale, I_H=3.0e-6 * scale)
        model = MBEJModel(p)
        errors[scale] = [abs(_deflection(model, x0, i0) / _rigid_reference(p, i0, x0) - 1)
                         for i0, x0 in [(2, 6.0), (0, 1.3), (4, 11.9)]]
    # 2.4e-4 expected at scale 1e7; round-off cond(K) eps ~ 1e-4: 1e-3 covers both
    assert max(errors[1e7]) < 1e-3, errors
    # and the error is the bending share: it falls about tenfold with a tenfold stiffer beam
    for e6, e7 in zip(errors[1e6], errors[1e7]):
        assert 5 < e6 / e7 < 20, errors


def test_static_equilibrium_of_bearing_forces(default_model):
    F = np.zeros((4, N_CB))
    F[RL] = [1e4, 3e4, 0.0, 2e4, 5e3]
    F[RR, 3] = 4e4
    u = default_model.static_solve(F, X_WHEELS)
    F_H, F_0 = default_model.bearing_forces(u, np.zeros_like(u))
    assert F_H.shape == (default_model.p.n_xb, N_CB) and F_0.shape == (default_model.p.n_xb, 2)
    total = F.sum()
    assert abs(F_H.sum() / total - 1) < 1e-9  # equilibrium: round-off of a well-conditioned solve
    assert abs(F_0.sum() / total - 1) < 1e-9  # equilibrium: round-off of a well-conditioned solve
    # each CB carries its own load through its sliding bearings
    np.testing.assert_allclose(F_H.sum(axis=0), F.sum(axis=0), rtol=0, atol=1e-9 * total)


def test_influence_rows_interpolate_a_cubic_exactly(default_model):
    """Hermite interpolation reproduces any cubic; rows are CB-major (i * p + w)."""
    m = default_model
    xn = m.x_nodes_cb
    u = np.zeros(m.ndof)
    coef = [(1e-3, -2e-4, 3e-5, -1e-6), (0, 1e-4, 0, 2e-6)]  # CB 2 and CB 4 fields
    for i, (c0, c1, c2, c3) in zip((1, 3), coef):
        u[m._cb_slice(i)][0::2] = c0 + c1 * xn + c2 * xn**2 + c3 * xn**3
        u[m._cb_slice(i)][1::2] = c1 + 2 * c2 * xn + 3 * c3 * xn**2
    x = np.array([0.0, 0.37, 6.0, 7.77, 12.0])
    Y = rows_to_wi(m.influence(x) @ u, len(x))
    for i, (c0, c1, c2, c3) in zip((1, 3), coef):
        np.testing.assert_allclose(Y[:, i], c0 + c1 * x + c2 * x**2 + c3 * x**3, rtol=1e-12, atol=1e-18)  # exact up to round-off
    assert np.all(Y[:, [0, 2, 4]] == 0)
    np.testing.assert_array_equal(rows_to_wi(wi_to_rows(Y), len(x)), Y)


# ----------------------------------------------------------------------------- 3. stepper
def _zhai_crossing(model, dt_m):
    """Full-model Zhai crossing at the stability-checked step; wheel displacements at t = k dt_m."""
    w_max = np.sqrt(sla.eigh(model.K, model.M, eigvals_only=True)[-1])
    dt = 1.6 / w_max  # 0.8 of the undamped limit 2 / w_max, then verified below
    dt = dt_m / np.ceil(dt_m / dt)  # an integer number of Zhai steps per modal step
    assert spectral_radius(model.M, model.C, model.K, dt) <= 1 + 1e-9  # stable (non-proportional damping)
    p = model.p
    z0, T = patch_crossing_window(p)
    n_m = int(np.ceil(T / dt_m))
    ratio = int(round(dt_m / dt))
    L = model.influence(X_WHEELS)

    def force(t):
        return -L.T @ wi_to_rows(patch_forces(p, z0 + 60 / 3.6 * t))

    _, X, _ = integrate_linear(model.M, model.C, model.K, force, np.zeros(model.ndof),
                               np.zeros(model.ndof), dt, n_m * ratio)
    Y = (X[ratio::ratio] @ L.T)  # (n_m, 20) CB-major
    return np.stack([rows_to_wi(y, 4) for y in Y])


def test_modal_stepper_agrees_with_zhai_full_model(coarse_model):
    dt_m = 2e-5  # modal step [s]; its midpoint force sampling is second order
    Yz = _zhai_crossing(coarse_model, dt_m)
    s = modal_stepper(coarse_model, dt_m, X_WHEELS, 6.0)
    _, Ym, _ = run_patch_crossing(s, coarse_model.p)
    peak = np.abs(Yz).max()
    err = np.abs(Ym - Yz).max() / peak
    # f_cut was chosen so truncation changes the default mesh's peaks by < 1e-3 (README study);
    # this coarse mesh has fewer modes above the cut-off, so the history must also stay within 1e-3
    assert err < 1e-3, err
    # per-beam peaks under the rear wheels, the quantity the impact factors use
    for w in (RL, RR):
        rel = np.abs(Ym[:, w].min(0) / Yz[:, w].min(0) - 1)
        assert np.all(rel < 1e-3), (w, rel)  # the < ~0.1 % peak change chosen for f_cut (docs/model.md §5)
    # all modes kept: only the O(dt^2) Zhai / hold errors remain, far below the truncation error
    s_all = modal_stepper(coarse_model, dt_m, X_WHEELS, 6.0, f_cut=np.inf)
    _, Ya, _ = run_patch_crossing(s_all, coarse_model.p)
    # (w dt)^2 / 24 = 1.6e-5 for 500 Hz content at the 2e-5 s midpoint hold; Zhai at <= dt/4 adds < 1/16 of it
    assert np.abs(Ya - Yz).max() / peak < 2e-5


def test_modal_static_limit():
    # zeta_s > 0: with only bearing dashpots the CB modes with nodes at every bearing are undamped
    model = MBEJModel(MBEJParams(zeta_s=0.02))
    F = np.zeros((4, N_CB))
    F[RL, 2], F[RR, 3] = 5.6e4, 3.0e4
    u = model.static_solve(F, X_WHEELS)
    y_static = rows_to_wi(model.influence(X_WHEELS) @ u, 4)
    s = modal_stepper(model, 5e-5, X_WHEELS, 6.0)
    s.step_n(F, 100_000)  # 5 s: exp(-zeta w t) = exp(-0.02 * 274 * 5) < 1e-11 for the lowest mode
    scale = np.abs(y_static).max()
    # truncated modes miss their static share: < 1e-3 of the peak (same bound as the dynamic peaks)
    assert np.abs(s.y - y_static).max() / scale < 1e-3
    assert np.abs(s.y - y_static).max() / scale > 1e-7  # the truncation is real, the test can fail
    assert np.abs(s.ydot).max() < 1e-12  # at rest: transient decayed to < 1e-11 of ~1e-2 m/s [m/s]
    F_H, F_0 = s.bearing_forces()
    assert abs(F_0.sum() / F.sum() - 1) < 1e-3  # equilibrium of the truncated basis, same bound
    s.static_correction = True  # the optional residual-flexibility term restores the static share
    np.testing.assert_allclose(s.y, y_static, rtol=0, atol=1e-9 * scale)  # exact statically: round-off
    np.testing.assert_allclose(s.y_monitor, rows_to_wi(model.influence([6.0]) @ u, 1)[0],
                               rtol=0, atol=1e-9 * scale)


def test_step_n_and_methods_agree(coarse_model):
    F = np.zeros((4, N_CB))
    F[RL, 1] = 4e4
    a = modal_stepper(coarse_model, 5e-5, X_WHEELS, 6.0)
    b = modal_stepper(coarse_model, 5e-5, X_WHEELS, 6.0, method="dense")
    assert a.method == "diag" and a.cond_V < a.COND_MAX
    for _ in range(37):
        a.step(F)
    b.step_n(F, 37)
    c = modal_stepper(coarse_model, 5e-5, X_WHEELS, 6.0)
    c.step_n(F, 37)
    scale = np.abs(a.y).max()
    # same exact transition computed three ways: round-off times cond(V) (~1e5) at most
    assert np.abs(a.y - b.y).max() < 1e-9 * scale
    assert np.abs(a.y - c.y).max() < 1e-9 * scale
    assert np.abs(a.ydot - b.ydot).max() < 1e-9 * np.abs(a.ydot).max()
    assert a.t == 37 * 5e-5 and a.n_steps == 37


def test_a_free_decay_leaves_no_subnormal_modal_coordinates(default_model):
    """A loaded joint left to decay (the vehicle gone, as in a 10 km/h reference's run-out) runs
    its damped modal coordinates down past 1e-308; subnormal numbers make each product ~100x
    slower, so the stepper sets coordinates below TINY to zero.  The outputs are those of a
    stepper that never flushes, to the absolute size of what was dropped."""
    F = np.zeros((4, N_CB))
    F[RL, 0], F[RR, 1] = 5e4, 4e4
    a = modal_stepper(default_model, 3e-4, X_WHEELS, 6.0)
    b = modal_stepper(default_model, 3e-4, X_WHEELS, 6.0)
    b.FLUSH_EVERY = 10 ** 12  # never
    tiny = np.finfo(float).tiny
    for st in (a, b):
        for _ in range(20):
            st.step(F)
        for _ in range(6000):  # 1.8 s of free decay
            st.step(np.zeros((4, N_CB)))
    zb = b._z.view(np.float64)
    assert ((zb != 0) & (np.abs(zb) < tiny)).any(), "the check needs subnormals without the flush"
    za = a._z.view(np.float64)
    assert not ((za != 0) & (np.abs(za) < tiny)).any()
    # what was dropped is < TINY per coordinate: the outputs differ by no more than that times the
    # largest output coefficient (|C| < 1e3 here)
    for name in ("y", "ydot", "y_monitor"):
        assert np.abs(getattr(a, name) - getattr(b, name)).max() <= 1e3 * a.TINY


def test_step_h_is_exact_for_any_length(coarse_model):
    """step_h with a length that is not a multiple of dt lands on the same state as step_n where
    the two grids meet (73 dt = 50 x 1.46 dt): one exact transition computed two ways, so
    round-off times cond(V) only; step_h(dt) is step bit for bit; both methods agree."""
    F = np.zeros((4, N_CB))
    F[RL, 2], F[RR, 1] = 5e4, 3e4
    for method in ("diag", "dense"):   # f_cut 1500 Hz: fewer modes, a cheaper expm for the dense form
        a = modal_stepper(coarse_model, 5e-5, X_WHEELS, 6.0, f_cut=1500.0, method=method)
        b = modal_stepper(coarse_model, 5e-5, X_WHEELS, 6.0, f_cut=1500.0, method=method)
        a.step_n(F, 73 * 3)
        for _ in range(150):
            b.step_h(F, 1.46 * 5e-5)
        assert b.t == pytest.approx(a.t, rel=1e-14) and b.n_steps == 0
        assert np.abs(a.y - b.y).max() < 1e-9 * np.abs(a.y).max()
        assert np.abs(a.ydot - b.ydot).max() < 1e-9 * np.abs(a.ydot).max()
        assert len(b._cache_h) == 1            # one length, one transition
    c, d = (modal_stepper(coarse_model, 5e-5, X_WHEELS, 6.0) for _ in range(2))
    for _ in range(5):
        c.step(F)
        d.step_h(F, 5e-5)
    assert np.array_equal(c.y, d.y) and c.t == d.t
    with pytest.raises(ValueError, match="h"):
        d.step_h(F, 0.0)


# ----------------------------------------------------------------------------- 4. state
def test_state_round_trip_is_bit_identical(default_model):
    rng = np.random.default_rng(1)
    forces = rng.uniform(0, 5e4, size=(60, 4, N_CB))
    s = modal_stepper(default_model, 5e-5, X_WHEELS, 6.0)
    for F in forces[:30]:
        s.step(F)
    state = s.get_state()
    ref = []
    for F in forces[30:]:
        s.step(F)
        ref.append((s.y.copy(), s.ydot.copy(), s.y_monitor.copy()))
    t_ref = s.t
    for target in (s, modal_stepper(default_model, 5e-5, X_WHEELS, 6.0)):
        target.set_state(state)
        for F, (y, yd, ym) in zip(forces[30:], ref):
            target.step(F)
            assert np.array_equal(target.y, y) and np.array_equal(target.ydot, yd)
            assert np.array_equal(target.y_monitor, ym)
        assert target.t == t_ref
    state["z"][:] = 0  # the dict holds copies
    assert np.any(s.get_state()["z"] != 0)


def test_set_wheel_paths_consistent_with_influence(default_model):
    s = modal_stepper(default_model, 5e-5, X_WHEELS, 6.0)
    F = np.zeros((4, N_CB))
    F[RL, 2] = 5e4
    for _ in range(40):
        s.step(F)
    u, ud = s.displacement()
    new = np.array([1.0, 3.3, 6.6, 11.9])
    s.set_wheel_paths(new)
    L = default_model.influence(new)
    scale = np.abs(u).max()
    np.testing.assert_allclose(s.y, rows_to_wi(L @ u, 4), rtol=0, atol=1e-12 * scale)  # same state, round-off only
    np.testing.assert_allclose(s.ydot, rows_to_wi(L @ ud, 4), rtol=0, atol=1e-12 * np.abs(ud).max())
    ym = default_model.influence([6.0]) @ u
    np.testing.assert_allclose(s.y_monitor, ym, rtol=0, atol=1e-12 * scale)
    assert s.n_steps == 40  # state kept
    # loads now enter at the new paths: a static solve with the new paths is approached
    assert not np.allclose(s.y, rows_to_wi(default_model.influence(X_WHEELS) @ u, 4))


# ----------------------------------------------------------------------------- 5. validation
@pytest.mark.parametrize("change, name", [
    ({"k1": -1.0}, "k1"), ({"E": 0.0}, "E"), ({"c2": -5.0}, "c2"), ({"f_cut": 0.0}, "f_cut"),
    ({"n_el_cb": 0}, "n_el_cb"), ({"n_el_xb": 1.5}, "n_el_xb"), ({"n_xb": 1}, "n_xb"),
    ({"zeta_s": 1.0}, "zeta_s"), ({"rhoA_Z": float("nan")}, "rhoA_Z"),
    ({"x_xb1": 1.5}, "x_xb1"), ({"s_xb": 1.5}, "s_xb"), ({"c_box": -0.1}, "c_box"),
])
def test_validate_names_the_parameter(change, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        MBEJParams(**change)


def test_defaults_valid_and_geometry():
    p = MBEJParams()
    assert p.W == pytest.approx(0.76, rel=1e-12)  # 6 B + 5 BZ
    np.testing.assert_allclose(p.z_axes(), [0.1, 0.24, 0.38, 0.52, 0.66], rtol=1e-12)
    np.testing.assert_allclose(p.x_xb(), 0.6 + 1.2 * np.arange(10), rtol=1e-12)
    with pytest.raises(ValueError, match="dt"):
        modal_stepper(MBEJModel(MBEJParams(n_el_cb=1, n_el_xb=1)), 0.0, X_WHEELS, 6.0)


def test_a_shared_modal_basis_file_is_read_back_bit_for_bit(default_model, tmp_path, monkeypatch):
    """$MBEJ_BASIS_CACHE (a folder; the bases are kept on disk by default, mbej_fmu/basis_cache.py):
    the first process writes the basis there, the next reads it instead of solving the eigenproblem
    again; what it reads is the computed basis to the bit, and a damaged file is computed again,
    not trusted (more in tests/test_basis_cache.py)."""
    from mbej_fmu import basis as mm

    monkeypatch.setenv(mm.BASIS_CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(mm, "_BASES", {})
    computed = mm.modal_basis(default_model, 4000.0)
    (path,) = tmp_path.glob("basis_*.npz")
    mm._BASES.clear()
    read = mm.modal_basis(default_model, 4000.0)
    assert read is not computed and sorted(read) == sorted(computed)
    for k, v in computed.items():
        if isinstance(v, np.ndarray):
            assert read[k].dtype == v.dtype and read[k].tobytes() == v.tobytes(), k
        else:
            assert read[k] == v or (v != v and read[k] != read[k]), k  # cond_V may be NaN
    path.write_bytes(b"not a basis")
    mm._BASES.clear()
    again = mm.modal_basis(default_model, 4000.0)
    assert again["phi"].tobytes() == computed["phi"].tobytes()
