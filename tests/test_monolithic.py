"""The monolithic reference run: a crossing at the basic conditions, its step convergence, and a
parked vehicle that must settle to the static solution of the coupled system."""
from dataclasses import replace

import numpy as np
import pytest

from master.evaluation.impact import history_impact_factors, peaks
from master.engines.monolithic import Monolithic, joint_model
from master.inputs.scenario import build_scenario
from mbej_fmu.model import modal_stepper
from vehicle_fmu.model import Vehicle
from vehicle_fmu.params import G


def run_monolithic(sc):
    return Monolithic().run(sc)


@pytest.fixture(scope="module")
def basic():
    sc = build_scenario()
    return sc, run_monolithic(sc), run_monolithic(sc.at_reference_speed())


def test_basic_crossing_gives_finite_impact_factors_with_peaks_on_or_behind_the_joint(basic):
    sc, h, ref = basic
    s = history_impact_factors(h, ref, sc.W)
    mu = np.array(list(s["mu"].values()))
    IM = np.array(s["IM"]["front"] + s["IM"]["rear"])
    assert np.all(np.isfinite(mu)) and np.all(np.isfinite(IM))
    assert np.all(mu > 0.05)  # the gaps excite the wheels: a clearly dynamic load
    # each tire's peak is reached with that tire on the joint or on the deck just behind it
    z_wheel = np.column_stack([h.z_front, h.z_front, h.z_rear, h.z_rear])
    z_at_peak = z_wheel[np.argmax(h.F_tire, axis=0), range(4)]
    assert np.all(z_at_peak > -sc.vehicle.a_s), z_at_peak
    assert np.all(z_at_peak < sc.W + 2.0), z_at_peak
    # time grid exact: t = n dt (every internal step near the joint; the far steps skip whole steps)
    n = np.round(h.t / sc.internal_step)
    np.testing.assert_array_equal(h.t, n * sc.internal_step)
    assert n[0] == 0 and np.all(np.diff(n) >= 1) and h.t[-1] >= sc.stop_time - sc.internal_step
    # the joint deflects downward under both axles
    y = peaks(h, sc.W).y
    assert np.all(y["front"] > 0) and np.all(y["rear"] > y["front"])


def test_halving_the_internal_step_changes_mu_and_IM_by_less_than_half_a_percent(basic):
    sc, h, ref = basic
    fine = replace(sc, dz=sc.dz / 2)
    s1 = history_impact_factors(h, ref, sc.W)
    s2 = history_impact_factors(run_monolithic(fine), run_monolithic(fine.at_reference_speed()), sc.W)
    mu1, mu2 = np.array(list(s1["mu"].values())), np.array(list(s2["mu"].values()))
    im1 = np.array(s1["IM"]["front"] + s1["IM"]["rear"])
    im2 = np.array(s2["IM"]["front"] + s2["IM"]["rear"])
    # the criterion: 0.5 % of the factor, absolute 0.005 (impact factors ~0.1..0.3)
    assert np.abs(mu2 - mu1).max() < 0.005
    assert np.abs(im2 - im1).max() < 0.005
    print(f"\nmax change on halving dt: mu {np.abs(mu2 - mu1).max():.2e}, IM {np.abs(im2 - im1).max():.2e}")


def test_parked_vehicle_on_the_joint_settles_to_the_static_solution():
    # more suspension damping and a 0.5 ms step only make the settling faster: the static
    # state does not depend on either (Zhai and the exact modal step have exact fixed points)
    sc = build_scenario(dt=5e-4, vehicle=dict(c_s1=4e4, c_s2=8e4))
    rp = replace(sc.run_params(), v=0.0, z_start=sc.W / 2 + sc.wheelbase)  # rear axle over the joint centre
    veh = Vehicle(sc.vehicle, sc.surface, rp)
    model = joint_model(sc)
    beam = modal_stepper(model, rp.dt, sc.x_wheels, sc.monitor)
    for _ in range(int(15.0 / rp.dt)):
        veh.set_beam(beam.y, beam.ydot)
        beam.step(veh.evaluate().F_beam)
        veh.advance(1)
    veh.set_beam(beam.y, beam.ydot)
    F = veh.evaluate().F_beam
    assert F[2:].sum() > 0.5 * veh.F_tire[2:].sum()  # the rear tires really stand on the centre beams
    weight = (sc.vehicle.m_C + 2 * sc.vehicle.m_w1 + 2 * sc.vehicle.m_w2) * G
    assert veh.F_tire.sum() == pytest.approx(weight, rel=1e-6)
    # the joint's deflections equal a direct static solve of the simulated (modal) joint model
    # under the final contact forces
    phi = beam._phi
    u = phi @ (phi.T @ model.load_vector(F, sc.x_wheels) / beam._w2)
    rows = beam._rows_wi(sc.x_wheels)
    y_static = (rows @ u).reshape(4, 5)
    np.testing.assert_allclose(beam.y, y_static, rtol=1e-6, atol=1e-6 * np.abs(y_static).max())
    # and the full (unreduced) FE static solve within the modal truncation error (< 0.1 %, see
    # tests/test_mbej_physics.py for the cut-off study)
    y_full = (rows @ model.static_solve(F, sc.x_wheels)).reshape(4, 5)
    np.testing.assert_allclose(beam.y, y_full, rtol=1e-3, atol=1e-3 * np.abs(y_full).max())


def _factors(s):
    return np.array(list(s["mu"].values()) + s["IM"]["front"] + s["IM"]["rear"])


def test_the_default_road_resolution_is_converged_at_10_and_120_kmh():
    """The internal step is dz / v: a 10 km/h run takes 3e-4 s steps, a 120 km/h run 2.5e-5 s.  At
    the default dz, mu and the peak CB deflections of the 10 km/h reference, and mu and IM of a
    120 km/h crossing (against its reference at the same dz), are within 1e-3 of their values at
    dz / 4 (the issue's criterion; dz / 2 shows the convergence is monotone, so dz / 4 is a fair
    stand-in for the converged value)."""
    base = build_scenario(d_out=0.6)
    eng = Monolithic()
    out = {}
    for div in (1, 2, 4):
        sc = replace(base, dz=base.dz / div)
        ref = eng.run(replace(sc, speed_kmh=10.0))
        fast = eng.run(replace(sc, speed_kmh=120.0))
        p_ref = peaks(ref, sc.W)
        out[div] = (np.concatenate([p_ref.F_tire / p_ref.F_static - 1, p_ref.y["front"] / 1e-3, p_ref.y["rear"] / 1e-3]),
                    _factors(history_impact_factors(fast, ref, sc.W)))
    for k, what in enumerate(("10 km/h: mu, y_s [mm]", "120 km/h: mu, IM")):
        d1 = np.abs(out[1][k] - out[4][k]).max()
        d2 = np.abs(out[2][k] - out[4][k]).max()
        print(f"\n{what}: |default - dz/4| = {d1:.2e}, |dz/2 - dz/4| = {d2:.2e}")
        assert d1 < 1e-3
        assert d2 < d1  # converging
    # the deflections enter IM as ratios: 1e-3 mm of a ~1-3 mm peak is < 1e-3 relative


def test_both_integrators_are_stable_at_every_speed_of_the_studies():
    """Zhai (the vehicle) is stable while omega_max dt < 2 undamped (docs/model.md §5; the test of
    cosim_common.zhai checks the spectral radius); the vehicle's stiffest mode is a wheel on its tire
    and suspension, bounded here with the tread's lumped stiffness K_tr (the tread alone, stiffer
    than K_T, which has the belt in series).  The joint's modal stepper is exact for any step (no
    limit).  Checked at every speed of docs/model.md §6 at the default dz (measured omega dt = 0.034
    at 10 km/h, where dt is largest)."""
    import scipy.linalg as sla

    from vehicle_fmu.model import static_tire_loads, vehicle_matrices
    from vehicle_fmu.tire import FlexibleRollerTire

    vp = build_scenario().vehicle
    M, C, K, T = vehicle_matrices(vp)
    F_s = static_tire_loads(vp)
    K_T = [vp.K_T1, vp.K_T1, vp.K_T2, vp.K_T2]
    tread = [FlexibleRollerTire(F_s[w], K_T[w], 0.0, vp.r0, vp.a_s, belt=True).K_tr for w in range(4)]
    K_tire = K.copy()
    for w in range(4):
        K_tire[3 + w, 3 + w] += tread[w]  # tread alone, K_tr >= its tangent stiffness
    w_max = np.sqrt(sla.eigh(K_tire, M, eigvals_only=True).max())
    for kmh in range(10, 121, 10):
        dt = build_scenario(speed_kmh=float(kmh)).internal_step
        assert w_max * dt < 1.8, (kmh, w_max * dt)  # Zhai's limit with 5 % damping: below 2
    print(f"\nomega_max = {w_max:.0f} rad/s; omega dt = {w_max * build_scenario(speed_kmh=10.0).internal_step:.3f} "
          f"at 10 km/h (limit 2)")
