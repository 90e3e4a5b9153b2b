"""The road roughness generator (cosim_common/road.py) and its C twin (cosim_common/c/road.c), issue 28.

- the PSD of the generated profiles, averaged over 20 seeds, within 10 % of ISO 8608's in octave
  bands inside the band (and the same check refuses the neighbouring class);
- SplitMix64 against its published outputs and an independent (numpy uint64) implementation;
  the same seed the same bits, another seed another profile;
- the C twin (built here with the FMUs' flags, loaded with ctypes) against Python;
- zero at the joint edges, over the joint and outside the stretches; the run-in starts at 0;
- flat and Gd_n0 = 0 give zeros; the refusals name the key or the file; the CSV round trip.
"""
from __future__ import annotations

import ctypes
import json
import math
import struct
import subprocess

import numpy as np
import pytest
from scipy import signal

from cosim_common import ckernel, pmath
from cosim_common.parameters import ParameterError
from cosim_common.road import (CLASSES, N0, ProfileFileError, RoadSpec, generate, harmonics, make_grid,
                               read_profile_csv, splitmix64, write_profile_csv)

W = 0.76                       # joint width, 6 B + 5 BZ of the default joint [m]
FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno", "-Wall", "-Wextra"]


def _take(stream, n):
    return [next(stream) for _ in range(n)]


# --------------------------------------------------------------------------------------------------
# the spectrum
# --------------------------------------------------------------------------------------------------
def _band_power(gd_n0, w, lo, hi):
    """int_lo^hi Gd_n0 (n/n0)^-w dn [m^2], in closed form."""
    if w == 1:
        return gd_n0 * N0 * math.log(hi / lo)
    return gd_n0 * N0 ** w * (hi ** (1 - w) - lo ** (1 - w)) / (1 - w)


OCTAVES = [(0.0625 * 2 ** i, 0.125 * 2 ** i) for i in range(5)]   # 0.0625 .. 2 cycles/m


def _band_estimates(spec_kw, seeds=range(20)):
    """Per octave band: the Welch estimate of the band's power [m^2], averaged over the seeds.  The
    profiles: 2000 m before the joint, no run-in, the coarsest grid allowed (1/(4 n_max))."""
    est = np.zeros(len(OCTAVES))
    for seed in seeds:
        p = generate(RoadSpec(seed=seed, length_before=2000.0, length_after=0.0, taper=0.0, dx=0.25 / 2.83,
                              **spec_kw), W)
        x = p.left[:p.grid.n_before + 1]
        f, psd = signal.welch(x, fs=1.0 / p.dx, window="hann", nperseg=2 ** 13, detrend="constant")
        df = f[1] - f[0]
        est += [psd[(f >= lo) & (f < hi)].sum() * df for lo, hi in OCTAVES]
    return est / len(seeds)


def _iso(gd_n0, w):
    return np.array([_band_power(gd_n0, w, lo, hi) for lo, hi in OCTAVES])


def test_psd_within_10_percent_of_the_class():
    """Class B, 20 seeds of 2000 m (Welch, Hann, 690 m segments: 0.0014 cycles/m bins, 43 or more
    per octave): each octave band's mean power within 10 % of the integral of ISO's Gd(n).  The
    bands stay an octave inside ISO's band (0.011..2.83), below where the 690 m segments do not
    resolve the longest waves and above where the band's last harmonics leak past its top.  Why
    10 %: each band holds ~25 harmonics, and a band edge that cuts one in half is 2 %; the edge bins
    of the estimate 2 % of an octave's; the seeds' scatter of the band power (harmonics closer than
    a bin beat, the mean over 20 seeds) a few %.  The measured errors are printed (-s).  The
    waviness's effect on the harmonics is checked in closed form below (a second spectrum here would
    double this test's 10-20 s)."""
    est = _band_estimates({"profile": "B"})
    ratios = est / _iso(CLASSES["B"], 2.0)
    print(f"\nclass B: estimate / ISO per octave {[round(float(r), 3) for r in ratios]}, "
          f"worst {np.max(np.abs(ratios - 1)):.1%}")
    assert np.all(np.abs(ratios - 1) <= 0.10), ratios
    # the criterion can fail: these profiles are not class A's (4 times less power), nor of w = 2.5
    assert np.all(est / _iso(CLASSES["A"], 2.0) > 3)
    assert np.max(np.abs(est / _iso(CLASSES["B"], 2.5) - 1)) > 0.10


def test_harmonics_carry_the_band_variance():
    """sum a_k^2 / 2 = int Gd dn over [n_min, n_max] to 1e-4 (midpoint rule in ln n, du^2/24 ~ 3e-5;
    w = 1, 2, 2.5), each a_k^2 / 2 = Gd(n_k) dn_k to round-off, the frequencies log-spaced (constant
    ratio) inside the band, the bands tiling it."""
    for w in (2.0, 2.5, 1.0):
        spec = RoadSpec(profile="custom", Gd_n0=256e-6, waviness=w)
        n, dn, a, phi = harmonics(spec)
        want = _band_power(spec.Gd_n0, w, spec.n_min, spec.n_max)
        assert abs(np.sum(a ** 2) / 2 / want - 1) < 1e-4, w
        assert np.allclose(a ** 2 / 2, spec.Gd_n0 * (n / N0) ** -w * dn, rtol=1e-13, atol=0)
    spec = RoadSpec(profile="C")
    n, dn, a, phi = harmonics(spec)
    assert np.allclose(n[1:] / n[:-1], n[1] / n[0], rtol=1e-12) and spec.n_min < n[0] < n[-1] < spec.n_max
    assert abs(dn.sum() / (spec.n_max - spec.n_min) - 1) < 1e-12
    assert np.all((phi >= 0) & (phi < 2 * math.pi))


# --------------------------------------------------------------------------------------------------
# SplitMix64 and reproducibility
# --------------------------------------------------------------------------------------------------
def _splitmix64_numpy(seed, n):
    """An independent implementation: numpy's wrapping uint64 arithmetic."""
    s, out = np.uint64(seed), []
    with np.errstate(over="ignore"):
        for _ in range(n):
            s = s + np.uint64(0x9E3779B97F4A7C15)
            z = (s ^ (s >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            out.append(int(z ^ (z >> np.uint64(31))))
    return out


def test_splitmix64_reference_values():
    """The published outputs (Rosetta Code's SplitMix64 task, seed 1234567; Vigna's splitmix64.c from
    state 0), checked before against the numpy implementation below, and 1000 outputs of several
    seeds equal to that implementation's."""
    assert _take(splitmix64(1234567), 5) == [6457827717110365317, 3203168211198807973, 9817491932198370423,
                                             4593380528125082431, 16408922859458223821]
    assert _take(splitmix64(0), 3) == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]
    for seed in (0, 1, 1234567, 2 ** 63 - 1, 0xDEADBEEF):
        assert _take(splitmix64(seed), 1000) == _splitmix64_numpy(seed, 1000), seed


def test_same_seed_same_bits_other_seed_other_profile():
    a, b = generate(RoadSpec(profile="C", seed=7), W), generate(RoadSpec(profile="C", seed=7), W)
    assert a.left.tobytes() == b.left.tobytes() and a.right.tobytes() == b.right.tobytes()
    assert a.left.tobytes() == a.right.tobytes()       # one profile for both tracks
    c = generate(RoadSpec(profile="C", seed=8), W)
    assert np.max(np.abs(a.left - c.left)) > 0.1 * np.max(np.abs(a.left))
    assert a.describe()["generator"] == "splitmix64" and a.describe()["seed"] == 7
    assert json.loads(json.dumps(a.describe()))["Gd_n0"] == 256e-6 and a.describe()["grid_dx"] == a.dx


# --------------------------------------------------------------------------------------------------
# the C twin
# --------------------------------------------------------------------------------------------------
class CSpec(ctypes.Structure):
    _fields_ = [("Gd_n0", ctypes.c_double), ("waviness", ctypes.c_double), ("seed", ctypes.c_uint64),
                ("length_before", ctypes.c_double), ("length_after", ctypes.c_double),
                ("n_min", ctypes.c_double), ("n_max", ctypes.c_double), ("n_harmonics", ctypes.c_int),
                ("taper", ctypes.c_double), ("dx", ctypes.c_double)]


class CGrid(ctypes.Structure):
    _fields_ = [("W", ctypes.c_double), ("dx", ctypes.c_double), ("n_before", ctypes.c_int),
                ("n_joint", ctypes.c_int), ("n_after", ctypes.c_int), ("n", ctypes.c_int)]


@pytest.fixture(scope="module")
def croad(tmp_path_factory):
    """road.c and pmath in a shared library (the FMUs' flags), its functions typed."""
    cc = ckernel.compiler_command()
    if cc is None:
        pytest.skip("no C compiler")
    lib = tmp_path_factory.mktemp("road") / "libroad.so"
    run = subprocess.run([*cc, *FLAGS, "-shared", "-fPIC", "-I", str(ckernel.PMATH_DIR), "-o", str(lib),
                          str(ckernel.PMATH_DIR / "road.c"), *map(str, ckernel.PMATH_SOURCES), "-lm"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "warning" not in run.stderr, run.stderr
    dll = ctypes.CDLL(str(lib))
    dll.road_check.argtypes = [ctypes.POINTER(CSpec)]
    dll.road_make_grid.argtypes = [ctypes.POINTER(CSpec), ctypes.c_double, ctypes.POINTER(CGrid)]
    dll.road_generate.argtypes = [ctypes.POINTER(CSpec), ctypes.POINTER(CGrid), ctypes.c_void_p, ctypes.c_void_p]
    dll.road_grid_z.argtypes, dll.road_grid_z.restype = [ctypes.POINTER(CGrid), ctypes.c_int], ctypes.c_double
    dll.road_error_key.argtypes, dll.road_error_key.restype = [ctypes.c_int], ctypes.c_char_p
    dll.road_class_Gd_n0.argtypes, dll.road_class_Gd_n0.restype = [ctypes.c_char_p], ctypes.c_double
    dll.road_splitmix64.argtypes = [ctypes.POINTER(ctypes.c_uint64)]
    dll.road_splitmix64.restype = ctypes.c_uint64
    dll.road_phase.argtypes, dll.road_phase.restype = [ctypes.c_uint64], ctypes.c_double
    return dll


def _cspec(spec, **override):
    values = {f: getattr(spec, f) for f, _ in CSpec._fields_}
    values.update(override)
    return CSpec(**values)


def _c_generate(dll, spec, w):
    """(grid, left, right) of the C twin."""
    cs, g = _cspec(spec), CGrid()
    assert dll.road_make_grid(ctypes.byref(cs), w, ctypes.byref(g)) == 0
    left, right = np.full(g.n, np.nan), np.full(g.n, np.nan)
    assert dll.road_generate(ctypes.byref(cs), ctypes.byref(g), left.ctypes.data, right.ctypes.data) == 0
    return g, left, right


C_CASES = [({"profile": "B", "seed": 1}, W), ({"profile": "E", "seed": 2 ** 63 - 1}, W),
           ({"profile": "custom", "Gd_n0": 3e-5, "waviness": 2.5, "seed": 99, "taper": 0.0, "length_after": 0.0}, W),
           ({"profile": "D", "seed": 5, "n_harmonics": 37, "dx": 0.013, "length_before": 35.0, "taper": 50.0}, 1.1),
           ({"profile": "A", "seed": 3}, 0.0), ({"profile": "flat"}, W)]


def test_c_twin_equals_python(croad):
    """The C twin's grid equals Python's to the bit and its profile Python's to 1e-15 of the profile's
    largest magnitude (the elementary functions: C pmath's fdlibm, Python the C library's, both within
    an ulp); the bit-equal share and the largest difference are printed (-s).  The same comparison
    tells another seed apart (it can fail)."""
    for kw, w in C_CASES:
        spec = RoadSpec(**kw)
        p = generate(spec, w)
        g, left, right = _c_generate(croad, spec, w)
        assert (g.dx, g.n_before, g.n_joint, g.n_after, g.n) == (p.dx, p.grid.n_before, p.grid.n_joint,
                                                                 p.grid.n_after, p.z.size), kw
        assert np.array([croad.road_grid_z(ctypes.byref(g), i) for i in range(g.n)]).tobytes() == p.z.tobytes()
        assert left.tobytes() == right.tobytes()
        scale = np.max(np.abs(p.left))
        diff = np.max(np.abs(left - p.left))
        if spec.rough:
            print(f"\n{kw}: max |C - Python| = {diff:.3g} m = {diff / scale:.3g} of max |r| = {scale:.3g} m; "
                  f"bit-equal {np.count_nonzero(left == p.left)}/{left.size}")
            assert diff <= 1e-15 * scale, kw
            assert left.tobytes() == p.left.tobytes(), kw
        else:
            assert np.all(left == 0) and np.all(p.left == 0)
    # dx = 0 in C: the default spacing, as None in Python
    g = CGrid()
    assert croad.road_make_grid(ctypes.byref(_cspec(RoadSpec(profile="B"), dx=0.0)), W, ctypes.byref(g)) == 0
    assert (g.dx, g.n) == (generate(RoadSpec(profile="B"), W).dx, generate(RoadSpec(profile="B"), W).z.size)
    code = croad.road_make_grid(ctypes.byref(_cspec(RoadSpec(profile="B"))), -0.1, ctypes.byref(g))
    assert croad.road_error_key(code) == b"W"
    g, left, _ = _c_generate(croad, RoadSpec(profile="B"), W)
    g.n += 1                                           # an inconsistent grid: refused, nothing written
    assert croad.road_generate(ctypes.byref(_cspec(RoadSpec(profile="B"))), ctypes.byref(g), left.ctypes.data,
                               None) == 12
    spec = RoadSpec(profile="B", seed=1)
    _, other, _ = _c_generate(croad, RoadSpec(profile="B", seed=2), W)
    assert np.max(np.abs(other - generate(spec, W).left)) > 1e-15 * np.max(np.abs(other))


def test_python_log_exp_are_pmaths(croad):
    """cosim_common.pmath's log and exp (what the harmonics use) give pm_log's and pm_exp's bits: on
    20 000 random arguments each (the harmonics' range and far beyond) and the special values.  The
    C library's differ from them on some (printed with -s): that is why road.py does not use math's."""
    pm_log, pm_exp = croad.pm_log, croad.pm_exp
    for f in (pm_log, pm_exp):
        f.argtypes, f.restype = [ctypes.c_double], ctypes.c_double
    rng = np.random.default_rng(28)
    cases = {"log": (pmath.log, pm_log, math.log, np.r_[np.exp(rng.uniform(-700, 700, 10_000)),
                                                        rng.uniform(0.001, 30.0, 10_000), 5e-324, 1.0, 2.0]),
             "exp": (pmath.exp, pm_exp, math.exp, np.r_[rng.uniform(-745, 709, 10_000), rng.uniform(-8, 8, 10_000),
                                                        0.0, 1.0, -1.0, 1e-30, 709.7, -745.1])}
    for name, (py, c, libm, xs) in cases.items():
        xs = xs.tolist()
        bad = [x for x in xs if struct.pack("<d", py(x)) != struct.pack("<d", c(x))]
        assert not bad, f"{name}: {len(bad)} of {len(xs)} differ from pmath's C, e.g. {bad[:3]}"
        print(f"\n{name}: the C library's differs from pmath's on {sum(libm(x) != c(x) for x in xs)} of {len(xs)}")
    assert math.isinf(pmath.log(0.0)) and math.isnan(pmath.log(-1.0)) and pmath.exp(-math.inf) == 0.0


def test_python_cos_array_is_pmaths(croad):
    """cosim_common.pmath.cos_array (the harmonics' and the run-in's cos) gives pm_cos's bits below
    2^20 pi/2: random arguments up to the 1e3 rad of the road's and far beyond, the multiples of pi/2
    and their neighbours (the reduction's cancellations), the special cases below 9 pi/4; beyond
    2^20 pi/2 (math.cos there) within an ulp.  np.cos differs from pm_cos on some (printed, -s)."""
    pm_cos = croad.pm_cos
    pm_cos.argtypes, pm_cos.restype = [ctypes.c_double], ctypes.c_double
    rng = np.random.default_rng(29)
    multiples = np.arange(-2000, 2001) * (math.pi / 2)
    x = np.concatenate([rng.uniform(-10, 10, 50_000), rng.uniform(-1e3, 1e3, 50_000),
                        rng.uniform(-1.6e6, 1.6e6, 20_000), multiples, np.nextafter(multiples, np.inf), np.nextafter(multiples, -np.inf),
                        [0.0, -0.0, 1e-300, 1e-9, -1e-9, math.pi / 4, 3 * math.pi / 4, 5 * math.pi / 4, 7 * math.pi / 4,
                         9 * math.pi / 4]])
    got, want = pmath.cos_array(x), np.array([pm_cos(v) for v in x.tolist()])
    bad = np.flatnonzero(got.view(np.uint64) != want.view(np.uint64))
    assert bad.size == 0, f"{bad.size} of {x.size} differ, e.g. x = {x[bad[:3]]}"
    print(f"\ncos: np.cos differs from pm_cos on {np.count_nonzero(np.cos(x) != want)} of {x.size}")
    far = rng.uniform(2e6, 1e9, 2000)
    assert np.all(np.abs(pmath.cos_array(far) - [pm_cos(v) for v in far.tolist()]) <= 2.3e-16)
    assert pmath.cos_array(np.zeros((2, 3))).shape == (2, 3) and np.isnan(pmath.cos_array([math.inf]))[0]


def test_c_splitmix64_phases_and_classes(croad):
    state = ctypes.c_uint64(1234567)
    assert [croad.road_splitmix64(ctypes.byref(state)) for _ in range(3)] == _take(splitmix64(1234567), 3)
    stream = splitmix64(42)
    for u in _take(stream, 100):
        assert croad.road_phase(u) == 2 * math.pi * ((u >> 11) * 2.0 ** -53)
    for name, value in CLASSES.items():
        assert croad.road_class_Gd_n0(name.encode()) == value
    assert croad.road_class_Gd_n0(b"flat") == 0.0
    assert croad.road_class_Gd_n0(b"F") == -1.0 and croad.road_class_Gd_n0(b"AB") == -1.0


@pytest.mark.parametrize("field, value, key", [
    ("Gd_n0", -1e-6, "road.Gd_n0"), ("Gd_n0", math.nan, "road.Gd_n0"), ("waviness", 0.0, "road.waviness"),
    ("waviness", 5.5, "road.waviness"), ("seed", 2 ** 63, "road.seed"), ("length_before", -1.0, "road.length_before"),
    ("length_after", math.inf, "road.length_after"), ("n_min", 0.0, "road.n_min"), ("n_min", 3.0, "road.n_min"),
    ("n_harmonics", 0, "road.n_harmonics"), ("n_harmonics", 100_001, "road.n_harmonics"),
    ("taper", -0.1, "road.taper"), ("dx", -0.01, "road.dx"), ("dx", 0.1, "road.dx")])
def test_c_refuses_what_python_refuses(croad, field, value, key):
    """The C check refuses each bad value with the code of the key Python names (and accepts the good
    spec it is made from)."""
    good = RoadSpec(profile="B")
    assert croad.road_check(ctypes.byref(_cspec(good))) == 0
    code = croad.road_check(ctypes.byref(_cspec(good, **{field: value})))
    assert croad.road_error_key(code).decode() == key
    g = CGrid()
    assert croad.road_make_grid(ctypes.byref(_cspec(good, **{field: value})), W, ctypes.byref(g)) == code
    kw = {"profile": "custom", "Gd_n0": 64e-6, field: value}
    with pytest.raises(ParameterError, match=key.replace(".", r"\.")):
        RoadSpec(**kw)


# --------------------------------------------------------------------------------------------------
# the joint, the ends, the run-in
# --------------------------------------------------------------------------------------------------
def test_zero_at_the_edges_over_the_joint_and_outside():
    spec = RoadSpec(profile="D", seed=11)
    p = generate(spec, W)
    g = p.grid
    ib, iw = g.n_before, g.n_before + g.n_joint
    assert p.z[ib] == 0.0 and p.z[iw] == W                    # both edges are nodes
    assert np.allclose(np.diff(p.z), p.dx, rtol=0, atol=1e-14) and p.dx <= spec.dx
    assert p.left[ib] == 0.0 and p.left[iw] == 0.0
    assert p.elevation(0.0) == 0.0 and p.elevation(W) == 0.0
    assert np.all(p.left[ib:iw + 1] == 0)
    inside = np.random.default_rng(0).uniform(0.0, W, 1000)
    assert np.all(p.elevation(inside) == 0) and np.all(p.elevation(inside, "right") == 0)
    # rough on both sides, right up to the edges
    assert np.max(np.abs(p.left[:ib])) > 1e-3 and np.max(np.abs(p.left[iw + 1:])) > 1e-3
    assert p.left[ib - 1] != 0 and p.left[iw + 1] != 0
    # flat beyond the stretches, and the run-out ends at 0
    assert p.z[0] <= -spec.length_before and p.z[-1] >= W + spec.length_after
    assert p.left[0] == 0.0 and p.left[-1] == 0.0
    outside = np.r_[np.linspace(-100, p.z[0], 50), np.linspace(p.z[-1], 100, 50)]
    assert np.all(p.elevation(outside) == 0)
    beyond = (p.z <= -spec.length_before) | (p.z >= W + spec.length_after)   # nodes at or past the far ends
    assert np.all(p.left[beyond] == 0) and np.count_nonzero(p.left[~beyond]) >= p.z.size - g.n_joint - 4
    # piecewise linear between the nodes
    i = ib - 40
    assert p.elevation(0.5 * (p.z[i] + p.z[i + 1])) == pytest.approx(0.5 * (p.left[i] + p.left[i + 1]), abs=1e-18)


def test_the_run_in_starts_at_zero_and_ends_at_the_taper():
    """With the run-in: 0 at the far end, the raised cosine's (pi s / 2 taper)^2 slope-free start,
    and from ``taper`` metres on exactly the profile without it."""
    kw = {"profile": "C", "seed": 4}
    with_, without = generate(RoadSpec(**kw), W), generate(RoadSpec(taper=0.0, **kw), W)
    s = with_.z + 20.0                             # distance from the stretch's far end
    before = np.arange(with_.z.size) <= with_.grid.n_before
    assert with_.left[0] == 0.0 and without.left[0] == 0.0
    ramp = before & (s > 0) & (s < 3.0)
    window = 0.5 - 0.5 * np.cos(np.pi * s[ramp] / 3.0)
    assert np.allclose(with_.left[ramp], without.left[ramp] * window, rtol=1e-12, atol=0)
    assert abs(with_.left[1]) < 1e-3 * np.max(np.abs(without.left[:50]))
    full = before & (s >= 3.0)
    assert with_.left[full].tobytes() == without.left[full].tobytes()
    assert np.max(np.abs(without.left[ramp] - with_.left[ramp])) > 1e-4     # the run-in does something
    after = np.arange(with_.z.size) >= with_.grid.n_before + with_.grid.n_joint
    assert np.all(with_.left[after & (with_.z < W + 10 - 3)] == without.left[after & (with_.z < W + 10 - 3)])
    assert with_.left[-1] == 0.0 and abs(with_.left[-2]) < 1e-3 * np.max(np.abs(without.left[after]))


def test_flat_and_zero_amplitude_give_zeros():
    for spec in (RoadSpec(), RoadSpec(profile="flat", seed=5), RoadSpec(profile="custom", Gd_n0=0.0, seed=5)):
        p = generate(spec, W)
        assert p.left.size > 100 and np.all(p.left == 0) and np.all(p.right == 0), spec
        assert not np.any(np.signbit(p.left))
    assert np.any(generate(RoadSpec(profile="A", seed=5), W).left != 0)


def test_the_grid():
    g = make_grid(0.76, 0.05, 20.0, 10.0)
    assert (g.n_joint, g.dx) == (16, 0.76 / 16) and g.n_before * g.dx >= 20.0 > (g.n_before - 1) * g.dx
    assert make_grid(0.0, 0.05, 1.0, 1.0).dx == 0.05
    assert RoadSpec().dx == 0.05 and RoadSpec(n_max=10.0).dx == 0.025
    with pytest.raises(ParameterError, match=r"road\.dx"):
        make_grid(0.76, 1e-7, 20.0, 10.0)


# --------------------------------------------------------------------------------------------------
# refusals
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, key", [
    ({"profile": "F"}, "road.profile"), ({"profile": "b"}, "road.profile"),
    ({"profile": "custom"}, "road.Gd_n0"), ({"profile": "custom", "Gd_n0": -1e-6}, "road.Gd_n0"),
    ({"profile": "custom", "Gd_n0": math.nan}, "road.Gd_n0"), ({"profile": "B", "Gd_n0": 1e-6}, "road.Gd_n0"),
    ({"profile": "flat", "Gd_n0": 1e-6}, "road.Gd_n0"),
    ({"waviness": -2.0}, "road.waviness"), ({"waviness": 6.0}, "road.waviness"),
    ({"seed": -1}, "road.seed"), ({"seed": 2 ** 63}, "road.seed"), ({"seed": 1.5}, "road.seed"),
    ({"seed": True}, "road.seed"), ({"n_min": 3.0}, "road.n_min"), ({"n_min": 0.0}, "road.n_min"),
    ({"n_max": -1.0}, "road.n_max"), ({"length_before": -1.0}, "road.length_before"),
    ({"length_after": -0.5}, "road.length_after"), ({"n_harmonics": 0}, "road.n_harmonics"),
    ({"n_harmonics": 10 ** 6}, "road.n_harmonics"), ({"taper": math.inf}, "road.taper"),
    ({"dx": 0.0}, "road.dx"), ({"dx": -0.05}, "road.dx"), ({"dx": 0.2}, "road.dx")])
def test_spec_refusals_name_the_key(kw, key):
    with pytest.raises(ParameterError) as e:
        RoadSpec(**kw)
    assert e.value.name == key and key in str(e.value)


def test_good_specs_pass():
    for kw in ({"profile": "E", "seed": 2 ** 63 - 1}, {"profile": "B", "Gd_n0": 64e-6},
               {"profile": "custom", "Gd_n0": 0.0, "waviness": 5.0}, {"length_before": 0.0, "length_after": 0.0}):
        RoadSpec(**kw)


# --------------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------------
def _write(path, text):
    path.write_text(text)
    return path


def _measured(path, z, header="z_m,elevation_mm", values=None):
    values = 3.0 * np.sin(z) if values is None else values
    return _write(path, header + "\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(z.tolist(), values.tolist())))


def test_csv_round_trip(tmp_path):
    p = generate(RoadSpec(profile="C", seed=21), W)
    path = write_profile_csv(tmp_path / "road_profile.csv", p)
    assert path.read_text().splitlines()[0] == "z_m,left_m,right_m"
    q = read_profile_csv(path, W, length_before=20.0, length_after=10.0, taper=0.0, dx=0.05)
    assert json.loads(json.dumps(q.describe()))["file"] == str(path)
    assert q.z.tobytes() == p.z.tobytes()
    assert q.left.tobytes() == p.left.tobytes() and q.right.tobytes() == p.right.tobytes()


def test_csv_units_tracks_and_the_cut(tmp_path):
    z = np.arange(-30.0, 15.0, 0.02)
    one = read_profile_csv(_measured(tmp_path / "mm.csv", z, "# measured\nz_m, elevation_mm"), W)
    s = 3e-3 * np.sin(one.z)
    ib, iw = one.grid.n_before, one.grid.n_before + one.grid.n_joint
    far = (one.z > -17.0) & (one.z < 0)                # beyond the run-in: the file, shifted to 0 at z = 0
    assert np.allclose(one.left[far], s[far] - 0.0, atol=1e-6)
    assert one.left[ib] == 0 and one.left[iw] == 0 and np.all(one.left[ib:iw] == 0)
    exit_ = (one.z > W) & (one.z < W + 7.0)
    assert np.allclose(one.left[exit_], s[exit_] - 3e-3 * np.sin(W), atol=1e-6)
    assert one.left.tobytes() == one.right.tobytes() and one.left[0] == 0.0 and one.left[-1] == 0.0
    text = "z_m,left_m,right_m\n" + "".join(f"{v!r},{0.001 * v!r},{-0.002 * v!r}\n" for v in z.tolist())
    two = read_profile_csv(_write(tmp_path / "two.csv", text), W, taper=0.0)
    assert two.left[0] == 0.0             # the first node is at or before -length_before
    assert np.allclose(two.left[1:ib + 1], 0.001 * two.z[1:ib + 1], rtol=0, atol=1e-15)
    assert np.allclose(two.right[1:ib + 1], -0.002 * two.z[1:ib + 1], rtol=0, atol=1e-15)


def _rows(z, values):
    return "".join(f"{a},{b}\n" for a, b in zip(z, values))


@pytest.mark.parametrize("case, problem", [
    ("nan", "non-finite"), ("inf", "non-finite"), ("short", "too short"), ("decreasing", "not strictly increasing"),
    ("repeated", "not strictly increasing"), ("coarse", "too coarse"), ("empty", "empty"),
    ("comments only", "empty"), ("header only", "no rows"), ("missing", "cannot be read"),
    ("no unit", "no unit"), ("bad first column", "first column"), ("text", "not numbers"), ("ragged", "fields")])
def test_csv_refusals_name_the_file(tmp_path, case, problem):
    z = np.round(np.arange(-25.0, 12.0, 0.05), 10).tolist()
    v = [0.0] * len(z)
    path = tmp_path / f"{case.replace(' ', '_')}.csv"
    body = {
        "nan": "z_m,elevation_m\n" + _rows(z[:100], v) + "-20.0,nan\n",
        "inf": "z_m,elevation_m\n" + _rows(z, v[:-1] + [math.inf]),
        "short": "z_m,elevation_m\n" + _rows(z[:-60], v),
        "decreasing": "z_m,elevation_m\n" + _rows(z[:300] + [z[298]] + z[300:], v + [0.0]),
        "repeated": "z_m,elevation_m\n" + _rows(z[:300] + [z[299]] + z[300:], v + [0.0]),
        "coarse": "z_m,elevation_m\n" + _rows(z[:200] + z[203:], v),
        "empty": "",
        "comments only": "# nothing here\n\n",
        "header only": "z_m,elevation_m\n",
        "no unit": "z_m,elevation\n" + _rows(z, v),
        "bad first column": "t_s,elevation_m\n" + _rows(z, v),
        "text": "z_m,elevation_m\n" + _rows(z[:10], v) + "abc,0\n",
        "ragged": "z_m,elevation_m\n" + _rows(z[:10], v) + "1.0,2.0,3.0\n",
    }.get(case)
    if body is not None:
        path.write_text(body)
    with pytest.raises(ProfileFileError) as e:
        read_profile_csv(path, W)
    assert str(path) in str(e.value) and problem in str(e.value), str(e.value)
    # the same file without its defect is read
    if case in ("nan", "short", "decreasing", "coarse"):
        read_profile_csv(_write(tmp_path / "good.csv", "z_m,elevation_m\n" + _rows(z, v)), W)
