"""The road the truck arrives on (issue 28): a scenario's ``[road]`` table.

    [road]
    profile = "B"          # "flat" (the default: today's runs, to the bit), an ISO 8608 class "A".."E",
                           # or "custom" with Gd_n0 [m^3] (and waviness) given
    seed = 7               # the phases' SplitMix64 seed (the same profile on every platform)
    length_before = 20.0   # rough stretch before the joint [m] (the vehicle starts before it: d_in)
    length_after = 10.0    # and after it [m]
    # n_min, n_max (the band, cycles/m), n_harmonics, taper, dx: cosim_common.road.RoadSpec
    # or a measured profile instead of profile = ...:
    file = "road.csv"      # distance and elevation, units in the header (cosim_common.road_file)

`Road` holds the table as checked (`cosim_common.road.RoadSpec`, or the file with the lengths, taper
and spacing a generated profile has); ``Road.profile(W)`` is the profile both wheel tracks follow
(`cosim_common.road.RoadProfile`, 0 over the joint), made once per process and spec.  The physics
is cosim_common's; this module only reads the table.
"""
from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field, fields, replace

from cosim_common.parameters import ParameterError, require
from cosim_common.road import RoadSpec, generate

from master.inputs.checks import ScenarioError

FILE_KEY = "file"
KEYS = (*(f.name for f in fields(RoadSpec)), FILE_KEY)
_INTEGERS = ("seed", "n_harmonics")
_STRINGS = ("profile", FILE_KEY)


@dataclass(frozen=True)
class Road:
    """The road of a scenario: ``spec`` (generated; also the lengths, taper and spacing of a measured
    profile) and ``file`` (a measured profile's CSV, or None)."""

    spec: RoadSpec = field(default_factory=RoadSpec)
    file: str | None = None

    @property
    def rough(self):
        """Whether the decks are not flat (a measured profile counts as rough)."""
        return self.file is not None or self.spec.rough

    def profile(self, W):
        """The `RoadProfile` of the joint width ``W`` [m], or None on a flat road."""
        if not self.rough:
            return None
        if self.file is None:
            return _generated(self.spec, float(W))
        st = os.stat(self.file)
        return _measured(self.file, st.st_mtime_ns, st.st_size, self.spec, float(W))

    def describe(self, W):
        """What a run's summary records of its road (JSON-able), or None on a flat road."""
        prof = self.profile(W)
        return None if prof is None else prof.describe()


@functools.lru_cache(maxsize=16)
def _generated(spec, W):
    return generate(spec, W)


@functools.lru_cache(maxsize=4)
def _measured(path, mtime_ns, size, spec, W):
    from cosim_common.road_file import read_profile_csv
    return read_profile_csv(path, W, length_before=spec.length_before, length_after=spec.length_after,
                            taper=spec.taper, dx=spec.dx)


def road_from_table(table) -> Road:
    """`Road` of a scenario's ``[road]`` table (None or {}: flat).  Unknown keys and values of the
    wrong type are refused naming the key (ScenarioError, ParameterError)."""
    values = dict(table or {})
    for key in values:
        if key not in KEYS:
            raise ScenarioError(f"unknown scenario key [road] {key!r}; allowed: {', '.join(sorted(KEYS))}")
    for key, value in values.items():
        if key in _STRINGS:
            require(isinstance(value, str), f"road.{key}", value, "a string")
        elif key in _INTEGERS:
            require(isinstance(value, int) and not isinstance(value, bool), f"road.{key}", value, "an integer")
        else:
            require(isinstance(value, (int, float)) and not isinstance(value, bool), f"road.{key}", value, "a number")
            values[key] = float(value)
    file = values.pop(FILE_KEY, None)
    if file is not None and values.get("profile", "flat") != "flat":
        raise ScenarioError(f"scenario keys [road] file and profile = {values['profile']!r} exclude each other: "
                            f"a measured profile or a generated one")
    return Road(RoadSpec(**values), file)


def with_road_values(road: Road, **values) -> Road:
    """A copy with spec fields replaced (a study's point: ``seed``, ``profile``); the resolved Gd_n0
    and dx are recomputed unless given."""
    spec = road.spec
    keep = {"Gd_n0": None if "profile" in values and spec.profile != "custom" else spec.Gd_n0, "dx": None}
    return replace(road, spec=replace(spec, **{**keep, **values}))


def check_road(road: Road, W, d_in):
    """The road fits the run: the vehicle starts before the rough stretch (its front axle at d_in >=
    length_before: the run-in begins at 0 under a vehicle in equilibrium on flat ground), and a
    measured profile reads (its refusals name the file).  Raises ParameterError."""
    if not road.rough:
        return
    require(d_in >= road.spec.length_before, "d_in", d_in,
            f">= [road] length_before = {road.spec.length_before:g} m, so that the vehicle starts before the "
            f"rough stretch (or shorten length_before)")
    from cosim_common.road_file import ProfileFileError
    try:
        road.profile(W)
    except OSError as exc:
        raise ParameterError("road.file", road.file, f"a readable file ({exc.strerror or exc})") from None
    except ProfileFileError as exc:
        raise ScenarioError(f"[road] file: {exc}") from None


def write_road_csv(path, road: Road, W):
    """The profile the run used, as ``road_profile.csv`` (distance along the road and the elevation of
    each wheel track, `cosim_common.road_file.write_profile_csv`)."""
    from cosim_common.road_file import write_profile_csv
    write_profile_csv(path, road.profile(W))
