"""The joint-surface mechanisms of issue 9 (docs/model.md §3, "Joint-surface mechanisms"): bridging
of the gaps, the supported patch length, height offsets of the centre beams and the exit deck,
and the static reference y_s of master/engines/static_reference.py.

Each tolerance says where it comes from; where it is not obvious that a criterion can fail, the
test also shows a case where it does."""
import math
from dataclasses import replace

import numpy as np
import pytest

from grid_reference import grid_contact_gaps

from master.engines.static_reference import parked_state
from vehicle_fmu.model import Vehicle
from vehicle_fmu.params import N_CB, RunParams, SurfaceParams

from mechanism_helpers import (_sweep_static, _edges, _near_edges, COMBOS, F_S, GAPS, JP, R0, REF, SEGS, SP, STATES, VP, _closed,
                               _reference_module, _tire)  # noqa: F401


# --------------------------------------------------------------------------- defaults = today
@pytest.mark.parametrize("impl", ["python", "c"])
def test_defaults_reproduce_todays_contact_to_the_bit(impl):
    """bridging 0, no offsets, geometric patch: the contact of commit f524926 (stored before the
    mechanisms were added) over 300 wheel positions, heights, velocities and beam states per
    switch set, stored again (tests/data/mech_reference/, 2026-12-24) when the tread's asin became
    our own (pmath's, issue 29: the same bits on every platform) instead of glibc's: 1-ulp
    differences of asin moved 41 of 4 800 tire forces by at most 3e-15 of the largest (F_beam 7e-15,
    f_b 5e-15, acc_w 1e-14), every other value equal.  The default path does the same arithmetic as before, so the numbers are equal,
    not close; and the comparison sees a bridging of 0.001 (it can fail).  The compiled kernel
    (vehicle_fmu/c/) does the same contact arithmetic, to the bit too; only its accelerations
    sum the 7 x 7 products in another order than numpy's BLAS: round-off, 1e-13 of the largest."""
    from vehicle_fmu import kernel
    if impl == "c" and not kernel.status()["available"]:
        pytest.skip(f"no compiled kernel: {kernel.status()['reason']}")
    mod = _reference_module()
    ref = np.load(REF / "contact_sweep.npz")

    def make(bw):
        def build(belt, pv, v, z_start, dt):
            rp = RunParams(v=v, z_start=z_start, belt=belt, patch_variable=pv, dt=dt, bridging=bw,
                           patch_supported=False)
            return Vehicle(VP, SurfaceParams(dh_1=0.0, dh_2=0.0, dh_3=0.0, dh_4=0.0, dh_5=0.0, exit_step=0.0), rp,
                           impl=impl)
        return build

    new = mod.contact_sweep(make(0.0))
    for key in ref.files:
        if impl == "c" and key == "acc_w":
            np.testing.assert_allclose(new[key], ref[key], rtol=0, atol=1e-13 * np.abs(ref[key]).max(), err_msg=key)
        else:
            np.testing.assert_array_equal(new[key], ref[key], err_msg=key)
    bridged = mod.contact_sweep(make(1e-3))
    moved = np.abs(bridged["F_tire"] - ref["F_tire"]).max()
    assert moved > 1e-3  # N: a bridging of 0.001 shows


# --------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("pv,sup,bw", COMBOS)
def test_closed_forms_equal_brute_force_quadrature(pv, sup, bw):
    """Segment forces and lever-rule shares of bridged gaps against `grid_contact_gaps` (cells of
    dxi weighted by their exact fraction on each segment and gap, lever rule at the midpoint).
    The grid's error is first order in dxi and oscillates with where the cells fall: a cell holding
    a loaded-set end where the integrand jumps (by C dDelta/dt) is off by up to jump dxi / 2, and
    the supported length on the grid by up to dxi per end (~dxi / L ~ 1e-4 per mm... of F).  So
    the bound is 5 dxi / (1 m) of F at both dxi = 1e-5 and 1e-6 m: a wrong term in the closed
    forms (a missing edge jump, a lever arm off by a cell) would not scale down with dxi.  Two wheel
    states: patch ends set by Delta = 0 (wheel moving down), or by the damper (moving up)."""
    tire = _tire(2, True, pv, bw, sup)
    for y_w, ydot_w in STATES:
        F, _, out, _, gout, _, f, a = _closed(tire, y_w, ydot_w)
        assert F > 0.2 * F_S[2] and out[1] > 0 and out[2] > 0
        if bw > 0:
            assert gout[0][0] > 0 and gout[0][1] > 0 and gout[1][0] > 0  # bridged gaps are loaded
        for dxi in (1e-5, 1e-6):
            seg, shares, fg, L = grid_contact_gaps(tire, y_w, ydot_w, SEGS, GAPS, tire.f_b_static, dxi)
            e = [abs(p - q) for p, q in zip(seg, out)] + [abs(p - q) for s, g in zip(shares, gout) for p, q in zip(s, g)]
            assert max(e) < 5 * dxi * F, (dxi, max(e) / F)
            assert abs(fg - f) < dxi ** 2  # the largest cell value: (dxi/2)^2 / (2 r0) + slope dxi / 2
            assert abs(L - 2 * a) < 2 * dxi  # the grid's supported length: two partial cells at most
        if bw == 0:
            assert gout == [[0.0, 0.0]] * len(GAPS)


@pytest.mark.parametrize("pv,sup,bw", COMBOS)
def test_belt_newton_derivatives_are_exact(pv, sup, bw):
    """dF/d(c - f_b) of the whole tire and of each segment and gap share (the belt Newton moves each
    by its own derivative) against central differences of step h = 1e-7 m: truncation (h / f)^2
    ~ 3e-10 and round-off 1e-16 F / h ~ 3e-5 N/m, so 1e-7 of dF separates exact from approximate
    (a missing moving-edge term is ~1e-3 of dF here)."""
    tire = _tire(2, True, pv, bw, sup)
    h = 1e-7
    for y_w, ydot_w in STATES:
        F, dF, out, dout, gout, dgout, _, _ = _closed(tire, y_w, ydot_w)
        up = _closed(tire, y_w - h, ydot_w)  # the wheel down = c - f_b up
        dn = _closed(tire, y_w + h, ydot_w)
        assert abs((up[0] - dn[0]) / (2 * h) - dF) < 1e-7 * dF
        for k in range(len(SEGS)):
            assert abs((up[2][k] - dn[2][k]) / (2 * h) - dout[k]) < 1e-7 * dF
        for k in range(len(GAPS)):
            for j in range(2):
                assert abs((up[4][k][j] - dn[4][k][j]) / (2 * h) - dgout[k][j]) < 1e-7 * dF
        assert abs(sum(dout) + sum(sum(d) for d in dgout) - dF) < 1e-9 * dF


# --------------------------------------------------------------------------- bridging
def test_full_bridging_makes_the_flat_rigid_joint_flat_ground():
    """beta = 1, equal edge heights: the virtual surfaces close the gaps at deck height, so a tire at
    its static height carries F_Ts wherever it is, each gap edge included: the integrand is that of
    flat ground and so is the patch (f moves to the virtual maximum by beta).  Left: round-off of
    the segment sums (~1e-14) and the belt root (accepted to ~1e-12 relative), hence 1e-11.  The
    beta = 0 tire in the same sweep loses a quarter of its load, and its force moves by ~2e-5 F_Ts
    per 0.01 mm near the edges, which the beta = 1 tire does not by nine orders of magnitude."""
    v1 = Vehicle(VP, SP, RunParams(bridging=1.0))
    v0 = Vehicle(VP, SP, RunParams())
    for w in (0, 2):
        zs = np.sort(np.concatenate([_near_edges(SP, w), np.linspace(-0.3, SP.W + 0.3, 301)]))
        F1, Fb1 = _sweep_static(v1, w, zs)
        F0, _ = _sweep_static(v0, w, zs)
        assert np.abs(F1 / F_S[w] - 1).max() < 1e-11
        assert (F0 / F_S[w]).min() < 0.8  # the criterion can fail: without bridging the load drops
        # continuity at the edges, 0.01 mm steps: beta = 1 flat, beta = 0 sloped
        step1 = np.abs(np.diff(F1)).max() / F_S[w]
        near = np.abs(np.diff(zs)) < 1.1e-5
        step0 = np.abs(np.diff(F0))[near].max() / F_S[w]
        assert step1 < 1e-11 and step0 > 1e-5
        # the beams' shares move continuously too: a beam's force changes by about the load on
        # 0.01 mm of tread, 1e-5 F_Ts / 2a ~ 5e-5 F_Ts (up to 1.5 times that at the patch centre)
        stepb = np.abs(np.diff(Fb1, axis=0))[near].max() / F_S[w]
        assert stepb < 2e-4
        print(f"\nwheel {w}: beta 1 |F/F_Ts - 1| {np.abs(F1 / F_S[w] - 1).max():.1e}, beta 0 min F/F_Ts "
              f"{(F0 / F_S[w]).min():.3f}; largest change per 0.01 mm at an edge: beta 0 {step0:.1e}, "
              f"beta 1 {step1:.1e} (beam shares {stepb:.1e})")


@pytest.mark.parametrize("y_w,ydot_w", [(0.0, 0.0), (-0.004, -0.15), (0.003, 0.2)])
def test_fully_bridged_tire_centred_over_a_gap_equals_flat_ground(y_w, ydot_w):
    """Centred over gap 3 at any height and wheel velocity, beta = 1 on the rigid joint: the same
    force as on the approach deck far from the joint (see above for the 1e-11)."""
    veh = Vehicle(VP, SP, RunParams(bridging=1.0))
    z_gap = 2 * (SP.B + SP.BZ) + SP.B / 2
    for w in (0, 2):
        F, _, _, _ = veh.tire_contact(w, z_gap, y_w, ydot_w)
        F_flat, Fb_flat, _, _ = veh.tire_contact(w, -2.0, y_w, ydot_w)
        assert not Fb_flat.any()
        assert F == pytest.approx(F_flat, rel=1e-11)


def test_parked_tire_over_a_gap_is_in_equilibrium_and_splits_by_the_lever_rule():
    """Front axle parked centred over gap 2 (between CB 1 and CB 2), beta = 0.5, on the flexible
    joint: the coupled static solve balances the vehicle to 1e-9 of F_Ts (it reaches ~1e-14) and
    the vehicle, held on the solved beam displacements at v = 0, does not move (1e-9 m in 0.5 s);
    MINPACK's hybr, which takes over when Newton does not converge, finds the same state.
    The beam forces are those of a brute-force quadrature of the same state (segments plus the
    lever-rule shares of the virtual surfaces, dxi = 1e-5 m: first-order error < 5e-5 of F)."""
    rp = RunParams(bridging=0.5, dt=5e-4)
    z = SP.B + SP.BZ + SP.B / 2
    st = parked_state(VP, SP, rp, JP, z)
    assert st.residual < 1e-9
    assert st.F_beam[0, 0] > 0.2 * F_S[0] and st.F_beam[0, 1] > 0.2 * F_S[0]
    fallback = parked_state(VP, SP, rp, JP, z, max_iter=1)  # one Newton step, then MINPACK's hybr
    np.testing.assert_allclose(fallback.F_beam, st.F_beam, rtol=0, atol=1e-9 * F_S.max())
    veh = Vehicle(VP, SP, replace(rp, v=0.0, z_start=z))
    veh.X = st.X.copy()
    veh.set_beam(st.y_beam, np.zeros((4, N_CB)))
    veh.evaluate()
    np.testing.assert_allclose(veh.F_beam, st.F_beam, rtol=0, atol=1e-9 * F_S.max())
    veh.advance(1000)
    assert np.abs(veh.X - st.X).max() < 1e-9
    for w in (0, 1):
        segs, tags, gaps, gtags = veh.surface(z, st.y_beam[w], np.zeros(N_CB))
        seg, shares, _, _ = grid_contact_gaps(veh.tires[w], st.X[3 + w], 0.0, segs, gaps, st.f_b[w], dxi=1e-5)
        Fb = np.zeros(N_CB)
        for (lo, hi, *_), t, q in zip(segs, tags, seg):
            if t >= 0:
                Fb[t] += q
        for (ta, tb), (pa, pb) in zip(gtags, shares):
            if ta >= 0:
                Fb[ta] += pa
            if tb >= 0:
                Fb[tb] += pb
        np.testing.assert_allclose(st.F_beam[w], Fb, rtol=0, atol=5e-5 * st.F_tire[w])
        # gap 2's own split (the force of its virtual surface and its moment about the edges)
        t = veh.tires[w]
        gout = [[0.0, 0.0] for _ in gaps]
        t._tread_force(t.y_Ts - st.X[3 + w] - st.f_b[w], 0.0, segs, [0.0] * len(segs), None, gaps, gout)
        k = gtags.index((0, 1))
        assert shares[k][0] > 0.05 * F_S[0] and shares[k][1] > 0.05 * F_S[0]
        np.testing.assert_allclose(gout[k], shares[k], rtol=0, atol=5e-5 * st.F_tire[w])


def test_proud_beam_force_change_is_of_order_K_T_dh():
    """CB 1 proud by dh = 2 mm, beta = 1, each tire rolling at 1 km/h with its axle held at the
    static height (a drum test: the contact is quasi-static and reads only the position).

    Closed form with the tire centred on CB 1: the bump, dh over the CB top and the two bridged
    ramps, has area dh (BZ + B), all inside the loaded patch, and it raises the largest deflection
    to f_1 = f_0 + dh, so at fixed c - f_b the tread force goes from F_Ts to
    F_1 = (2 a_0 F_Ts + K_tr dh (BZ + B)) / (2 a_1), a_1 = a(f_1), with tangent stiffness
    K_1 = K_tr a_0 / a_1 - F_1 (r0 - f_1) / a_1^2; the belt in series lets the axle see
    dF = (F_1 - F_Ts) k_b / (K_1 + k_b).  Left out: the curvature of the tread law over the belt's
    ~0.5 mm extra travel, ~0.2 %; tolerance 1 %.  Over the passage the force peaks ~10 % higher,
    before the tire is centred (the bump is still in the patch but no longer raises f, so the
    patch does not soften); of order K_T dh, below it since the bump is narrower than the patch."""
    dh = 2e-3
    rp = RunParams(v=1 / 3.6, bridging=1.0, z_start=-0.3, dt=1e-3)  # 0.28 mm per step
    veh = Vehicle(VP, replace(SP, dh_1=dh), rp)
    z1 = SP.z_axes()[0]
    for w in (0, 2):
        K_T = VP.K_T1 if w < 2 else VP.K_T2
        t = veh.tires[w]
        f0, a0, r0 = t.f_static, t.a_static, VP.r0
        f1 = f0 + dh
        a1 = math.sqrt(f1 * (2 * r0 - f1))
        F1 = (2 * a0 * F_S[w] + t.K_tr * dh * (SP.BZ + SP.B)) / (2 * a1)
        K1 = t.K_tr * a0 / a1 - F1 * (r0 - f1) / a1 ** 2
        estimate = (F1 - F_S[w]) * t.k_b / (K1 + t.k_b)
        centred = veh.tire_contact(w, z1, 0.0)[0] - F_S[w]
        assert centred == pytest.approx(estimate, rel=0.01)
        veh.n_steps = 0
        peak = 0.0
        while veh.z_front < 0.5:  # ~ 2.6 s at 1 km/h
            veh.n_steps += 1
            peak = max(peak, veh.tire_contact(w, veh.z_front, 0.0)[0] - F_S[w])
        assert centred <= peak < 1.2 * centred
        assert 0.2 < peak / (K_T * dh) < 1.0
        print(f"\nwheel {w}, CB 1 proud by 2 mm: centred {centred:.0f} N (closed form {estimate:.0f} N), "
              f"peak {peak:.0f} N, K_T dh = {K_T * dh:.0f} N")


