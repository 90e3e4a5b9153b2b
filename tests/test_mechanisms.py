"""The joint-surface mechanisms of issue 9 (docs/model.md §3, "Joint-surface mechanisms"): bridging
of the gaps, the supported patch length, height offsets of the centre beams and the exit deck,
and the static reference y_s of master/engines/static_reference.py.

Each tolerance says where it comes from; where it is not obvious that a criterion can fail, the
test also shows a case where it does."""
import importlib.util
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from grid_reference import grid_contact_gaps

from master.engines.monolithic import Monolithic
from master.inputs.scenario import build_scenario
from master.engines.static_reference import flexibility, joint_modes, parked_state, static_reference
from cosim_common.parameters import ParameterError
from mbej_fmu.model import ModalStepper, modal_stepper
from mbej_fmu.params import MBEJParams
from vehicle_fmu.model import Vehicle, static_tire_loads, wheel_paths
from vehicle_fmu.params import N_CB, RunParams, SurfaceParams, VehicleParams
from vehicle_fmu.tire import FlexibleRollerTire

REF = Path(__file__).parent / "data" / "mech_reference"
VP, SP, JP = VehicleParams(), SurfaceParams(), MBEJParams()
F_S = static_tire_loads(VP)


def _reference_module():
    spec = importlib.util.spec_from_file_location("make_reference", REF / "make_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _tire(w=2, belt=True, pv=True, bw=0.0, sup=False):
    K_T = VP.K_T1 if w < 2 else VP.K_T2
    C_T = VP.C_T1 if w < 2 else VP.C_T2
    return FlexibleRollerTire(F_S[w], K_T, C_T, VP.r0, VP.a_s, belt, pv, bw, sup)


# a deck, a gap, a lowered moving CB top, a gap, a raised CB top moving the other way, a gap and a
# higher deck (patch coordinates [m], elevation [m], velocity [m/s]): sloped, moving virtual surfaces
R0 = VP.r0
SEGS = [(-R0, -0.08, 0.0, 0.0, -1), (-0.02, 0.06, -0.002, 0.05, 0), (0.12, 0.20, 0.003, -0.1, 1),
        (0.26, R0, 0.001, 0.0, -1)]
GAPS = [(-0.08, -0.02, -0.08, -0.02, 0.0, 0.0, -0.002, 0.05), (0.06, 0.12, 0.06, 0.12, -0.002, 0.05, 0.003, -0.1),
        (0.20, 0.26, 0.20, 0.26, 0.003, -0.1, 0.001, 0.0)]
STATES = ((-0.004, -0.2), (-0.002, 0.3))  # (y_w [m], ydot_w [m/s]): patch ends set by Delta = 0, or by the damper
COMBOS = [(pv, sup, bw) for pv in (True, False) for sup in (False, True) for bw in (0.0, 0.4, 1.0)]


def _closed(tire, y_w, ydot_w, segs=SEGS, gaps=GAPS, f_b=None):
    """Closed-form tread force at a given belt displacement: (F, dF, seg forces, seg derivatives,
    gap shares, gap share derivatives, f, a)."""
    f_b = tire.f_b_static if f_b is None else f_b
    out, dout = [0.0] * len(segs), [0.0] * len(segs)
    gout, dgout = [[0.0, 0.0] for _ in gaps], [[0.0, 0.0] for _ in gaps]
    F, dF, f, a = tire._tread_force(tire.y_Ts - y_w - f_b, ydot_w, segs, out, dout, gaps, gout, dgout)
    return F, dF, out, dout, gout, dgout, f, a


# --------------------------------------------------------------------------- defaults = today
@pytest.mark.parametrize("impl", ["python", "c"])
def test_defaults_reproduce_todays_contact_to_the_bit(impl):
    """bridging 0, no offsets, geometric patch: the contact of commit f524926 (stored before the
    mechanisms were added) over 300 wheel positions, heights, velocities and beam states per
    switch set.  The default path does the same arithmetic as before, so the numbers are equal,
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
def _sweep_static(veh, w, zs):
    """Tire w held at its static height (y_w = 0), at rest, on the rigid joint, at positions zs."""
    F = np.empty(len(zs))
    Fb = np.empty((len(zs), N_CB))
    for k, z in enumerate(zs):
        F[k], Fb[k], _, _ = veh.tire_contact(w, z, 0.0)
    return F, Fb


def _edges(sp):
    tops = sp.cb_tops()
    return [0.0] + [e for t in tops for e in t] + [sp.W]


def _near_edges(sp, w):
    """Wheel positions within 0.05 mm (steps of 0.01 mm) of those where a support edge lies under the
    wheel centre or under an end of the static loaded patch: where a jump in F would show."""
    f_s = _tire(w).f_static
    rho = math.sqrt(f_s * (2 * VP.r0 - f_s))
    centres = [e + s for e in _edges(sp) for s in (0.0, -rho, rho)]
    return np.array(sorted(c + k * 1e-5 for c in centres for k in range(-5, 6)))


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


# --------------------------------------------------------------------------- supported patch
def test_supported_patch_is_the_geometric_patch_on_flat_ground():
    """Far from the joint the supported length is the contact length 2 sqrt(d (2 r0 - d)), the same
    expression as the geometric 2a, so the forces agree to round-off (1e-13 relative: the
    derivative that the belt Newton accepts its last step with is formed in another order)."""
    for pv in (True, False):
        for belt in (True, False):
            geo = Vehicle(VP, SP, RunParams(patch_variable=pv, belt=belt))
            sup = Vehicle(VP, SP, RunParams(patch_variable=pv, belt=belt, patch_supported=True))
            for y_w in np.linspace(-0.01, 0.008, 7):
                for ydot in (-0.3, 0.0, 0.2):
                    for w in (0, 2):
                        a = geo.tire_contact(w, -2.0, y_w, ydot)
                        b = sup.tire_contact(w, -2.0, y_w, ydot)
                        assert b[0] == pytest.approx(a[0], rel=1e-13, abs=1e-9)
                        assert b[3] == pytest.approx(a[3], rel=1e-12, abs=1e-12)


def test_supported_patch_keeps_most_of_the_support_over_the_gaps():
    """At its static height, rigid joint, beta = 0: over the gaps the geometric reading loses a
    quarter of the load (belt on; ~44 % of the tread's, belt off) and the supported reading about a
    quarter of that; it also gains where the gaps cut the lightly loaded patch ends (more load on
    less length).  Sweep at 1 mm (the minimum is flat to ~1e-4 over it).  Continuous: < 1e-4 F_Ts
    per 0.01 mm where a support edge passes the wheel centre or a patch end (the slope is
    ~1e-2 F_Ts per mm; a jump in the supported length would show as ~1e-2 F_Ts)."""
    zs = np.arange(-0.3, SP.W + 0.3, 1e-3)
    for belt, w in ((True, 0), (True, 2), (False, 2)):
        res = {}
        for sup in (False, True):
            veh = Vehicle(VP, SP, RunParams(belt=belt, patch_supported=sup))
            F, _ = _sweep_static(veh, w, zs)
            res[sup] = F / F_S[w]
            zn = _near_edges(SP, w)
            Fn, _ = _sweep_static(veh, w, zn)
            near = np.diff(zn) < 1.1e-5
            assert np.abs(np.diff(Fn))[near].max() < 1e-4 * F_S[w]
        loss_geo, loss_sup = 1 - res[False].min(), 1 - res[True].min()
        print(f"\nbelt {belt}, wheel {w}: largest loss over the gaps at static height: geometric "
              f"{loss_geo:.3f}, supported {loss_sup:.3f} ({loss_sup / loss_geo:.0%} of it remains); "
              f"supported peak gain {res[True].max() - 1:+.3f}")
        assert loss_geo > 0.2
        assert 0 < loss_sup < 0.35 * loss_geo


# --------------------------------------------------------------------------- height offsets
def test_static_start_is_clear_of_the_joint_whatever_the_offsets():
    """d_in >= r0 puts the whole tire (|xi| <= r0) on the approach deck at t = 0, so offsets,
    bridging and the supported patch leave the start in equilibrium exactly; a tire whose loaded
    patch reaches the first gap does see CB 1's offset (the check can fail)."""
    sp = replace(SP, dh_1=0.005, dh_2=-0.004, exit_step=0.01)
    today = Vehicle(VP, SP, RunParams(z_start=-VP.r0))
    assert np.abs(today.F_tire / today.F_static - 1).max() < 1e-14  # the discrete static solve
    for kw in (dict(), dict(bridging=1.0), dict(bridging=0.5, patch_supported=True)):
        veh = Vehicle(VP, sp, RunParams(z_start=-VP.r0, **kw))
        np.testing.assert_array_equal(veh.F_tire, today.F_tire)
        np.testing.assert_array_equal(veh.acc_w, today.acc_w)
        near = Vehicle(VP, sp, RunParams(z_start=-0.05, **kw))
        if kw:
            assert abs(near.F_tire[0] - near.F_static[0]) > 100.0


def test_exit_step_and_offsets_shift_the_surface():
    """A tire on the exit deck stepped up by s carries what it would carry at y_w lowered by s; a tire
    centred on CB 3's top (patch on CB 2..4 and gaps) with every dh = s likewise, on the rigid joint
    with beta = 1 (only the joint surface moves, and the approach deck is beyond the patch)."""
    s = 0.003
    veh0 = Vehicle(VP, SP, RunParams(bridging=1.0))
    veh = Vehicle(VP, replace(SP, exit_step=s, **{f"dh_{i}": s for i in range(1, 6)}), RunParams(bridging=1.0))
    for w in (0, 2):
        assert veh.tire_contact(w, SP.W + 2.0, 0.0)[0] == pytest.approx(veh0.tire_contact(w, SP.W + 2.0, -s)[0],
                                                                        rel=1e-12)
        z3 = SP.z_axes()[2]
        assert veh.tire_contact(w, z3, 0.0)[0] == pytest.approx(veh0.tire_contact(w, z3, -s)[0], rel=1e-11)


# --------------------------------------------------------------------------- static reference
def _scaled(jp, lam):
    """The joint lam times stiffer and heavier: the same modes and frequencies, flexibility / lam."""
    return jp.replace(E=jp.E * lam, k1=jp.k1 * lam, k2=jp.k2 * lam, rhoA_Z=jp.rhoA_Z * lam,
                      rhoA_H=jp.rhoA_H * lam, c1=jp.c1 * lam, c2=jp.c2 * lam)


def test_static_reference_on_a_rigid_flat_joint_is_the_flexibility_times_the_static_loads():
    """beta = 1, dh = 0: a tire parked over a CB axis is fully supported, so on a joint 1e6 times
    stiffer (same modes, flexibility / 1e6) the coupled solution has F_T = F_Ts (to ~1e-8: the
    wheels sink by ~1e-9 m) and lam y_s equals the modal flexibility of the default joint times the
    beam forces of the tire on rigid ground, to 1e-6 (the coupling is O(1/lam) ~ 1e-7 of it).  On
    the default joint the coupled y_s differs from that uncoupled product by the sinking of the
    wheels into the joint: reported."""
    lam = 1e6
    rp = RunParams(bridging=1.0)
    stiff = static_reference(VP, SP, rp, _scaled(JP, lam))
    ref = static_reference(VP, SP, rp, JP)
    veh = Vehicle(VP, SP, rp)
    flex = flexibility(JP, wheel_paths(VP, rp.x_LR), rp.x_LR)
    expect = {}
    for event, shift in (("front", 0.0), ("rear", VP.l1 + VP.l2)):
        y = []
        for i, z_i in enumerate(SP.z_axes()):
            Fb = np.zeros((4, N_CB))
            zf = z_i + shift
            for w, zw in enumerate((zf, zf, zf - VP.l1 - VP.l2, zf - VP.l1 - VP.l2)):
                F, Fb[w], _, _ = veh.tire_contact(w, zw, 0.0)
                assert F == pytest.approx(F_S[w], rel=1e-11)
            y.append(float(flex.G_mon[i] @ Fb.ravel()))
        expect[event] = np.array(y)
    for st in stiff.states:
        np.testing.assert_allclose(st.F_tire, F_S, rtol=1e-7)
        assert st.residual < 1e-9
    np.testing.assert_allclose(lam * stiff.front, expect["front"], rtol=1e-6)
    np.testing.assert_allclose(lam * stiff.rear, expect["rear"], rtol=1e-6)
    coupling = max(np.abs(ref.front / expect["front"] - 1).max(), np.abs(ref.rear / expect["rear"] - 1).max())
    print(f"\nstatic reference, default joint, beta = 1: front {np.round(ref.front * 1e3, 4)} mm, rear "
          f"{np.round(ref.rear * 1e3, 4)} mm; coupled vs uncoupled up to {coupling:.1e}; modal vs full FE "
          f"{ref.truncation:.1e}")
    assert coupling < 0.05


def test_static_reference_is_coupled_static_equilibrium_fast_and_modal(monkeypatch):
    """The ten solves: each in equilibrium to 1e-9 (Newton reaches ~1e-14), axle loads the static
    ones to 1e-9 (statics of the body: only the warp of the four wheels is indeterminate), y_s the
    modal flexibility times the solved forces, within the modal truncation (< 1.5e-3; ~1e-3 at
    f_cut = 4 kHz) of the full FE solve, and the same basis as ModalStepper.  Under a second for
    the ten once the joint's modes are cached (measured ~0.1 s)."""
    rp = RunParams(bridging=0.5)
    joint_modes(JP)
    static_reference(VP, SP, rp, JP)  # warm the vehicle cache
    import scipy.linalg

    def no(*a, **k):  # fast because nothing is solved again: checked, not timed (issue 29: no durations)
        raise AssertionError("the eigen-solver ran again")

    monkeypatch.setattr(scipy.linalg, "eigh", no)
    monkeypatch.setattr(scipy.linalg, "eig", no)
    ref = static_reference(VP, SP, rp, JP)
    monkeypatch.undo()
    for st in ref.states:
        assert st.residual < 1e-9
        assert st.F_tire[:2].sum() == pytest.approx(2 * F_S[0], rel=1e-9)
        assert st.F_tire[2:].sum() == pytest.approx(2 * F_S[2], rel=1e-9)
    assert 1e-4 < ref.truncation < 1.5e-3
    np.testing.assert_allclose(ref.front, ref.front_full, rtol=1.5e-3)
    # the stepper's basis: the same modal flexibility
    stepper = modal_stepper(joint_modes(JP)[0], 5e-5, wheel_paths(VP, rp.x_LR), rp.x_LR)
    rows = stepper._rows_wi(wheel_paths(VP, rp.x_LR)) @ stepper._phi
    G_stepper = (rows / stepper._w2) @ rows.T
    np.testing.assert_allclose(flexibility(JP, wheel_paths(VP, rp.x_LR), rp.x_LR).G, G_stepper, rtol=1e-12,
                               atol=1e-12 * np.abs(G_stepper).max())
    print(f"\nten static solves, no eigen-solve again; modal vs full FE {ref.truncation:.1e}")


def test_slow_crossing_approaches_the_static_reference():
    """A 2 km/h monolithic crossing with beta = 1 (the surface is flat but for the joint's own
    deflection), front event up to CB 2: with the axle over CB 1's and CB 2's axes the deflection is
    within 0.5 % of y_s (measured 0.15 % and 0.35 %: the body still rocks slowly as the wheels sink
    ~1.4 mm into the joint); the peak of CB 1 over the event is 2.4 % above y_s because the static
    influence line peaks 19 mm past the axis (the patch leaves the approach deck), and within
    0.5 % of the static peak (measured 0.1 %).  dt = 1 ms: the joint is stepped exactly and the
    fastest vehicle mode (wheel hop, ~10 Hz) is resolved; 5e-5 s moves these values by 3e-5."""
    base = build_scenario()
    sc = replace(base, speed_kmh=2.0, dt=1e-3, d_in=VP.r0, bridging=1.0)
    z_ax = SP.z_axes()
    n = int((z_ax[1] + 0.05 + sc.d_in) / sc.v / sc.dt)
    h = Monolithic().run(sc, n)
    rp = sc.run_params()
    axis = static_reference(sc.vehicle, sc.surface, rp, sc.joint, sc.monitor)
    down = -h.y_mon
    for i in (0, 1):
        at_axis = np.interp(z_ax[i], h.z_front, down[:, i])
        assert at_axis == pytest.approx(axis.front[i], rel=5e-3)
    peak_dyn = down[:, 0].max()
    # the peaks of the static influence lines: off the axis for the outer beams, on it for CB 3
    # (the joint is symmetric about it); never below the axis values
    peak = static_reference(sc.vehicle, sc.surface, rp, sc.joint, sc.monitor, at="peak")
    best = peak.front[0]
    assert 0.01 < peak.z_front[0] - z_ax[0] < 0.03 and 0.01 < z_ax[4] - peak.z_front[4] < 0.03
    assert peak.front[2] == pytest.approx(axis.front[2], rel=1e-9)
    # (CB 3's peak is its axis value, found by the same search: equal to the 1e-9 above, either side)
    assert np.all(peak.front >= axis.front * (1 - 1e-9)) and np.all(peak.rear >= axis.rear * (1 - 1e-9))
    assert peak_dyn == pytest.approx(best, rel=5e-3)
    assert peak_dyn / axis.front[0] - 1 > 0.02
    print(f"\n2 km/h: CB 1 at its axis {np.interp(z_ax[0], h.z_front, down[:, 0]) / axis.front[0] - 1:+.2e}, "
          f"CB 2 {np.interp(z_ax[1], h.z_front, down[:, 1]) / axis.front[1] - 1:+.2e} from y_s; CB 1 peak "
          f"{peak_dyn / axis.front[0] - 1:+.2e} from y_s, {peak_dyn / best - 1:+.2e} from the static peak")


# --------------------------------------------------------------------------- bad values
@pytest.mark.parametrize("cls,name,value", [
    (RunParams, "bridging", 1.5), (RunParams, "bridging", -0.1), (RunParams, "bridging", math.nan),
    (SurfaceParams, "dh_1", math.nan), (SurfaceParams, "dh_3", 0.2), (SurfaceParams, "dh_5", -0.12),
    (SurfaceParams, "exit_step", math.inf), (SurfaceParams, "exit_step", "0.01"),
])
def test_bad_values_raise_parameter_error_naming_the_parameter(cls, name, value):
    with pytest.raises(ParameterError, match=rf"parameter {name} = "):
        cls(**{name: value})


def test_frozen_supported_patch_needs_a_gap_shorter_than_the_patch():
    with pytest.raises(ParameterError, match="parameter B = "):
        Vehicle(VP, SurfaceParams(B=0.25), RunParams(patch_supported=True, patch_variable=False))
    Vehicle(VP, SurfaceParams(B=0.25), RunParams(patch_supported=True, patch_variable=False, bridging=1.0))


def test_static_reference_refuses_a_surface_other_than_the_joints():
    with pytest.raises(ParameterError, match="parameter B = "):
        static_reference(VP, SurfaceParams(B=0.05), RunParams(), JP)
