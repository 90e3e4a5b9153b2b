"""Fatigue of the centre-beam welds (issue 13): weld moments and stresses of the joint
(mbej_fmu.model, docs/model.md §8) and cycles and damage (master.evaluation.fatigue).

Each tolerance is justified in a one-line comment next to it.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from master.evaluation.fatigue import (AASHTO_THRESHOLD_KSI, KSI, FatigueOptions, cycles_to_failure, assess,
                            miner_damage, rainflow_cycles, reversals)
from cosim_common.parameters import ParameterError
from mbej_fmu.model import MBEJModel, modal_stepper, weld_stress
from mbej_fmu.params import N_CB, MBEJParams
from mbej_fmu.testloads import RL, RR, patch_crossing_window, patch_forces

X_WHEELS = np.array([5.93, 7.93, 6.0, 7.86])  # FL, FR, RL, RR paths for x_LR = 6 m (docs/model.md §7) [m]
P = 56.4e3  # static rear tire load (docs/model.md §7) [N]
MPA = 1e6  # [Pa]


@pytest.fixture(scope="module")
def default_model():
    return MBEJModel(MBEJParams())


@pytest.fixture(scope="module")
def default_stepper(default_model):
    return modal_stepper(default_model, 5e-5, X_WHEELS, 6.0)


def _point(i=2, F=P):
    """One downward point load F on CB i (0-based): array (1, N_CB)."""
    out = np.zeros((1, N_CB))
    out[0, i] = F
    return out


def _tmm_moments(EI, L, x_sup, k, x_load, F):
    """Closed form: moments [N m, sagging +] at the supports x_sup of a free-free Euler-Bernoulli
    beam (length L, bending stiffness EI) on point springs k to rigid ground under a downward
    point load F at x_load, by transfer matrices of the state (w, w', M, V) (exact between the
    point events: the homogeneous cubic), with M = V = 0 at both ends."""
    events = sorted([(x, "spring") for x in x_sup] + [(x_load, "load"), (L, "end")])

    def field(h):
        T = np.eye(4)
        T[0, 1:] = h, h * h / (2 * EI), h**3 / (6 * EI)
        T[1, 2:] = h / EI, h * h / (2 * EI)
        T[2, 3] = h
        return T

    def run(s0):
        s, x, at = np.array(s0, float), 0.0, {}
        for xe, kind in events:
            s[:4] = field(xe - x) @ s[:4]
            x = xe
            if kind == "spring":
                at[xe] = s[2]
                s[3] -= k * s[0]          # spring force -k w (up +) steps the shear
            elif kind == "load":
                s[3] -= F * s[4]          # downward load (the 5th entry carries the load scale)
        return s, at

    b, a1, a2 = run([0, 0, 0, 0, 1])[0], run([1, 0, 0, 0, 0])[0], run([0, 1, 0, 0, 0])[0]
    w0, t0 = np.linalg.solve([[a1[2], a2[2]], [a1[3], a2[3]]], [-b[2], -b[3]])
    at = run([w0, t0, 0, 0, 1])[1]
    return np.array([at[x] for x in x_sup])


# ----------------------------------------------------------------------------- 1. moments, statics
# load positions on CB 3: over XB 5 (a node), mid-span (a node 0.6 m from the bearings), inside
# the elements next to XB 5 and XB 7 (the default RR wheel path 7.86 m), on the overhang
LOADS = (5.4, 6.0, 5.47, 7.86, 0.3)


def test_weld_moment_matches_the_continuous_beam_on_elastic_supports():
    """Rigid crossbeams and box bearings (x 1e6): CB 3 is a free-free beam on ten springs k1."""
    errors = {}
    for scale in (1e4, 1e6):
        p = MBEJParams(I_H=3.0e-6 * scale, k2=1.0e8 * scale)
        model = MBEJModel(p)
        for x in LOADS:
            u = model.static_solve(_point(), [x])
            exact = _tmm_moments(p.E * p.I_Z, p.L_Z, p.x_xb(), p.k1, x, P)
            got = model.weld_moments(u, _point(), [x])[:, 2]
            errors[scale, x] = np.abs(got - exact).max() / np.abs(exact).max()
            if scale == 1e6 and x in (5.47, 7.86):
                plain = model.weld_moments(u)[:, 2]   # nodal curvature only, no in-element term
                # the check can fail: the load inside the adjacent element is missed by ~30 %
                assert np.abs(plain - exact).max() / np.abs(exact).max() > 0.1
    # residual XB compliance at x 1e6 is ~4e-6 of the support's (measured 3.7e-6 at 7.86 m)
    assert max(e for (s, _), e in errors.items() if s == 1e6) < 1e-5, errors
    # and it is that compliance (not the moment recovery): the error falls ~100-fold per 100-fold
    for x in LOADS:
        assert 50 < errors[1e4, x] / errors[1e6, x] < 200, errors


def test_weld_moment_equals_statics_of_the_fe_bearing_forces_at_any_mesh():
    """Default joint (coupled crossbeams): the moment over XB j is the statics of the forces on
    the free-free CB to its left (bearing forces of the FE solve, load), at every mesh."""
    for n_el in (1, 8):
        model = MBEJModel(MBEJParams(n_el_cb=n_el))
        p = model.p
        for x in LOADS:
            u = model.static_solve(_point(), [x])
            F_H, _ = model.bearing_forces(u, None)
            xj = p.x_xb()
            statics = np.array([np.sum(F_H[:j, 2] * (xj[j] - xj[:j]))
                                - (P * (xj[j] - x) if x < xj[j] else 0.0) for j in range(p.n_xb)])
            got = model.weld_moments(u, _point(), [x])[:, 2]
            # Hermite elements are nodally exact and the in-element term exact: round-off only
            assert np.abs(got - statics).max() < 1e-9 * np.abs(statics).max(), (n_el, x)


def test_plain_nodal_curvature_converges_at_first_order():
    """Without the in-element term a load inside the adjacent element at a fixed fraction of it
    (here 1/3) leaves an error P h xi (1 - xi)^2 / 2: first order in h (the term removes it)."""
    err = []
    for n_el in (4, 8, 16):
        model = MBEJModel(MBEJParams(n_el_cb=n_el))
        x = 5.4 + model.p.s_xb / n_el / 3
        u = model.static_solve(_point(), [x])
        exact = model.weld_moments(u, _point(), [x])[4, 2]
        err.append(abs(model.weld_moments(u)[4, 2] - exact))
        xi, h = 1 / 3, model.p.s_xb / n_el
        # the closed form of the missing fixed-end moment, to round-off
        assert err[-1] == pytest.approx(P * h * xi * (1 - xi) ** 2 / 2, rel=1e-9)
    assert err[0] / err[1] == pytest.approx(2.0, rel=1e-9)  # first order: halves with h
    assert err[1] / err[2] == pytest.approx(2.0, rel=1e-9)


def test_stepper_weld_outputs_are_exact_in_a_static_state(default_model, default_stepper):
    F = np.zeros((4, N_CB))
    F[RL, 2], F[RR, 2], F[0, 1] = P, P, 3.0e4  # RR at 7.86 m lies inside the element next to XB 7
    u = default_model.static_solve(F, X_WHEELS)
    M = default_model.weld_moments(u, F, X_WHEELS)
    F_H, _ = default_model.bearing_forces(u, None)
    s = default_stepper
    s.set_static(F)
    for _ in range(3):  # the static state is the fixed point of the step
        # static share of the truncated modes and fixed-end term: exact up to round-off
        np.testing.assert_allclose(s.weld_moments(), M, rtol=0, atol=1e-9 * np.abs(M).max())
        np.testing.assert_allclose(s.weld_bearing_forces(), F_H, rtol=0, atol=1e-9 * np.abs(F_H).max())
        s.step(F)
    # the check can fail: the modal rows alone miss 4.5 % of the largest moment here (5-30 %
    # of single loads' moments at 4 kHz)
    q_only = (s._Cweld @ s._z).real[:M.size].reshape(M.shape)
    assert np.abs(q_only - M).max() > 0.02 * np.abs(M).max()
    # stress formula: default section 2 I_Z / HZ, no bearing-force term
    p = default_model.p
    np.testing.assert_allclose(s.weld_stresses(), M / (2 * p.I_Z / p.HZ), rtol=1e-12,
                               atol=1e-9 * np.abs(M).max() / p.section_modulus())
    q = p.replace(W_Z=1.5e-4, A_weld=2.0e-3)
    np.testing.assert_allclose(weld_stress(q, M, F_H), M / 1.5e-4 - F_H / 2.0e-3, rtol=1e-15)


# ----------------------------------------------------------------------------- 2. moments, dynamics
def _patch_crossing(stepper, v, tail=0.05, margin=0.3):
    """Weld moments and stresses (n, n_xb, N_CB) of a rear-axle patch crossing at speed v [m/s]
    (testloads.run_patch_crossing, recording the weld outputs), plus ``tail`` s after it."""
    p = stepper.model.p
    z0, T = patch_crossing_window(p, v, margin)
    n = int(np.ceil((T + tail) / stepper.dt))
    stepper.reset()
    M = np.empty((n, p.n_xb, N_CB))
    S = np.empty((n, p.n_xb, N_CB))
    for k in range(n):
        stepper.step(patch_forces(p, z0 + v * (k + 0.5) * stepper.dt))
        M[k], S[k] = stepper.weld_moments(), stepper.weld_stresses()
    return M, S


def test_weld_moment_mesh_convergence_over_a_crossing(default_stepper):
    """Ranges of the weld moments over a 60 km/h patch crossing, meshes 4/2, 8/2 (default), 16/4."""
    ranges = {}
    for n_el, stepper in ((4, None), (8, default_stepper), (16, None)):
        if stepper is None:
            stepper = modal_stepper(MBEJModel(MBEJParams(n_el_cb=n_el, n_el_xb=max(2, n_el // 4))),
                                   5e-5, X_WHEELS, 6.0)
        M, _ = _patch_crossing(stepper, 60 / 3.6)
        ranges[n_el] = M.max(0) - M.min(0)
    big = ranges[16] > 0.2 * ranges[16].max()  # the welds that matter for fatigue
    d48 = np.abs(ranges[4][big] / ranges[8][big] - 1).max()
    d816 = np.abs(ranges[8][big] / ranges[16][big] - 1).max()
    # default mesh within 1 % of the twice-finer one (measured 0.59 %; the governing weld 0.09 %)
    assert d816 < 1e-2, (d48, d816)
    # about second order (measured ratio 3.6; first order would give 2): slower than the deflection
    assert d48 / d816 > 2.8, (d48, d816)


# ----------------------------------------------------------------------------- 3. cycles, damage
def test_rainflow_gives_the_astm_e1049_cycles():
    history = [-2, 1, -3, 5, -1, 3, -4, 4, -2]  # ASTM E1049-85 Fig. 6
    r, c = rainflow_cycles(history)
    got = {float(x): float(c[r == x].sum()) for x in np.unique(r)}
    assert got == {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}  # ASTM E1049-85 Table 4
    # as one period of a repeating history: 5 -1 3 -4 4 -2 1 -3 5 closes (-1, 3), (-2, 1),
    # (4, -3) and then (5, -4): one full cycle each of 4, 3, 7 and 9
    r, c = rainflow_cycles(history, repeating=True)
    got = {float(x): float(c[r == x].sum()) for x in np.unique(r)}
    assert got == {3.0: 1.0, 4.0: 1.0, 7.0: 1.0, 9.0: 1.0}
    assert rainflow_cycles([1.0, 1.0, 1.0])[0].size == 0  # a constant history has no cycle


def test_the_numpy_reversals_are_the_rainflow_package_s_to_the_bit():
    """`reversals` replaces the package's Python loop: the same values for plateaus (runs of equal
    points, at the start, inside, at the end), monotone, constant and short series, and noise."""
    import rainflow
    g = np.random.default_rng(7)
    cases = [[], [1.0], [1.0, 2.0], [2.0, 2.0], [1.0, 1.0, 1.0], [0, 0, 1, 2, 2, 1, 1, 3, 3],
             [5, 5, 5, 4, 4, 6, 6, 6], [0, 1, 2, 3], [0, 1, 1, 0], [3, 2, 2, 2]]
    cases += [np.round(g.normal(size=n) * 3) for n in (3, 7, 50, 500)]   # many ties
    cases += [g.normal(size=2000).cumsum(), np.sin(np.linspace(0, 40, 4001)) * 1e8]
    for x in cases:
        want = [v for _, v in rainflow.reversals(np.asarray(x, float))]
        got = reversals(x)
        assert got.tolist() == want, x
    for rep in (False, True):  # and the cycles counted from them
        h = g.normal(size=3000).cumsum()
        r, c = rainflow_cycles(h, repeating=rep)
        if not rep:
            want = [(r_, c_) for r_, _, c_, _, _ in rainflow.extract_cycles(h) if r_ > 0]
            assert list(zip(r.tolist(), c.tolist())) == want


@pytest.mark.parametrize("opts", [FatigueOptions(), FatigueOptions(detail_category=90, gamma_Mf=1.35)])
def test_constant_amplitude_damage_equals_the_sn_closed_form(opts):
    c, d, lim = (v / (opts.gamma_Ff * opts.gamma_Mf) for v in opts.sn_limits())  # design limits
    n = 40
    mid = 0.5 * (d + lim)
    for dsig, closed in [(1.4 * c, n * 1.4**3 / 2e6), (mid, n / (5e6 * (d / mid) ** 5)), (0.9 * lim, 0.0)]:
        history = np.tile([dsig / 2, -dsig / 2], n)  # n cycles of range dsig about a zero mean
        r, k = rainflow_cycles(history, repeating=True)
        assert np.allclose(r, dsig, rtol=1e-15) and np.all(k == 1.0) and k.sum() == n
        # the same arithmetic in another order: round-off only
        assert miner_damage(r, k, opts) == pytest.approx(closed, rel=1e-12, abs=0)
    # the slopes meet: continuous at the constant-amplitude limit and the cut-off
    N = cycles_to_failure(np.array([d * (1 + 1e-12), d * (1 - 1e-12), lim * (1 + 1e-12)]), opts)
    assert N[0] == pytest.approx(5e6, rel=1e-9) and N[1] == pytest.approx(5e6, rel=1e-9)
    assert N[2] == pytest.approx(1e8, rel=1e-9) and np.isinf(cycles_to_failure([0.999 * lim], opts)[0])


def test_ranges_below_the_cut_off_add_nothing():
    opts = FatigueOptions()
    c, d, lim = opts.sn_limits()
    A, s = 0.6 * c, 0.9 * lim  # big cycles of range 1.2 c; small ones just below the cut-off
    big = np.tile([A, -A], 10)
    wiggly = np.tile([A, A - s, A, -A, -A + s, -A], 10)  # a small cycle at every peak and valley
    r0, k0 = rainflow_cycles(big, repeating=True)
    r1, k1 = rainflow_cycles(wiggly, repeating=True)
    assert k1.sum() == k0.sum() + 20 and np.isclose(r1, s, rtol=1e-12).sum() == 20  # counted ...
    assert miner_damage(r1, k1, opts) == miner_damage(r0, k0, opts) > 0  # ... and add nothing at all


def test_parked_vehicle_gives_no_damage(default_stepper):
    F = np.zeros((4, N_CB))
    F[RL, 2], F[RR, 3] = P, P
    s = default_stepper
    s.set_static(F)
    S = np.empty((200, 10, N_CB))
    for k in range(200):
        s.step(F)
        S[k] = s.weld_stresses()
    res = assess(S)
    assert np.abs(S).max() > 30 * MPA  # it is loaded (measured 49 MPa)
    # the exact transition keeps the static state to round-off (~1e-12 of the stress)
    assert max(max(row) for row in res["max_stress_range"]) < 1e-6 * np.abs(S).max()
    assert all(d == 0 for row in res["damage"] for d in row) and res["infinite_life"]
    assert res["crossings_to_failure"][5][2] is None
    # the check can fail: the same load put on suddenly from rest rings and damages
    s.reset()
    for k in range(200):
        s.step(F)
        S[k] = s.weld_stresses()
    assert max(max(row) for row in assess(S)["damage"]) > 0


def test_damage_rises_with_speed_where_the_stress_range_does(default_stepper):
    res = {}
    for kmh in (30, 90):
        _, S = _patch_crossing(default_stepper, kmh / 3.6)
        res[kmh] = assess(S)
        json.dumps(res[kmh], allow_nan=False)  # JSON-able as it stands
    rng = {k: np.array(r["max_stress_range"]) for k, r in res.items()}
    dmg = {k: np.array(r["damage"]) for k, r in res.items()}
    up = rng[90] > rng[30]
    assert up.sum() >= 30  # most welds see a larger range at 90 km/h (measured 36 of 50)
    assert np.all(dmg[90][up] >= dmg[30][up])  # where the range rises, the damage does not fall
    hit = up & (dmg[90] > 0)
    assert hit.sum() >= 5 and np.all(dmg[90][hit] > dmg[30][hit])  # and rises where there is any
    g30, g90 = res[30]["governing"], res[90]["governing"]
    # measured: XB 6 / CB 5 33.3 MPa, 2.1e-8 per crossing at 30 km/h; XB 6 / CB 1 46.4 MPa, 1.1e-7 at 90
    assert g90["max_stress_range"] > g30["max_stress_range"] and g90["damage"] > g30["damage"] > 0
    assert g90["crossings_to_failure"] == pytest.approx(1 / g90["damage"], rel=1e-12)
    # AASHTO C threshold 10 ksi = 69 MPa is above every range of this one-axle patch load
    assert res[90]["aashto_threshold"] == pytest.approx(10 * KSI) and res[90]["infinite_life"]


# ----------------------------------------------------------------------------- 4. the joint FMU
def test_fmu_weld_outputs_equal_the_physics(fmus_built, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from mbej_fmu import interface as mbej_if
    params = {"f_cut": 1500.0, "W_Z": 1.5e-4, "A_weld": 2.0e-3}  # fewer modes; both stress terms
    md = read_model_description(str(fmus_built["mbej"]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmus_built["mbej"]), str(tmp_path / "x")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="weld")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setReal([vr[k] for k in params], list(params.values()))
    f.exitInitializationMode()
    names_F = [f"F_{w}_{i}" for w in mbej_if.WHEELS for i in range(1, 6)]
    names_M = [f"M_{j}_{i}" for j in range(1, 11) for i in range(1, 6)]
    names_s = [f"sigma_{j}_{i}" for j in range(1, 11) for i in range(1, 6)]
    x0 = [mbej_if.X_WHEELS_START[w] for w in mbej_if.WHEELS]
    st = modal_stepper(MBEJModel(MBEJParams(**params)), 5e-5, x0, 6.0)
    h, n_steps = 1e-4, 400
    got, ref = np.empty((n_steps, 100)), np.empty((n_steps, 100))
    for n in range(n_steps):
        z = -0.1 + 16.67 * n * h  # a moving rear-axle patch load, 0.3 m behind a front one
        F = patch_forces(st.model.p, z - 0.3) + patch_forces(st.model.p, z, F=3.2e4, wheels=(0, 1))
        f.setReal([vr[k] for k in names_F], list(F.ravel()))
        f.doStep(n * h, h)
        got[n] = f.getReal([vr[k] for k in names_M + names_s])
        st.step_n(F, 2)
        ref[n] = np.concatenate([st.weld_moments().ravel(), st.weld_stresses().ravel()])
    f.terminate()
    f.freeInstance()
    scale = np.abs(ref).max(axis=0)
    assert scale[:50].max() > 1e3 and scale[50:].max() > 20 * MPA  # the welds were loaded
    # the FMU runs the same numpy code in the same order: round-off of reordering only
    assert np.max(np.abs(got - ref) / scale) <= 1e-12
    assert np.abs(ref[:, 50:] - ref[:, :50] / 1.5e-4).max() > 1e-3 * scale[50:].max()  # F_H term on


# ----------------------------------------------------------------------------- 5. bad input
@pytest.mark.parametrize("change, name", [({"W_Z": -1e-4}, "W_Z"), ({"W_Z": float("nan")}, "W_Z"),
                                          ({"A_weld": -1e-3}, "A_weld")])
def test_bad_section_refused_with_the_parameter_named(change, name):
    with pytest.raises(ParameterError, match=rf"\b{name}\b") as e:
        MBEJParams(**change)
    assert e.value.name == name


@pytest.mark.parametrize("change, name", [({"detail_category": 75}, "detail_category"),
                                          ({"aashto_category": "F"}, "aashto_category"),
                                          ({"gamma_Mf": 0.0}, "gamma_Mf"),
                                          ({"aashto_load_factor": -1.75}, "aashto_load_factor"),
                                          ({"repeating": "yes"}, "repeating")])
def test_bad_fatigue_option_refused_with_the_option_named(change, name):
    with pytest.raises(ParameterError, match=rf"\b{name}\b") as e:
        FatigueOptions(**change)
    assert e.value.name == name
    with pytest.raises(ParameterError, match="detail_categry"):
        FatigueOptions.from_dict({"detail_categry": 71})


def test_defaults_and_thresholds():
    o = FatigueOptions()
    c, d, lim = o.sn_limits()
    assert (c, round(d / MPA, 1), round(lim / MPA, 1)) == (71 * MPA, 52.3, 28.7)  # EN 1993-1-9 Fig. 7.1
    assert AASHTO_THRESHOLD_KSI["C"] == 10.0 and o.aashto_threshold() == pytest.approx(68.95 * MPA, rel=1e-4)
    assert MBEJParams().section_modulus() == pytest.approx(2 * 5e-6 / 0.12, rel=1e-15)
    assert MBEJParams(W_Z=1.92e-4).section_modulus() == 1.92e-4
