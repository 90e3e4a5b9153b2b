"""The portable elementary functions of the native FMUs (``cosim_common/c/pmath.c``).

pmath.c is Sun's fdlibm (asin, log, exp, expm1, sin, cos, with fdlibm's full argument reduction for
sin/cos: Cody-Waite below 2^20*pi/2, Payne-Hanek beyond) written against IEEE 754 double arithmetic
and integer bit manipulation only, so that an FMU gives the same bits on every platform, where the
C libraries do not (glibc and the Windows UCRT round some of these differently).

Here, compiled with the FMUs' flags (``-std=c99 -O2 -ffp-contract=off -fno-fast-math
-fno-math-errno``) together with ``tests/c_host/pmath_driver.c``:

- against Python's ``math`` (glibc's libm: correctly rounded or within an ulp), on at least 200 000
  random inputs per function and range (fixed seed): every result within **1 ulp** of glibc's.  Why
  1 ulp: fdlibm documents an error below 1 ulp, i.e. its result is one of the two doubles around the
  exact value; glibc's result is one of those two as well, so the two can differ by at most one ulp
  (and are equal where both round correctly).  How many are bit-equal is printed (``-s``).  One
  exception, found here: at the hardest-to-reduce double, 6381956970095103*2^797, glibc 2.36's cos is
  8 ulps from the exact value (pmath's is the correctly rounded one), so the few chosen huge trig
  arguments are compared with exact values computed in 700-digit decimal arithmetic instead;
- the special values of C99 (NaN, +-inf, +-0, subnormals, out of the domain, overflow, underflow)
  exactly, to the bit (NaN: the input NaN quieted, or the one default NaN 0x7ff8000000000000);
- that the check fails on a result 2 ulps off, and the bit comparison on one flipped bit;
- the same driver cross-compiled with zig for Windows (run under wine) and for aarch64 Linux (run
  under qemu-user), on ~20 000 inputs: their results **bit-identical** to the Linux x86_64 build's
  (and the macOS builds compile).
"""
from __future__ import annotations

import ctypes
import decimal
import functools
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PMATH = ROOT / "cosim_common" / "c" / "pmath.c"
DRIVER = HERE / "c_host" / "pmath_driver.c"
FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno"]
SEED = 20261224
N = 200_000
FUNCTIONS = ("asin", "log", "exp", "expm1", "sin", "cos")
DEFAULT_NAN = 0x7FF8000000000000
QUIET_BIT = 0x0008000000000000

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="built and compared on Linux")


def _cc():
    return shutil.which("cc") or shutil.which("gcc")


@pytest.fixture(scope="module")
def pm(tmp_path_factory):
    """pmath.c and the driver in a shared library, loaded with ctypes: ``pm(name, x)`` -> results."""
    if _cc() is None:
        pytest.skip("no C compiler (cc or gcc)")
    lib = tmp_path_factory.mktemp("pmath") / "libpmath.so"
    subprocess.run([_cc(), *FLAGS, "-Wall", "-Wextra", "-shared", "-fPIC", "-I", str(PMATH.parent),
                    "-o", str(lib), str(PMATH), str(DRIVER), "-lm"], check=True, capture_output=True, text=True)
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


@pytest.mark.parametrize("name", FUNCTIONS)
def test_within_one_ulp_of_glibc(pm, name):
    """Every result within 1 ulp of glibc's (fdlibm's documented error is below 1 ulp, glibc's is
    within one too: both are one of the two doubles around the exact value); prints how many are
    bit-equal."""
    total = equal = 0
    lines = []
    for label, x in _inputs(name).items():
        got, ref = pm(name, x), _glibc(name, x)
        if label == HUGE_LABEL:
            # a few chosen huge arguments, among them the hardest to reduce of all doubles,
            # 6381956970095103*2^797 = 5.319372648326541e+255 (x mod pi/2 ~ 4.7e-19): there glibc
            # 2.36 itself is 8 ulps from the exact value (and fdlibm bit-equal to it), so these are
            # compared with the exact values, computed here in 700-digit decimal arithmetic
            exact = np.array([_exact_trig(name, v) for v in x.tolist()])
            off = _ulps(ref, exact)
            lines.append(f"  {name} {label}: against the exact values; glibc bit-equal to them "
                         f"{int(np.count_nonzero(off == 0))}/{x.size}, at most {off.max():.0f} ulp off")
            ref = exact
        eq = _check(name, x, got, ref)
        total, equal = total + x.size, equal + eq
        lines.append(f"  {name} {label}: {eq}/{x.size} bit-equal, the rest 1 ulp apart")
    print(f"\n{name}: {equal}/{total} bit-equal to glibc ({100.0 * equal / total:.3f} %), "
          f"none more than 1 ulp apart\n" + "\n".join(lines))
    assert total >= N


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


@pytest.mark.parametrize("name", FUNCTIONS)
def test_special_values_exactly(pm, name):
    """C99's special values to the bit: +-0 (sign kept), +-inf, subnormals, out of the domain (the
    one default NaN, whatever the platform's hardware makes), overflow to +inf, underflow to +0 or
    the smallest subnormal, expm1's -1; NaN in -> the same NaN out, quieted."""
    x = np.array([v for v, _ in SPECIAL[name]], dtype=np.float64)
    expected = [DEFAULT_NAN if e == _DNAN else _bit(e) for _, e in SPECIAL[name]]
    got = _bits(pm(name, x))
    wrong = [(f"{name}({v!r})", hex(int(g)), hex(e)) for v, g, e in zip(x.tolist(), got, expected) if int(g) != e]
    assert not wrong, wrong
    nan_in = np.array(NAN_INPUTS, dtype=np.uint64)
    nan_out = _bits(pm(name, _doubles(nan_in)))
    assert [hex(int(v)) for v in nan_out] == [hex(int(v) | QUIET_BIT) for v in nan_in]


def test_special_values_where_glibc_has_a_value(pm):
    """The special inputs whose result is a number, and subnormal inputs/results: within an ulp of
    glibc, and where glibc's value is exact (0, 1, inf, -1, x itself) to the bit."""
    for name in FUNCTIONS:
        for v, e in SPECIAL[name]:
            if e == _DNAN:
                continue
            try:
                ref = getattr(math, name)(v)
            except (ValueError, OverflowError):    # math raises where C returns -inf / inf
                ref = e
            got = float(pm(name, np.array([v]))[0])
            assert _ulps(np.array([got]), np.array([ref]))[0] <= 1, (name, v, got, ref)
            if ref in (0.0, 1.0, -1.0, _INF, -_INF) or ref == v:
                assert _bit(got) == _bit(ref), (name, v, got, ref)


def test_the_checks_can_fail(pm):
    """A result 2 ulps off is caught by the 1-ulp check, among 200 000 right ones, and so is a result
    of the wrong sign; the bit comparisons tell -0 from +0 and the x86 hardware's default NaN
    (0xfff8...) from pmath's; one flipped bit is caught by the cross-platform comparison."""
    x = _rng().uniform(-10.0, 10.0, N)
    got, ref = pm("sin", x), _glibc("sin", x)
    _check("sin", x, got, ref)                       # passes as it is
    bad = got.copy()
    bad[12345] = np.nextafter(np.nextafter(bad[12345], np.inf), np.inf)
    with pytest.raises(AssertionError, match="1 of 200000"):
        _check("sin", x, bad, ref)
    bad = got.copy()
    bad[777] = -bad[777]
    with pytest.raises(AssertionError):
        _check("sin", x, bad, ref)
    assert _ulps(np.array([math.nan]), np.array([1.0]))[0] > 1
    assert _ulps(np.array([1.0]), np.array([np.nextafter(1.0, 2.0)]))[0] == 1
    assert _ulps(np.array([0.0]), np.array([-_TINY]))[0] == 1
    # the bit comparisons: -0 against +0, and the x86 default NaN against the one pmath returns
    assert _bit(-0.0) != _bit(0.0)
    assert int(_bits(pm("asin", np.array([2.0])))[0]) == DEFAULT_NAN != 0xFFF8000000000000
    lin = _hex_lines(_bits(got[:100]))
    flipped = list(lin)
    flipped[50] = f"{int(flipped[50], 16) ^ 1:016x}"
    with pytest.raises(AssertionError, match="1 of 100"):
        _assert_bit_identical("flipped", flipped, lin, ["sin"] * 100, got[:100])


# ---------------------------------------------------------------------------------------------------
# the same driver on other platforms: bit-identical results

def _hex_lines(bits):
    return [f"{int(b):016x}" for b in bits]


def _assert_bit_identical(platform, lines, reference, names, x):
    assert len(lines) == len(reference), f"{platform}: {len(lines)} results for {len(reference)} inputs"
    diff = [i for i, (a, b) in enumerate(zip(lines, reference)) if a != b]
    assert not diff, (f"{platform}: {len(diff)} of {len(reference)} results differ from Linux x86_64's, e.g. "
                      + ", ".join(f"{names[i]}({x[i]!r}) {lines[i]} vs {reference[i]}" for i in diff[:5]))


@pytest.fixture(scope="module")
def cross_inputs(tmp_path_factory):
    """~20 000 inputs (every function: its ranges sampled, its special values, NaNs) in a file, and
    the Linux x86_64 build's results: ``(path, names, x, linux_lines)``."""
    if _cc() is None:
        pytest.skip("no C compiler (cc or gcc)")
    rng = np.random.default_rng(SEED + 1)
    names, xs = [], []
    for name in FUNCTIONS:
        per = list(_inputs(name).values())
        for x in per:
            take = x if x.size <= 200 else rng.choice(x, 3600 // len(per), replace=False)
            xs.append(take)
            names += [name] * take.size
        special = np.array([v for v, _ in SPECIAL[name]] + [0.0], dtype=np.float64)
        special = np.concatenate([special, _doubles(np.array(NAN_INPUTS, dtype=np.uint64))])
        xs.append(special)
        names += [name] * special.size
    x = np.concatenate(xs)
    d = tmp_path_factory.mktemp("pmath_cross")
    path = d / "inputs.txt"
    path.write_text("".join(f"{n} {h}\n" for n, h in zip(names, _hex_lines(_bits(x)))))
    exe = d / "pmath_driver"
    subprocess.run([_cc(), *FLAGS, "-I", str(PMATH.parent), "-o", str(exe), str(PMATH), str(DRIVER), "-lm"],
                   check=True, capture_output=True, text=True)
    out = d / "linux_x86_64.txt"
    subprocess.run([str(exe), str(path), str(out)], check=True, capture_output=True, text=True, timeout=60)
    return path, names, x, out.read_text().splitlines()


@pytest.fixture(scope="module")
def libm_linux(cross_inputs, tmp_path_factory):
    """The same inputs through glibc's functions (the driver built with -DPMD_USE_LIBM): what the
    other platforms' C libraries are compared with, to show what pmath is for."""
    path = cross_inputs[0]
    d = tmp_path_factory.mktemp("libm")
    exe, out = d / "libm_driver", d / "libm_linux_x86_64.txt"
    subprocess.run([_cc(), *FLAGS, "-DPMD_USE_LIBM", "-I", str(PMATH.parent), "-o", str(exe), str(DRIVER), "-lm"],
                   check=True, capture_output=True, text=True)
    subprocess.run([str(exe), str(path), str(out)], check=True, capture_output=True, text=True, timeout=60)
    return out.read_text().splitlines()


def _libm_differences(platform, lines, reference, names):
    """How many results of a platform's C library differ from glibc's, per function (printed only:
    it depends on the C library the platform has, here wine's own ucrtbase and glibc for aarch64)."""
    counts = {}
    for a, b, n in zip(lines, reference, names):
        if a != b:
            counts[n] = counts.get(n, 0) + 1
    print(f"{platform}, its C library's functions instead: {sum(counts.values())} of {len(reference)} results "
          f"differ from glibc x86_64's ({', '.join(f'{k} {v}' for k, v in sorted(counts.items())) or 'none'})")


def test_the_linux_program_gives_the_library_s_bits(pm, cross_inputs):
    """The driver as a program (the one cross-compiled below) and as the library tested above: the
    same bits (the reference of the cross-platform comparisons is what was checked against glibc)."""
    path, names, x, linux = cross_inputs
    assert len(x) >= 20_000
    lib = []
    for name in FUNCTIONS:
        idx = [i for i, n in enumerate(names) if n == name]
        lib.append((idx, _hex_lines(_bits(pm(name, x[idx])))))
    ref = [""] * len(x)
    for idx, lines in lib:
        for i, h in zip(idx, lines):
            ref[i] = h
    _assert_bit_identical("Linux program", linux, ref, names, x)


def _zig():
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-m", "ziglang"]


def _zig_build(target, exe, *extra, libm=False):
    sources = [str(DRIVER)] if libm else [str(PMATH), str(DRIVER)]
    subprocess.run([*_zig(), "cc", "-target", target, *FLAGS, *(["-DPMD_USE_LIBM"] if libm else []),
                    "-I", str(PMATH.parent), "-o", str(exe), *extra, *sources],
                   check=True, capture_output=True, text=True, timeout=900)


def _wine():
    return shutil.which("wine") or shutil.which("wine64") or next(
        (p for p in ("/usr/lib/wine/wine64",) if Path(p).is_file()), None)


@pytest.mark.slow  # zig's first build of a target's C runtime, and wine's Windows environment (~10 s)
@pytest.mark.skipif(_wine() is None, reason="wine is not installed (apt-get install wine64)")
def test_windows_build_under_wine_is_bit_identical_to_linux(cross_inputs, libm_linux, tmp_path):
    """pmath's results on Windows (zig's x86_64-windows-gnu, under wine) to the bit Linux's; the
    Windows C library's own functions, for comparison, printed."""
    if _zig() is None:
        pytest.skip("no zig (pip install ziglang) to cross-compile")
    path, names, x, linux = cross_inputs
    env = {**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": str(tmp_path / "wine")}
    results = {}
    for libm in (False, True):
        exe = tmp_path / ("libm_driver.exe" if libm else "pmath_driver.exe")
        _zig_build("x86_64-windows-gnu", exe, libm=libm)
        out = tmp_path / f"windows_x86_64_{int(libm)}.txt"
        run = subprocess.run([_wine(), str(exe), str(path), str(out)], capture_output=True, text=True,
                             timeout=600, env=env)
        assert run.returncode == 0, run.stderr[-3000:]
        results[libm] = out.read_text().splitlines()
    _assert_bit_identical("Windows x86_64 (wine)", results[False], linux, names, x)
    print(f"\nWindows x86_64 under wine: pmath's {len(linux)} results bit-identical to Linux x86_64's")
    _libm_differences("Windows x86_64 under wine", results[True], libm_linux, names)


def _qemu():
    q = shutil.which("qemu-aarch64") or shutil.which("qemu-aarch64-static")
    return q if q and Path("/usr/aarch64-linux-gnu/lib").is_dir() else None


@pytest.mark.slow  # zig's first build of a target's C runtime
@pytest.mark.skipif(_qemu() is None, reason="no qemu-aarch64 with /usr/aarch64-linux-gnu "
                                            "(apt-get install qemu-user libc6-arm64-cross)")
def test_aarch64_linux_build_under_qemu_is_bit_identical_to_linux(cross_inputs, libm_linux, tmp_path):
    """pmath's results on aarch64 Linux (zig's aarch64-linux-gnu.2.17, under qemu-user) to the bit
    x86_64's; aarch64 glibc's own functions, for comparison, printed."""
    if _zig() is None:
        pytest.skip("no zig (pip install ziglang) to cross-compile")
    path, names, x, linux = cross_inputs
    results = {}
    for libm in (False, True):
        exe = tmp_path / ("libm_driver_aarch64" if libm else "pmath_driver_aarch64")
        _zig_build("aarch64-linux-gnu.2.17", exe, "-lm", libm=libm)
        out = tmp_path / f"linux_aarch64_{int(libm)}.txt"
        run = subprocess.run([_qemu(), "-L", "/usr/aarch64-linux-gnu", str(exe), str(path), str(out)],
                             capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr[-3000:]
        results[libm] = out.read_text().splitlines()
    _assert_bit_identical("Linux aarch64 (qemu)", results[False], linux, names, x)
    print(f"\nLinux aarch64 under qemu: pmath's {len(linux)} results bit-identical to Linux x86_64's")
    _libm_differences("Linux aarch64 under qemu", results[True], libm_linux, names)


@pytest.mark.slow  # zig's first build for a target
@pytest.mark.parametrize("target", ["x86_64-macos", "aarch64-macos"])
def test_macos_builds_compile_cleanly(target, tmp_path):
    """The macOS targets cannot be run here: pmath.c compiles for them with the FMUs' flags, warning-free."""
    if _zig() is None:
        pytest.skip("no zig (pip install ziglang) to cross-compile")
    subprocess.run([*_zig(), "cc", "-target", target, *FLAGS, "-Wall", "-Wextra", "-Werror", "-c",
                    "-o", str(tmp_path / "pmath.o"), str(PMATH)], check=True, capture_output=True, text=True,
                   timeout=900)



def test_the_python_twin_of_asin_gives_pm_asin_s_bits(pm):
    """``cosim_common.pmath.asin`` (the vehicle's Python reference uses it, so that the reference and
    the C model give the same bits): equal to pm_asin to the bit on the random inputs of every range
    (a quarter of each, for time) and the special values, and it can differ from glibc's."""
    from cosim_common.pmath import asin
    special = np.array([0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 0.975, 2.0 ** -26, 2.0 ** -27, 5e-324,
                        np.nextafter(1.0, 0.0), 1.0 + 2 ** -52, -3.0, np.inf, -np.inf, np.nan])
    xs = [special] + [x[: N // 4] for x in _inputs("asin").values()]
    x = np.concatenate(xs)
    twin = np.array([asin(v) for v in x.tolist()], dtype=np.float64)
    c = pm("asin", x)
    differ = np.flatnonzero(_bits(twin) != _bits(c))
    assert differ.size == 0, [(x[i], twin[i], c[i]) for i in differ[:5]]
    finite = x[special.size:]
    assert np.count_nonzero(_bits(twin[special.size:]) != _bits(_glibc("asin", finite))) > 0  # not math.asin
