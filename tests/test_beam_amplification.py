"""The per-beam amplification (master.evaluation.impact.beam_loads, docs/calibration.md): 1 under a load applied
slowly to the joint, the closed-form shock spectrum of an undamped single mode under a half-sine
pulse, and 1 + IM = A L in a run's summary, with null where it cannot be computed.
"""
import json
import math

import numpy as np
import pytest
from scipy.signal import lsim

from master.evaluation.impact import EVENTS, Peaks, beam_amplification, beam_loads, impact_factors
from master.run.job import run_crossing
from master.engines.monolithic import Monolithic
from master.inputs.scenario import build_scenario
from master.engines.static_reference import flexibility
from master.evaluation.summary import crossing_summary, json_safe
from mbej_fmu.model import MBEJModel, modal_stepper

RL, CB1 = 2, 0  # wheel index of the left rear wheel (the monitor path), index of CB 1


def _all_front(n):
    return {"front": np.ones(n, bool), "rear": np.zeros(n, bool)}


def _amplification(t, F_beam, y_down, G_mon):
    """A = y_max / y_st of each CB in the front event of a history (rows all front)."""
    masks = _all_front(len(t))
    b = beam_loads(t, F_beam, masks, G_mon)
    with np.errstate(invalid="ignore"):  # the unloaded CBs of the single-mode beam: 0 / 0
        return y_down.max(axis=0) / b["static_deflection"]["front"], b


def _joint_response(sc, force_of_t, t_end, dt, where):
    """The modal joint of ``sc`` (the runs' model) under downward forces force_of_t(t) [N] held over
    each step, applied at (wheel, CB) pairs ``where``: (t, F_beam (n, 4, 5), y_mon down + (n, 5))."""
    st = modal_stepper(MBEJModel(sc.joint), dt, sc.x_wheels, sc.monitor)
    n = int(round(t_end / dt))
    t = np.arange(n + 1) * dt
    F = np.zeros((n + 1, 4, 5))
    for w, i in where:
        F[:, w, i] = force_of_t(t)
    y = np.zeros((n + 1, 5))
    for k in range(n):
        st.step(F[k])
        y[k + 1] = -st.y_monitor
    return t, F, y


def test_a_load_applied_slowly_to_the_joint_is_amplified_by_one():
    sc = build_scenario({})
    G_mon = flexibility(sc.joint, sc.x_wheels, sc.monitor).G_mon
    t_ramp, P = 1.0, 5e4   # a smooth (1 - cos) ramp over 1 s to 50 kN [s, N]: 43x the joint's first period

    def ramp(t):
        return P * 0.5 * (1.0 - np.cos(np.pi * np.clip(t / t_ramp, 0.0, 1.0)))

    where = [(RL, CB1), (RL, 1), (3, CB1)]  # the monitor wheel on CB 1 and CB 2, the right rear wheel on CB 1
    t, F, y = _joint_response(sc, ramp, 1.3, 1e-3, where)
    A, b = _amplification(t, F, y, G_mon)
    print(f"\nslow load: A - 1 = {np.array2string(A - 1, precision=2)}")
    # quasi-static: the lag of a ramp this slow is (omega_1 t_ramp)^-2 ~ 1e-5 of the static deflection, and the
    # stepper's modes are those of the flexibility, so every CB (loaded or carried by the crossbeams) gives 1
    assert np.abs(A - 1.0).max() < 1e-3
    assert b["peak_force"]["front"][CB1] == pytest.approx(2 * P, rel=1e-12)  # two wheels on CB 1
    # the criterion can fail: the same load applied at once (a step) is amplified far beyond 1e-3
    t, F, y = _joint_response(sc, lambda t: np.where(t >= 0.0, P, 0.0), 0.3, 1e-4, where)
    A_step, _ = _amplification(t, F, y, G_mon)
    assert A_step[CB1] > 1.1


def half_sine_spectrum(tau):
    """Closed-form shock spectrum of an undamped single degree of freedom under a half-sine force of
    duration t_d = tau T (T its natural period): the largest response over the static response to
    the peak force.  beta = Omega / omega = 1 / (2 tau); during the pulse
    y / y_st = (sin Omega t - beta sin omega t) / (1 - beta^2), whose maxima (beta < 1) are at
    t_n = 2 pi n / (omega (1 + beta)) <= t_d with value sin(2 pi n beta / (1 + beta)) / (1 - beta); after
    it a free vibration of amplitude 2 beta |cos(pi / (2 beta))| / |1 - beta^2|."""
    beta = 1.0 / (2.0 * tau)
    residual = 2.0 * beta * abs(math.cos(math.pi / (2.0 * beta))) / abs(1.0 - beta ** 2)
    forced = 0.0
    n = 1
    while beta < 1.0 and 2.0 * n / (1.0 + beta) <= 2.0 * tau:  # omega t_n <= omega t_d, in units of pi
        forced = max(forced, math.sin(2.0 * math.pi * n * beta / (1.0 + beta)) / (1.0 - beta))
        n += 1
    return max(forced, residual)


@pytest.mark.parametrize("tau", [0.2, 0.35, 0.8, 1.5, 3.0])
def test_an_undamped_single_mode_beam_under_a_half_sine_pulse_follows_the_shock_spectrum(tau):
    # a simply supported beam (L = 1.2 m) in its first mode, sin(pi x / L), modal mass m, 45 Hz; the pulse
    # acts at x0 through the left rear wheel on CB 1, the monitor point is at x_m (not x0)
    L, m, f = 1.2, 20.0, 45.0                        # [m], [kg], [Hz]
    x0, x_m = 0.45, 0.6                              # [m]
    w = 2 * math.pi * f
    T = 1.0 / f
    t_d, P = tau * T, 4e4                            # pulse duration [s], peak [N]
    phi0, phim = math.sin(math.pi * x0 / L), math.sin(math.pi * x_m / L)
    G_mon = np.zeros((5, 20))
    G_mon[CB1, RL * 5 + CB1] = phim * phi0 / (m * w * w)  # static deflection at x_m per unit force at x0

    def force(t):
        return np.where((t >= 0) & (t <= t_d), P * np.sin(np.pi * np.clip(t, 0, t_d) / t_d), 0.0)

    t_end = t_d + 2.0 * T                              # the free vibration's first maximum is within T / 2
    dt = min(t_d, T) / 2000.0
    t = np.arange(0.0, t_end, dt)
    # q'' + w^2 q = phi0 F(t) / m, integrated exactly for a force linear between the rows (scipy's lsim, 'foh')
    system = ([[0.0, 1.0], [-w * w, 0.0]], [[0.0], [phi0 / m]], [[phim, 0.0]], [[0.0]])
    _, y_m, _ = lsim(system, force(t), t, interp=True)
    F = np.zeros((len(t), 4, 5))
    F[:, RL, CB1] = force(t)
    y = np.zeros((len(t), 5))
    y[:, CB1] = y_m
    A, b = _amplification(t, F, y, G_mon)
    expected = half_sine_spectrum(tau)
    print(f"\ntau {tau}: A {A[CB1]:.5f}, closed form {expected:.5f}")
    # the sampled peak misses the true one by (2 pi dt / T)^2 / 2 < 5e-6, the integration is exact but for the
    # force's kink at t_d (within a row): 2 % is the bound, far above both
    assert A[CB1] == pytest.approx(expected, rel=0.02)
    assert b["peak_force"]["front"][CB1] == pytest.approx(P, rel=1e-5)
    assert b["pulse_duration"]["front"][CB1] == pytest.approx(t_d, rel=2e-3)  # within a row of the grid


def test_the_spectrum_of_the_test_is_the_known_one():
    # a check of the closed form itself: pi/2 at tau = 1/2 (resonance over half a period), 1.77 at its
    # maximum near tau = 0.8, 1 + 1/(2 tau) - ... tending to 1 for long pulses, and ~ 4 tau for short ones
    assert half_sine_spectrum(0.5 + 1e-7) == pytest.approx(math.pi / 2, rel=1e-5)
    assert max(half_sine_spectrum(x) for x in np.linspace(0.6, 1.0, 81)) == pytest.approx(1.768, abs=2e-3)
    assert half_sine_spectrum(50.0) == pytest.approx(1.0, abs=0.02)
    assert half_sine_spectrum(0.01) == pytest.approx(4 * 0.01, rel=1e-3)


def test_a_run_summary_decomposes_1_plus_IM_into_amplification_and_load():
    sc = build_scenario({"run": {"d_out": 0.6, "dz": 2e-3, "reference": "static"}})
    s = json_safe(crossing_summary(run_crossing(sc, Monolithic())))
    json.dumps(s, allow_nan=False)  # valid JSON
    ba = s["beam_amplification"]
    for ev in EVENTS:
        for i in range(5):
            # 1 + IM = (y_max / y_st) (y_st / y_s): the two factors of the definition, to round-off
            assert ba["factor"][ev][i] * ba["load_factor"][ev][i] == pytest.approx(1 + s["IM"][ev][i], rel=1e-12)
            assert 0 < ba["pulse_duration"][ev][i] < 0.1 and ba["peak_force"][ev][i] > 0
        assert ba["reference_factor"][ev] == [None] * 5  # the static reference: no reference run
    assert all(0.0 < z < 2.0 for z in s["peak_tire_position"].values())


def test_without_per_beam_loads_every_value_is_null():
    run = Peaks(np.full(4, 5e4), {"front": np.ones(5), "rear": np.ones(5)}, np.full(4, 4e4))
    out = impact_factors(run, run)
    assert all(v is None for k in out["beam_amplification"].values() for ev in EVENTS for v in k[ev])
    assert out["peak_tire_position"] == {w: None for w in ("FL", "FR", "RL", "RR")}
    # and a stored record of an older version (no "beam") reads back without them
    again = Peaks.from_json({k: v for k, v in run.to_json().items()})
    assert again.beam is None and beam_amplification(again, again)["factor"]["front"] == [None] * 5
