"""Zhai's explicit two-step integration method (docs/model.md §5).

    X_{n+1} = X_n + V_n dt + (1/2 + psi) A_n dt^2 - psi A_{n-1} dt^2
    V_{n+1} = V_n + (1 + phi) A_n dt - phi A_{n-1} dt

with psi = phi = 0 on the first step and psi = phi = 1/2 afterwards (second order, no
numerical damping).  The acceleration A_{n+1} = M^-1 (R_{n+1} - C V_{n+1} - K X_{n+1}) is
computed by the caller from the new state, so a subsystem whose forces depend on its state
needs no iteration.

Steps of unequal length (`zhai_update_ratio`).  The psi and phi terms extrapolate the
acceleration linearly with the slope (A_n - A_{n-1}) / s, s = t_n - t_{n-1} the length of the
previous step.  A step of another length h keeps that slope when both are scaled by the step
ratio r = h / s:

    X_{n+1} = X_n + V_n h + (1/2 + psi r) A_n h^2 - psi r A_{n-1} h^2
    V_{n+1} = V_n + (1 + phi r) A_n h - phi r A_{n-1} h

r = 1 is the method above bit for bit.  Local errors stay O(h^3) for any r (V: the
extrapolated acceleration integrated exactly, error (h^2 s / 4) A''; X: the same (1/3) h^3 A'
term as the constant-step method), so any sequence of steps of at most dt is second order in
dt (``tests/test_zhai.py``).  Leaving psi, phi at 1/2 instead is first order.
"""
from __future__ import annotations

import numpy as np

PSI = 0.5  # Zhai parameter psi after the first step [-]
PHI = 0.5  # Zhai parameter phi after the first step [-]


def zhai_update(x, v, a, a_prev, dt, first):
    """One Zhai predictor step.

    Parameters
    ----------
    x, v, a : ndarray, shape (n,)
        Displacement [m or rad], velocity [per s] and acceleration [per s^2] at t_n.
    a_prev : ndarray, shape (n,)
        Acceleration at t_{n-1} (ignored on the first step).
    dt : float
        Time step [s].
    first : bool
        True on the very first step after (re)initialisation: psi = phi = 0.

    Returns
    -------
    x_new, v_new : ndarray, shape (n,)
        Displacement and velocity at t_{n+1}.
    """
    if first:
        return x + v * dt + 0.5 * a * dt * dt, v + a * dt
    x_new = x + v * dt + (0.5 + PSI) * a * dt * dt - PSI * a_prev * dt * dt
    v_new = v + (1.0 + PHI) * a * dt - PHI * a_prev * dt
    return x_new, v_new


def zhai_update_ratio(x, v, a, a_prev, h, r, first):
    """One Zhai step of length h after a step of length h / r (step ratio r = h / s, see above).

    Parameters as :func:`zhai_update`, with ``h`` the length of this step [s] and ``r`` its
    ratio to the previous step [-] (ignored on the first step).  ``r = 1`` gives
    :func:`zhai_update` bit for bit.
    """
    if first:
        return x + v * h + 0.5 * a * h * h, v + a * h
    psi = PSI * r
    phi = PHI * r
    x_new = x + v * h + (0.5 + psi) * a * h * h - psi * a_prev * h * h
    v_new = v + (1.0 + phi) * a * h - phi * a_prev * h
    return x_new, v_new


def integrate_linear_steps(M, C, K, force, x0, v0, steps):
    """Integrate M x'' + C x' + K x = force(t) with Zhai's method over steps of any lengths.

    Like :func:`integrate_linear`, with ``steps`` the sequence of step lengths [s]: each step
    uses the ratio to the one before (:func:`zhai_update_ratio`).  Returns t, X, V at the
    ``len(steps) + 1`` points.
    """
    M = np.atleast_2d(np.asarray(M, float))
    C = np.atleast_2d(np.asarray(C, float))
    K = np.atleast_2d(np.asarray(K, float))
    Minv = np.linalg.inv(M)
    n = M.shape[0]
    steps = np.asarray(steps, float)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    X = np.empty((len(steps) + 1, n))
    V = np.empty((len(steps) + 1, n))
    x = np.array(x0, float).reshape(n)
    v = np.array(v0, float).reshape(n)
    a = Minv @ (force(0.0) - C @ v - K @ x)
    a_prev = a
    X[0], V[0] = x, v
    for k, h in enumerate(steps):
        r = 1.0 if k == 0 else h / steps[k - 1]
        x, v = zhai_update_ratio(x, v, a, a_prev, h, r, k == 0)
        a_prev = a
        a = Minv @ (force(t[k + 1]) - C @ v - K @ x)
        X[k + 1], V[k + 1] = x, v
    return t, X, V


def integrate_linear(M, C, K, force, x0, v0, dt, n_steps):
    """Integrate M x'' + C x' + K x = force(t) with Zhai's method (reference use, dense).

    Parameters
    ----------
    M, C, K : ndarray, shape (n, n)
        Mass [kg], damping [N s/m] and stiffness [N/m] matrices.
    force : callable
        ``force(t) -> ndarray (n,)`` external force [N].
    x0, v0 : ndarray, shape (n,)
        Initial displacement [m] and velocity [m/s].
    dt : float
        Time step [s].
    n_steps : int
        Number of steps.

    Returns
    -------
    t : ndarray, shape (n_steps + 1,)
    X, V : ndarray, shape (n_steps + 1, n)
    """
    M = np.atleast_2d(np.asarray(M, float))
    C = np.atleast_2d(np.asarray(C, float))
    K = np.atleast_2d(np.asarray(K, float))
    Minv = np.linalg.inv(M)
    n = M.shape[0]
    X = np.empty((n_steps + 1, n))
    V = np.empty((n_steps + 1, n))
    x = np.array(x0, float).reshape(n)
    v = np.array(v0, float).reshape(n)
    a = Minv @ (force(0.0) - C @ v - K @ x)
    a_prev = a
    X[0], V[0] = x, v
    for k in range(n_steps):
        x, v = zhai_update(x, v, a, a_prev, dt, k == 0)
        a_prev = a
        a = Minv @ (force((k + 1) * dt) - C @ v - K @ x)
        X[k + 1], V[k + 1] = x, v
    return np.arange(n_steps + 1) * dt, X, V


def spectral_radius(M, C, K, dt):
    """Spectral radius of Zhai's discrete update (psi = phi = 1/2) for M x'' + C x' + K x = 0.

    The update acts on (x_n, v_n, a_{n-1}); a value above 1 means the step is unstable.
    This is how stability is judged for non-proportionally damped systems (docs/model.md §5).
    """
    M = np.atleast_2d(np.asarray(M, float))
    C = np.atleast_2d(np.asarray(C, float))
    K = np.atleast_2d(np.asarray(K, float))
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    Ak = -Minv @ K  # a_n = Ak x_n + Ac v_n
    Ac = -Minv @ C
    I = np.eye(n)
    Z = np.zeros((n, n))
    # state s_n = (x_n, v_n, a_{n-1});  a_n = Ak x_n + Ac v_n
    h = dt
    Xx = I + (0.5 + PSI) * h * h * Ak
    Xv = h * I + (0.5 + PSI) * h * h * Ac
    Xa = -PSI * h * h * I
    Vx = (1 + PHI) * h * Ak
    Vv = I + (1 + PHI) * h * Ac
    Va = -PHI * h * I
    T = np.block([[Xx, Xv, Xa], [Vx, Vv, Va], [Ak, Ac, Z]])
    return float(np.max(np.abs(np.linalg.eigvals(T))))
