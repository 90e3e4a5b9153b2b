"""Static reference deflections of the centre beams: the coupled static equilibrium of the parked
vehicle on the joint (issue 9; docs/model.md §6, "Static reference").

docs/model.md §6 takes y_s, the denominator of IM, from a crossing at 10 km/h, which is itself
dynamic (a tire over the gaps is excited even then).  This module gives the other reading: y_s,i is
the static downward deflection of CB i at the monitor point with an axle parked over CB i's axis
z_i = i B + (i - 1/2) BZ, front axle (front event) or rear axle (rear event).

Equations (all velocities zero, displacements from the static state on flat rigid ground):

    K X = R(X, y),        R_w = F_T,w(X, y) - F_Ts,w           vehicle (7 DOFs, docs/model.md §2)
    y = -G F_beam(X, y)                                         joint under the wheels (20 values)

F_T, F_beam are the contact law of ``vehicle_fmu.tire`` (belt root solved inside, at zero
velocities; bridging, patch length and height offsets as in the RunParams/SurfaceParams given),
y (4, 5) the displacement of CB i under wheel w (up +) and G the static flexibility of the modal
joint model that the dynamic runs use: G = L Phi Omega^-2 Phi^T L^T with the modes Phi, Omega of
``ModalStepper`` (the undamped modes below f_cut, computed by the same call) and L the Hermite
rows at the wheel paths; the monitor deflection is y_mon = -L_mon Phi Omega^-2 Phi^T L^T F_beam.  A
crossing slow enough therefore converges to these values; the full FE static solve (no modal
truncation, ``MBEJModel.static_solve`` under the same forces) is reported beside them
(``y_full``; they differ by the truncation, ~7e-4 relative at the default f_cut = 4 kHz).

Unknowns: X (7) and y (20); ``scipy.optimize.root`` (MINPACK hybrid method), scaled to mm and to
the static load.  ``joint_params=None`` parks the vehicle on a rigid joint (X alone).

Imports only the physics packages (vehicle_fmu, mbej_fmu, cosim_common) and numpy/scipy.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from cosim_common.parameters import ParameterError
from mbej_fmu.assembly import wi_to_rows
from mbej_fmu.basis import static_flexibility
from mbej_fmu.model import MBEJModel, modal_basis
from mbej_fmu.params import MBEJParams
from vehicle_fmu.model import Vehicle, wheel_paths
from vehicle_fmu.params import N_CB, RunParams, SurfaceParams, VehicleParams

from master.engines.joint_models import model_of

_MM = 1e-3  # unknowns are solved in mm [m]
_STEP_MAX = 5e-3  # longest Newton step in any unknown [m, rad]: half a static tread deflection (~11 mm)
_RESIDUAL_MAX = 1e-6  # largest residual of an equilibrium accepted (forces relative, displacements in m) [-]
_JOINTS = {}  # MBEJParams -> (MBEJModel, Omega^2 (m,), Phi (ndof, m))
_CACHE_MAX = 8


def joint_modes(joint_params: MBEJParams):
    """The joint model and its modes below f_cut, (MBEJModel, w2 (m,) [rad^2/s^2], Phi (ndof, m)).

    The basis ``ModalStepper`` uses (`mbej_fmu.model.modal_basis`, computed once per process and
    parameter set and shared with the dynamic runs)."""
    entry = _JOINTS.get(joint_params)
    if entry is None:
        if len(_JOINTS) >= _CACHE_MAX:
            _JOINTS.clear()
        model = model_of(joint_params)  # the monolithic engine's, where it has one
        basis = modal_basis(model, float(joint_params.f_cut))
        entry = _JOINTS[joint_params] = (model, basis["w2"], basis["phi"])
    return entry


def _rows_wi(model, x):
    """Hermite rows of the CB deflections at x (p,), ordered [w, i] (w-major), shape (5 p, ndof)."""
    x = np.atleast_1d(np.asarray(x, float))
    L = model.influence(x)
    order = np.arange(N_CB * len(x)).reshape(N_CB, len(x)).T.ravel()
    return L[order]


@dataclass(frozen=True)
class Flexibility:
    """Static flexibility of the joint at the wheel paths and the monitor point [m/N].

    ``G`` (20, 20): displacement (up +) of CB i under wheel w (row w*5 + i) per unit DOWNWARD force
    of wheel w' on CB i' (column w'*5 + i'), with a minus sign: y = -G F.  ``G_mon`` (5, 20): the same
    for CB i at the monitor point.  ``full_mon(F)``: the full FE static solve at the monitor."""

    G: np.ndarray
    G_mon: np.ndarray
    model: MBEJModel
    x_wheels: np.ndarray
    x_monitor: float

    def full_mon(self, F_beam):
        """Monitor deflection (5,) [m, up +] of the unreduced FE model under F_beam (4, 5) [N, down]:
        ``-(R_mon K^-1 L^T) F`` with the matrix made once per flexibility (`_full_mon_rows`), the
        static solve under these forces to round-off (a static reference asks at 10 positions)."""
        F = np.asarray(F_beam, float)
        if not np.isfinite(F).all():
            raise ValueError("array must not contain infs or NaNs")   # (as the solve's own check says it)
        return -(self._full_mon_rows @ wi_to_rows(F))

    @cached_property
    def _full_mon_rows(self):
        """(5, 20): the full FE model's monitor deflection per unit upward force on each CB under each
        wheel, columns CB-major (`mbej_fmu.assembly.wi_to_rows`)."""
        return static_flexibility(self.model, [self.x_monitor], self.x_wheels)  # (one position: rows_wi's order)

    def full_wheels(self, F_beam):
        """Deflection under the wheels (4, 5) [m, up +] of the unreduced FE model under F_beam."""
        u = self.model.static_solve(np.asarray(F_beam, float), self.x_wheels)
        return (_rows_wi(self.model, self.x_wheels) @ u).reshape(4, N_CB)


_FLEX = {}  # (MBEJParams, wheel paths, monitor) -> Flexibility: the same for every parked position of a crossing


def flexibility(joint_params: MBEJParams, x_wheels, x_monitor):
    """The modal static flexibility (Phi Omega^-2 Phi^T) of the joint at the wheels and the monitor
    (read-only arrays, kept per process: a static reference parks the vehicle at 10 and more positions
    with the same joint and paths, and the products over the modes were a third of its time)."""
    key = (joint_params, tuple(float(x) for x in np.atleast_1d(x_wheels)), float(x_monitor))
    flex = _FLEX.get(key)
    if flex is None:
        model, w2, phi = joint_modes(joint_params)
        Lw = _rows_wi(model, x_wheels) @ phi
        Lm = _rows_wi(model, [x_monitor]) @ phi
        Lw_s = Lw / w2
        flex = Flexibility(G=Lw_s @ Lw.T, G_mon=(Lm / w2) @ Lw.T, model=model,
                           x_wheels=np.asarray(x_wheels, float).copy(), x_monitor=float(x_monitor))
        for a in (flex.G, flex.G_mon, flex.x_wheels):
            a.setflags(write=False)
        if len(_FLEX) >= _CACHE_MAX:
            _FLEX.pop(next(iter(_FLEX)))
        _FLEX[key] = flex
    return flex


def monitor_flexibility(sc):
    """``G_mon`` of `flexibility` for the scenario ``sc``'s joint at its wheel paths and monitor point:
    the static deflection of each CB at the monitor under a unit force on each wheel's CB
    ((5, 20) [m/N]), what the evaluation's per-beam loads need (`master.evaluation.impact.beam_loads`),
    handed on with the crossing; None if the joint model cannot be had (it fails)."""
    try:
        return flexibility(sc.joint, sc.x_wheels, sc.monitor).G_mon
    except (ArithmeticError, ValueError):
        return None


@dataclass(frozen=True)
class ParkedState:
    """Coupled static state of the parked vehicle.

    X (7,) vehicle DOFs [m, rad] from the flat-ground static state; y_beam (4, 5) CB i under wheel
    w [m, up +]; F_tire (4,), F_beam (4, 5) contact forces [N]; f_b (4,) belt displacement [m];
    y_monitor (5,) modal-model deflection at the monitor [m, up +] and y_monitor_full (5,) that
    of the full FE model under the same forces (None on a rigid joint); residual: the largest
    equation residual, forces relative to the largest static tire load and beam displacements in
    metres; z_front [m]; nfev: contact evaluations of the solve (one tire each in Newton's
    Jacobian, the whole vehicle in the hybr fallback)."""

    z_front: float
    X: np.ndarray
    y_beam: np.ndarray
    F_tire: np.ndarray
    F_beam: np.ndarray
    f_b: np.ndarray
    F_static: np.ndarray
    y_monitor: np.ndarray | None
    y_monitor_full: np.ndarray | None
    residual: float
    nfev: int


def _check_surface(sp: SurfaceParams, jp: MBEJParams):
    for name in ("B", "BZ", "HZ"):
        if getattr(sp, name) != getattr(jp, name):
            raise ParameterError(name, getattr(sp, name), f"equal to the joint's {name} = {getattr(jp, name)!r} m")


def parked_state(vp: VehicleParams, sp: SurfaceParams, rp: RunParams, joint_params: MBEJParams | None,
                 z_front, x_monitor=None, guess=None, tol=1e-14, max_iter=30):
    """Static equilibrium of the vehicle parked with its front axle at z_front [m] on the joint
    (``joint_params``; None: rigid joint).  ``x_monitor`` defaults to the left-rear path rp.x_LR;
    ``guess`` is an optional ParkedState to start from.  Returns a `ParkedState`.

    Newton's method on (X, y under the wheels whose patch reaches the joint), the Jacobian by
    forward differences wheel by wheel (each tire's contact depends on its own wheel and beams
    only), until the update is below ``tol`` [m]; if it does not converge in ``max_iter``
    iterations, ``scipy.optimize.root`` (hybr) takes over from the last iterate, and from the start
    if an iterate went so far off that the Jacobian is singular or the update not finite (seen at a
    30 mm gap with CB1 proud, the supported patch and no bridging, from the previous axle
    position's state)."""
    veh = _vehicle(vp, sp, rp)
    x_monitor = rp.x_LR if x_monitor is None else float(x_monitor)
    flex = None
    if joint_params is not None:
        _check_surface(sp, joint_params)
        flex = flexibility(joint_params, wheel_paths(vp, rp.x_LR), x_monitor)
    K = veh.K
    F_s = veh.F_static
    r0 = vp.r0
    z_front = float(z_front)
    z = [z_front, z_front, z_front - veh.wheelbase, z_front - veh.wheelbase]
    on = [] if flex is None else [w for w in range(4) if -r0 < z[w] < sp.W + r0]  # wheels on the joint
    n_y = N_CB * len(on)
    G = None
    if on:
        rows = np.concatenate([np.arange(N_CB) + N_CB * w for w in on])
        G = flex.G[np.ix_(rows, rows)]
    fb = [t.f_b_static for t in veh.tires]

    def unpack(u):
        X = u[:7]
        y = np.zeros((4, N_CB))
        for k, w in enumerate(on):
            y[w] = u[7 + N_CB * k:7 + N_CB * (k + 1)]
        return X, y

    def contacts(X, y):
        F = np.empty(4)
        Fb = np.zeros((4, N_CB))
        for w in range(4):
            F[w], Fb[w], fb[w], _ = veh.tire_contact(w, z[w], X[3 + w], 0.0, y[w], None, fb[w])
        return F, Fb

    def residual(u):
        X, y = unpack(u)
        F, Fb = contacts(X, y)
        R = np.zeros(7)
        R[3:] = F - F_s
        r = K @ X - R
        if on:
            r = np.concatenate([r, u[7:] + G @ Fb[on].ravel()])
        return r, F, Fb

    def jacobian(u, F, Fb, h=1e-8):
        X, y = unpack(u)
        J = np.zeros((7 + n_y, 7 + n_y))
        J[:7, :7] = K
        for w in range(4):
            k = on.index(w) if w in on else None
            cols = [3 + w] + ([] if k is None else list(range(7 + N_CB * k, 7 + N_CB * (k + 1))))
            for c in cols:
                yw, yb = X[3 + w], y[w].copy()
                if c == 3 + w:
                    yw = yw + h
                else:
                    yb[c - 7 - N_CB * k] += h
                F1, Fb1, _, _ = veh.tire_contact(w, z[w], yw, 0.0, yb, None, fb[w])
                J[3 + w, c] -= (F1 - F[w]) / h
                if on:
                    dFb = (Fb1 - Fb[w]) / h
                    if k is not None:
                        J[7:, c] += G[:, N_CB * k:N_CB * (k + 1)] @ dFb
        if on:
            J[7:, 7:] += np.eye(n_y)
        return J

    u = np.zeros(7 + n_y)
    if guess is not None:
        u[:7] = guess.X
        for k, w in enumerate(on):
            u[7 + N_CB * k:7 + N_CB * (k + 1)] = guess.y_beam[w]
    nfev = 0
    converged = False
    u_start = u.copy()
    for _ in range(max_iter):
        r, F, Fb = residual(u)
        try:
            du = np.linalg.solve(jacobian(u, F, Fb), -r)
        except np.linalg.LinAlgError:  # an iterate thrown far off (a tire lifted or sunk): the fallback, afresh
            du = None
        nfev += 1 + (7 + n_y)
        if du is None or not np.isfinite(du).all():
            u = u_start
            break
        big = np.abs(du).max()
        if big > _STEP_MAX:  # a step longer than the tread's deflection leaves the contact's basin: shortened
            du = du * (_STEP_MAX / big)
        u = u + du
        if np.abs(du).max() < tol:
            converged = True
            break
    if not converged:
        from scipy.optimize import root  # the fallback only: the import alone is 0.6 s
        scale = np.concatenate([np.full(7, float(F_s.max())), np.full(n_y, _MM)])
        sol = root(lambda v: residual(v * _MM)[0] / scale, u / _MM, method="hybr", options={"xtol": 1e-13})
        u = sol.x * _MM
        nfev += int(sol.nfev)
    r, F, Fb = residual(u)
    X, y = unpack(u)
    if flex is not None:
        y = -(flex.G @ Fb.ravel()).reshape(4, N_CB)  # also under the wheels off the joint
    res = float(max(np.abs(r[:7]).max() / F_s.max(), np.abs(r[7:]).max() if n_y else 0.0))
    if not res <= _RESIDUAL_MAX:  # neither method found it: say so, rather than return a state that is none
        raise ArithmeticError(f"no static equilibrium found with the front axle at z = {z_front:.4g} m (largest "
                              f"residual {res:.3g} after {nfev} contact evaluations)")
    y_mon = y_full = None
    if flex is not None:
        y_mon = -flex.G_mon @ Fb.ravel()
        y_full = flex.full_mon(Fb)
    return ParkedState(z_front, X.copy(), y, F, Fb, np.array(fb), F_s.copy(), y_mon, y_full, res, nfev)


_VEHICLES = {}


def _vehicle(vp, sp, rp):
    """A Vehicle for the contact law of these parameters (cached: the tire calibration is the cost)."""
    key = (vp, sp, replace(rp, v=0.0, z_start=0.0))
    veh = _VEHICLES.get(key)
    if veh is None:
        if len(_VEHICLES) >= _CACHE_MAX:
            _VEHICLES.clear()
        veh = _VEHICLES[key] = Vehicle(*key)
    return veh


@dataclass(frozen=True)
class StaticReference:
    """Static reference deflections of the five centre beams at the monitor point [m, DOWN +].

    front[i], rear[i]: CB i with the front (rear) axle at z_front[i] (z_rear[i]) (over CB i's axis,
    or at the peak of the static influence line), modal joint model (the one the dynamic runs
    use); front_full, rear_full: the same forces on the full FE model; truncation: the largest
    relative difference between the two; states: the ten ParkedStates (front events CB 1..5, then
    rear events)."""

    front: np.ndarray
    rear: np.ndarray
    front_full: np.ndarray
    rear_full: np.ndarray
    truncation: float
    z_front: np.ndarray
    z_rear: np.ndarray
    states: tuple

    def as_dict(self):
        """{"front": [...], "rear": [...]} like ``static_beam_deflection`` of master.evaluation.impact.history_impact_factors."""
        return {"front": [float(v) for v in self.front], "rear": [float(v) for v in self.rear]}


def static_reference(vp: VehicleParams, sp: SurfaceParams, rp: RunParams, joint_params: MBEJParams,
                     x_monitor=None, at="axis", n_scan=15, xatol=1e-5):
    """y_s,i of each centre beam i at the monitor point with the front axle, and with the rear axle,
    parked over CB i's axis (coupled static equilibrium, see the module docstring).

    ``x_monitor`` defaults to the left-rear wheel path rp.x_LR (docs/model.md §6).  ``at="axis"``
    (default) parks the axle over the axis z_i = i B + (i - 1/2) BZ; ``at="peak"`` takes the largest
    static deflection of CB i over axle positions within one pitch B + BZ of the axis (the peak
    of the static influence line, which is what the peak of a crossing slow enough tends to; a
    scan of ``n_scan`` positions, then a bounded Brent search to ``xatol`` [m]).  Returns a
    `StaticReference` (arrays of 5 each, m, downward +)."""
    if at not in ("axis", "peak"):
        raise ParameterError("at", at, "'axis' or 'peak'")
    z_axes = sp.z_axes()
    wheelbase = vp.l1 + vp.l2
    pitch = sp.B + sp.BZ
    res = {"front": [], "rear": [], "front_full": [], "rear_full": [], "z": [], "states": []}
    guess = None
    for event, shift in (("front", 0.0), ("rear", wheelbase)):
        for i in range(N_CB):
            z_i = z_axes[i] + shift
            st = parked_state(vp, sp, rp, joint_params, z_i, x_monitor, guess=guess)
            if at == "peak":
                cache = {}

                def down(z, g=st):
                    if z not in cache:
                        cache[z] = parked_state(vp, sp, rp, joint_params, z, x_monitor, guess=g)
                    return -cache[z].y_monitor[i]

                from scipy.optimize import minimize_scalar

                zs = np.linspace(z_i - pitch, z_i + pitch, n_scan)
                k = int(np.argmax([down(z) for z in zs]))
                lo, hi = zs[max(k - 1, 0)], zs[min(k + 1, n_scan - 1)]
                minimize_scalar(lambda z: -down(z, cache[zs[k]]), bounds=(lo, hi), method="bounded",
                                      options={"xatol": xatol})
                best = max(cache, key=lambda z: -cache[z].y_monitor[i])
                st = cache[best]
            guess = st
            res[event].append(-st.y_monitor[i])
            res[event + "_full"].append(-st.y_monitor_full[i])
            res["z"].append(st.z_front - shift)
            res["states"].append(st)
    front, rear = np.array(res["front"]), np.array(res["rear"])
    front_full, rear_full = np.array(res["front_full"]), np.array(res["rear_full"])
    modal = np.concatenate([front, rear])
    full = np.concatenate([front_full, rear_full])
    z = np.array(res["z"])
    return StaticReference(front, rear, front_full, rear_full, float(np.max(np.abs(modal / full - 1.0))),
                           z[:N_CB], z[N_CB:], tuple(res["states"]))
