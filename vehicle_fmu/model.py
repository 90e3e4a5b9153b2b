"""The 7-DOF two-axle vehicle on flexible-roller tires, integrated with Zhai's method.

DOFs (docs/model.md §2), in this order: body bounce y_C [m], pitch theta_C [rad, nose up +],
roll phi_C [rad, left side up +], wheel displacements y_w of FL, FR, RL, RR [m].  All are
measured from static equilibrium on flat rigid ground; y is up positive.

The suspension is linear, so  M X'' + C X' + K X = R(X, X', t)  with constant M, C, K and the
tire contact forces in R: R_w = F_T,w - F_Ts,w for the four wheels.

The joint surface (docs/model.md §1, §3): approach deck at 0, centre-beam tops at dh_i + y_Zi,
exit deck at exit_step, the gaps between them carrying nothing or, with bridging > 0, a virtual
surface through their edges whose load goes to the two neighbouring supports by the lever rule
(`vehicle_fmu.tread`); `Vehicle.surface` lists what one tire sees, `Vehicle.tire_contact` evaluates
one tire alone.

The vehicle reads the joint through its *beam inputs*: the displacement and velocity of each
centre beam under each wheel, set with `set_beam`.  Within a communication step the beam
displacement is extrapolated linearly, y(t) = y_set + v_set (t - t_set), so one internal step
after `set_beam` uses exactly the values that were set (the monolithic case).

Evaluation is explicit: `evaluate` computes the contact (forces, patch, belt, accelerations)
at the current time from the state and the beam inputs, if anything changed since the last
evaluation; the contact attributes (`F_beam`, `F_tire`, `a_patch`, `f_b`, `acc_w`) only read
the result of the last evaluation and refuse to answer while it is out of date, so reading
them never changes anything.  `advance` evaluates before each step itself.  The belt root of
each evaluation starts from the root of the previous one (a warm start: the root is
independent of it to ~1e-14 relative), so the sequence of evaluate calls is part of the
computation, and readers are not.

Composition: a `Vehicle` holds its state in one array (`vehicle_fmu.state.VehicleState`, layout
`vehicle_fmu.layout`) and a backend that does the work on it, picked when it is made
(`vehicle_fmu.kernel.select`): `vehicle_fmu.compiled.CompiledBackend` (the C model, the native
FMU's code) or `vehicle_fmu.python_backend.PythonBackend` (the reference).  Both implement the
setup, the contact and the steps; this class does the bookkeeping and is the public face.
"""
from __future__ import annotations

import math

import numpy as np

from cosim_common import clock
from cosim_common.parameters import require

from . import kernel as _kernel
from .assembly import static_tire_loads, vehicle_matrices, wheel_paths  # noqa: F401  (the public API)
from .compiled import CompiledBackend
from .layout import N_DOF, NRAMP_MAX  # noqa: F401
from .params import N_CB, RoadParams, RunParams, SurfaceParams, VehicleParams, parameter_vector
from .python_backend import PythonBackend
from .road_params import check_road_fits, road_profile
from .state import VehicleState

# both imported here, not when first needed: in an FMU the package's folder may be gone by then (fmpy
# deletes an instance's unpacked copy; a later instance of the same build shares these modules)
BACKENDS = {"c": CompiledBackend, "python": PythonBackend}


class _View:
    """A named view of the vehicle's state array: reading gives the view (updated in place by the
    next step), assigning copies the values into it."""

    def __init__(self, doc):
        self.__doc__ = doc

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, veh, owner=None):
        if veh is None:
            return self
        return getattr(veh.state, self.name)

    def __set__(self, veh, value):
        getattr(veh.state, self.name)[...] = value


class Vehicle:
    """The vehicle driving at constant speed over the joint surface.

    Parameters
    ----------
    vp, sp, rp : VehicleParams, SurfaceParams, RunParams
        Vehicle, joint-surface and run parameters (validated here).
    impl : {"auto", "c", "python"} or None
        Which implementation does the work (`vehicle_fmu.kernel.select`; default the module switch
        or ``$MBEJ_VEHICLE_KERNEL``, else "auto": the C model if it loads, else Python).

    Attributes (valid after `reset`, `set_beam` and `advance`)
    ----------
    impl : str
        "c" or "python".
    t : float
        Time since reset, ``n_steps * dt`` plus the steps of other lengths (`advance_span`) [s].
    F_beam : ndarray, shape (4, 5)
        Contact force of wheel w on centre beam i [N, >= 0, pressing down].
    F_tire : ndarray, shape (4,)
        Total contact force of each tire [N] (beams and decks).
    F_static : ndarray, shape (4,)
        Static tire loads [N].
    z_front, z_rear : float
        Axle positions along the driving direction [m].
    x_wheels : ndarray, shape (4,)
        Lateral wheel paths [m].
    y_C, theta_C, phi_C : float
        Body bounce [m], pitch [rad], roll [rad].
    y_w, v_w, acc_w : ndarray, shape (4,)
        Wheel displacement [m], velocity [m/s], acceleration [m/s^2].
    a_patch, f_b : ndarray, shape (4,)
        Contact-patch half-length [m] and belt displacement [m].
    X, V, A, A_prev : ndarray, shape (7,)
        DOF displacements, velocities, accelerations of the last evaluation and of the step before
        (views into the state; assigning copies into them).
    M, C, K, T, Minv : ndarray
        The matrices (7, 7), strokes (4, 7) and 1 / diag(M) (7,).
    tires : list of FlexibleRollerTire
        The calibrated tires (the C model's constants on the compiled implementation).
    state : VehicleState
        The array and its named views.
    """

    def __init__(self, vp: VehicleParams, sp: SurfaceParams, rp: RunParams, impl=None, road: RoadParams | None = None):
        self.vp, self.sp, self.rp = vp, sp, rp
        self.road_params = RoadParams() if road is None else road
        check_road_fits(vp, sp, rp, self.road_params)
        self.impl = _kernel.select(impl)
        self.state = VehicleState()
        self.state.params[:] = parameter_vector(vp, sp, rp, self.road_params)
        self._backend = BACKENDS[self.impl](self.state, vp, sp, rp)
        self.tires = self._backend.tires
        self.wheelbase = vp.l1 + vp.l2  # [m]
        self.F_static = self.state.F_static
        self.x_wheels = self.state.x_wheels
        self.Minv = self.state.Minv
        self.C, self.K, self.T = self.state.C, self.state.K, self.state.T
        self.M = np.diag(self.state.M_diag)
        self.road = None  # (x0, dx, left, right) as set_road was given it, or None
        prof = road_profile(self.road_params, sp.W)   # (road.c makes the same bits in the native FMU)
        if prof is not None:
            self.set_road(prof.x0, prof.dx, prof.left, prof.right)
        self.reset()

    X = _View("DOF displacements (7,) [m, rad] (a view updated in place)")
    V = _View("DOF velocities (7,) (a view updated in place)")
    A = _View("DOF accelerations (7,) of the last evaluation (a view)")
    A_prev = _View("accelerations of the step before (7,) (a view)")

    # ------------------------------------------------------------------ the road
    def set_road(self, x0, dx=None, left=None, right=None):
        """The road profile under the decks (issue 28), or ``set_road(None)``: flat decks (the default).

        The elevation [m, up +] on the grid z_j = x0 + j dx (j = 0 .. n-1) [m] of each wheel track:
        ``left`` for FL and RL, ``right`` for FR and RR (n values each), linear between grid points,
        0 outside the grid and over the joint (0 <= z <= W; the centre-beam tops do not change).  It
        adds to the decks' offsets (the exit deck's ``exit_step``); the decks stay rigid and at rest.
        A parameter, not state: `get_state` / `set_state` leave it alone, a pickled copy carries it.
        `reset` evaluates the contact on it (static equilibrium is that of flat ground).  Refused:
        non-finite values, dx <= 0, fewer than 2 points, tracks of different lengths, and a dx so
        fine that a patch would hold more than `vehicle_fmu.layout.NRAMP_MAX` pieces
        (dx >= 2 r0 / (NRAMP_MAX - 4))."""
        if x0 is None:
            self._backend.set_road(None)
            self.road = None
        else:
            x0 = require(_finite(x0), "x0", x0, "a finite number", "m", kind="argument")
            dx = require(_finite(dx) and dx > 0.0, "dx", dx, "> 0", "m", kind="argument")
            dx_min = 2.0 * self.vp.r0 / (NRAMP_MAX - 4)
            require(dx >= dx_min, "dx", dx, f">= 2 r0 / {NRAMP_MAX - 4} = {dx_min!r} (at most {NRAMP_MAX} road "
                    "pieces under a tire)", "m", kind="argument")
            tracks = []
            for name, v in (("left", left), ("right", right)):
                a = np.asarray(v, dtype=float)
                require(a.ndim == 1 and a.size >= 2, f"len({name})", a.size if a.ndim == 1 else a.shape,
                        ">= 2 (a 1-D array of grid values)", kind="argument")
                bad = np.flatnonzero(~np.isfinite(a))
                if bad.size:
                    k = int(bad[0])
                    require(False, f"{name}[{k}]", float(a[k]), "a finite number", "m", kind="argument")
                tracks.append(a.copy())
            require(tracks[1].size == tracks[0].size, "len(right)", tracks[1].size,
                    f"len(left) = {tracks[0].size}", kind="argument")
            self._backend.set_road((float(x0), float(dx), int(tracks[0].size),
                                    tuple(t.tolist() for t in tracks)))
            self.road = (float(x0), float(dx), tracks[0], tracks[1])
        self.state.stale = True
        return self

    # ------------------------------------------------------------------ state
    def reset(self):
        """Static equilibrium on flat rigid ground at t = 0, beam inputs zero."""
        self._backend.reset()

    def get_state(self):
        """The whole internal state as a dict of copies (restored bit-identically by set_state; a state
        of either implementation restores into the other)."""
        return {"state": self.state.get()}

    def set_state(self, s):
        """Restore a state returned by `get_state`."""
        self.state.put(s["state"])

    @property
    def n_steps(self):
        """Internal steps of dt since reset."""
        return self.state.n_steps

    @n_steps.setter
    def n_steps(self, value):
        self.state.n_steps = value

    # ------------------------------------------------------------------ kinematics
    @property
    def t(self):
        s = self.state
        return s.n_steps * self.rp.dt + clock.total(s.t_part)

    def axle_positions(self, t=None):
        """Front and rear axle positions z [m] at time t (default: now)."""
        t = self.t if t is None else t
        zf = self.rp.z_start + self.rp.v * t
        return zf, zf - self.wheelbase

    @property
    def z_front(self):
        return self.axle_positions()[0]

    @property
    def z_rear(self):
        return self.axle_positions()[1]

    @property
    def y_C(self):
        return self.state.X.item(0)

    @property
    def theta_C(self):
        return self.state.X.item(1)

    @property
    def phi_C(self):
        return self.state.X.item(2)

    @property
    def y_w(self):
        return self.state.X[3:7].copy()

    @property
    def v_w(self):
        return self.state.V[3:7].copy()

    # ------------------------------------------------------------------ the last evaluation
    def _evaluated(self, name):
        if self.state.stale:
            raise RuntimeError(f"Vehicle.{name} is out of date: call evaluate() after set_beam/advance")

    @property
    def acc_w(self):
        """Wheel accelerations (4,) [m/s^2] of the last evaluation."""
        self._evaluated("acc_w")
        return self.state.A[3:7].copy()

    @property
    def F_beam(self):
        """Contact force (4, 5) of each wheel on each centre beam [N] of the last evaluation (a copy)."""
        self._evaluated("F_beam")
        return self.state.F_beam.copy()

    @property
    def F_tire(self):
        """Total contact force (4,) of each tire [N] of the last evaluation (a copy)."""
        self._evaluated("F_tire")
        return self.state.F_tire.copy()

    @property
    def a_patch(self):
        """Contact-patch half-length (4,) [m] of the last evaluation (a copy)."""
        self._evaluated("a_patch")
        return self.state.a_patch.copy()

    @property
    def f_b(self):
        """Belt displacement (4,) [m] of the last evaluation (a copy)."""
        self._evaluated("f_b")
        return self.state.fb.copy()

    # ------------------------------------------------------------------ dynamics
    def _contact(self, t):
        """Contact forces at time t from the current X, V and the (extrapolated) beam inputs."""
        self._backend.contact(t)

    def evaluate(self):
        """Evaluate the contact (forces, belt, accelerations) at the current time if the state or
        the beam inputs changed since the last evaluation; returns self.

        A step followed by `set_beam` costs one evaluation: `advance` leaves the vehicle out of
        date and the evaluation happens when asked for (or at the next step)."""
        self._backend.evaluate()
        return self

    def set_beam(self, y, v):
        """Set the beam displacement y and velocity v under each wheel, shape (4, 5) [m, m/s, up +],
        at the current time; the contact forces and accelerations follow from them."""
        s = self.state
        s.beam_y[...] = np.asarray(y, float).reshape(4, N_CB)
        s.beam_v[...] = np.asarray(v, float).reshape(4, N_CB)
        s.t_set = self.t
        s.stale = True

    def advance(self, n=1):
        """Advance by n internal Zhai steps of dt (beam inputs extrapolated linearly)."""
        self._backend.advance(n)
        return self

    def advance_span(self, n, last=0.0):
        """Advance by n internal steps of dt, then by one step of length ``last`` (0 <= last <= dt).

        The time span of a communication step that is not a multiple of dt.  Steps whose length
        differs from the one before use Zhai's method with the step ratio r = h / h_prev
        (`cosim_common.zhai.zhai_update_ratio`, second order for any sequence of steps): the
        shorter last step, and the first full step after it; the other full steps are
        `advance` (bit-identical to r = 1).  After a step shorter than dt, call this method
        (not `advance`) for the next steps, so that the first of them uses its ratio.
        """
        n = int(n)
        last = float(last)
        require(n >= 0, "n", n, ">= 0", kind="argument")
        require(0.0 <= last <= self.rp.dt, "last", last, f"in [0, dt = {self.rp.dt!r}]", "s", kind="argument")
        self._backend.advance_span(n, last)
        return self

    # ------------------------------------------------------------------ one tire
    def surface(self, zk, by, bv, tau=0.0):
        """The joint surface under a tire at zk [m] in its patch coordinates, as the tire reads it.

        ``by``, ``bv`` (5,): centre-beam displacement [m] and velocity [m/s] under the tire, the
        elevation being ``by + bv tau + dh``.  Returns ``(segs, tags, gaps, gtags)``: the supporting
        segments (lo, hi, w, wdot, tag) clipped to |xi| <= r0 and their beam index (-1 for a deck);
        the gaps (lo, hi, za, zb, wa, va, wb, vb) reaching into the patch and the beam indices of
        the supports before and after each (both None unless bridging > 0 or patch_supported)."""
        return self._backend.surface(zk, by, bv, tau)

    def surface_of(self, w, zk, by, bv, tau=0.0, y_w=None):
        """The surface under tire w (0..3 = FL, FR, RL, RR) at zk, on its road track (`set_road`):
        `surface`'s ``(segs, tags, gaps, gtags)`` and ``ramps``, the sloped road pieces
        (lo, hi, wa, g) on the decks (elevation wa + g (xi - lo) on [lo, hi]).  A deck part on which
        the profile is level is one flat segment in ``segs`` (so without a road, or with a level one,
        ``ramps`` is empty and the rest is `surface`); otherwise its pieces are in ``ramps``: all those
        within |xi| <= r0, or with the wheel displacement ``y_w`` [m] given (as the contact does) only
        those the tread can reach (within the chord at depth y_Ts - y_w + the part's highest point)."""
        return self._backend.surface_of(w, zk, by, bv, tau, y_w)

    def tire_contact(self, w, z, y_w, ydot_w=0.0, beam_y=None, beam_v=None, f_b_guess=None):
        """Contact of tire w (0..3 = FL, FR, RL, RR) alone, as a function of its arguments (the
        vehicle's state is neither read nor changed): wheel at position z [m] with displacement
        y_w [m] and velocity ydot_w [m/s] (up +), centre beams under it at beam_y (5,) [m] moving
        with beam_v (5,) [m/s] (default 0).  Returns (F [N], F_beam (5,) [N], f_b [m], a [m])."""
        by = [0.0] * N_CB if beam_y is None else [float(v) for v in beam_y]
        bv = [0.0] * N_CB if beam_v is None else [float(v) for v in beam_v]
        fb0 = self.tires[w].f_b_static if f_b_guess is None else float(f_b_guess)
        row = np.zeros(N_CB)
        F, fb, a = self._backend.tire(w, float(z), float(y_w), float(ydot_w), by, bv, 0.0, fb0, row)
        return F, row, fb, a

    # ------------------------------------------------------------------ copies
    def __getstate__(self):
        """Pickle and deepcopy: the parameters, the implementation and the state (the backend is rebuilt)."""
        return {"params": (self.vp, self.sp, self.rp), "impl": self.impl, "state": self.get_state(),
                "road": self.road, "road_params": self.road_params}

    def __setstate__(self, d):
        self.__init__(*d["params"], impl=d["impl"], road=d.get("road_params"))
        road = d.get("road")
        if road is not None:
            self.set_road(*road)
        self.set_state(d["state"])


def _finite(x):
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False
