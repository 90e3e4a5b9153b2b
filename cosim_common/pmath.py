"""The Python twins of ``cosim_common/c/pmath``'s ``pm_asin``, ``pm_log`` and ``pm_exp``: fdlibm's
arcsine, logarithm and exponential, operation for operation, so the Python reference of the vehicle and
its C model (which uses pm_asin instead of the platform's libm, for the same bits on every platform,
issue 29) compute the same bits; log and exp for the road's harmonics (``cosim_common/road.py``, whose
C twin uses pm_log and pm_exp, issue 28).

Python floats are IEEE binary64 and +, -, *, / and ``math.sqrt`` are correctly rounded, so the same
sequence of operations gives the same result as the C code compiled with ``-ffp-contract=off``.
``math.asin``, ``math.log``, ``math.exp`` (the platform's libm) may differ from them in the last bit.
"""
from __future__ import annotations

import math
import struct

import numpy as np

_PIO2_HI = 1.57079632679489655800e+00
_PIO2_LO = 6.12323399573676603587e-17
_PIO4_HI = 7.85398163397448278999e-01
_PS0, _PS1, _PS2 = 1.66666666666666657415e-01, -3.25565818622400915405e-01, 2.01212532134862925881e-01
_PS3, _PS4, _PS5 = -4.00555345006794114027e-02, 7.91534994289814532176e-04, 3.47933107596021167570e-05
_QS1, _QS2 = -2.40339491173441421878e+00, 2.02094576023350569471e+00
_QS3, _QS4 = -6.88283971605453293030e-01, 7.70381505559019352791e-02
_PACK, _UNPACK = struct.Struct("<d").pack, struct.Struct("<Q").unpack


def _high_word(x):
    return _UNPACK(_PACK(x))[0] >> 32


def _clear_low_word(x):
    return struct.unpack("<d", struct.pack("<Q", _UNPACK(_PACK(x))[0] & 0xFFFFFFFF00000000))[0]


def asin(x: float) -> float:
    """arcsine of x, the bits of pm_asin (NaN for |x| > 1 or NaN)."""
    if x != x:
        return x
    hx = _high_word(x)
    ix = hx & 0x7FFFFFFF
    if ix >= 0x3FF00000:                    # |x| >= 1
        if x == 1.0 or x == -1.0:
            return x * _PIO2_HI + x * _PIO2_LO
        return math.nan
    if ix < 0x3FE00000:                     # |x| < 0.5
        if ix < 0x3E500000:                 # |x| < 2**-26
            return x
        t = x * x
        p = t * (_PS0 + t * (_PS1 + t * (_PS2 + t * (_PS3 + t * (_PS4 + t * _PS5)))))
        q = 1.0 + t * (_QS1 + t * (_QS2 + t * (_QS3 + t * _QS4)))
        w = p / q
        return x + x * w
    w = 1.0 - abs(x)                        # 0.5 <= |x| < 1
    t = w * 0.5
    p = t * (_PS0 + t * (_PS1 + t * (_PS2 + t * (_PS3 + t * (_PS4 + t * _PS5)))))
    q = 1.0 + t * (_QS1 + t * (_QS2 + t * (_QS3 + t * _QS4)))
    s = math.sqrt(t)
    if ix >= 0x3FEF3333:                    # |x| > 0.975
        w = p / q
        t = _PIO2_HI - (2.0 * (s + s * w) - _PIO2_LO)
    else:
        w = _clear_low_word(s)
        c = (t - w * w) / (s + w)
        r = p / q
        p = 2.0 * s * r - (_PIO2_LO - 2.0 * c)
        q = _PIO4_HI - 2.0 * w
        t = _PIO4_HI - (p - q)
    return t if hx < 0x80000000 else -t


_LN2_HI, _LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10
_TWO54 = 1.80143985094819840000e+16
_LG1, _LG2, _LG3 = 6.666666666666735130e-01, 3.999999999940941908e-01, 2.857142874366239149e-01
_LG4, _LG5, _LG6 = 2.222219843214978396e-01, 1.818357216161805012e-01, 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01
_INVLN2 = 1.44269504088896338700e+00
_P1, _P2, _P3 = 1.66666666666666019037e-01, -2.77777777770155933842e-03, 6.61375632143793436117e-05
_P4, _P5 = -1.65339022054652515390e-06, 4.13813679705723846039e-08
_O_THRESHOLD, _U_THRESHOLD = 7.09782712893383973096e+02, -7.45133219101941108420e+02
_TWOM1000, _TWO1023 = 9.33263618503218878990e-302, 8.98846567431157953865e+307


def _bits(x):
    return _UNPACK(_PACK(x))[0]


def _words(hi, lo):
    return struct.unpack("<d", struct.pack("<Q", ((hi & 0xFFFFFFFF) << 32) | (lo & 0xFFFFFFFF)))[0]


def _s32(u):
    return u - (1 << 32) if u & 0x80000000 else u


def log(x: float) -> float:
    """natural logarithm of x, the bits of pm_log (fdlibm's e_log.c; -inf at +-0, NaN below 0)."""
    if x != x:
        return x
    b = _bits(x)
    hx, lx = _s32(b >> 32), b & 0xFFFFFFFF
    k = 0
    if hx < 0x00100000:                     # x < 2**-1022
        if ((hx & 0x7FFFFFFF) | (lx != 0)) == 0:
            return -math.inf
        if hx < 0:
            return math.nan
        k -= 54
        x *= _TWO54                         # subnormal: scale up
        hx = _s32(_bits(x) >> 32)
    if hx >= 0x7FF00000:
        return x
    k += (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    x = _words(hx | (i ^ 0x3FF00000), _bits(x) & 0xFFFFFFFF)   # normalize x or x/2
    k += i >> 20
    f = x - 1.0
    if (0x000FFFFF & (2 + hx)) < 3:         # -2**-20 <= f < 2**-20
        if f == 0.0:
            if k == 0:
                return 0.0
            dk = float(k)
            return dk * _LN2_HI + dk * _LN2_LO
        r = f * f * (0.5 - 0.33333333333333333 * f)
        if k == 0:
            return f - r
        dk = float(k)
        return dk * _LN2_HI - ((r - dk * _LN2_LO) - f)
    s = f / (2.0 + f)
    dk = float(k)
    z = s * s
    i = hx - 0x6147A
    w = z * z
    j = 0x6B851 - hx
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    i |= j
    r = t2 + t1
    if i > 0:
        hfsq = 0.5 * f * f
        if k == 0:
            return f - (hfsq - s * (hfsq + r))
        return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + dk * _LN2_LO)) - f)
    if k == 0:
        return f - s * (f - r)
    return dk * _LN2_HI - ((s * (f - r) - dk * _LN2_LO) - f)


def exp(x: float) -> float:
    """e to the x, the bits of pm_exp (fdlibm's e_exp.c with openlibm's exp(1))."""
    if x != x:
        return x
    hx = _bits(x) >> 32
    xsb = (hx >> 31) & 1
    hx &= 0x7FFFFFFF
    if hx >= 0x40862E42:                    # |x| >= 709.78...
        if hx >= 0x7FF00000:
            return x if xsb == 0 else 0.0
        if x > _O_THRESHOLD:
            return math.inf
        if x < _U_THRESHOLD:
            return 0.0
    if x == 1.0:
        return 2.718281828459045235360
    k, hi, lo = 0, 0.0, 0.0
    if hx > 0x3FD62E42:                     # |x| > 0.5 ln2
        if hx < 0x3FF0A2B2:                 # and |x| < 1.5 ln2
            hi = x - (-_LN2_HI if xsb else _LN2_HI)
            lo = -_LN2_LO if xsb else _LN2_LO
            k = 1 - xsb - xsb
        else:
            k = int(_INVLN2 * x + (-0.5 if xsb else 0.5))   # C's conversion truncates, as int() does
            t = float(k)
            hi = x - t * _LN2_HI
            lo = t * _LN2_LO
        x = hi - lo
    elif hx < 0x3E300000:                   # |x| < 2**-28
        if 1.0e300 + x > 1.0:
            return 1.0 + x
    t = x * x
    twopk = _words(0x3FF00000 + (k if k >= -1021 else k + 1000) * 0x100000, 0)
    c = x - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    if k == 0:
        return 1.0 - ((x * c) / (c - 2.0) - x)
    y = 1.0 - ((lo - (x * c) / (2.0 - c)) - hi)
    if k >= -1021:
        if k == 1024:
            return y * 2.0 * _TWO1023
        return y * twopk
    return y * twopk * _TWOM1000


# cos over an array: pm_cos (fdlibm's s_cos.c, k_cos.c, k_sin.c, e_rem_pio2.c) elementwise in numpy, whose
# float64 +, -, * are the same correctly rounded operations (numpy never fuses a multiply and an add)
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_INVPIO2, _TOINT = 6.36619772367581382433e-01, 6.75539944105574400000e+15
_PIO2_1, _PIO2_1T = 1.57079632673412561417e+00, 6.07710050650619224932e-11
_PIO2_2, _PIO2_2T = 6.07710050630396597660e-11, 2.02226624879595063154e-21
_PIO2_3, _PIO2_3T = 2.02226624871116645580e-21, 8.47842766036889956997e-32


def _kernel_cos(x, y):
    z = x * x
    w = z * z
    r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


def _kernel_sin(x, y):            # iy = 1
    z = x * x
    w = z * z
    r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    v = z * x
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


def _exponent(v):
    return ((v.view(np.uint64) >> np.uint64(52)) & np.uint64(0x7FF)).astype(np.int64)


def cos_array(x):
    """cos of every element of x (float64 array), the bits of pm_cos for |x| < ~2^20 pi/2 = 1.6e6 (the
    reduction by pi/2 of fdlibm's e_rem_pio2.c: its special cases below 9 pi/4 and its medium case
    with up to three steps); beyond it (Payne-Hanek in pm_cos) math.cos, within an ulp of pm_cos.
    NaN for +-inf and NaN (pm_cos gives a NaN input back quieted, this the default NaN)."""
    x = np.asarray(x, dtype=np.float64)
    shape, x = x.shape, np.ravel(x)
    ix = (x.view(np.uint64) >> np.uint64(32)).astype(np.int64)
    neg = ix >= 0x80000000
    ix &= 0x7FFFFFFF
    with np.errstate(invalid="ignore", over="ignore"):
        # the medium reduction for all; its 2nd and 3rd steps where the 1st cancelled
        fn = (x * _INVPIO2 + _TOINT) - _TOINT
        r = x - fn * _PIO2_1
        w = fn * _PIO2_1T
        y0 = r - w
        j = ix >> 20
        again = np.flatnonzero((j - _exponent(y0)) > 16)
        if again.size:
            f2, t = fn[again], r[again]
            w2 = f2 * _PIO2_2
            r2 = t - w2
            w2 = f2 * _PIO2_2T - ((t - r2) - w2)
            y2 = r2 - w2
            third = (j[again] - _exponent(y2)) > 49
            t = r2
            w3 = f2 * _PIO2_3
            r3 = t - w3
            w3 = f2 * _PIO2_3T - ((t - r3) - w3)
            r[again] = np.where(third, r3, r2)
            w[again] = np.where(third, w3, w2)
            y0[again] = np.where(third, r3 - w3, y2)
        y1 = (r - y0) - w
        n = np.where(ix < 0x413921FB, fn, 0.0).astype(np.int64)
        # below 9 pi/4: fdlibm's special cases (but at pi/2, pi, 3pi/2, 2pi: the medium case)
        low = np.flatnonzero((ix > 0x3FE921FB) & (ix <= 0x401C463B))
        if low.size:
            il, xl, ng = ix[low], x[low], neg[low]
            m = np.select([il <= 0x4002D97C, il <= 0x400F6A7A, il <= 0x4015FDBC], [1, 2, 3], 4)
            special = np.where(m <= 2, (il & 0xFFFFF) != 0x921FB, (il != 0x4012D97C) & (il != 0x401921FB))
            low, il, xl, ng, m = low[special], il[special], xl[special], ng[special], m[special]
            p1 = np.choose(m - 1, [_PIO2_1, 2 * _PIO2_1, 3 * _PIO2_1, 4 * _PIO2_1])
            p1t = np.choose(m - 1, [_PIO2_1T, 2 * _PIO2_1T, 3 * _PIO2_1T, 4 * _PIO2_1T])
            z = np.where(ng, xl + p1, xl - p1)
            a = np.where(ng, z + p1t, z - p1t)
            y0[low], y1[low] = a, np.where(ng, (z - a) + p1t, (z - a) - p1t)
            n[low] = np.where(ng, -m, m)
        q = n & 3
        odd = np.flatnonzero(q & 1)
        even = np.flatnonzero((q & 1) == 0)
        out = np.empty_like(x)
        out[even] = _kernel_cos(y0[even], y1[even])
        out[odd] = _kernel_sin(y0[odd], y1[odd])
        flip = (q == 1) | (q == 2)
        out[flip] = -out[flip]
    small = ix <= 0x3FE921FB
    if np.any(small):
        out[small] = np.where(ix[small] < 0x3E46A09E, 1.0, _kernel_cos(x[small], 0.0))
    big = (ix >= 0x413921FB) & (ix < 0x7FF00000)
    if np.any(big):
        out[big] = [math.cos(v) for v in x[big].tolist()]
    out[ix >= 0x7FF00000] = np.nan   # inf: the default NaN; NaN: a NaN (pm_cos: the input's, quieted)
    return out.reshape(shape)
