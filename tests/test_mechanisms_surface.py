"""The tire on the joint surface (issue 16), continued: the supported patch (the geometric patch on
flat ground, most of the support kept over the gaps) and the height offsets of the beams and the exit
step (a static start clear of the joint, the surface shifted).
"""
import math
from dataclasses import replace

import numpy as np
import pytest


from master.engines.monolithic import Monolithic
from master.inputs.scenario import build_scenario
from master.engines.static_reference import flexibility, joint_modes, static_reference
from cosim_common.parameters import ParameterError
from mbej_fmu.model import modal_stepper
from vehicle_fmu.model import Vehicle, wheel_paths
from vehicle_fmu.params import N_CB, RunParams, SurfaceParams

from mechanism_helpers import (_sweep_static, _edges, _near_edges, COMBOS, F_S, GAPS, JP, R0, REF, SEGS, SP, STATES, VP, _closed,
                               _reference_module, _tire)  # noqa: F401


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
