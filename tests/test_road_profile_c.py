"""The C twin of the road generator (cosim_common/c/road.c, the native vehicle FMU's) against Python
(cosim_common/road.py), issue 28: built here with the FMUs' flags into a shared library, loaded
with ctypes; the same grids and profiles to the bit, pmath's Python twins of log, exp and cos equal
to the C ones, the same refusals with the same keys.
"""
from __future__ import annotations

import ctypes
import math
import struct
import subprocess

import numpy as np
import pytest

from cosim_common import ckernel, pmath
from cosim_common.parameters import ParameterError
from cosim_common.road import CLASSES, RoadSpec, generate, splitmix64

W = 0.76                       # joint width, 6 B + 5 BZ of the default joint [m]
FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno", "-Wall", "-Wextra"]


def _take(stream, n):
    return [next(stream) for _ in range(n)]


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


