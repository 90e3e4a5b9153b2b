"""The exact modal stepper of the joint (plain numpy; the compiled kernel: ``compiled.py``).

:class:`ModalStepper` advances the reduced modal model of an `assembly.MBEJModel` exactly over
each step under wheel forces held over it, and reads the outputs (under the wheels, at the monitor,
at the welds) from its state.  Its basis comes from `basis.modal_basis`.  Equations and
verification: ``mbej_fmu/README.md``.
"""
from __future__ import annotations

import numpy as np

from cosim_common import clock
from cosim_common.parameters import positive, require

from . import basis as _basis
from .assembly import MBEJModel
from .params import N_CB
from .welds import weld_stress


class ModalStepper:
    """Reduced modal model of an :class:`MBEJModel`, advanced exactly over each step.

    The basis holds the undamped modes Phi (mass-normalised) with frequency <= f_cut.  In
    modal coordinates ``q'' + Phi^T C Phi q' + Omega^2 q = Phi^T f`` (the full reduced
    damping matrix: bearing dashpots make it non-proportional).  With ``z = [q; q']`` and
    ``A = [[0, I], [-Omega^2, -C_r]]`` a force held constant over the step (zero-order hold)
    gives exactly ``z_{n+1} = Phi_d z_n + Gamma f_n``, ``Phi_d = expm(A dt)``.  No stability
    limit, no numerical damping.

    Two equivalent realisations (``method``):

    * ``"diag"`` (default): A is diagonalised once, ``A = V diag(lam) V^-1``; the state is
      ``eta = V^-1 z`` (complex; one of each conjugate pair is kept), so a step is an
      element-wise product plus one small input mat-vec.  Used when ``cond(V)`` is moderate
      (it is ~1e2..1e3 here); otherwise ``"auto"`` falls back to ``"dense"``.
    * ``"dense"``: ``Phi_d = expm(A dt)`` and ``Gamma`` from the augmented ``expm`` (real).

    Outputs depend on the state only (no direct feedthrough from the force): ``y`` is the
    displacement at the end of the step just taken.  ``static_correction=True`` adds the
    residual static flexibility of the truncated modes times the force held over that step
    (off by default; it makes the output depend on that step's input).  The weld outputs
    (:meth:`weld_moments`, :meth:`weld_stresses`) always add it, and the fixed-end moments of
    wheels inside the elements next to a bearing (docs/model.md §8).

    Parameters
    ----------
    model : MBEJModel
    dt : float
        Step [s].
    x_wheels : array_like, shape (4,)
        Lateral paths of the wheels FL, FR, RL, RR [m].
    x_monitor : float
        Lateral monitor position [m].
    f_cut : float, optional
        Modal cut-off [Hz]; default ``model.p.f_cut``.  ``np.inf`` keeps every mode.
    method : {"auto", "diag", "dense"}
    static_correction : bool

    This is the numpy reference; `compiled.CompiledModalStepper` runs the same on the compiled
    kernel.  `mbej_fmu.model.modal_stepper` picks one of the two, as `vehicle_fmu.model.Vehicle`
    picks its backend: by `kernel.select`.
    """

    N_WHEELS = 4  # wheels FL, FR, RL, RR [-]
    COND_MAX = _basis.COND_MAX  # largest cond(V) accepted by method="auto" for the diagonal form [-]
    # Modal coordinates below TINY are set to 0 every FLUSH_EVERY steps: a free decay (a joint
    # left at rest by the vehicle, or before it) runs them down into subnormal numbers, which make
    # every product with them ~100 times slower on x86 (measured: the 10 km/h reference's joint
    # outputs 2.4x slower once 16 of 305 coordinates were subnormal).  1e-200 is nothing beside any
    # displacement, velocity or moment this model computes (the pinned run summaries of
    # tests/test_golden.py stay bit-identical with the flush).
    TINY = 1e-200
    FLUSH_EVERY = 64
    impl = "python"  # what runs the steps and outputs: "python" (numpy) here, "c" in compiled.py
    # output blocks (first row, rows, shape) of _Cout: y, ydot (wheel-major [w, i]), y_monitor
    _BLOCKS = ((0, N_WHEELS * N_CB, (N_WHEELS, N_CB)), (N_WHEELS * N_CB, N_WHEELS * N_CB, (N_WHEELS, N_CB)),
               (2 * N_WHEELS * N_CB, N_CB, (N_CB,)))

    def __init__(self, model: MBEJModel, dt, x_wheels, x_monitor, f_cut=None,
                 method="auto", static_correction=False):
        positive("dt", dt, "s")
        self.model = model
        self.dt = float(dt)
        self.f_cut = float(model.p.f_cut if f_cut is None else f_cut)
        require(self.f_cut > 0, "f_cut", self.f_cut, "> 0", "Hz")
        basis = _basis.modal_basis(model, self.f_cut, method)
        w2, phi = basis["w2"], basis["phi"]
        self.n_modes = m = len(w2)
        self.frequencies = np.sqrt(w2) / (2 * np.pi)  # modal frequencies of the basis [Hz]
        self._phi = phi
        self._w2 = w2
        self._A = basis["A"]
        self.method = basis["method"]
        self.cond_V = basis["cond_V"]
        if self.method == "diag":
            self._lam = basis["lam"]
            self._Vz = basis["Vz"]                  # (2m, m')  z = Re(_Vz @ eta)
            self._Vinv_f = basis["Vinv_f"]          # (m', m)   eta-load of a modal force
            self._Vinv_q = basis["Vinv_q"]          # (m', m)   eta of a modal displacement
            self._adv = np.exp(self._lam * self.dt)  # per-step advance factors
            self._gain = np.expm1(self._lam * self.dt) / self._lam
            dtype = complex
            nstate = len(self._lam)
        else:
            self._Phi, self._Gam_modal = self._dense_transition(self.dt)
            dtype = float
            nstate = 2 * m
        self._dtype = dtype
        self._z = np.zeros(nstate, dtype)
        self._tmp = np.zeros(nstate, dtype)
        self._n = 0
        self._t_part = clock.ZERO  # sum of the steps not of length dt (step_h) [s]
        self._f_last = np.zeros(self.N_WHEELS * N_CB)
        self._invalidate()
        self._cache_n = {}
        # weld quantities (docs/model.md §8): rows of the moment and of the bearing elongation
        # of every (XB j, CB i), XB-major, on the full DOFs and on the modal coordinates
        self._weld_full = basis["weld_full"]
        self._weld_modal = basis["weld_modal"]                      # (2 n_xb N_CB, m)
        self.static_correction = bool(static_correction)
        self._x_monitor = float(x_monitor)
        self.set_wheel_paths(x_wheels)

    # ------------------------------------------------------------------ set-up helpers
    def _dense_transition(self, h):
        """Real (Phi_d, Gamma_modal) for step h: Gamma_modal maps a modal force (m,) to z."""
        m = self.n_modes
        aug = np.zeros((3 * m, 3 * m))
        aug[:2 * m, :2 * m] = self._A
        aug[m:2 * m, 2 * m:] = np.eye(m)
        import scipy.linalg as sla  # here: its import is 0.16 s, and a run's master needs no stepper
        E = sla.expm(aug * h)
        return E[:2 * m, :2 * m], E[:2 * m, 2 * m:]

    def _rows_wi(self, x):
        """Influence rows of the model at x (p,) re-ordered to [w, i] flattened (w-major)."""
        x = np.atleast_1d(np.asarray(x, float))
        L = self.model.influence(x)
        order = np.arange(N_CB * len(x)).reshape(N_CB, len(x)).T.ravel()
        return L[order]

    def set_wheel_paths(self, x_wheels):
        """Set the wheel paths (4,) [m]: rebuild the load and output matrices; keep the state."""
        x_wheels = np.asarray(x_wheels, float).reshape(self.N_WHEELS)
        self.x_wheels = x_wheels.copy()
        Lw = self._rows_wi(x_wheels) @ self._phi                   # (20, m): q -> y [w, i]
        Lm = self._rows_wi([self._x_monitor]) @ self._phi          # (5, m)
        m = self.n_modes
        if self.method == "diag":
            self._G = np.ascontiguousarray(self._gain[:, None] * (self._Vinv_f @ (-Lw.T)))
            Vq, Vv = self._Vz[:m], self._Vz[m:]
            self._Cout = np.vstack([Lw @ Vq, Lw @ Vv, Lm @ Vq])     # (45, m') complex
        else:
            self._G = np.ascontiguousarray(self._Gam_modal @ (-Lw.T))
            Z = np.zeros_like(Lw)
            self._Cout = np.vstack([np.hstack([Lw, Z]), np.hstack([Z, Lw]),
                                    np.hstack([Lm, np.zeros_like(Lm)])])
        # residual static flexibility of the truncated modes (25, 20) [m/N]: rows wheels then
        # monitor, columns wheel forces; used only with static_correction=True
        Lw_full = self._rows_wi(x_wheels)
        Lo_full = np.vstack([Lw_full, self._rows_wi([self._x_monitor])])
        import scipy.linalg as sla
        if self.model._chol is None:
            self.model._chol = sla.cho_factor(self.model.K)
        Kinv_Lt = sla.cho_solve(self.model._chol, Lw_full.T)
        self._D = -(Lo_full @ Kinv_Lt - (np.vstack([Lw, Lm]) / self._w2) @ Lw.T)
        self._set_weld_rows(Lw, Kinv_Lt)
        self._cache_n = {}
        self._cache_h = {}
        self._invalidate()

    def _set_weld_rows(self, Lw, Kinv_Lt):
        """Output rows of the weld moments and bearing forces (docs/model.md §8).

        ``_Cweld`` (2 n_w, state) maps the state to [M; F_H]; ``_Dweld`` (2 n_w, 20) maps the
        force held over the last step to the static share of the truncated modes (always on for
        these outputs: the modal moment misses 5-30 % of a static moment at f_cut = 4 kHz) and,
        for the moments, to the fixed-end moments of wheels inside an element next to a bearing.
        """
        p = self.model.p
        R = self._weld_modal
        nw = R.shape[0] // 2
        m = self.n_modes
        if self.method == "diag":
            Vq, Vv = self._Vz[:m], self._Vz[m:]
            self._Cweld = np.vstack([R[:nw] @ Vq, -p.k1 * (R[nw:] @ Vq) - p.c1 * (R[nw:] @ Vv)])
        else:
            Z = np.zeros((nw, m))
            self._Cweld = np.vstack([np.hstack([R[:nw], Z]), np.hstack([-p.k1 * R[nw:], -p.c1 * R[nw:]])])
        res = -(self._weld_full @ Kinv_Lt - (R / self._w2) @ Lw.T)   # residual static flexibility
        self._Dweld = np.vstack([res[:nw] + self.model.weld_moment_load_matrix(self.x_wheels),
                                 -p.k1 * res[nw:]])

    def set_monitor(self, x_monitor):
        """Set the lateral monitor position [m]; keep the state."""
        self._x_monitor = float(x_monitor)
        self.set_wheel_paths(self.x_wheels)

    # ------------------------------------------------------------------ time stepping
    def reset(self):
        """Zero state (static equilibrium of the self-weight), t = 0."""
        self._z[:] = 0
        self._f_last[:] = 0
        self._n = 0
        self._t_part = clock.ZERO
        self._invalidate()

    def set_static(self, F):
        """Put the joint at rest in static equilibrium under DOWNWARD wheel forces F (4, N_CB) [N]
        (a parked vehicle): the fixed point of ``step(F)``; the time is kept.

        The modal state is the static one of the basis (``q = Omega^-2 Phi^T f``, ``q' = 0``), so
        ``y`` is the full static deflection less the truncated modes' share unless
        ``static_correction`` is on; the weld outputs always include that share (exact).
        """
        f = np.asarray(F, float).reshape(-1)
        q = (self._G_modal_force_map() @ f) / self._w2
        if self.method == "diag":
            self._z[:] = self._Vinv_q @ q
        else:
            self._z[:] = np.concatenate([q, np.zeros_like(q)])
        self._f_last[:] = f
        self._invalidate()

    def step(self, F):
        """Advance by dt under DOWNWARD wheel forces F (4, N_CB) [N] held over the step."""
        f = np.asarray(F, float).reshape(-1)
        z = self._z
        if self.method == "diag":
            z *= self._adv
        else:
            np.dot(self._Phi, z, out=self._tmp)
            z, self._tmp = self._tmp, z
            self._z = z
        z += self._G @ f
        self._f_last[:] = f
        self._n += 1
        if not self._n % self.FLUSH_EVERY:
            self._flush_tiny()
        self._invalidate()

    def _flush_tiny(self):
        """Set modal coordinates below `TINY` to zero (before they become subnormal)."""
        v = self._z.view(np.float64)
        v[np.abs(v) < self.TINY] = 0.0

    def step_n(self, F, n):
        """Advance by n steps (n dt) under constant DOWNWARD wheel forces F (4, N_CB) [N].

        Exact for the held force, so equal to n calls of :meth:`step` up to round-off.  The
        n-step transition is computed once per n and cached (cleared by set_wheel_paths).
        """
        n = int(n)
        require(n >= 0, "n", n, ">= 0")
        if n == 0:
            return
        if n == 1:
            return self.step(F)
        if n not in self._cache_n:
            self._cache_n[n] = self._transition(n * self.dt)
        self._advance(F, *self._cache_n[n])
        self._n += n

    H_CACHE = 8  # step lengths step_h keeps the transition of (the dense method's is costly) [-]

    def step_h(self, F, h):
        """Advance by a step of any length h > 0 [s] under DOWNWARD wheel forces F (4, N_CB) [N]
        held over it: exact like :meth:`step_n` (``exp(lam h)`` and its input gain), for a
        communication step that is not a multiple of dt.  ``h == dt`` is :meth:`step`.

        The transitions of the last ``H_CACHE`` lengths are kept (cleared by set_wheel_paths):
        a host stepping with a constant odd step computes its transition once.  In the diagonal
        form a new length costs ~m' complex exponentials and an (m', 20) product; in the dense
        form an ``expm`` of the augmented (3m, 3m) matrix (about as long as the model's build).
        """
        h = float(h)
        positive("h", h, "s")
        if h == self.dt:
            return self.step(F)
        tr = self._cache_h.get(h)
        if tr is None:
            if len(self._cache_h) >= self.H_CACHE:
                self._cache_h.pop(next(iter(self._cache_h)))
            tr = self._cache_h[h] = self._transition(h)
        self._advance(F, *tr)
        self._t_part = clock.add(self._t_part, h)

    def _transition(self, h):
        """The exact transition over a step of length h [s] under a held force: (advance, input
        gain), the gain contiguous for the per-step product."""
        if self.method == "diag":
            adv = np.exp(self._lam * h)
            G = (np.expm1(self._lam * h) / self._lam)[:, None] * (self._G / self._gain[:, None])
        else:
            adv, Gm = self._dense_transition(h)
            G = Gm @ (self._G_modal_force_map())
        return adv, np.ascontiguousarray(G)

    def _advance(self, F, adv, G):
        """z <- adv z + G f for DOWNWARD wheel forces F (step_n, step_h; the clock is the caller's)."""
        f = np.asarray(F, float).reshape(-1)
        if self.method == "diag":
            self._z *= adv
            self._z += G @ f
        else:
            self._z = adv @ self._z + G @ f
            self._tmp = np.empty_like(self._z)
        self._flush_tiny()
        self._f_last[:] = f
        self._invalidate()

    def _G_modal_force_map(self):
        """Modal force per unit wheel force (m, 20) (dense method)."""
        return -(self._rows_wi(self.x_wheels) @ self._phi).T

    # ------------------------------------------------------------------ outputs
    def _invalidate(self):
        """The state changed: outputs are computed again when asked for."""
        self._out = self._wout = None

    def _outputs(self):
        if self._out is None:
            out = self._Cout @ self._z
            self._out = out.real if self.method == "diag" else out
        return self._out

    def _block(self, k):
        """Output block k of `_BLOCKS` (y, ydot, y_monitor) in its shape: here all three from one product."""
        first, count, shape = self._BLOCKS[k]
        return self._outputs()[first:first + count].reshape(shape)

    @property
    def t(self):
        """Time since reset [s] = step count * dt, plus the steps of other lengths (step_h)."""
        return self._n * self.dt + clock.total(self._t_part)

    @property
    def n_steps(self):
        """Steps taken since reset [-]."""
        return self._n

    @property
    def y(self):
        """Displacement (4, N_CB) of CB i under wheel w [m, up +] at the current time."""
        y = self._block(0)
        if self.static_correction:
            y = y + (self._D[:4 * N_CB] @ self._f_last).reshape(self.N_WHEELS, N_CB)
        return y

    @property
    def ydot(self):
        """Velocity (4, N_CB) of CB i under wheel w [m/s, up +]."""
        return self._block(1)

    @property
    def y_monitor(self):
        """Displacement (N_CB,) of each CB at the monitor position [m, up +]."""
        y = self._block(2)
        if self.static_correction:
            y = y + self._D[4 * N_CB:] @ self._f_last
        return y

    def _weld(self):
        if self._wout is None:
            out = self._Cweld @ self._z
            self._wout = (out.real if self.method == "diag" else out) + self._Dweld @ self._f_last
        return self._wout

    def _weld_block(self, k):
        """Weld block k: 0 the moments, 1 the bearing forces (XB-major); here both from one product."""
        nw = self._Cweld.shape[0] // 2
        return self._weld()[k * nw:(k + 1) * nw]

    def weld_moments(self):
        """Bending moments (n_xb, N_CB) [N m, sagging +] of CB i over XB j at the current time.

        From precomputed rows on the modal state plus the static share of the truncated modes
        and the fixed-end moments of wheels inside the elements next to a bearing, both for the
        force held over the last step (docs/model.md §8): exact in a static state.
        """
        return self._weld_block(0).reshape(-1, N_CB)

    def weld_bearing_forces(self):
        """Sliding-bearing forces F_H (n_xb, N_CB) [N, > 0 in compression] as the weld stresses use
        them: :meth:`bearing_forces` plus the static share of the truncated modes."""
        return self._weld_block(1).reshape(-1, N_CB)

    def weld_stresses(self):
        """Nominal stresses (n_xb, N_CB) [Pa, tension +] at the CB/XB welds (CB bottom fibre):
        :func:`weld_stress` of :meth:`weld_moments` and (only if ``A_weld > 0``) :meth:`weld_bearing_forces`."""
        p = self.model.p
        return weld_stress(p, self.weld_moments(), self.weld_bearing_forces() if p.A_weld > 0 else None)

    def modal_state(self):
        """Real modal coordinates q (m,) and velocities qdot (m,) of the current state."""
        z = (self._Vz @ self._z).real if self.method == "diag" else self._z
        return z[:self.n_modes].copy(), z[self.n_modes:].copy()

    def displacement(self):
        """Reconstructed full displacement and velocity (ndof,) each [m, rad; per s]."""
        q, qd = self.modal_state()
        return self._phi @ q, self._phi @ qd

    def bearing_forces(self):
        """Bearing forces (F_H (n_xb, N_CB), F_0 (n_xb, 2)) [N] of the current state (see MBEJModel)."""
        return self.model.bearing_forces(*self.displacement())

    # ------------------------------------------------------------------ state save/restore
    def get_state(self):
        """Whole internal state as a dict of copied arrays and ints."""
        return {"z": self._z.copy(), "n": int(self._n), "f_last": self._f_last.copy(),
                "x_wheels": self.x_wheels.copy(), "x_monitor": float(self._x_monitor),
                "t_part": self._t_part}

    def set_state(self, state):
        """Restore a state from :meth:`get_state`; continuation is bit-identical."""
        if not np.array_equal(state["x_wheels"], self.x_wheels) or state["x_monitor"] != self._x_monitor:
            self._x_monitor = float(state["x_monitor"])
            self.set_wheel_paths(state["x_wheels"])
        z = np.asarray(state["z"])
        if z.shape != self._z.shape:
            raise ValueError(f"state vector has shape {z.shape}, expected {self._z.shape}")
        self._z[:] = z   # in place: the compiled kernel holds the address of the state
        self._n = int(state["n"])
        self._t_part = tuple(float(v) for v in state.get("t_part", clock.ZERO))
        self._f_last[:] = state["f_last"]
        self._invalidate()
