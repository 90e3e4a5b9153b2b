"""The tire on a rough deck (issue 28, item 2): a road profile under the decks, `Vehicle.set_road`.

Within the patch a deck is the profile's linear pieces ("ramps", `Vehicle.surface_of`), on each of
which the tread deflection is a line minus the circle cap: the closed form of the bridged gaps'
virtual surfaces (`vehicle_fmu.tread.line_load`).  What is checked here:

* the C model equals the Python reference to the bit (asserted at the 1e-12 relative bound of
  tests/test_kernel.py; the same operations, so the differences printed are 0), on random grids,
  both decks, wheels at the joint's edges (road pieces, centre beams and gaps in one patch), every
  switch, belt on and off; a crossing of the whole vehicle to the BLAS round-off of its 7 x 7
  products (1e-12, as test_kernel.py);
* a level road, set or cleared, is today's surface and today's forces, bit for bit;
* a long harmonic (5 m, 1 mm) is followed: the force change is the tire's flat-ground stiffness
  times the rise, less the patch's filtering, which for this wave is 0.3-0.9 % (derived below);
* a harmonic shorter than the patch (0.1 m, 0.15 m against 2a = 0.25 m) is filtered by
  sin(ka)/(ka), and the force is the exact penetration integral (an independent quadrature);
* the refusals, and that the road is a parameter: it survives state round trips and copies, and
  the C model frees its copy.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq, minimize_scalar

from vehicle_fmu import kernel, layout
from vehicle_fmu.model import Vehicle, static_tire_loads
from vehicle_fmu.params import N_CB, RunParams, SurfaceParams, VehicleParams
from tests.vehicle_pair_helpers import (contact_worst, cross_side_by_side, tread_force_worst, worst as _worst,
                                     worst_differences)

RTOL = 1e-12  # tests/test_kernel.py's bound; the contact is in fact equal to the bit
VP = VehicleParams()
F_S = static_tire_loads(VP)
SP = SurfaceParams(dh_1=0.002, dh_2=-0.001, dh_4=0.0015, exit_step=0.003)
SWITCHES = [(pv, sup, bw) for pv in (True, False) for sup in (False, True) for bw in (0.0, 0.5, 1.0)]
Z5 = np.zeros(N_CB)

needs_kernel = pytest.mark.skipif(not kernel.status()["available"],
                                  reason=f"no compiled kernel: {kernel.status()['reason']}")


def _rough(rng, sp=SP, dx=0.05, sigma=2e-3, start=-3.0):
    """A random road from about ``start`` over both decks and the joint to 3 m past it (x0 not on
    a grid point of the joint's edges): (x0, dx, left, right), correlated noise of about sigma."""
    x0 = start + float(rng.uniform(0.0, dx))
    n = int((sp.W + 3.0 - start) / dx)
    left = np.cumsum(rng.normal(0.0, sigma, n)) * 0.3
    right = left * 0.5 + rng.normal(0.0, sigma, n)
    return x0, dx, left - left.mean(), right - right.mean()


def _positions(sp, n, rng):
    """Wheel positions over the decks and at the joint's edges: patches on road pieces alone, on
    pieces, beams and gaps together, and on both decks at once (W < 2 r0)."""
    z = np.concatenate([np.linspace(-1.2, sp.W + 1.2, n), rng.uniform(-VP.r0, VP.r0, n // 4),
                        sp.W + rng.uniform(-VP.r0, VP.r0, n // 4), [0.0, sp.W, -VP.r0, sp.W + VP.r0]])
    return z


# --------------------------------------------------------------------------- parity
@needs_kernel
@pytest.mark.parametrize("pv,sup,bw", SWITCHES)
def test_rough_surface_and_tread_force_equal_python(pv, sup, bw):
    """`surface_of` (segments, gaps with the decks' edges on the road, road pieces) and
    `_tread_force` with every output, C against Python, on random grids (dx 0.05, 0.02, 0.009 m),
    both wheel tracks, 5 deflections x 3 wheel velocities, moving beams."""
    rp = RunParams(bridging=bw, patch_supported=sup, patch_variable=pv)
    py, c = Vehicle(VP, SP, rp, impl="python"), Vehicle(VP, SP, rp, impl="c")
    rng = np.random.default_rng(11)
    worst = {}
    n = n_ramps = 0
    for dx in (0.05, 0.02, 0.009):
        road = _rough(rng, dx=dx)
        py.set_road(*road)
        c.set_road(*road)
        for w in (0, 1, 2, 3):
            tire = py.tires[w]
            for z in _positions(SP, 24, rng):
                by, bv = rng.uniform(-3e-3, 3e-3, N_CB), rng.uniform(-0.3, 0.3, N_CB)
                sp_ = py.surface_of(w, z, by, bv, 2.5e-5)
                sc_ = c.surface_of(w, z, by, bv, 2.5e-5)
                assert sp_ == sc_, (w, z)  # the same floats, not only close ones
                segs, _, gaps, _, ramps = sp_
                n_ramps = max(n_ramps, len(ramps))
                for dc in (-0.03, -0.006, 0.0, 0.004, 0.03):
                    for ydot in (-0.4, 0.0, 0.35):
                        cc = tire.y_Ts - tire.f_b_static + dc
                        tread_force_worst(worst, tire, cc, ydot, segs, gaps, F_S[w], F_S[w] / 1e-3, ramps)
                        n += 1
    print(f"\n{n} rough tread forces (pv={pv}, sup={sup}, bw={bw}, up to {n_ramps} pieces): worst difference "
          "/ scale " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert 20 <= n_ramps <= layout.NRAMP_MAX  # the fine grid fills the patch with pieces
    assert max(worst.values()) <= RTOL, worst


@needs_kernel
@pytest.mark.parametrize("belt", [True, False])
@pytest.mark.parametrize("pv,sup,bw", [(True, False, 0.0), (False, False, 0.0), (True, True, 0.5),
                                       (False, True, 1.0)])
def test_rough_contact_and_belt_root_equal_python(belt, pv, sup, bw):
    """`contact` (the belt root with the bracket's top on the road pieces) and the whole tire
    (`tire_contact`: forces on the beams with the lever-rule shares), C against Python."""
    rp = RunParams(belt=belt, bridging=bw, patch_supported=sup, patch_variable=pv)
    py, c = Vehicle(VP, SP, rp, impl="python"), Vehicle(VP, SP, rp, impl="c")
    rng = np.random.default_rng(5)
    road = _rough(rng, dx=0.02, sigma=3e-3)
    py.set_road(*road)
    c.set_road(*road)
    worst = {"F": 0.0, "f_b": 0.0, "a": 0.0, "seg": 0.0, "gap": 0.0, "F_beam": 0.0}
    for w in range(4):
        tire = py.tires[w]
        for z in _positions(SP, 60, rng):
            by, bv = rng.uniform(-3e-3, 1e-3, N_CB), rng.uniform(-0.2, 0.2, N_CB)
            segs, _, gaps, _, ramps = py.surface_of(w, z, by, bv)
            for y_w in (-0.006, 0.0, 0.004, 0.012, 0.05):
                ydot = float(rng.uniform(-0.5, 0.5))
                for guess in (tire.f_b_static, float(rng.uniform(0.0, 0.04))):
                    contact_worst(worst, tire, y_w, ydot, segs, guess, gaps, F_S[w], ramps)
                    A, B = py.tire_contact(w, z, y_w, ydot, by, bv, guess), c.tire_contact(w, z, y_w, ydot, by, bv, guess)
                    worst["F_beam"] = max(worst["F_beam"], _worst(B[1], A[1], F_S[w]), _worst(B[0], A[0], F_S[w]))
    print(f"\nrough contacts (belt={belt}, pv={pv}, sup={sup}, bw={bw}): worst difference / scale "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) <= RTOL, worst


@needs_kernel
@pytest.mark.parametrize("kw", [{}, {"bridging": 1.0, "patch_supported": True}, {"belt": False, "patch_variable": False}])
def test_rough_crossing_equals_python(kw):
    """The vehicle crossing the joint on a rough road (both tracks, beams moving), C against
    Python, with state round trips between them (the road stays each vehicle's own)."""
    rp = RunParams(z_start=-1.0, **kw)
    road = _rough(np.random.default_rng(2), dx=0.05, sigma=1.5e-3, start=-6.0)  # the rear axle starts at -5.3 m
    py, c = Vehicle(VP, SP, rp, impl="python"), Vehicle(VP, SP, rp, impl="c")
    for veh in (py, c):
        veh.set_road(*road)
        veh.reset()
    hist = cross_side_by_side(py, c, 1500, ("X", "F_tire", "F_beam"))
    worst = worst_differences(hist)
    F = np.array(hist["F_tire"][0])
    print(f"\nrough crossing {kw}: worst difference / max |value| " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items())
          + f"; F_tire range / F_static {np.ptp(F, axis=0) / F_S}")
    assert np.all(np.ptp(F, axis=0) > 0.02 * F_S)  # the road moves the forces (not a flat crossing)
    assert max(worst.values()) <= RTOL, worst


@pytest.mark.parametrize("impl", ["python", pytest.param("c", marks=needs_kernel)])
def test_the_pieces_out_of_reach_change_nothing(impl):
    """The contact keeps only the road pieces within the chord at depth y_Ts - y_w + their highest point
    (`surface_of` with y_w): the forces are those with every piece of |xi| <= r0, to the belt root's
    round-off (the bracket's top, hence the Newton path, can differ: 1e-12 relative)."""
    rng = np.random.default_rng(8)
    veh = Vehicle(VP, SP, RunParams(bridging=0.5), impl=impl)
    veh.set_road(*_rough(rng, dx=0.01, sigma=2e-3))
    worst, fewer = 0.0, 0
    for w in range(4):
        tire = veh.tires[w]
        for z in _positions(SP, 40, rng):
            for y_w in (-0.01, 0.0, 0.01):
                full = veh.surface_of(w, z, Z5, Z5, 0.0)
                near = veh.surface_of(w, z, Z5, Z5, 0.0, y_w)
                assert near[:4] == full[:4] and set(near[4]) <= set(full[4])
                fewer += len(near[4]) < len(full[4])
                F = veh.tire_contact(w, z, y_w, 0.1)[0]
                segs, _, gaps, _, ramps = full
                if impl == "c":
                    Ff = kernel.contact(tire, y_w, 0.1, segs, tire.f_b_static, gaps, ramps)[0]
                else:
                    Ff = tire.contact(y_w, 0.1, segs, tire.f_b_static, [0.0] * len(segs), gaps,
                                      None if gaps is None else [[0.0, 0.0] for _ in gaps], ramps)[0]
                worst = max(worst, abs(F - Ff) / F_S[w])
    print(f"\n{impl}: pieces cropped in {fewer} surfaces; worst difference / F_static {worst:.1e}")
    assert fewer > 100 and worst <= 1e-12


# --------------------------------------------------------------------------- a level road is today's
def _crossing(veh, steps=1200):
    out = []
    for k in range(steps):
        t = 2 * k * veh.rp.dt
        veh.set_beam(1e-3 * np.sin(50 * t + np.arange(20).reshape(4, 5)),
                     50e-3 * np.cos(50 * t + np.arange(20).reshape(4, 5)))
        veh.advance(2)
        veh.evaluate()
        out.append(np.concatenate([veh.X, veh.F_tire, veh.F_beam.ravel(), veh.a_patch, veh.f_b]))
    return np.array(out)


@pytest.mark.parametrize("impl", ["python", pytest.param("c", marks=needs_kernel)])
@pytest.mark.parametrize("kw", [{}, {"bridging": 0.5, "patch_supported": True}, {"belt": False, "patch_variable": False}])
def test_a_level_road_is_todays_surface_bit_for_bit(impl, kw):
    """A road of zeros (over both decks and the joint), and set_road(None) after a rough one, give
    exactly the surface and the crossing without a road: the level deck parts stay one flat segment."""
    rp = RunParams(z_start=-0.8, **kw)
    ref = _crossing(Vehicle(VP, SP, rp, impl=impl))
    zero = Vehicle(VP, SP, rp, impl=impl)
    n = int((SP.W + 6.0) / 0.05)
    zero.set_road(-3.0, 0.05, np.zeros(n), np.zeros(n))
    zero.reset()
    for w in range(4):
        for z in np.linspace(-1.0, SP.W + 1.0, 57):
            got = zero.surface_of(w, z, Z5 + 1e-3, Z5)
            assert got[4] == [] and got[:4] == zero.surface(z, Z5 + 1e-3, Z5)
    assert np.array_equal(_crossing(zero), ref)
    cleared = Vehicle(VP, SP, rp, impl=impl)
    cleared.set_road(*_rough(np.random.default_rng(1)))
    cleared.set_road(None)
    cleared.reset()
    assert np.array_equal(_crossing(cleared), ref)
    # and the road is not ignored: the rough one changes the crossing
    rough = Vehicle(VP, SP, rp, impl=impl)
    rough.set_road(*_rough(np.random.default_rng(1)))
    rough.reset()
    assert not np.array_equal(_crossing(rough, 300), ref[:300])


def test_a_level_road_above_the_deck_is_one_flat_segment():
    """A constant profile c is a flat segment at dh + c (no pieces): the flat code path, not the line
    form with g = 0 (which rounds differently)."""
    veh = Vehicle(VP, SP, RunParams(), impl="python")
    veh.set_road(-5.0, 0.05, np.full(300, 2e-3), np.full(300, 2e-3))
    segs, tags, gaps, gtags, ramps = veh.surface_of(0, -1.0, Z5, Z5)
    assert ramps == [] and segs == [(-VP.r0, VP.r0, 2e-3, 0.0, -1)]


# --------------------------------------------------------------------------- quasi-static
def _harmonic(x0, x1, dx, lam, amp, phase=0.0):
    n = int(round((x1 - x0) / dx)) + 1
    z = x0 + dx * np.arange(n)
    return z, amp * np.cos(2.0 * np.pi * z / lam + phase)


@pytest.mark.parametrize("impl", ["python", pytest.param("c", marks=needs_kernel)])
@pytest.mark.parametrize("belt,pv", [(True, True), (True, False), (False, True), (False, False)])
def test_a_long_harmonic_is_followed_with_the_tire_stiffness(impl, belt, pv):
    """A wave of 5 m and 1 mm under an axle held at its static height: the force change is K u(z),
    K the tire's stiffness on flat ground (a central difference in y_w), u the rise under the axle.

    To first order in the amplitude the tread sees the wave's mean over the contact, with the
    roller's weighting: k_T uniform over [-a, a] and, with the variable patch, k_T = K_tr / (2a)
    following the deflection at the centre.  At a fixed tread compression a wave u0 cos(k xi) about
    the axle changes the force by (K_tread - K_tr (1 - H)) u0, H = sin(ka)/(ka) the mean of the cosine
    over the patch (K_tread = K_tr - F a'/a the tread's tangent stiffness; with the frozen patch
    K_tread = K_tr, a = a_s): a uniform rise would give K_tread u0.  The belt in series takes its share
    of both alike (the belt root moves the tread compression uniformly), so the tire's response is
    K u0 (1 - K_tr (1 - H) / K_tread), a filter of 0.3-1.4 % here (ka = 0.15).  Checked: the
    projection of the force change on u against that to 1e-3 relative (left over: the profile's
    linear interpolation on dx = 0.05 m, (k dx)^2 / 12 = 3e-4, and terms of order (ka)^4), and every
    point against K u to 2 % of K A (the second-order term 1/2 K'' u^2, up to 0.75 % with the static
    patch, plus the filter)."""
    lam, amp = 5.0, 1e-3
    veh = Vehicle(VP, SurfaceParams(), RunParams(belt=belt, patch_variable=pv), impl=impl)
    tire = veh.tires[0]
    F0 = veh.tire_contact(0, -10.0, 0.0)[0]
    e = 1e-6
    K = (veh.tire_contact(0, -10.0, -e)[0] - veh.tire_contact(0, -10.0, e)[0]) / (2 * e)
    z, prof = _harmonic(-30.0, -1.0, 0.05, lam, amp, -np.pi / 2)  # amp sin(k z)
    veh.set_road(z[0], 0.05, prof, prof)
    zs = np.linspace(-15.0, -10.0, 101)[:-1]
    u = amp * np.sin(2.0 * np.pi * zs / lam)
    dF = np.array([veh.tire_contact(0, zk, 0.0)[0] for zk in zs]) - F0
    a = tire.a_static
    ka = 2.0 * np.pi / lam * a
    H = math.sin(ka) / ka
    K_tread = 1.0 / (1.0 / K - 1.0 / tire.k_b) if belt else K
    K_eff = K * (1.0 - tire.K_tr * (1.0 - H) / K_tread)
    fit = float(np.dot(dF, u) / np.dot(u, u))
    resid = float(np.max(np.abs(dF - K * u))) / (K * amp)
    print(f"\n{impl} belt={belt} pv={pv}: K = {K:.6g} N/m, projection / K = {fit / K:.6f}, predicted "
          f"{K_eff / K:.6f} (H = {H:.6f}), max |dF - K u| / (K A) = {resid:.2e}")
    assert abs(fit / K_eff - 1.0) <= 1e-3
    assert resid <= 0.02


# --------------------------------------------------------------------------- enveloping
def _quadrature(tire, c, z, prof, zk):
    """The penetration integral of docs/model.md §3 computed independently of the closed forms:
    Delta(xi) = c + w(zk + xi) - h(xi), w the profile interpolated by numpy (0 off the grid), on each
    grid cell the set Delta > 0 by brentq about the cell's maximum (minimize_scalar), the integral by
    quad; f = max Delta sets a (variable patch).  Returns (F, f)."""
    r0 = tire.r0
    nodes = np.concatenate([[-r0], z[(z > zk - r0) & (z < zk + r0)] - zk, [r0]])

    def delta(xi):
        return c + float(np.interp(zk + xi, z, prof, left=0.0, right=0.0)) - (r0 - math.sqrt(r0 * r0 - xi * xi))

    total, f = 0.0, 0.0
    for lo, hi in zip(nodes[:-1], nodes[1:]):
        m = minimize_scalar(lambda x: -delta(x), bounds=(lo, hi), method="bounded", options={"xatol": 1e-13})
        xm = min((lo, hi, m.x), key=lambda x: -delta(x))
        dm = delta(xm)
        f = max(f, dm)
        if dm <= 0.0:
            continue
        a_ = lo if delta(lo) >= 0.0 else brentq(delta, lo, xm, xtol=1e-15)
        b_ = hi if delta(hi) >= 0.0 else brentq(delta, xm, hi, xtol=1e-15)
        total += quad(delta, a_, b_, epsabs=1e-16, epsrel=1e-13)[0]
    a = math.sqrt(f * (2.0 * r0 - f)) if tire.patch_variable else tire.a_static
    return tire.K_tr * total / (2.0 * a), f


@pytest.mark.parametrize("impl", ["python", pytest.param("c", marks=needs_kernel)])
@pytest.mark.parametrize("lam", [0.1, 0.15])
def test_a_short_harmonic_is_enveloped(impl, lam):
    """A wave shorter than the patch (0.1 m, 0.15 m; 2 a_s = 0.25 m) of 0.1 mm, on a grid of
    dx = 0.01 m, under a tread held at its static deflection (c - f_b = f_static, no damping).

    (1) The force is the exact penetration integral: the closed forms against `_quadrature`, to
    1e-9 relative, with the patch frozen and variable.
    (2) The filter: with k_T = K_tr / (2 a_s) frozen, to first order in the amplitude the force
    change is k_T times the integral of the surface over the contact [-a_s, a_s] (the contact's ends
    move, but the integrand is 0 there: second order), so a wave A cos(k z) gives
    K_tr A H cos(k zk), H = sin(k a_s) / (k a_s) the mean of cos over the patch.  The profile is the
    wave's linear interpolant, whose amplitude at k is A sinc^2(k dx / 2) (its aliases at
    2 pi / dx -/+ k are filtered to < 3e-4 A): the measured factor (the force's Fourier component at
    k over one wavelength, / K_tr A) is compared with sinc^2(k dx/2) H to 2e-3 of the unfiltered
    response K_tr A (second-order and alias terms, measured 4e-4 and less), and must be far from 1
    (the response of a tire that ignored the wave's shape under the patch: sampled at the centre)."""
    amp, dx = 1e-4, 0.01
    out = {}
    for pv in (False, True):
        veh = Vehicle(VP, SurfaceParams(), RunParams(belt=False, patch_variable=pv), impl=impl)
        tire = veh.tires[0]
        z, prof = _harmonic(-8.0, -2.0, dx, lam, amp)
        veh.set_road(z[0], dx, prof, prof)
        zs = -5.0 + np.linspace(0.0, lam, 41)[:-1]
        F = []
        worst = 0.0
        for j, zk in enumerate(zs):
            segs, _, gaps, _, ramps = veh.surface_of(0, zk, Z5, Z5)
            assert segs == [] and len(ramps) >= 2 * VP.r0 / dx
            if impl == "c":
                Fk = kernel.tread_force(tire, tire.f_static, 0.0, segs, gaps, ramps)[0]
            else:
                Fk = tire._tread_force(tire.f_static, 0.0, segs, [], None, gaps, None, None, ramps)[0]
            F.append(Fk)
            if j % 4 == 0:
                Fq, _ = _quadrature(tire, tire.f_static, z, prof, zk)
                worst = max(worst, abs(Fk - Fq) / Fq)
        out[pv] = (np.array(F), worst, tire)
        print(f"\n{impl} lam={lam} pv={pv}: closed form vs quadrature, worst relative {worst:.1e}")
        assert worst <= 1e-9
    F, _, tire = out[False]
    k = 2.0 * np.pi / lam
    comp = 2.0 * np.mean(F * np.cos(k * zs))  # Fourier component at k over one wavelength
    factor = comp / (tire.K_tr * amp)
    ka = k * tire.a_static
    H = math.sin(ka) / ka
    s = math.sin(k * dx / 2) / (k * dx / 2)
    print(f"{impl} lam={lam}: ka = {ka:.3f}, filter measured {factor:.5f}, closed form sinc^2 H = {s * s * H:.5f} "
          f"(H = sin(ka)/(ka) = {H:.5f}, interpolation sinc^2 = {s * s:.5f}); F variation {np.ptp(F):.1f} N "
          f"against K_tr A = {tire.K_tr * amp:.1f} N")
    assert abs(factor - s * s * H) <= 2e-3
    assert abs(factor) < 0.3


@pytest.mark.parametrize("impl", ["python", pytest.param("c", marks=needs_kernel)])
@pytest.mark.parametrize("depth", [0.01, 0.2])
def test_a_run_of_loaded_pieces_ends_at_the_joint(impl, depth):
    """On a joint narrower than the patch (B = BZ = 0.01 m: W = 0.11 m) a deep tread loads the road
    pieces of both decks all along: the pieces before and after the joint are two runs, not one (a run's
    closed form integrates over its whole span).  The road pieces' force, alone (no segments, the
    tread at rest), is the penetration integral over the pieces by quadrature, to 1e-9.  At 0.2 m deep the
    loaded intervals reach |xi| > r0 / 2, where `tread_road.S_diff` takes S at each end, not one asin."""
    sp = SurfaceParams(B=0.01, BZ=0.01)
    veh = Vehicle(VP, sp, RunParams(), impl=impl)
    rng = np.random.default_rng(4)
    veh.set_road(*_rough(rng, sp=sp, dx=0.05, sigma=1e-3))
    tire, r0 = veh.tires[0], VP.r0
    d = tire.y_Ts - tire.f_b_static + depth
    spans = wide = 0
    for zk in np.linspace(0.0, sp.W, 12):
        ramps = veh.surface_of(0, zk, Z5, Z5)[4]
        if impl == "c":
            F, _, _, a = kernel.tread_force(tire, d, 0.0, [], None, ramps)[:4]
        else:
            F, _, _, a = tire._tread_force(d, 0.0, [], None, None, None, None, None, ramps)
        exact = 0.0
        for lo, hi, wa, g in ramps:  # on each piece the set Delta > 0 by brentq about its top, then quad
            def delta(x, lo=lo, wa=wa, g=g):
                return d + wa + g * (x - lo) - (r0 - math.sqrt(r0 * r0 - x * x))
            xm = min(max(g * r0 / math.sqrt(1.0 + g * g), lo), hi)
            if delta(xm) <= 0.0:
                continue
            a_ = lo if delta(lo) >= 0.0 else brentq(delta, lo, xm, xtol=1e-15)
            b_ = hi if delta(hi) >= 0.0 else brentq(delta, xm, hi, xtol=1e-15)
            exact += quad(delta, a_, b_, epsabs=1e-16, epsrel=1e-13)[0]
            wide += a_ * a_ + b_ * b_ > 0.5 * r0 * r0
        spans += any(ramps[k][1] < 0.0 < sp.W - zk <= ramps[k + 1][0] for k in range(len(ramps) - 1))
        assert abs(F * 2.0 * a / tire.K_tr - exact) <= 1e-9 * exact, zk
    assert spans >= 10  # the patch reaches over the joint onto both decks
    assert (wide > 0) == (depth > 0.1)  # S_diff's two ways, one asin and S at each end


def test_S_diff_and_inner_max_are_the_closed_forms_they_replace():
    """`tread_road.line_root` against `chord.line_span`, bit for bit; `tread_road.S_diff` (one asin for S(xb) - S(xa) where xa^2 + xb^2 <= r0^2 / 2, else S at each end)
    against `chord.S_of` at both ends, to round-off, on both sides of that bound; `tread_road.inner_max`
    (a piece's top with one square root) against `chord.line_cap_max`, to round-off, and bit for bit where
    the top falls outside the piece (the end's value)."""
    from vehicle_fmu.chord import S_of, line_cap_max
    from vehicle_fmu.tread_road import S_diff, inner_max
    r0 = VP.r0
    r2 = r0 * r0
    rng = np.random.default_rng(8)
    one = both = 0
    for _ in range(2000):
        xa, xb = np.sort(rng.uniform(-0.999 * r0, 0.999 * r0, 2))
        sa, sb = math.sqrt(r2 - xa * xa), math.sqrt(r2 - xb * xb)
        ref = S_of(r2, r0, xb, sb) - S_of(r2, r0, xa, sa)
        assert abs(S_diff(r2, r0, xa, sa, xb, sb) - ref) <= 4e-16 * r2, (xa, xb)
        one += xa * xa + xb * xb <= 0.5 * r2
        both += xa * xa + xb * xb > 0.5 * r2
    assert one > 300 and both > 300
    for _ in range(500):
        lo = float(rng.uniform(-0.3, 0.2))
        hi, wa, g = lo + float(rng.uniform(0.001, 0.1)), float(rng.normal(0.0, 0.01)), float(rng.normal(0.0, 0.1))
        ul = wa - (r0 - math.sqrt(r2 - lo * lo))
        ur = (wa + g * (hi - lo)) - (r0 - math.sqrt(r2 - hi * hi))
        got, ref = inner_max(r0, wa, g, lo, hi, ul, ur), line_cap_max(r0, wa, g, lo, lo, hi)
        xs = g * r0 / math.sqrt(1.0 + g * g)
        if lo <= xs <= hi:
            assert abs(got - ref) <= 4e-16 * r0, (lo, hi, g)
        else:
            assert got == ref, (lo, hi, g)
    from vehicle_fmu.chord import line_span
    from vehicle_fmu.tread_road import line_root
    roots = 0
    for _ in range(2000):  # line_root: line_span's end where it is a root on the cap, the same bits
        A, g = float(rng.uniform(-0.01, 0.06)), float(rng.normal(0.0, 0.2))
        span = line_span(r0, A, g)
        for up in (True, False):
            x = line_root(r0, A, g, up)
            if x is not None and -r0 < x < r0:
                assert x == span[1 if up else 0], (A, g, up)
                roots += 1
    assert roots > 1500
