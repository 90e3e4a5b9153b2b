"""Road roughness ahead of and after the joint (issue 28): ISO 8608 profiles, synthetic or measured.

The vehicle's road coordinate z [m] runs along the driving direction; the joint occupies
0 <= z <= W, the approach deck is z < 0, the exit deck z > W.  This module makes the elevation
r(z) [m] of the two wheel tracks (left, right) that the vehicle's tyres follow *outside* the
joint; over the joint itself r = 0 (the joint's own surface is the joint model's).  Plain numpy and
the standard library; ``cosim_common/c/road.c`` is its C twin (the native vehicle FMU's).

ISO 8608 displacement PSD (one-sided, in the spatial frequency n [cycles/m])::

    Gd(n) = Gd(n0) (n / n0)^-w ,   n0 = 0.1 cycles/m, w the waviness (2 for ISO's classes)

with Gd(n0) the class's geometric mean: A 16e-6, B 64e-6, C 256e-6, D 1024e-6, E 4096e-6 m^3.
Over the band [n_min, n_max] the variance is int Gd dn = Gd(n0) n0^2 (1/n_min - 1/n_max) for w = 2:
an rms of 3.8 mm for class A over ISO's band 0.011..2.83 cycles/m, 7.6 mm for B, 15 mm for C.

The synthetic profile, a sum of harmonics with random phases::

    z_r(x) = sum_k a_k cos(2 pi n_k x + phi_k),   a_k = sqrt(2 Gd(n_k) dn_k),   k = 0 .. K-1

* **Bands, logarithmic.** [n_min, n_max] is cut into K bands of equal width in ln n, u_min = ln
  n_min, du = (ln n_max - u_min) / K; band k spans e_k = exp(u_min + k du) .. e_{k+1}, n_k =
  exp(u_min + (k + 1/2) du) (its geometric midpoint), dn_k = e_{k+1} - e_k.  Why not linear: the
  band spans 2.4 decades and, for w = 2, the variance sits in the long waves (Gd dn ~ dn / n^2);
  200 linear bands would be 0.014 cycles/m wide, wider than the whole first octave
  (0.011..0.022), and the profile would repeat its pattern every 1/dn = 71 m (over 1/dn every
  harmonic's phase advances by the same angle).  Log bands give
  every octave the same ~25 harmonics (2.8 % relative width each, for K = 200 over ISO's band) and
  frequencies with no common period.  Each harmonic carries its band's variance Gd(n_k) dn_k
  (midpoint rule in ln n: for w = 2 a relative error of du^2/24 ~ 3e-5).
* **Phases** phi_k = 2 pi (u_k >> 11) 2^-53, u_k the k-th output of SplitMix64 (Steele, Lea &
  Flood 2014; Vigna's reference splitmix64.c) seeded with ``seed``: a generator written out here in
  64-bit integer arithmetic, so the profile of a seed never changes with a numpy version, and the
  C twin computes the same phases to the bit.
* **One profile for both wheel tracks** (left = right).  Why: a two-track model needs a coherence
  function between tracks ~2 m apart, which ISO 8608 does not give; identical tracks excite bounce
  and pitch only, no roll, so the road's share of the joint's loads is not mixed with a roll
  response whose model we would have to invent.  The outputs carry both tracks (a measured CSV
  may give two), so a correlated model can come later without changing the interface.

The cut-out of the joint and the ends (the same in C):

* the profile is evaluated at the grid's nodes over the stretch before the joint,
  [-length_before, 0], and after it, [W, W + length_after]; each part is shifted so that it is
  exactly 0 at its joint edge (r(0) = r(W) = 0: the joint is set at the road's local level; a step
  at the edges stays the scenario's own height-offset parameters);
* a raised-cosine window w(s) = (1 - cos(pi s / taper)) / 2, s the distance from the stretch's far
  end (s < taper; 1 beyond), multiplies the part before the joint (a vehicle parked in equilibrium
  on the flat road drives into the roughness smoothly: elevation and slope start at 0) **and the
  part after it, from its far end** (without it the road would step from r(W + length_after) to
  the flat 0 there);
* outside the rough stretches the road is flat, r = 0.

The grid.  One uniform grid covers [-length_before, W + length_after] with both joint edges as
nodes: the spacing is ``dx_used = W / n_W``, n_W = the fewest steps over the joint with
dx_used <= dx (dx itself if W = 0); n_b and n_a steps before and after, the fewest that cover the
stretches.  Node i is at z_i = (i - n_b) dx_used for i < n_b + n_W and W + (i - n_b - n_W) dx_used
from there on: a uniform grid (to an ulp of W), with z = 0 and z = W exactly nodes, so that the
piecewise-linear interpolation of the nodes is 0 at both edges and over the joint.

Order of the floating-point operations, the same in the C twin; exp, log and cos are pmath's (the
Python twins in ``cosim_common/pmath.py`` of the C ``pm_exp``, ``pm_log``, ``pm_cos``, not the C
library's, which rounds differently in some ulp-cases), so that Python and C give the same bits
(for cos arguments below 2^20 pi/2 = 1.6e6 rad, i.e. z below ~90 km for n_max = 2.83; beyond it the
Python side uses math.cos, an ulp from pm_cos at most):

1. per harmonic k = 0 .. K-1, in a scalar loop: e_k = exp(u_min + k du), e_{k+1} likewise, n_k =
   exp(u_min + (k + 0.5) du), dn_k = e_{k+1} - e_k, Gd_k = Gd_n0 exp(-w log(n_k / n0)), a_k =
   sqrt(2 Gd_k dn_k), phi_k = 2 pi ((u_k >> 11) 2^-53), c_k = 2 pi n_k;
2. per node (numpy, elementwise, no reassociation): acc = 0.0, then for k in order
   acc = acc + a_k cos(c_k z + phi_k);
3. before: r = (acc - acc(z=0)) w(z + length_before); after: r = (acc - acc(z=W)) w(W +
   length_after - z); w(s) = 0 for s <= 0, 0.5 - 0.5 cos((pi / taper) s) for s < taper, else 1;
   then r + 0.0 (a -0.0 becomes +0.0).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass

import numpy as np

from cosim_common.parameters import ParameterError, parameter, require
from cosim_common.pmath import cos_array as _cos, exp as _exp, log as _log

__all__ = ["CLASSES", "GENERATOR", "N0", "ParameterError", "RoadGrid", "RoadProfile", "RoadSpec", "generate",
           "harmonics", "make_grid", "phase", "splitmix64"]  # measured profiles: cosim_common.road_file

N0 = 0.1                      # ISO 8608 reference spatial frequency [cycles/m]
CLASSES = {"A": 16e-6, "B": 64e-6, "C": 256e-6, "D": 1024e-6, "E": 4096e-6}  # Gd(n0), geometric mean [m^3]
PROFILES = ("flat", *CLASSES, "custom")
GENERATOR = "splitmix64"      # the phases' generator, as describe() records it
MAX_HARMONICS = 100_000       # more harmonics than this is a mistake, not a finer spectrum [-]
MAX_NODES = 50_000_000        # largest grid (two float64 tracks: 800 MB) [-]
DX_MAX = 0.05                 # largest default grid spacing [m]
CSV_MAX_SPACING = 0.1         # coarsest spacing accepted in a measured profile [m]
TWO_PI = 2.0 * math.pi        # [rad]
_MASK = (1 << 64) - 1
_GOLDEN = 0x9E3779B97F4A7C15
_KEY = "road."


# ---------------------------------------------------------------------------------------------------
# SplitMix64
# ---------------------------------------------------------------------------------------------------
def splitmix64(seed):
    """The SplitMix64 stream of ``seed`` (an int in [0, 2^64)): an endless generator of ints in [0, 2^64).

    state += 0x9E3779B97F4A7C15; z = state; z = (z ^ z>>30) * 0xBF58476D1CE4E5B9;
    z = (z ^ z>>27) * 0x94D049BB133111EB; yield z ^ z>>31 (all modulo 2^64).
    """
    state = seed & _MASK
    while True:
        state = (state + _GOLDEN) & _MASK
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
        yield z ^ (z >> 31)


def phase(u):
    """The phase [rad] in [0, 2 pi) of one 64-bit output: 2 pi ((u >> 11) 2^-53)."""
    return TWO_PI * ((u >> 11) * 2.0 ** -53)


# ---------------------------------------------------------------------------------------------------
# The specification
# ---------------------------------------------------------------------------------------------------
def _number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _finite_at_least(name, value, lo, unit, lo_open):
    ok = _number(value) and math.isfinite(value) and (value > lo if lo_open else value >= lo)
    return require(ok, _KEY + name, value, f"{'>' if lo_open else '>='} {lo:g}", unit)


@dataclass(frozen=True)
class RoadSpec:
    """The road ahead of and after the joint, as a scenario's [road] table gives it.

    ``profile``: "flat", an ISO 8608 class "A" .. "E" (its Gd(n0); ``Gd_n0`` must then be left
    unset or equal it), or "custom" (``Gd_n0`` given).  Every value is checked here; a bad one
    raises `ParameterError` naming its key as the table writes it (``road.profile``, ...).

    After the checks ``Gd_n0`` and ``dx`` hold the values in use (the class's Gd(n0), 0 for flat;
    the default spacing): `dataclasses.replace` to another class or n_max must pass ``Gd_n0=None``
    or ``dx=None`` again (else the old value is refused with a message saying so).
    """

    profile: str = parameter("flat", None, "flat, an ISO 8608 class A..E, or custom")
    Gd_n0: float | None = parameter(None, "m3", "displacement PSD at n0 = 0.1 cycles/m (None: the class's)")
    waviness: float = parameter(2.0, "1", "exponent w of Gd(n) = Gd(n0) (n/n0)^-w")
    seed: int = parameter(0, None, "seed of the phases (SplitMix64)")
    length_before: float = parameter(20.0, "m", "rough stretch before the joint")
    length_after: float = parameter(10.0, "m", "rough stretch after the joint")
    n_min: float = parameter(0.011, "1/m", "lowest spatial frequency [cycles/m]")
    n_max: float = parameter(2.83, "1/m", "highest spatial frequency [cycles/m]")
    n_harmonics: int = parameter(200, None, "number of harmonics (log-spaced bands)")
    taper: float = parameter(3.0, "m", "raised-cosine run-in (and run-out) at the stretches' far ends")
    dx: float | None = parameter(None, "m", "largest grid spacing (None: min(1/(4 n_max), 0.05))")

    def __post_init__(self):
        require(isinstance(self.profile, str) and self.profile in PROFILES, "road.profile", self.profile,
                "one of " + ", ".join(repr(p) for p in PROFILES))
        set_ = object.__setattr__
        g = self.Gd_n0
        if g is not None:
            _finite_at_least("Gd_n0", g, 0.0, "m3", False)
        if self.profile == "custom":
            require(g is not None, "road.Gd_n0", g, "given (a finite number >= 0 m3) with road.profile = 'custom'")
        elif self.profile == "flat":
            require(g is None or g == 0, "road.Gd_n0", g, "unset or 0 with road.profile = 'flat'")
            set_(self, "Gd_n0", 0.0)
        else:
            want = CLASSES[self.profile]
            require(g is None or g == want, "road.Gd_n0", g,
                    f"unset or {want:g} m3 with road.profile = {self.profile!r} (use 'custom' for another value)")
            set_(self, "Gd_n0", want)
        set_(self, "Gd_n0", float(self.Gd_n0))
        w = self.waviness
        require(_number(w) and math.isfinite(w) and 0 < w <= 5, "road.waviness", w, "in (0, 5]")
        s = self.seed
        require(isinstance(s, numbers.Integral) and not isinstance(s, bool) and 0 <= s < 2 ** 63,
                "road.seed", s, "an integer in [0, 2^63)")
        _finite_at_least("length_before", self.length_before, 0.0, "m", False)
        _finite_at_least("length_after", self.length_after, 0.0, "m", False)
        _finite_at_least("n_min", self.n_min, 0.0, "1/m", True)
        _finite_at_least("n_max", self.n_max, 0.0, "1/m", True)
        require(self.n_min < self.n_max, "road.n_min", self.n_min, f"< road.n_max = {self.n_max:g} 1/m")
        k = self.n_harmonics
        require(isinstance(k, numbers.Integral) and not isinstance(k, bool) and 1 <= k <= MAX_HARMONICS,
                "road.n_harmonics", k, f"an integer in [1, {MAX_HARMONICS}]")
        _finite_at_least("taper", self.taper, 0.0, "m", False)
        quarter = 0.25 / self.n_max   # four nodes per shortest wavelength at least
        if self.dx is None:
            set_(self, "dx", min(quarter, DX_MAX))
        else:
            _finite_at_least("dx", self.dx, 0.0, "m", True)
            require(self.dx <= quarter, "road.dx", self.dx,
                    f"<= 1/(4 road.n_max) = {quarter:g} m (four nodes per shortest wavelength)")
        for name in ("waviness", "length_before", "length_after", "n_min", "n_max", "taper", "dx"):
            set_(self, name, float(getattr(self, name)))
        set_(self, "seed", int(s))
        set_(self, "n_harmonics", int(k))

    @property
    def rough(self):
        """True unless the profile is flat (or of zero amplitude)."""
        return self.Gd_n0 > 0

    def describe(self):
        """What the outputs record: the spec (every field, dx resolved) and the method."""
        return {**asdict(self), "n0": N0, "generator": GENERATOR,
                "phase": "2 pi (u >> 11) 2^-53, u the k-th SplitMix64 output of seed",
                "bands": "log", "tracks": "identical (left = right)",
                "taper_window": "raised cosine at the far ends of both stretches"}


# ---------------------------------------------------------------------------------------------------
# The grid and the profile
# ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RoadGrid:
    """The uniform grid of a road: spacing ``dx`` [m], ``n_before``, ``n_joint``, ``n_after`` steps
    before, over and after the joint (W [m] its width): n = n_before + n_joint + n_after + 1 nodes,
    node ``n_before`` at z = 0 and node ``n_before + n_joint`` at z = W exactly."""

    W: float
    dx: float
    n_before: int
    n_joint: int
    n_after: int

    @property
    def n(self):
        return self.n_before + self.n_joint + self.n_after + 1

    @property
    def x0(self):
        """The first node [m] (<= -length_before)."""
        return float(-self.n_before * self.dx)

    def z(self):
        """The nodes [m], shape (n,): (i - n_before) dx, from the exit edge on W + (i - i_W) dx."""
        i = np.arange(self.n, dtype=np.float64)
        iw = self.n_before + self.n_joint
        return np.where(i < iw, (i - self.n_before) * self.dx, self.W + (i - iw) * self.dx)


def _steps(length, dx, start=0.0):
    """The fewest steps of dx from ``start`` that reach start + length (the same test in C)."""
    k = math.ceil(length / dx)
    while start + k * dx < start + length:
        k += 1
    return int(k)


def make_grid(W, dx, length_before, length_after):
    """The grid of a road of joint width W [m], largest spacing dx [m] and rough stretches
    length_before, length_after [m] (see the module docstring); ParameterError if it has more than
    MAX_NODES nodes."""
    require(_number(W) and math.isfinite(W) and W >= 0, "W", W, ">= 0", "m")
    W = float(W)
    n_joint = 0
    if W > 0:
        n_joint = max(1, math.ceil(W / dx))
        if W / n_joint > dx:   # round-off of the division
            n_joint += 1
        dx = W / n_joint
    total = length_before / dx + length_after / dx + n_joint
    require(total < MAX_NODES, "road.dx", dx, f"large enough for at most {MAX_NODES} grid nodes", "m")
    return RoadGrid(W, float(dx), _steps(length_before, dx), n_joint, _steps(length_after, dx, W))


def _window(s, taper):
    """The raised-cosine run-in, elementwise: 0 for s <= 0, (1 - cos(pi s/taper))/2 below taper, else 1."""
    s = np.asarray(s, dtype=np.float64)
    out = np.ones_like(s)
    out[s <= 0] = 0.0
    part = (s > 0) & (s < taper)
    if np.any(part):    # (taper > 0)
        out[part] = 0.5 - 0.5 * _cos((math.pi / taper) * s[part])
    return out


def harmonics(spec):
    """The harmonics of a spec: arrays n_k [cycles/m], dn_k [cycles/m], a_k [m], phi_k [rad], each
    shape (n_harmonics,), in the order of step 1 of the module docstring."""
    k_n = spec.n_harmonics
    u_min = _log(spec.n_min)
    du = (_log(spec.n_max) - u_min) / k_n
    stream = splitmix64(spec.seed)
    n, dn, a, phi = (np.empty(k_n) for _ in range(4))
    w, g0 = spec.waviness, spec.Gd_n0
    for k in range(k_n):
        lo, hi = _exp(u_min + k * du), _exp(u_min + (k + 1) * du)
        n[k] = _exp(u_min + (k + 0.5) * du)
        dn[k] = hi - lo
        gd = g0 * _exp(-w * _log(n[k] / N0))
        a[k] = math.sqrt(2.0 * gd * dn[k])
        phi[k] = phase(next(stream))
    return n, dn, a, phi


def _harmonic_sum(z, n, a, phi):
    """acc(z) = sum_k a_k cos(2 pi n_k z + phi_k), summed in k order, elementwise over z."""
    acc = np.zeros_like(z)
    for nk, ak, pk in zip(n.tolist(), a.tolist(), phi.tolist()):
        acc = acc + ak * _cos((TWO_PI * nk) * z + pk)
    return acc


def _cut(z, values, grid, length_before, length_after, taper):
    """The joint cut out: each part shifted to 0 at its joint edge, the windows at the far ends, 0
    over the joint and outside the stretches.  ``values`` at the nodes ``z``; returns a new array."""
    ib, iw = grid.n_before, grid.n_before + grid.n_joint
    out = np.zeros_like(values)
    if length_before > 0:
        out[:ib + 1] = (values[:ib + 1] - values[ib]) * _window(z[:ib + 1] + length_before, taper)
    if length_after > 0:
        out[iw:] = (values[iw:] - values[iw]) * _window((grid.W + length_after) - z[iw:], taper)
    return out + 0.0   # -0.0 (a negative value times the window's 0) -> +0.0


class RoadProfile:
    """The elevation of the two wheel tracks on one uniform grid.

    Attributes
    ----------
    grid : RoadGrid
    x0, dx : float
        The first node and the spacing [m].
    z : ndarray, shape (n,)
        The nodes [m] (``grid.z()``).
    left, right : ndarray, shape (n,)
        Elevation [m] of the left and right wheel tracks at the nodes; 0 over the joint.
    info : dict
        Where it came from (`RoadSpec.describe` or the file), for the outputs.
    """

    def __init__(self, grid, left, right, info):
        self.grid, self.info = grid, dict(info)
        self.x0, self.dx, self.W = grid.x0, grid.dx, grid.W
        self.z = grid.z()
        self.left = np.ascontiguousarray(left, dtype=np.float64)
        self.right = np.ascontiguousarray(right, dtype=np.float64)
        assert self.left.shape == self.right.shape == self.z.shape

    def elevation(self, z, track="left"):
        """Elevation [m] of ``track`` ("left" or "right") at z [m] (scalar or array): piecewise-linear
        between the nodes, 0 outside the grid."""
        require(track in ("left", "right"), "track", track, "'left' or 'right'", kind="argument")
        values = self.left if track == "left" else self.right
        out = np.interp(np.asarray(z, dtype=np.float64), self.z, values, left=0.0, right=0.0)
        return float(out) if np.ndim(out) == 0 else out

    def describe(self):
        """The spec or source, the grid and the profile's size, for the outputs."""
        return {**self.info, "W": self.W, "grid_x0": self.x0, "grid_dx": self.dx, "grid_nodes": int(self.z.size),
                "rms_left": float(np.sqrt(np.mean(self.left ** 2))), "max_abs": float(max(
                    np.max(np.abs(self.left), initial=0.0), np.max(np.abs(self.right), initial=0.0)))}


def generate(spec, W):
    """The synthetic profile of ``spec`` (a `RoadSpec`) around a joint of width W [m]: a `RoadProfile`
    with identical tracks (exact zeros for a flat spec or Gd_n0 = 0)."""
    grid = make_grid(W, spec.dx, spec.length_before, spec.length_after)
    z = grid.z()
    values = np.zeros(grid.n)
    if spec.rough:
        ib, iw = grid.n_before, grid.n_before + grid.n_joint
        rough = np.r_[0:ib + 1, iw:grid.n]    # the joint's inner nodes stay 0
        n, _, a, phi = harmonics(spec)
        values[rough] = _harmonic_sum(z[rough], n, a, phi)
    left = _cut(z, values, grid, spec.length_before, spec.length_after, spec.taper)
    return RoadProfile(grid, left, left.copy(), spec.describe())
