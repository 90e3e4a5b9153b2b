"""Parameters: declared once, with unit and meaning, and checked with one error type.

Both FMUs and the master declare their parameters as fields of frozen dataclasses::

    m_C: float = parameter(15600.0, "kg", "sprung mass")

The unit (an FMI unit name, see ``cosim_common.fmi_table.UNITS``) and the description live in
the field's metadata, from which the FMI interface tables and the README tables are generated.
A dataclass checks its values in ``__post_init__`` with the helpers below, so an instance out of
range cannot exist; every check raises :class:`ParameterError`, whose message names the
parameter, its value and the allowed range:

    parameter m_C = -1.0 kg is out of range: it must be > 0
"""
from __future__ import annotations

import math
import numbers
from dataclasses import field, fields


class ParameterError(ValueError):
    """A parameter (or input) is out of range or of the wrong kind.

    Attributes
    ----------
    name : str
        The parameter, as the user writes it.
    value : object
        The value given.
    rule : str
        What the value must be (``"> 0"``, ``"in [0, 1]"``, ...).
    """

    def __init__(self, name, value, rule, kind="parameter"):
        self.name, self.value, self.rule, self.kind = name, value, rule, kind
        super().__init__(f"{kind} {name} = {_shown(value)} is out of range: it must be {rule}")

    def __reduce__(self):
        # rebuilt from its fields when it crosses a process boundary (a pool worker's failure);
        # the default, cls(*args) with the message alone, fails and breaks the whole pool
        return type(self), (self.name, self.value, self.rule, self.kind)


def _shown(value):
    """A value as a message shows it: a float (numpy's too) to 12 digits without the noise of a unit
    conversion (0.119, not 0.11900000000000001), anything else as its repr."""
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, numbers.Integral)):
        text = repr(float(value))
        return text if len(text) <= 12 else format(float(value), ".12g")
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return str(int(value))
    return repr(value)


def parameter(default, unit, description, **kw):
    """A dataclass field with its FMI unit name (None for Boolean/Integer) and description."""
    return field(default=default, metadata={"unit": unit, "description": description, **kw})


def same_as(cls, name):
    """A dataclass field with the default, unit and description of field ``name`` of dataclass
    ``cls``: one definition for a parameter that two tables carry."""
    f = next(f for f in fields(cls) if f.name == name)
    return field(default=f.default, metadata=f.metadata)


def unit_of(cls, name):
    """FMI unit name of field ``name`` of dataclass ``cls`` ("1" for dimensionless)."""
    return next(f.metadata.get("unit") for f in fields(cls) if f.name == name)


def _is_number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _with_unit(rule, unit):
    return f"{rule} {unit}" if unit and unit != "1" else rule


def require(ok, name, value, rule, unit="", kind="parameter"):
    """Raise `ParameterError` naming ``name``, ``value`` and ``rule`` (with its unit) unless ``ok``."""
    if not ok:
        raise ParameterError(name, value, _with_unit(rule, unit), kind)
    return value


def finite(name, value, unit=""):
    """A finite number."""
    return require(_is_number(value) and math.isfinite(value), name, value, "a finite number", unit)


def positive(name, value, unit=""):
    """A finite number > 0."""
    return require(_is_number(value) and math.isfinite(value) and value > 0, name, value, "> 0", unit)


def non_negative(name, value, unit=""):
    """A finite number >= 0."""
    return require(_is_number(value) and math.isfinite(value) and value >= 0, name, value, ">= 0", unit)


def in_range(name, value, lo, hi, unit="", lo_open=False, hi_open=False):
    """A finite number in [lo, hi] (or an open end), the range written into the message."""
    ok = _is_number(value) and math.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    rule = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    return require(ok, name, value, rule, unit)


def integer(name, value, lowest, highest=None):
    """An integer (not a bool) >= lowest (and <= highest if given)."""
    ok = (isinstance(value, numbers.Integral) and not isinstance(value, bool)) or (
        isinstance(value, float) and value.is_integer())
    if highest is None:
        return require(ok and value >= lowest, name, value, f"an integer >= {lowest}")
    return require(ok and lowest <= value <= highest, name, value, f"an integer in [{lowest}, {highest}]")


def one_of(name, value, choices):
    """One of the given values."""
    text = ", ".join(repr(c) for c in choices)
    return require(value in choices, name, value, f"one of {text}")


def check_fields(obj, positive_names=(), non_negative_names=()):
    """`positive` / `non_negative` on the named fields of a dataclass instance (units from metadata)."""
    units = {f.name: f.metadata.get("unit") or "" for f in fields(obj)}
    for name in positive_names:
        positive(name, getattr(obj, name), units[name])
    for name in non_negative_names:
        non_negative(name, getattr(obj, name), units[name])
