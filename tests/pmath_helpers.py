"""What the tests of cosim_common/c/pmath.h share: the library under ctypes (`pm`), bit helpers, the
inputs per function and the exact values of hard trigonometric arguments."""
from __future__ import annotations

import ctypes
import decimal
import functools
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PMATH_DIR = ROOT / "cosim_common" / "c"
PMATH = sorted(PMATH_DIR.glob("pmath_*.c"))  # the parts of pmath (pmath.h the interface)
DRIVER = HERE / "c_host" / "pmath_driver.c"
FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno"]
SEED = 20261224
N = 200_000
FUNCTIONS = ("asin", "log", "exp", "expm1", "sin", "cos")
DEFAULT_NAN = 0x7FF8000000000000
QUIET_BIT = 0x0008000000000000



def _cc():
    return shutil.which("cc") or shutil.which("gcc")


@pytest.fixture(scope="module")
def pm(tmp_path_factory):
    """pmath and the driver in a shared library, loaded with ctypes: ``pm(name, x)`` -> results."""
    if _cc() is None:
        pytest.skip("no C compiler (cc or gcc)")
    lib = tmp_path_factory.mktemp("pmath") / "libpmath.so"
    subprocess.run([_cc(), *FLAGS, "-Wall", "-Wextra", "-shared", "-fPIC", "-I", str(PMATH_DIR),
                    "-o", str(lib), *map(str, PMATH), str(DRIVER), "-lm"], check=True, capture_output=True, text=True)
    dll = ctypes.CDLL(str(lib))
    dll.pmd_eval.argtypes = [ctypes.c_char_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long]
    dll.pmd_eval.restype = ctypes.c_int

    def run(name, x):
        x = np.ascontiguousarray(x, dtype=np.float64)
        y = np.empty_like(x)
        assert dll.pmd_eval(name.encode(), x.ctypes.data, y.ctypes.data, x.size) == 0
        return y
    return run


def _bits(x):
    return np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)


def _bit(v):
    """The bit pattern of one double, as an int."""
    return int(_bits(np.array([v], dtype=np.float64))[0])


def _doubles(bits):
    return np.asarray(bits, dtype=np.uint64).view(np.float64)


def _glibc(name, x):
    f = getattr(math, name)
    return np.array([f(v) for v in np.asarray(x, dtype=np.float64).tolist()], dtype=np.float64)


def _ulps(a, b):
    """The distance between a and b in units in the last place (doubles counted in order; +0 and
    -0 count as one point; both NaN: 0, one NaN: huge)."""
    def order(v):
        i = _bits(v).view(np.int64)
        return np.where(i < 0, np.int64(-2**63) - i, i)    # -0 -> 0, negatives below, monotone
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    oa, ob = order(a), order(b)
    ua, ub = oa.view(np.uint64), ob.view(np.uint64)     # the difference modulo 2^64 is exact
    d = np.where(oa >= ob, ua - ub, ub - ua).astype(np.float64)
    na, nb = np.isnan(a), np.isnan(b)
    d[na & nb] = 0
    d[na ^ nb] = np.inf
    return d


def _check(name, x, got, ref, tol=1):
    """Every result within ``tol`` ulps of the reference; returns how many are bit-equal."""
    d = _ulps(got, ref)
    bad = np.flatnonzero(d > tol)
    assert bad.size == 0, (f"{name}: {bad.size} of {x.size} results more than {tol} ulp from glibc's, e.g. "
                           + ", ".join(f"{name}({x[i]!r}) = {got[i]!r}, glibc {ref[i]!r} ({d[i]:.0f} ulp)"
                                       for i in bad[:5]))
    return int(np.count_nonzero(_bits(got) == _bits(ref)))


def _rng():
    return np.random.default_rng(SEED)


def _loguniform(rng, lo, hi, n):
    return np.exp(rng.uniform(math.log(lo), math.log(hi), n))


def _signed(rng, x):
    return np.where(rng.random(x.size) < 0.5, -x, x)


def _near_multiples_of_pio2():
    """k*pi/2 (as doubles, k up to 10^6, and the same scaled by 2^20..2^200) and their neighbours
    within 4 ulps: the cancellation cases of the reduction."""
    k = np.concatenate([np.arange(1, 2001), np.unique(np.round(np.geomspace(2001, 1e6, 500)))])
    base = np.concatenate([k * (math.pi / 2), (math.pi / 2) * 2.0 ** np.arange(20, 201, 10)])
    base = np.concatenate([base, -base])
    out = [base]
    for n in range(1, 5):
        up, down = base.copy(), base.copy()
        for _ in range(n):
            up, down = np.nextafter(up, np.inf), np.nextafter(down, -np.inf)
        out += [up, down]
    return np.concatenate(out)


HUGE_TRIG = np.array([1e22, -1e22, 1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308,
                      2.0 ** 1023, 2.0 ** 1000, 2.0 ** 60, 2.0 ** 30, 2.0 ** 20 * math.pi / 2, 1647099.3291652855,
                      6381956970095103.0 * 2.0 ** 797, 5.319372648326541e+255, 1e15, 1e16, 1e17, 3.1415926535897e10,
                      8.98846567431158e307, 1.2e200, 7.7e100, 123456789012.0])


HUGE_LABEL = "huge (1e22, 1e300, DBL_MAX, ...)"


@functools.lru_cache(maxsize=None)
def _pi(digits):
    """pi to ``digits`` significant digits (the decimal module documentation's recipe)."""
    with decimal.localcontext() as c:
        c.prec = digits + 2
        three = decimal.Decimal(3)
        lasts, t, s, n, na, d, da = 0, three, 3, 1, 0, 0, 24
        while s != lasts:
            lasts = s
            n, na = n + na, na + 8
            d, da = d + da, da + 32
            t = (t * n) / d
            s += t
        c.prec = digits
        return +s


def _exact_trig(name, x):
    """sin or cos of one double, correctly rounded: x reduced by pi/2 in 700-digit decimal arithmetic
    (x is below 2e308, so the remainder keeps ~390 correct digits), the Taylor series on the rest."""
    D = decimal.Decimal
    with decimal.localcontext() as c:
        c.prec = 700
        xd = D(float(x))                       # exact
        h = _pi(700) / 2
        k = (xd / h).to_integral_value(rounding=decimal.ROUND_HALF_EVEN)
        r = xd - k * h                         # |r| <= pi/4
        r2, term, sin_r, i = r * r, r, D(0), 1
        while term != 0 and abs(term) > D(10) ** -720:
            sin_r += term
            term = -term * r2 / ((i + 1) * (i + 2))
            i += 2
        term, cos_r, i = D(1), D(0), 0
        while term != 0 and abs(term) > D(10) ** -720:
            cos_r += term
            term = -term * r2 / ((i + 1) * (i + 2))
            i += 2
        q = (int(k) + (1 if name == "cos" else 0)) % 4   # cos(x) = sin(x + pi/2)
        val = (sin_r, cos_r, -sin_r, -cos_r)[q]
        return float(val)                      # float(str(...)): correctly rounded


def _inputs(name):
    """The random (and chosen) inputs per function: each range at least N values."""
    rng = _rng()
    if name == "asin":
        return {"[-1, 1]": rng.uniform(-1.0, 1.0, N),
                "|x| in [1e-12, 0.5] log-uniform": _signed(rng, _loguniform(rng, 1e-12, 0.5, N)),
                "1 - |x| in [1e-16, 0.1] log-uniform": _signed(rng, 1.0 - _loguniform(rng, 1e-16, 0.1, N))}
    if name == "log":
        return {"[1e-300, 1e300] log-uniform": _loguniform(rng, 1e-300, 1e300, N),
                "1 + [-0.3, 0.3]": 1.0 + rng.uniform(-0.3, 0.3, N),
                "1 + [-1e-6, 1e-6]": 1.0 + rng.uniform(-1e-6, 1e-6, N),
                "subnormal": _loguniform(rng, 5e-324, 2.2e-308, 20_000)}
    if name == "exp":
        return {"[-745, 709.7]": rng.uniform(-745.0, 709.7, N),
                "[-1, 1]": rng.uniform(-1.0, 1.0, N),
                "|x| in [1e-20, 1] log-uniform": _signed(rng, _loguniform(rng, 1e-20, 1.0, N)),
                "subnormal results [-745.1, -708.4]": rng.uniform(-745.1, -708.4, 20_000)}
    if name == "expm1":
        return {"[-40, 709]": rng.uniform(-40.0, 709.0, N),
                "[-1, 1]": rng.uniform(-1.0, 1.0, N),
                "|x| < 1e-5": rng.uniform(-1e-5, 1e-5, N),
                "|x| in [1e-300, 1e-5] log-uniform": _signed(rng, _loguniform(rng, 1e-300, 1e-5, N))}
    assert name in ("sin", "cos")
    return {"[-10, 10]": rng.uniform(-10.0, 10.0, N),
            "[-1e6, 1e6]": rng.uniform(-1e6, 1e6, N),
            "|x| in [2^20 pi/2, 1e300] log-uniform (Payne-Hanek)":
                _signed(rng, _loguniform(rng, 2.0 ** 20 * math.pi / 2, 1e300, 50_000)),
            "near multiples of pi/2": _near_multiples_of_pio2(),
            HUGE_LABEL: HUGE_TRIG,
            "|x| < pi/4": _signed(rng, _loguniform(rng, 1e-12, math.pi / 4, 50_000))}


_INF, _NAN = math.inf, math.nan
_TINY = 5e-324           # the smallest subnormal
_SUB = 2.225073858507201e-308   # the largest subnormal
_DNAN = "default NaN"    # the invalid operation's NaN: 0x7ff8000000000000
SPECIAL = {
    "asin": [(0.0, 0.0), (-0.0, -0.0), (1.0, math.pi / 2), (-1.0, -math.pi / 2), (_TINY, _TINY), (-_TINY, -_TINY),
             (_SUB, _SUB), (1e-300, 1e-300), (np.nextafter(1.0, 2.0), _DNAN), (np.nextafter(-1.0, -2.0), _DNAN),
             (2.0, _DNAN), (-2.0, _DNAN), (1e300, _DNAN), (_INF, _DNAN), (-_INF, _DNAN)],
    "log": [(0.0, -_INF), (-0.0, -_INF), (1.0, 0.0), (_INF, _INF), (-1.0, _DNAN), (-_TINY, _DNAN),
            (-_INF, _DNAN), (-1e300, _DNAN), (2.0, math.log(2.0)), (math.e, 1.0)],
    "exp": [(0.0, 1.0), (-0.0, 1.0), (_INF, _INF), (-_INF, 0.0), (_TINY, 1.0), (-_TINY, 1.0), (1e-300, 1.0),
            (709.79, _INF), (710.0, _INF), (1e300, _INF), (1.7976931348623157e308, _INF),
            (-745.14, 0.0), (-746.0, 0.0), (-1e300, 0.0), (-1.7976931348623157e308, 0.0),
            (-745.13, _TINY), (1.0, math.e)],
    "expm1": [(0.0, 0.0), (-0.0, -0.0), (_INF, _INF), (-_INF, -1.0), (_TINY, _TINY), (-_TINY, -_TINY),
              (1e-300, 1e-300), (-1e-300, -1e-300), (_SUB, _SUB), (710.0, _INF), (1e300, _INF),
              (-40.0, math.expm1(-40.0)), (-50.0, -1.0), (-1000.0, -1.0), (-1e300, -1.0)],
    "sin": [(0.0, 0.0), (-0.0, -0.0), (_TINY, _TINY), (-_TINY, -_TINY), (_SUB, _SUB), (1e-300, 1e-300),
            (_INF, _DNAN), (-_INF, _DNAN)],
    "cos": [(0.0, 1.0), (-0.0, 1.0), (_TINY, 1.0), (-_TINY, 1.0), (1e-300, 1.0), (_INF, _DNAN), (-_INF, _DNAN)],
}
# NaN inputs: the same NaN out, quieted (payload and sign kept)
NAN_INPUTS = [0x7FF8000000000000, 0xFFF8000000000000, 0x7FF0000000000001, 0xFFF4000000000123,
              0x7FFFFFFFFFFFFFFF, 0x7FF8DEADBEEF0000]


def _hex_lines(bits):
    return [f"{int(b):016x}" for b in bits]


def _assert_bit_identical(platform, lines, reference, names, x):
    assert len(lines) == len(reference), f"{platform}: {len(lines)} results for {len(reference)} inputs"
    diff = [i for i, (a, b) in enumerate(zip(lines, reference)) if a != b]
    assert not diff, (f"{platform}: {len(diff)} of {len(reference)} results differ from Linux x86_64's, e.g. "
                      + ", ".join(f"{names[i]}({x[i]!r}) {lines[i]} vs {reference[i]}" for i in diff[:5]))
