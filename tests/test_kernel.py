"""The compiled vehicle kernel (the C model, vehicle_fmu/c/) against the Python reference (issue 12).

The kernel repeats tire.py's and model.py's arithmetic in the same order, and is built without
fused multiply-adds, so the contact (segment forces, lever-rule shares, their derivatives, the
belt root, the patch half-length) is asked to equal the Python code to 1e-12 relative and is in
fact equal to the bit; the accelerations differ by the summation order of the 7 x 7 products
(numpy hands them to BLAS), ~1e-16, and a crossing carries that round-off along.  Every test
prints the largest difference it saw (``pytest -s``) beside its bound.

The session builds the kernel when the source tree has none (tests/conftest.py); without a
compiler the comparisons are skipped and the fallback tests still run.
"""
from __future__ import annotations

import shutil
import time

from pathlib import Path

import numpy as np
import pytest

from master.engines import static_reference as static_ref
from master.evaluation.impact import impact_factors, peaks, Peaks
from master.engines.monolithic import Monolithic
from master.inputs.scenario import build_scenario
from vehicle_fmu import kernel
from vehicle_fmu.model import Vehicle, static_tire_loads
from vehicle_fmu.params import N_CB, RunParams, SurfaceParams, VehicleParams
from vehicle_fmu.tire import FlexibleRollerTire
from tests.vehicle_pair_helpers import (contact_worst, cross_side_by_side, tread_force_worst, worst as _worst,
                                     worst_differences)

RTOL = 1e-12  # the bound, relative to each quantity's scale
VP = VehicleParams()
F_S = static_tire_loads(VP)
SP_OFFSETS = SurfaceParams(dh_1=0.002, dh_2=-0.001, dh_3=0.0, dh_4=0.0015, dh_5=-0.002, exit_step=0.003)
# (patch_variable, patch_supported, bridging): every combination of the switches
SWITCHES = [(pv, sup, bw) for pv in (True, False) for sup in (False, True) for bw in (0.0, 0.5, 1.0)]

needs_kernel = pytest.mark.skipif(not kernel.status()["available"],
                                  reason=f"no compiled kernel: {kernel.status()['reason']}")


def _tire(w, belt=True, pv=True, bw=0.0, sup=False):
    K_T = VP.K_T1 if w < 2 else VP.K_T2
    C_T = VP.C_T1 if w < 2 else VP.C_T2
    return FlexibleRollerTire(F_S[w], K_T, C_T, VP.r0, VP.a_s, belt, pv, bw, sup)


def _surfaces(sp, n, seed):
    """n tire states over the joint: (z, beam y (5,), beam v (5,), tau), wheel positions from before
    the joint's entry to past its exit, beams displaced by up to +-3 mm and moving at +-0.3 m/s."""
    rng = np.random.default_rng(seed)
    z = np.linspace(-VP.r0 - 0.05, sp.W + VP.r0 + 0.05, n) + rng.uniform(-1e-3, 1e-3, n)
    by = rng.uniform(-3e-3, 3e-3, (n, N_CB))
    bv = rng.uniform(-0.3, 0.3, (n, N_CB))
    tau = rng.choice([0.0, 2.5e-5, 5e-5], n)
    return list(zip(z, by, bv, tau))


# --------------------------------------------------------------------------- the tread force
@needs_kernel
@pytest.mark.parametrize("pv,sup,bw", SWITCHES)
def test_tread_force_equals_python_over_a_sweep(pv, sup, bw):
    """`_tread_force` at a given c - f_b, every output: total force, its derivative, f, a, the force
    on each segment and its derivative, the lever-rule shares of each gap and their derivatives.
    120 wheel positions over the joint with offsets x 5 deflections x 3 wheel velocities, front and
    rear tire."""
    geo = Vehicle(VP, SP_OFFSETS, RunParams(bridging=bw, patch_supported=sup, patch_variable=pv), impl="python")
    worst = {}
    n = 0
    for w in (0, 2):
        tire = geo.tires[w]
        scale_F, scale_d = F_S[w], F_S[w] / 1e-3  # N, N per mm of deflection
        for z, by, bv, tau in _surfaces(SP_OFFSETS, 120, seed=w):
            segs, _, gaps, _ = geo.surface(z, by, bv, tau)
            for dc in (-0.03, -0.006, 0.0, 0.004, 0.04):
                for ydot in (-0.4, 0.0, 0.35):
                    c = tire.y_Ts - tire.f_b_static + dc
                    tread_force_worst(worst, tire, c, ydot, segs, gaps, scale_F, scale_d)
                    n += 1
    print(f"\n{n} tread-force evaluations (pv={pv}, sup={sup}, bw={bw}): worst difference / scale "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) <= RTOL, worst


@needs_kernel
@pytest.mark.parametrize("belt", [True, False])
@pytest.mark.parametrize("pv,sup,bw", SWITCHES)
def test_contact_and_belt_root_equal_python(belt, pv, sup, bw):
    """`contact`: the belt root by the safeguarded Newton (accepted step, bisection, warm start from a
    good and from a poor guess), the patch half-length, the segment forces and gap shares."""
    geo = Vehicle(VP, SP_OFFSETS, RunParams(belt=belt, bridging=bw, patch_supported=sup, patch_variable=pv),
                  impl="python")
    worst = {"F": 0.0, "f_b": 0.0, "a": 0.0, "seg": 0.0, "gap": 0.0}
    rng = np.random.default_rng(7)
    n = 0
    for w in (1, 3):
        tire = geo.tires[w]
        for z, by, bv, tau in _surfaces(SP_OFFSETS, 150, seed=10 + w):
            segs, _, gaps, _ = geo.surface(z, by, bv, tau)
            for y_w in (-0.006, -0.002, 0.0, 0.003, 0.012, 0.05):
                ydot = float(rng.uniform(-0.5, 0.5))
                for guess in (tire.f_b_static, float(rng.uniform(0.0, 0.04))):
                    contact_worst(worst, tire, y_w, ydot, segs, guess, gaps, F_S[w])
                    n += 1
    print(f"\n{n} contacts (belt={belt}, pv={pv}, sup={sup}, bw={bw}): worst difference / scale "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) <= RTOL, worst


# --------------------------------------------------------------------------- the vehicle
def _pair(rp, sp=SP_OFFSETS):
    return Vehicle(VP, sp, rp, impl="python"), Vehicle(VP, sp, rp, impl="c")


@needs_kernel
@pytest.mark.parametrize("belt", [True, False])
@pytest.mark.parametrize("pv,sup,bw", SWITCHES)
def test_vehicle_evaluate_equals_python(belt, pv, sup, bw):
    """A whole evaluation of both axles from random states (the sweep of tests/test_mechanisms.py's
    reference): tire forces, beam forces (with lever-rule shares), patch, belt, accelerations; and
    `tire_contact`.  The accelerations go through the 7 x 7 products (BLAS in numpy): round-off,
    bounded relative to the largest acceleration of the sample."""
    rp = RunParams(v=1.0, z_start=-0.3, belt=belt, patch_variable=pv, bridging=bw, patch_supported=sup)
    py, c = _pair(rp)
    rng = np.random.default_rng(3)
    worst = {}
    W = SP_OFFSETS.W
    for _ in range(120):
        n = int(rng.integers(0, int((W + 5.3) / (rp.v * rp.dt))))
        X = np.concatenate([rng.uniform(-2e-3, 2e-3, 3), rng.uniform(-4e-3, 4e-3, 4)])
        V = rng.uniform(-0.3, 0.3, 7)
        y, v = rng.uniform(-3e-3, 1e-3, (4, N_CB)), rng.uniform(-0.2, 0.2, (4, N_CB))
        for veh in (py, c):
            veh.n_steps = n
            veh.X = X.copy()
            veh.V = V.copy()
            veh.state.fb[:] = [t.f_b_static for t in veh.tires]
            veh.set_beam(y, v)
            veh.evaluate()
        acc_scale = float(np.max(np.abs(py.A)))
        for key, s in (("F_tire", F_S.max()), ("F_beam", F_S.max()), ("a_patch", VP.r0), ("f_b", 1e-2),
                       ("acc_w", acc_scale)):
            worst[key] = max(worst.get(key, 0.0), _worst(getattr(c, key), getattr(py, key), s))
        worst["A"] = max(worst.get("A", 0.0), _worst(c.A, py.A, acc_scale))
        w = int(rng.integers(0, 4))
        z = float(rng.uniform(-0.6, W + 0.6))
        a = py.tire_contact(w, z, X[3 + w], V[3 + w], y[w], v[w])
        b = c.tire_contact(w, z, X[3 + w], V[3 + w], y[w], v[w])
        worst["tire_contact"] = max(worst.get("tire_contact", 0.0), _worst(b[0], a[0], F_S[w]),
                                    _worst(b[1], a[1], F_S[w]), _worst(b[2], a[2], 1e-2), _worst(b[3], a[3], VP.r0))
    print(f"\nvehicle evaluations (belt={belt}, pv={pv}, sup={sup}, bw={bw}): worst difference / scale "
          + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) <= RTOL, worst


@needs_kernel
@pytest.mark.parametrize("kw", [{}, {"bridging": 1.0, "patch_supported": True}, {"belt": False, "patch_variable": False}])
def test_advance_and_state_equal_python_over_a_crossing(kw):
    """The vehicle alone crossing a moving joint surface (prescribed beam motion), in communication
    steps of 2 internal steps as the FMU takes them; every 50 steps the state is moved from one
    implementation into the other and back (get_state / set_state)."""
    rp = RunParams(z_start=-0.6, **kw)
    py, c = _pair(rp)
    scale = {"X": 0.0, "V": 0.0, "F_tire": F_S.max(), "F_beam": F_S.max()}
    worst = worst_differences(cross_side_by_side(py, c, 1800, scale), scale)
    assert py.n_steps == c.n_steps == 3600
    print(f"\nvehicle crossing {kw}: worst difference / max |value| " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) <= RTOL, worst


@needs_kernel
def test_a_gap_wider_than_the_tire_gives_no_contact_in_both():
    """With B > 2 r0 a tire in the middle of the gap has no segment under it: the C contact read an
    uninitialised value there (the Python one raised on max() of nothing); both now give the gap
    edges alone, here no contact at all.  (The master refuses such a gap; an FMU host may set it.)"""
    sp = SurfaceParams(B=1.4)
    rp = RunParams(z_start=-0.6)
    py, c = Vehicle(VP, sp, rp, impl="python"), Vehicle(VP, sp, rp, impl="c")
    assert c.impl == "c"
    mid = 0.7   # the front axle over the middle of the first gap [0, B]: 0.7 m from either edge, more than r0
    for veh in (py, c):
        veh.set_beam(np.zeros((4, 5)), np.zeros((4, 5)))
    steps = int(round((mid + 0.6) / (rp.v * rp.dt)))
    for veh in (py, c):
        veh.advance(steps)
        veh.evaluate()
    assert np.array_equal(np.asarray(py.F_tire), np.asarray(c.F_tire)), (py.F_tire, c.F_tire)
    assert np.all(np.isfinite(np.asarray(c.F_tire)))


@needs_kernel
def test_steps_of_other_lengths_equal_python():
    """Communication steps that are not a multiple of dt (`Vehicle.advance_span`: n steps of dt and
    a shorter last one, the FMU's any-step rule): the kernel's loop reads the time as n_steps dt
    plus the sum of the shorter steps, as Vehicle.t does, so both implementations see the same
    surface at the same instants (a kernel counting n_steps dt alone lags by the short steps)."""
    rp = RunParams(z_start=-0.2)
    py, c = _pair(rp)
    for k in range(300):
        y = np.full((4, N_CB), -1e-3 * np.sin(0.01 * k))
        v = np.full((4, N_CB), -1e-3 * np.cos(0.01 * k))
        for veh in (py, c):
            veh.set_beam(y, v)
            veh.advance_span(3, 0.37 * rp.dt)
    for veh in (py, c):
        veh.evaluate()
    assert c.t == py.t == pytest.approx(300 * 3.37 * rp.dt, rel=1e-12)
    assert _worst(c.F_tire, py.F_tire, F_S.max()) <= RTOL
    assert np.abs(c.X - py.X).max() <= RTOL * np.abs(py.X).max()


@needs_kernel
@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the Python path overflows on the way
def test_failures_are_errors_in_both():
    """An absurd beam input (1e300 m) and a NaN make both implementations fail with the errors the
    engines and the FMU catch (ArithmeticError, ValueError: Python's math raises a domain error
    where C goes on to a non-finite force), without taking the step."""
    for impl in ("python", "c"):
        veh = Vehicle(VP, SurfaceParams(), RunParams(z_start=0.2), impl=impl)
        y = np.zeros((4, N_CB))
        y[0, 1] = 1e300
        veh.set_beam(y, np.zeros((4, N_CB)))
        with pytest.raises((FloatingPointError, ValueError)):
            veh.advance(1)
        assert veh.n_steps == 0
        y[0, 1] = float("nan")
        veh.set_beam(y, np.zeros((4, N_CB)))
        with pytest.raises((FloatingPointError, ValueError)):
            veh.evaluate()


# --------------------------------------------------------------------------- whole crossings
def _crossing(sc, impl):
    kernel.set_default(impl)
    static_ref._VEHICLES.clear()  # the static reference caches its vehicle: one per implementation
    try:
        h = Monolithic().run(sc)
        y_s = static_ref.static_reference(sc.vehicle, sc.surface, sc.run_params(), sc.joint, sc.monitor).as_dict()
    finally:
        kernel.set_default(None)
        static_ref._VEHICLES.clear()
    assert h.ok, h.error
    p = peaks(h, sc.W)
    ref = Peaks(h.F_static, {ev: np.asarray(y_s[ev]) for ev in ("front", "rear")}, h.F_static)
    return h, impact_factors(p, ref)


@needs_kernel
@pytest.mark.parametrize("kw", [{}, {"bridging": 0.5, "patch_length": "supported", "dh_mm": [2, 0, -1, 0, 1]}])
def test_monolithic_crossing_equals_python(kw):
    """``build_scenario(d_out=0.6)`` run by the monolithic engine on each implementation.

    Bounds: mu and IM (IM against the static reference, computed on the same implementation) to
    1e-12 absolute (they are ~0.1).  Histories: displacements (y_w, y_mon) to 1e-12 of their largest
    magnitude; forces (F_tire, F_beam, and acc_w as m_w acc_w) to 1e-11 of the largest tire force,
    a_patch to 1e-11 of its largest value.  Why 1e-11 there: the states of the two runs differ by
    round-off (1e-18 m, from the order of the 7 x 7 products), and that is enough, at a few isolated
    steps, to switch the belt Newton between accepting its last update (an error ~F'' step^2, up to
    ~4e-12 of F by tire.py's design) and one more iteration; the steps before and after agree to
    ~1e-15 and nothing accumulates (measured: one such step in 8473, 3.8e-12 of F on a tire at rest
    on the deck, the wheel displacements 3e-18 m apart there)."""
    sc = build_scenario(d_out=0.6, **kw)
    t0 = time.perf_counter()
    h_py, s_py = _crossing(sc, "python")
    t1 = time.perf_counter()
    h_c, s_c = _crossing(sc, "c")
    t2 = time.perf_counter()
    mu = max(abs(s_c["mu"][w] - s_py["mu"][w]) for w in s_py["mu"])
    im = max(abs(a - b) for ev in ("front", "rear") for a, b in zip(s_c["IM"][ev], s_py["IM"][ev]))
    F_max = float(np.max(np.abs(h_py.F_tire)))
    m_w = np.array([sc.vehicle.m_w1] * 2 + [sc.vehicle.m_w2] * 2)
    hist = {"F_tire": (_worst(h_c.F_tire, h_py.F_tire, F_max), 1e-11),
            "F_beam": (_worst(h_c.F_beam, h_py.F_beam, F_max), 1e-11),
            "m_w acc_w": (_worst(h_c.acc_w * m_w, h_py.acc_w * m_w, F_max), 1e-11),
            "a_patch": (_worst(h_c.a_patch, h_py.a_patch, float(np.max(h_py.a_patch))), 1e-11),
            "y_w": (_worst(h_c.y_w, h_py.y_w, float(np.max(np.abs(h_py.y_w)))), RTOL),
            "y_mon": (_worst(h_c.y_mon, h_py.y_mon, float(np.max(np.abs(h_py.y_mon)))), RTOL),
            "z_front": (_worst(h_c.z_front, h_py.z_front, 1.0), 0.0)}
    print(f"\nmonolithic crossing {kw or 'basic'} ({len(h_py.t)} steps; python {t1 - t0:.2f} s, c {t2 - t1:.2f} s, "
          f"each with its static reference): |d mu| {mu:.1e}, |d IM| {im:.1e} (bound {RTOL:.0e}); histories "
          + ", ".join(f"{k} {v:.1e} ({b:.0e})" for k, (v, b) in hist.items()))
    assert mu <= RTOL and im <= RTOL
    assert all(v <= b for v, b in hist.values()), hist


# --------------------------------------------------------------------------- selection and fallback
def test_selection_by_argument_switch_and_environment(monkeypatch):
    monkeypatch.delenv(kernel.ENV, raising=False)
    rp = RunParams()
    assert type(Vehicle(VP, SurfaceParams(), rp, impl="python")) is Vehicle
    monkeypatch.setenv(kernel.ENV, "python")
    assert Vehicle(VP, SurfaceParams(), rp).impl == "python"
    monkeypatch.setenv(kernel.ENV, "bogus")
    with pytest.raises(ValueError, match=kernel.ENV):
        Vehicle(VP, SurfaceParams(), rp)
    monkeypatch.setenv(kernel.ENV, "auto")
    expected = "c" if kernel.status()["available"] else "python"
    assert Vehicle(VP, SurfaceParams(), rp).impl == expected
    kernel.set_default("python")  # the module switch wins over the environment
    try:
        monkeypatch.setenv(kernel.ENV, "c")
        assert Vehicle(VP, SurfaceParams(), rp).impl == "python"
        assert Vehicle(VP, SurfaceParams(), rp, impl="auto").impl == expected  # the argument wins
    finally:
        kernel.set_default(None)
    with pytest.raises(ValueError):
        kernel.set_default("fortran")
    assert "vehicle physics:" in kernel.describe(expected)


def test_asking_for_c_without_a_kernel_is_an_error_and_auto_falls_back(monkeypatch):
    """Where no compiled kernel loads (win64, no compiler), "auto" gives the Python physics and
    says why; "c" is refused with that reason."""
    monkeypatch.setattr(kernel.KERNEL, "_state", (None, None, None, "no compiled kernel (test)"))
    assert not kernel.status()["available"]
    veh = Vehicle(VP, SurfaceParams(), RunParams(), impl="auto")
    assert type(veh) is Vehicle and veh.impl == "python"
    assert "pure Python (no compiled kernel (test))" in kernel.describe("python")
    with pytest.raises(RuntimeError, match="no compiled kernel"):
        Vehicle(VP, SurfaceParams(), RunParams(), impl="c")


@needs_kernel
def test_a_library_built_from_another_source_is_refused(monkeypatch):
    path = kernel.status()["path"]
    monkeypatch.setattr(kernel.BUILD, "source_hash", lambda: "0" * 16)
    with pytest.raises(RuntimeError, match="built from another source"):
        kernel.KERNEL._open(Path(path))


@needs_kernel
def test_a_library_compiled_with_other_flags_is_refused(monkeypatch):
    """One set of flags for every build path (setup.py, the FMU build, the session build here):
    a library that records others is refused, since they could change the results' last bits."""
    path = kernel.status()["path"]
    assert kernel.library().vk_build_flags().decode() == kernel.BUILD.flags_text()
    monkeypatch.setattr(kernel.BUILD, "flags_text", lambda: "-O3 -ffast-math")
    with pytest.raises(RuntimeError, match="compiled with other flags"):
        kernel.KERNEL._open(Path(path))


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="needs a C compiler")
def test_setup_py_builds_the_kernel_with_the_flags_of_kernel_build(tmp_path):
    """pip's build step (setup.py build_ext) compiles with kernel_build's flags, not setuptools'
    (-O3 -g -fwrapv from the Python build): the library it makes loads here."""
    import subprocess
    import sys
    root = Path(__file__).resolve().parents[1]
    run = subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--build-lib", str(tmp_path / "lib"),
                          "--build-temp", str(tmp_path / "tmp")], cwd=root, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    built = list((tmp_path / "lib" / "vehicle_fmu").glob("_kernel*.so"))
    assert len(built) == 1
    lib, _ = kernel.KERNEL._open(built[0])  # refused if its flags were not kernel_build's
    assert lib.vk_build_flags().decode() == kernel.BUILD.flags_text()


def test_deepcopy_and_pickle_keep_the_state():
    import copy
    import pickle
    veh = Vehicle(VP, SurfaceParams(), RunParams(z_start=-0.3))
    veh.set_beam(np.full((4, N_CB), -1e-3), np.zeros((4, N_CB)))
    veh.advance(40)
    for other in (copy.deepcopy(veh), pickle.loads(pickle.dumps(veh))):
        assert type(other) is type(veh)
        other.advance(10)
        veh2 = copy.deepcopy(veh)
        veh2.advance(10)
        np.testing.assert_array_equal(other.X, veh2.X)
        np.testing.assert_array_equal(other.evaluate().F_beam, veh2.evaluate().F_beam)
    assert veh.n_steps == 40
