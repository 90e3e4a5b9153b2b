"""Measured road profiles (issue 28): a CSV file read onto the grid of `cosim_common.road.generate`,
checked before it is used, and the profile a run used written back (``road_profile.csv``).

Comma-separated; ``#`` lines and blank lines are skipped.  Header: ``z_m`` (or ``distance_m``),
then ``elevation_m`` / ``elevation_mm`` (one track, both wheel tracks) or ``left_m,right_m`` (or
``_mm``).  Refused, naming the file and the problem (`ProfileFileError`): unreadable, empty, only a
header, an unknown column or unit, a value that is not a number or not finite, a ragged row, a
distance that does not increase strictly, a spacing above ``max_spacing`` (0.1 m: 3.5 points per
shortest ISO wavelength), a file that does not cover the run's stretch.  A measured profile gets
the same cut at the joint, shift to 0 at its edges and taper as a generated one.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from cosim_common.parameters import require
from cosim_common.road import (CSV_MAX_SPACING, DX_MAX, RoadProfile, _cut, _finite_at_least, _number,
                               make_grid)

__all__ = ["HEADER_HELP", "ProfileFileError", "read_profile_csv", "write_profile_csv"]


class ProfileFileError(ValueError):
    """A road profile file cannot be used: the message names the file and the problem."""

    def __init__(self, path, problem):
        self.path, self.problem = str(path), problem
        super().__init__(f"road profile file {self.path}: {problem}")

    def __reduce__(self):
        return type(self), (self.path, self.problem)


_DISTANCE = ("z_m", "distance_m")
_SCALE = {"m": 1.0, "mm": 1e-3}
_TRACKS = {("elevation",): ("elevation", "elevation"), ("left", "right"): ("left", "right")}
HEADER_HELP = ("the header names the columns with their units: 'z_m' (or 'distance_m'), then 'elevation_m' "
               "or 'elevation_mm' (one track, used for both), or 'left_m,right_m' (or _mm)")


def _header(path, names):
    """The elevation columns' scales [m per unit] and which file column each track reads."""
    names = [n.strip().lower() for n in names]
    if not names or names[0] not in _DISTANCE:
        raise ProfileFileError(path, f"the first column is {names[0] if names else ''!r}, not the distance "
                                     f"in m: {HEADER_HELP}")
    quantities, scales = [], []
    for name in names[1:]:
        q, _, unit = name.rpartition("_")
        if unit not in _SCALE:
            raise ProfileFileError(path, f"column {name!r} has no unit m or mm: {HEADER_HELP}")
        quantities.append(q)
        scales.append(_SCALE[unit])
    if tuple(quantities) not in _TRACKS:
        raise ProfileFileError(path, f"columns {', '.join(names)}: {HEADER_HELP}")
    left, right = _TRACKS[tuple(quantities)]
    return scales, quantities.index(left), quantities.index(right)


def read_profile_csv(path, W, *, length_before=20.0, length_after=10.0, taper=3.0, dx=DX_MAX,
                     max_spacing=CSV_MAX_SPACING):
    """A measured road profile from a CSV file, on the grid of `generate`: a `RoadProfile`.

    The file: comma-separated; lines that start with ``#`` and blank lines are skipped; the first
    other line is the header (`HEADER_HELP`); every other line a row of numbers.  The distance is
    the road coordinate z [m] (joint at 0 <= z <= W), strictly increasing, spacing at most
    ``max_spacing`` [m] (default 0.1 m: 3.5 points per shortest ISO 8608 wavelength, 1/2.83 m, and
    half a tyre's contact length), and it must cover the run's stretch [-length_before, W +
    length_after].  The profile is interpolated linearly at the grid's nodes (spacing at most
    ``dx`` [m]), then treated as the synthetic one: each part shifted to 0 at its joint edge, the
    file's values over the joint ignored (0), the raised-cosine ``taper`` [m] at both far ends, 0
    outside.  Raises `ProfileFileError` (the file and the problem) or `ParameterError` (a bad
    argument).
    """
    for name, value, lo_open in (("length_before", length_before, False), ("length_after", length_after, False),
                                 ("taper", taper, False), ("dx", dx, True), ("max_spacing", max_spacing, True)):
        _finite_at_least(name, value, 0.0, "m", lo_open)
    require(_number(W) and math.isfinite(W) and W >= 0, "W", W, ">= 0", "m")
    path = Path(path)
    try:
        with open(path, newline="") as f:
            lines = [(i + 1, line) for i, line in enumerate(f.read().splitlines())
                     if line.strip() and not line.lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError) as e:
        raise ProfileFileError(path, f"cannot be read ({e.__class__.__name__}: {e})") from e
    if not lines:
        raise ProfileFileError(path, f"is empty (no header, no rows): {HEADER_HELP}")
    scales, il, ir = _header(path, next(csv.reader([lines[0][1]])))
    if len(lines) < 2:
        raise ProfileFileError(path, "has a header but no rows")
    width = len(scales) + 1
    rows = np.empty((len(lines) - 1, width))
    for r, (number, line) in enumerate(lines[1:]):
        fields_ = next(csv.reader([line]))
        if len(fields_) != width:
            raise ProfileFileError(path, f"line {number} has {len(fields_)} fields, the header {width}")
        try:
            rows[r] = [float(v) for v in fields_]
        except ValueError:
            raise ProfileFileError(path, f"line {number} is not numbers: {line.strip()!r}") from None
        if not np.all(np.isfinite(rows[r])):
            raise ProfileFileError(path, f"line {number} has a non-finite value: {line.strip()!r}")
    z = rows[:, 0]
    step = np.diff(z)
    if np.any(step <= 0):
        r = int(np.flatnonzero(step <= 0)[0]) + 1
        raise ProfileFileError(path, f"the distance is not strictly increasing: line {lines[r + 1][0]} has z = "
                                     f"{float(z[r])!r} m after {float(z[r - 1])!r} m")
    if step.size and step.max() > max_spacing:
        r = int(np.argmax(step)) + 1
        raise ProfileFileError(path, f"too coarse: {step[r - 1]:g} m between z = {float(z[r - 1])!r} and "
                                     f"{float(z[r])!r} m "
                                     f"(line {lines[r + 1][0]}), more than {max_spacing:g} m")
    need = (-float(length_before), float(W) + float(length_after))
    if z[0] > need[0] or z[-1] < need[1]:
        raise ProfileFileError(path, f"too short: it covers z in [{z[0]:g}, {z[-1]:g}] m, the run needs "
                                     f"[{need[0]:g}, {need[1]:g}] m")
    grid = make_grid(W, dx, length_before, length_after)
    nodes = grid.z()
    tracks = [_cut(nodes, np.interp(nodes, z, rows[:, 1 + i] * scales[i]), grid, length_before, length_after, taper)
              for i in (il, ir)]
    info = {"profile": "file", "file": str(path), "columns": lines[0][1].strip(), "length_before": float(length_before),
            "length_after": float(length_after), "taper": float(taper), "dx": float(dx), "file_range_m": [z[0], z[-1]]}
    return RoadProfile(grid, tracks[0], tracks[1], info)


def write_profile_csv(path, profile):
    """Write ``profile`` (a `RoadProfile`) as CSV: header ``z_m,left_m,right_m``, one row per node,
    each number in Python's shortest round-trip form (read back bit-equal).  Returns the path."""
    path = Path(path)
    with open(path, "w", newline="") as f:
        f.write("z_m,left_m,right_m\n")
        for row in zip(profile.z.tolist(), profile.left.tolist(), profile.right.tolist()):
            f.write(",".join(repr(v) for v in row) + "\n")
    return path
