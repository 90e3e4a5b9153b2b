"""A joint design: the parameters that fix the native joint's modal basis, and their digest.

Apart from ``basis_file.py`` (which needs numpy and scipy to compute a basis) so that a host asking
whether it has the FMU of a design already (`fmu_build.native_joint.design_fmu`) imports neither.
"""
from __future__ import annotations

import hashlib
from dataclasses import fields

from .params import MBEJParams

# parameters a host may still set in a native joint: they do not enter the basis (the weld section
# and its stress, the monitor point, the internal step); every other parameter is fixed by the design
TUNABLE = ("HZ", "W_Z", "A_weld", "x_monitor", "dt")
FIXED = tuple(f.name for f in fields(MBEJParams) if f.name not in TUNABLE)


def design_digest(p: MBEJParams):
    """SHA-256 (hex) of the fixed parameters' values (repr, exact): the design a basis is for."""
    text = ";".join(f"{name}={getattr(p, name)!r}" for name in FIXED)
    return hashlib.sha256(text.encode()).hexdigest()
