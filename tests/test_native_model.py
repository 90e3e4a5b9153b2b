"""The C model's setup (vehicle_fmu/c/: the checks, the calibration, the constants) against the
Python reference, as the native FMU and the compiled kernel run it (issue 19.1).

* scipy's brentq ported to C finds the same double as scipy's, on the calibration's functions and
  on others, and fails the same way;
* the tire calibration is bit-identical to `FlexibleRollerTire`'s over a grid of loads, stiffnesses,
  radii, patch lengths and switches;
* the constants of the setup (static loads, wheel paths, M, T, tires, segments) are bit-identical;
  C and K are 4-term sums that numpy hands to BLAS (fused multiply-adds, its own order): they
  differ only where the exact result is 0 by the left/right symmetry (bounce-roll, pitch-roll), by
  round-off;
* the parameter checks refuse the same values with the same messages: every field's range (read
  from its metadata by Python, generated into the C range table) and the cross-field equations,
  on a matrix of bad values;
* the C messages write numbers as Python's repr does.

Skipped without the compiled kernel (no C compiler).
"""
from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest
from scipy.optimize import brentq

from vehicle_fmu import kernel, layout
from vehicle_fmu.assembly import static_tire_loads
from vehicle_fmu.model import Vehicle
from vehicle_fmu.params import PARAMETERS, RoadParams, RunParams, SurfaceParams, VehicleParams
from vehicle_fmu.tire import FlexibleRollerTire

pytestmark = pytest.mark.skipif(not kernel.status()["available"],
                                reason=f"no compiled kernel: {kernel.status()['reason']}")


# --------------------------------------------------------------------------- brentq
FUNCTIONS = [
    (lambda x: x ** 3 - 2.0, 0.0, 2.0),
    (lambda x: math.cos(x) - x, 0.0, 1.0),
    (lambda x: math.exp(x) - 5.0, 0.0, 3.0),
    (lambda x: (x - 0.3) * (x + 7.0) * (x - 11.0), -1.0, 5.0),
    (lambda x: math.atan(1e3 * (x - 0.123456789)), -3.0, 4.0),   # steep: many bisections
    (lambda x: x - 1e-12, 0.0, 1.0),                             # a root near the end
]


@pytest.mark.parametrize("k", range(len(FUNCTIONS)))
@pytest.mark.parametrize("xtol,rtol", [(1e-16, 8.9e-16), (1e-17, 8.9e-16), (2e-12, 4 * np.finfo(float).eps),
                                       (1e-6, 1e-10)])
def test_brentq_port_finds_scipys_root_to_the_bit(k, xtol, rtol):
    f, a, b = FUNCTIONS[k]
    ref = brentq(f, a, b, xtol=xtol, rtol=rtol, maxiter=200)
    got, status = kernel.brentq(f, a, b, xtol, rtol, 200)
    assert status == 0 and got == ref, (got, ref)


def test_brentq_port_fails_as_scipy_does():
    f = lambda x: x * x + 1.0  # noqa: E731  (no root)
    with pytest.raises(ValueError, match="must have different signs"):
        brentq(f, -1.0, 1.0)
    assert kernel.brentq(f, -1.0, 1.0, 1e-12, 1e-15, 100)[1] == -1
    with pytest.raises(RuntimeError, match="Failed to converge"):
        brentq(math.sin, 1.0, 4.0, xtol=1e-16, rtol=8.9e-16, maxiter=3)
    assert kernel.brentq(math.sin, 1.0, 4.0, 1e-16, 8.9e-16, 3)[1] == -2
    nan_at = lambda x: float("nan") if x > 0.5 else x - 0.75  # noqa: E731
    with pytest.raises(ValueError, match="is NaN"):
        brentq(nan_at, 0.0, 1.0)
    assert kernel.brentq(nan_at, 0.0, 1.0, 1e-12, 1e-15, 100)[1] == -3


# --------------------------------------------------------------------------- calibration
GRID = [(F, K, r0, a_s, belt, pv)
        for F in (5e3, 31_868.1, 56_395.0, 2e5) for K in (5e5, 1e6, 2e6, 4e6) for r0 in (0.4, 0.5425, 0.6)
        for a_s in (0.08, 0.11, 0.15) for belt in (True, False) for pv in (True, False)]


def test_tire_calibration_is_bit_identical_to_python():
    """Every constant of every tire of the grid (576 tires; with the belt those whose tread would be
    softer than K_T are refused by both, with the same message)."""
    compared = refused = 0
    for F, K, r0, a_s, belt, pv in GRID:
        try:
            t = FlexibleRollerTire(F, K, 0.002 * K, r0, a_s, belt, pv, 0.5, True)
        except ValueError as e:
            with pytest.raises(ValueError) as c:
                kernel.calibrate(F, K, 0.002 * K, r0, a_s, belt, pv, 0.5, True)
            text, rc, _ = c.value.args
            if rc == 3:  # a parameter: the C gives the rule of ParameterError's message
                assert str(e) == f"parameter a_s = {a_s!r} is out of range: it must be {text}"
            else:        # a root search: scipy's message after what was searched for
                assert text.endswith(": " + str(e)), (text, str(e))
            refused += 1
            continue
        c = kernel.calibrate(F, K, 0.002 * K, r0, a_s, belt, pv, 0.5, True)
        for name, value in c.items():
            assert float(getattr(t, name)) == value, (F, K, r0, a_s, belt, pv, name, value, getattr(t, name))
        compared += 1
    print(f"\n{compared} tire calibrations bit-identical, {refused} refused by both")
    assert compared > 400 and refused > 0  # the grid reaches both outcomes


def test_setup_constants_equal_python():
    for kw in ({}, {"belt": False, "patch_variable": False}, {"bridging": 0.7, "patch_supported": True}):
        vp = VehicleParams(m_C=14000.0, l1=3.1, b2=0.91, c_s1=9000.0)
        sp = SurfaceParams(B=0.05, dh_2=0.001, exit_step=-0.002)
        rp = RunParams(x_LR=5.2, z_start=-0.9, **kw)
        py, c = Vehicle(vp, sp, rp, impl="python"), Vehicle(vp, sp, rp, impl="c")
        a, b = py.state.array, c.state.array
        consts = slice(0, layout.OFFSET["NSTEPS"])
        differ = np.flatnonzero(a[consts] != b[consts])
        in_matrices = {layout.OFFSET["CMAT"] + k for k in range(49)} | {layout.OFFSET["KMAT"] + k for k in range(49)}
        assert set(differ) <= in_matrices, [layout.BLOCKS[i] for i in differ]
        for M in ("C", "K"):
            d = np.abs(getattr(py, M) - getattr(c, M))
            exact_zero = getattr(c, M) == 0.0  # the entries that differ are C's exact zeros
            assert np.all(exact_zero[d > 0])
            # a 4-term sum carries <= 4 eps of its largest term
            assert d.max() <= 1e-15 * np.abs(getattr(py, M)).max(), (M, d.max())
        np.testing.assert_array_equal(c.F_static, static_tire_loads(vp))


# --------------------------------------------------------------------------- parameter checks
def _bad_values():
    """(overrides) sets of bad values: each field's range from below and above (and NaN, inf), and
    the cross-field conditions; some with several bad values (the first in check order is reported)."""
    cases = []
    for cls, f in PARAMETERS:
        rng = f.metadata.get("range")
        if rng is None:
            continue
        lo, hi, lo_open, hi_open = rng
        if math.isfinite(lo):
            cases.append({f.name: lo if lo_open else lo - 1e-9})
        if math.isfinite(hi):
            cases.append({f.name: hi if hi_open else hi * 1.5})
        cases += [{f.name: math.nan}, {f.name: -math.inf}]
    cases += [
        {"a_s": 0.5425}, {"a_s": 0.6, "r0": 0.55},                                 # a_s < r0
        {"dh_3": 0.12}, {"exit_step": -0.2}, {"dh_1": 0.05, "HZ": 0.04},           # |dh| < HZ
        {"B": 0.25, "patch_supported": True, "patch_variable": False},             # B < 2 a_s (frozen)
        {"B": 0.22, "a_s": 0.11, "patch_supported": True, "patch_variable": False, "bridging": 0.99},
        {"K_T1": 1e8},                                                             # tread softer than K_T
        {"K_T2": 3e7, "belt": True},
        {"m_C": -1.0, "B": 0.0, "dt": 0.0},                                        # several: the first
        {"r0": 0.1, "dh_5": 1.0},
        {"m_C": -0.30000000000000004}, {"dh_2": 0.1 + 0.2},                     # shown to 12 digits (0.3)
        # the road (issue 28): whole numbers, its own conditions, then with the vehicle
        {"road_class": 2.5}, {"road_seed": 3.0000001}, {"road_n_harmonics": 0.0}, {"road_class": 7.0},
        {"road_Gd_n0": 1e-5}, {"road_class": 3, "road_Gd_n0": 1e-5}, {"road_n_min": 3.0}, {"road_n_min": 2.83},
        {"road_dx": 0.1}, {"road_n_max": 10.0, "road_dx": 0.03},
        {"road_class": 2},                                                         # starts on the rough stretch
        {"road_class": 6, "road_Gd_n0": 1e-6, "z_start": -19.9},
        {"road_class": 2, "z_start": -20.0, "road_dx": 0.008},                   # finer than a patch holds
        {"road_class": 2, "z_start": -20.0, "r0": 3.5, "a_s": 0.2},              # the default spacing too fine
        {"road_class": 1, "z_start": -2.0, "road_length_before": 2.0, "road_n_max": 40.0, "road_dx": 0.00625},
    ]
    return cases


def _python_message(over):
    kw = {cls: {f.name: over[f.name] for f in fields(cls) if f.name in over}
          for cls in (VehicleParams, SurfaceParams, RunParams, RoadParams)}
    try:
        Vehicle(VehicleParams(**kw[VehicleParams]), SurfaceParams(**kw[SurfaceParams]), RunParams(**kw[RunParams]),
                impl="python", road=RoadParams(**kw[RoadParams]))
    except ValueError as e:
        return str(e)
    return None


def _c_message(over):
    return kernel.setup_message([float(over.get(f.name, f.default)) for _, f in PARAMETERS])


def test_c_and_python_refuse_the_same_parameters_with_the_same_message():
    cases = _bad_values()
    for over in cases:
        py, c = _python_message(over), _c_message(over)
        assert py is not None and py == c, (over, py, c)
    for ok in ({"a_s": 0.12}, {"dh_3": 0.119}, {"B": 0.25, "patch_supported": True, "patch_variable": False,
                                                "bridging": 1.0}, {"v": 0.0}, {"dt": 1e-3},
               {"road_class": 2, "z_start": -20.0}, {"road_class": 6, "road_Gd_n0": 0.0},
               {"road_class": 5, "z_start": -5.0, "road_length_before": 5.0, "road_dx": 0.009}):
        assert _python_message(ok) is None and _c_message(ok) is None, ok   # the boundaries that are allowed
    print(f"\n{len(cases)} bad parameter sets: the same message from C and Python, e.g. {_c_message(cases[0])!r}")


def test_a_calibration_that_fails_fails_in_both():
    """Belt off with an absurdly soft K_T: no static deflection in [1e-9 r0, r0 / 2] (scipy's brentq:
    "f(a) and f(b) must have different signs"; the C says which tire)."""
    over = {"belt": False, "K_T1": 1.0}
    py, c = _python_message(over), _c_message(over)
    assert py == "f(a) and f(b) must have different signs"
    assert c.startswith("tire FL cannot be calibrated") and py in c


def test_c_repr_is_pythons():
    rng = np.random.default_rng(5)
    values = [0.0, -0.0, 1.0, 0.1, 1e-5, 1e-4, 1e16, 1e15, 123456789.0, 60 / 3.6, 5e-324, 1.7976931348623157e308,
              math.inf, -math.inf, math.nan, -2.5e-7, 1e22, 0.30000000000000004]
    values += list(rng.uniform(-1e6, 1e6, 500)) + list(10.0 ** rng.uniform(-300, 300, 500))
    bad = [(v, kernel.c_repr(v)) for v in map(float, values) if kernel.c_repr(v) != repr(v)]
    assert not bad, bad[:5]
