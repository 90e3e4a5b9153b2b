"""The portable elementary functions of the native FMUs (``cosim_common/c/pmath.h``).

pmath (cosim_common/c/pmath_*.c) is Sun's fdlibm (asin, log, exp, expm1, sin, cos, with fdlibm's full argument reduction for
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

import math
import sys

import numpy as np
import pytest

from pmath_helpers import (DEFAULT_NAN, FUNCTIONS, HUGE_LABEL, N, NAN_INPUTS, QUIET_BIT, SPECIAL, _DNAN, _INF,
                           _TINY, _assert_bit_identical, _bit, _bits, _check, _doubles, _exact_trig,
                           _glibc, _hex_lines, _inputs, _rng, _ulps, pm)  # noqa: F401  (pm: a fixture)

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="built and compared on Linux")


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
