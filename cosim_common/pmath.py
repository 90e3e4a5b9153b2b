"""The Python twin of ``cosim_common/c/pmath_asin_log.c``'s ``pm_asin``: fdlibm's arcsine, operation for
operation, so the Python reference of the vehicle and its C model (which uses pm_asin instead of the
platform's libm, for the same bits on every platform, issue 29) compute the same bits.

Python floats are IEEE binary64 and +, -, *, / and ``math.sqrt`` are correctly rounded, so the same
sequence of operations gives the same result as the C code compiled with ``-ffp-contract=off``.
``math.asin`` (the platform's libm) may differ from it in the last bit.
"""
from __future__ import annotations

import math
import struct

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
