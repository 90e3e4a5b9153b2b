"""Coupling algorithms: each moves values between the two simulators and steps them over one
communication step [t, t + h].  The runner owns the time loop.

Call order, for every algorithm, at each communication point t_n (done by `Coupling.observe`
before `step` is called):

1. get the joint's outputs at t_n (beam displacement/velocity under each wheel; the joint has
   no direct feedthrough, so they depend on its state only);
2. set them as the vehicle's inputs and get the vehicle's outputs at t_n (its contact forces
   feed through from those inputs, so they are now consistent with the joint at t_n);
3. record.

Then `step(coupling, t, h)` sets the joint's force input and steps both FMUs; it returns the
number of coupling iterations it used (1 for the non-iterative ones).
"""
from __future__ import annotations

import numpy as np

from vehicle_fmu.params import N_CB

N_F = 4 * N_CB  # exchanged contact forces [-]

# Adams-Bashforth weights: the mean over [t_n, t_n + h] of the polynomial through the last
# 1, 2 or 3 force values (the joint integrates a held force exactly, so the mean is what counts)
EXTRAPOLATION_WEIGHTS = {0: (1.0,), 1: (1.5, -0.5), 2: (23 / 12, -16 / 12, 5 / 12)}


class Algorithm:
    """Base class: `step` does the bookkeeping, subclasses implement `_step_impl`."""

    name = "base"

    def __init__(self, extrapolation=0):
        self.extrapolation = int(extrapolation)
        self._F_hist = []  # last forces at communication points, newest first

    def held_force(self, F_now):
        """Force to hold over the coming step: F_now extrapolated with the step's history."""
        hist = [F_now] + self._F_hist
        order = min(self.extrapolation, len(hist) - 1)
        w = EXTRAPOLATION_WEIGHTS[order]
        out = w[0] * hist[0]
        for k in range(1, len(w)):
            out = out + w[k] * hist[k]
        return out

    def step(self, c, t, h, equal_steps=True):
        """One communication step from t to t + h; ``equal_steps`` is False when h differs from the
        previous step (the extrapolation weights assume equal steps, so its history restarts)."""
        F_now = c.vehicle_out.values[:N_F].copy()
        if not equal_steps:
            self._F_hist = []
        iterations = self._step_impl(c, t, h, F_now)
        self._F_hist.insert(0, F_now)
        del self._F_hist[max(self.extrapolation, 1):]
        return iterations

    def _step_impl(self, c, t, h, F_now):
        raise NotImplementedError


class Jacobi(Algorithm):
    """Both FMUs step from the values exchanged at t_n: the vehicle from the joint's state at t_n
    (extrapolated inside the vehicle with the beam velocity), the joint under the vehicle's force
    at t_n (held, or extrapolated with ``extrapolation`` = 1, 2)."""

    name = "jacobi"

    def _step_impl(self, c, t, h, F_now):
        c.set_joint_forces(self.held_force(F_now))
        c.vehicle.do_step(t, h)
        c.joint.do_step(t, h)
        return 1


class GaussSeidel(Algorithm):
    """The vehicle steps first; the joint then takes its fresh forces: it holds the mean of the
    vehicle's force at t_n and at t_n + h (the latter computed by the vehicle with the beam
    extrapolated over the step)."""

    name = "gauss-seidel"

    def _step_impl(self, c, t, h, F_now):
        c.vehicle.do_step(t, h)
        F_new = c.vehicle.get(c.vehicle_out)[:N_F]
        c.set_joint_forces(0.5 * (F_now + F_new))
        c.joint.do_step(t, h)
        return 1


class Iterative(Algorithm):
    """Strong coupling by fixed-point iteration over the step.

    Save both FMU states; step both; from the results form the step's exchanged values anew —
    for the vehicle the beam's secant velocity (y(t_n + h) - y(t_n)) / h, so that its linear
    extrapolation of the beam hits the joint's end-of-step displacement, and for the joint the
    mean (F(t_n) + F(t_n + h)) / 2 of the vehicle's forces; restore both states and re-step until
    the exchanged values change by less than the tolerance in a weighted RMS norm
    sqrt(mean((dx / (atol + rtol |x|))^2)) <= 1, the values normalised first by their nominal
    scales (forces by the static tire load, beam velocities by ``V_SCALE``).  The first
    iteration is the Jacobi step.
    """

    name = "iterative"
    V_SCALE = 0.01  # nominal beam velocity [m/s]

    def __init__(self, extrapolation=0, rtol=1e-6, atol=1e-6, max_iter=10):
        super().__init__(extrapolation)
        self.rtol, self.atol, self.max_iter = float(rtol), float(atol), int(max_iter)
        self.not_converged = 0  # steps that ended at max_iter

    def _step_impl(self, c, t, h, F_now):
        n2 = 2 * N_F
        y_now = c.vehicle_in.values[:N_F].copy()      # beam displacement at t_n (set by observe)
        v_bar = c.vehicle_in.values[N_F:n2].copy()    # first guess: beam velocity at t_n
        F_bar = self.held_force(F_now)
        F_scale = np.repeat(c.F_static, N_CB)
        s_v = c.vehicle.get_state()
        s_j = c.joint.get_state()
        try:
            for k in range(1, self.max_iter + 1):
                if k > 1:
                    c.vehicle.set_state(s_v)
                    c.joint.set_state(s_j)
                    c.vehicle_in.values[N_F:n2] = v_bar
                    c.vehicle.set(c.vehicle_in)
                c.set_joint_forces(F_bar)
                c.vehicle.do_step(t, h)
                c.joint.do_step(t, h)
                y_new = c.joint.get(c.joint_out)[:N_F]
                F_new = c.vehicle.get(c.vehicle_out)[:N_F]
                v_next = (y_new - y_now) / h
                F_next = 0.5 * (F_now + F_new)
                dv = (v_next - v_bar) / self.V_SCALE
                dF = (F_next - F_bar) / F_scale
                wv = self.atol + self.rtol * np.abs(v_next / self.V_SCALE)
                wF = self.atol + self.rtol * np.abs(F_next / F_scale)
                err = np.sqrt(np.mean(np.concatenate([(dv / wv) ** 2, (dF / wF) ** 2])))
                if err <= 1.0:
                    return k
                v_bar, F_bar = v_next, F_next
            self.not_converged += 1
            return self.max_iter
        finally:
            if not c.vehicle.failed:
                c.vehicle.free_state(s_v)
            if not c.joint.failed:
                c.joint.free_state(s_j)


ALGORITHMS = {"jacobi": Jacobi, "gauss-seidel": GaussSeidel, "iterative": Iterative}
