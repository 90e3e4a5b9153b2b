"""Vehicle and tire physics, checked against equilibrium, the calibration target K_T and an
independent grid quadrature of the contact integral."""
import math

import numpy as np
import pytest

from grid_reference import grid_contact

from vehicle_fmu.model import Vehicle, static_tire_loads
from vehicle_fmu.params import RunParams, SurfaceParams, VehicleParams
from vehicle_fmu.tire import FlexibleRollerTire

FLAT = [(-math.inf, math.inf, 0.0, 0.0, -1)]
SWITCHES = [(True, True), (False, True), (True, False), (False, False)]


@pytest.mark.parametrize("belt,patch_variable", SWITCHES)
def test_rest_on_flat_ground_is_equilibrium(belt, patch_variable):
    veh = Vehicle(VehicleParams(), SurfaceParams(), RunParams(v=0.0, belt=belt, patch_variable=patch_variable,
                                                              dt=1e-4))
    veh.advance(20000)  # 2 s
    veh.evaluate()
    # the static compression is solved on the contact law itself, so only round-off remains
    np.testing.assert_allclose(veh.F_tire, veh.F_static, rtol=1e-9)
    # drift: round-off accelerations of ~1e-11 m/s^2 give well under a nanometre in 2 s
    assert np.abs(veh.X).max() < 1e-9
    assert np.abs(veh.V).max() < 1e-9
    assert veh.t == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize("belt", [True, False])
@pytest.mark.parametrize("axle", [1, 2])
def test_flat_ground_small_perturbation_stiffness_is_K_T(belt, axle):
    vp = VehicleParams()
    F_s = static_tire_loads(vp)[2 * (axle - 1)]
    K_T = vp.K_T1 if axle == 1 else vp.K_T2
    C_T = vp.C_T1 if axle == 1 else vp.C_T2
    tire = FlexibleRollerTire(F_s, K_T, C_T, vp.r0, vp.a_s, belt=belt, patch_variable=True)
    F0, fb, _ = tire.contact(0.0, 0.0, FLAT, tire.f_b_static)
    assert F0 == pytest.approx(F_s, rel=1e-12)
    h = 1e-6  # central difference: truncation ~ (h/f)^2 ~ 1e-8, round-off ~ 1e-9 relative
    Fu, _, _ = tire.contact(+h, 0.0, FLAT, fb)
    Fd, _, _ = tire.contact(-h, 0.0, FLAT, fb)
    K = (Fd - Fu) / (2 * h)
    assert K / K_T == pytest.approx(1.0, abs=1e-3)  # the tolerance; we reach ~1e-9
    # the damping of a fully loaded flat patch is the lumped C_T; with the belt on, the quasi-static
    # belt spring in series lets part of the motion through, leaving C_T (1 - K_T / k_b)
    Fv, _, _ = tire.contact(0.0, -0.01, FLAT, fb)
    C_eff = C_T * (1 - K_T / tire.k_b) if belt else C_T
    # the belt moves by ~5 um, so the tread tangent stiffness changes by ~(5 um / 11 mm) * 0.4 % ~ 1e-6
    assert (Fv - F0) / 0.01 == pytest.approx(C_eff, rel=1e-5)


def test_belt_calibration_matches_model_md_closed_forms_to_their_parabolic_error():
    """docs/model.md's K_tr = 1.5 F_Ts/f_s and k_b assume a parabolic tread; the exact circle differs
    by O(f_s / r0) ~ 2 %, which bounds the difference to our exact calibration."""
    vp = VehicleParams()
    F_s = static_tire_loads(vp)[0]
    tire = FlexibleRollerTire(F_s, vp.K_T1, vp.C_T1, vp.r0, vp.a_s, belt=True)
    f_s = vp.r0 - math.sqrt(vp.r0 ** 2 - vp.a_s ** 2)
    assert tire.f_static == pytest.approx(f_s, rel=1e-10)
    assert tire.a_static == pytest.approx(vp.a_s, rel=1e-10)
    assert tire.K_tr == pytest.approx(1.5 * F_s / f_s, rel=f_s / vp.r0)
    assert tire.k_b == pytest.approx(F_s / (F_s / vp.K_T1 - f_s), rel=f_s / vp.r0)
    # docs/model.md: belt displacement ~17-21 mm exceeds the tread deflection ~11 mm
    assert 0.015 < tire.f_b_static < 0.023 and tire.f_b_static > tire.f_static


@pytest.mark.parametrize("patch_variable", [True, False])
def test_closed_form_contact_equals_fine_grid_quadrature(patch_variable):
    """The closed-form patch integral is the dxi -> 0 limit of docs/model.md's grid with exact cell
    fractions: the grid error is first order in dxi (partial cells at segment edges)."""
    vp = VehicleParams()
    F_s = static_tire_loads(vp)[2]
    tire = FlexibleRollerTire(F_s, vp.K_T2, vp.C_T2, vp.r0, vp.a_s, True, patch_variable)
    fb = tire.f_b_static
    # a deck, a lowered moving centre-beam top, a gap, a raised one (patch coordinates)
    segs = [(-math.inf, -0.05, 0.0, 0.0, -1), (0.01, 0.09, -0.002, 0.05, 0), (0.15, math.inf, 0.001, -0.1, 1)]
    out = [0.0] * 3
    F, _, _, _ = tire._tread_force(tire.y_Ts - 0.003 - fb, -0.2, segs, out)
    assert F > 0.2 * F_s and all(o > 0 for o in out[:2])
    coarse, _ = grid_contact(tire, 0.003, -0.2, segs, fb, dxi=1e-3)
    fine, _ = grid_contact(tire, 0.003, -0.2, segs, fb, dxi=1e-5)
    err_coarse = max(abs(g - o) for g, o in zip(coarse, out)) / F
    err_fine = max(abs(g - o) for g, o in zip(fine, out)) / F
    assert err_coarse < 3e-4      # docs/model.md's 1 mm grid: a few 1e-5 here
    assert err_fine < 1e-5        # 100x finer grid
    assert err_fine < 0.2 * err_coarse


def test_contact_force_is_continuous_over_the_joint():
    """Point sampling would make F_T a staircase of ~0.5 % steps; ours moves by far less than that
    when the wheel moves by 0.01 mm (the slope over the gap edges is ~1 % per mm)."""
    veh = Vehicle(VehicleParams(), SurfaceParams(), RunParams(v=1.0, z_start=-0.3, dt=1e-5))
    prev = None
    worst = 0.0
    for _ in range(int(0.9 / 1e-5 / 10)):
        veh.X[:] = 0.0  # hold the wheel still: only the position along the profile changes
        veh.V[:] = 0.0
        veh.n_steps += 10
        veh._contact(veh.t)
        F = veh.F_tire[0]
        if prev is not None:
            worst = max(worst, abs(F - prev) / veh.F_static[0])
        prev = F
    assert worst < 2e-3


def test_rigid_crossing_loads_peak_over_or_behind_the_joint():
    rp = RunParams()
    veh = Vehicle(VehicleParams(), SurfaceParams(), rp)
    W = SurfaceParams().W
    best = np.zeros(4)
    where = np.zeros(4)
    W = SurfaceParams().W
    while veh.z_rear < W + 1.5:
        veh.advance(1)
        veh.evaluate()
        z = np.array([veh.z_front] * 2 + [veh.z_rear] * 2)
        better = veh.F_tire > best
        best[better] = veh.F_tire[better]
        where[better] = z[better]
    mu = best / veh.F_static - 1
    assert np.all(np.isfinite(mu)) and np.all(mu > 0.05)
    # the peaks happen with the tire on or just behind the joint
    assert np.all(where > -VehicleParams().a_s) and np.all(where < W + 1.5)


@pytest.mark.parametrize("cls,name,value", [
    (VehicleParams, "m_C", -1.0), (VehicleParams, "K_T2", 0.0), (VehicleParams, "a_s", 0.6),
    (SurfaceParams, "B", 0.0), (RunParams, "v", -2.0), (RunParams, "dt", 0.0),
])
def test_bad_parameters_are_named(cls, name, value):
    with pytest.raises(ValueError, match=name):
        cls(**{name: value})


def test_advance_span_with_steps_of_dt_is_advance_bit_for_bit():
    a, b = (Vehicle(VehicleParams(), SurfaceParams(), RunParams()) for _ in range(2))
    a.advance(1500)
    for _ in range(500):
        b.advance_span(3)
    a.evaluate(), b.evaluate()
    assert np.array_equal(a.X, b.X) and np.array_equal(a.V, b.V) and a.t == b.t


def test_advance_span_with_a_shorter_last_step_stays_on_the_dt_solution():
    """Communication steps of 1.46 dt (one step of dt, one of 0.46 dt, the next full step with
    its ratio 1 / 0.46) against steps of dt, where the grids meet (every 73 dt), over the front
    axle's crossing: within 3x the discretisation error of Zhai at dt itself, measured as the
    difference to a dt / 2 run (the error of the dt run is ~4/3 of that difference, and the
    shorter steps' run has an error of the same kind and size: their sum is below 8/3 of it)."""
    dt, T = 5e-5, 0.12

    def run(rp, n, last, every):
        v = Vehicle(VehicleParams(), SurfaceParams(), rp)
        out, k = [], 0
        while v.t < T:
            v.advance_span(n, last)
            k += 1
            if k % every == 0:
                v.evaluate()
                out.append((v.t, v.F_tire.copy(), v.X.copy()))
        return out

    odd = run(RunParams(), 1, 0.46 * dt, 50)               # every 50 steps of 1.46 dt = 73 dt
    ref = run(RunParams(), 73, 0.0, 1)
    half = run(RunParams(dt=dt / 2), 146, 0.0, 1)
    n = min(len(odd), len(ref), len(half))
    assert n >= 30
    for (t1, F1, X1), (t2, F2, X2), (t3, F3, X3) in zip(odd[:n], ref[:n], half[:n]):
        assert t1 == pytest.approx(t2, rel=1e-12) and t2 == pytest.approx(t3, rel=1e-12)
    dF = max(np.abs(a[1] - b[1]).max() for a, b in zip(odd[:n], ref[:n]))
    dX = max(np.abs(a[2] - b[2]).max() for a, b in zip(odd[:n], ref[:n]))
    eF = max(np.abs(a[1] - b[1]).max() for a, b in zip(ref[:n], half[:n]))
    eX = max(np.abs(a[2] - b[2]).max() for a, b in zip(ref[:n], half[:n]))
    swing = max(np.abs(F[:2] - ref[0][1][:2]).max() for _, F, _ in ref[:n])
    assert swing > 0.02 * ref[0][1][0], swing                             # the front tires felt the joint
    assert dF <= 3 * eF and dX <= 3 * eX, (dF, eF, dX, eX)
