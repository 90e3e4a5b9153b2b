"""Coupling algorithms: each moves values between the two simulators and steps them over one
communication step [t, t + h].  The runner owns the time loop; the algorithms know the
simulators only through the `simulator.Simulator` protocol and the named signals of a
`Coupling` (``vehicle_out["F_beam"]``, ``joint_out["y"]`` ...).

Call order, for every algorithm:

* ``initialise(c)`` once, after both simulators are initialised: the wheel paths go from the
  vehicle to the joint (they are constant during a crossing);
* at each communication point t_n, ``c.observe()`` (the runner calls it, then records):
  1. get the joint's outputs at t_n (beam displacement/velocity under each wheel; the joint has
     no direct feedthrough, so they depend on its state only);
  2. set them as the vehicle's inputs and get the vehicle's outputs at t_n (its contact forces
     feed through from those inputs, so they are now consistent with the joint at t_n);
* then ``step(c, t, h)`` sets the joint's force input and steps both simulators; it returns the
  number of coupling iterations it used (1 for the non-iterative ones).
"""
from __future__ import annotations

import numpy as np

from master.coupling.contract import JOINT_IN, JOINT_OUT, JOINT_PATHS, VEHICLE_IN, VEHICLE_OUT, VEHICLE_PATHS

# Adams-Bashforth weights: the mean over [t_n, t_n + h] of the polynomial through the last
# 1, 2 or 3 force values (the joint integrates a held force exactly, so the mean is what counts)
EXTRAPOLATION_WEIGHTS = {0: (1.0,), 1: (1.5, -0.5), 2: (23 / 12, -16 / 12, 5 / 12)}


class Coupling:
    """The two simulators and the signals they exchange.

    Parameters
    ----------
    vehicle, joint : Simulator
    F_static : array (4,)
        Static tire loads [N] (the force scale of the iterative algorithm's norm).
    vehicle_out_keys, joint_out_keys : iterable of str, optional
        The output signals to exchange (default all of `contract.VEHICLE_OUT` / `JOINT_OUT`; a
        foreign FMU may lack the recorded ones).
    """

    def __init__(self, vehicle, joint, F_static, vehicle_out_keys=None, joint_out_keys=None):
        self.vehicle, self.joint = vehicle, joint
        self.vehicle_in = vehicle.bind(VEHICLE_IN)
        self.vehicle_out = vehicle.bind(VEHICLE_OUT.only(vehicle_out_keys or VEHICLE_OUT.keys))
        self.joint_in = joint.bind(JOINT_IN)
        self.joint_out = joint.bind(JOINT_OUT.only(joint_out_keys or JOINT_OUT.keys))
        self.F_static = np.asarray(F_static, float)
        # the joint's beam outputs lead its buffer in the vehicle's input order: one copy
        names_in, names_out = self.vehicle_in.layout.names, self.joint_out.layout.names
        self._beam_copy = len(names_in) if names_out[:len(names_in)] == names_in else None

    def connect_paths(self):
        """Give the joint the vehicle's wheel paths (x_<W>)."""
        src = self.vehicle.bind(VEHICLE_PATHS)
        dst = self.joint.bind(JOINT_PATHS)
        self.vehicle.get(src)
        dst["x"][...] = src["x_wheels"]
        self.joint.set(dst)

    def observe(self):
        """Outputs at the current communication point, consistent with each other (see above)."""
        self.joint.get(self.joint_out)
        if self._beam_copy is not None:
            self.vehicle_in.values[:] = self.joint_out.values[:self._beam_copy]
        else:
            self.vehicle_in["y_beam"][...] = self.joint_out["y"]
            self.vehicle_in["v_beam"][...] = self.joint_out["ydot"]
        self.vehicle.set(self.vehicle_in)
        self.vehicle.get(self.vehicle_out)

    def forces(self):
        """The vehicle's contact forces (4, 5) [N], a copy."""
        return self.vehicle_out["F_beam"].copy()

    def set_joint_forces(self, F):
        self.joint_in["F"][...] = F
        self.joint.set(self.joint_in)


class Algorithm:
    """Base class: `step` does the bookkeeping, subclasses implement `_step_impl`.

    ``not_converged`` counts the steps an iterative algorithm ended without meeting its tolerance."""

    name = "base"

    def __init__(self, extrapolation=0):
        self.extrapolation = int(extrapolation)
        self._F_hist = []  # last forces at communication points, newest first
        self.not_converged = 0

    def initialise(self, c: Coupling):
        """Once, after both simulators are initialised: connect the wheel paths."""
        c.connect_paths()

    def held_force(self, F_now):
        """Force to hold over the coming step: F_now extrapolated with the step's history."""
        hist = [F_now] + self._F_hist
        order = min(self.extrapolation, len(hist) - 1)
        w = EXTRAPOLATION_WEIGHTS[order]
        out = w[0] * hist[0]
        for k in range(1, len(w)):
            out = out + w[k] * hist[k]
        return out

    def step(self, c: Coupling, t, h, equal_steps=True):
        """One communication step from t to t + h; ``equal_steps`` is False when h differs from the
        previous step (the extrapolation weights assume equal steps, so its history restarts)."""
        F_now = c.forces()
        if not equal_steps:
            self._F_hist = []
        iterations = self._step_impl(c, t, h, F_now)
        self._F_hist.insert(0, F_now)
        del self._F_hist[max(self.extrapolation, 1):]
        return iterations

    def _step_impl(self, c, t, h, F_now):
        raise NotImplementedError


class Jacobi(Algorithm):
    """Both simulators step from the values exchanged at t_n: the vehicle from the joint's state at
    t_n (extrapolated inside the vehicle with the beam velocity), the joint under the vehicle's
    force at t_n (held, or extrapolated with ``extrapolation`` = 1, 2)."""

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
        c.vehicle.get(c.vehicle_out)
        c.set_joint_forces(0.5 * (F_now + c.vehicle_out["F_beam"]))
        c.joint.do_step(t, h)
        return 1


class Iterative(Algorithm):
    """Strong coupling by fixed-point iteration over the step.

    Save both states; step both; from the results form the step's exchanged values anew — for
    the vehicle the beam's secant velocity (y(t_n + h) - y(t_n)) / h, so that its linear
    extrapolation of the beam hits the joint's end-of-step displacement, and for the joint the
    mean (F(t_n) + F(t_n + h)) / 2 of the vehicle's forces; restore both states and re-step until
    the exchanged values change by less than the tolerance in a weighted RMS norm
    sqrt(mean((dx / (atol + rtol |x|))^2)) <= 1, the values normalised first by their nominal
    scales (forces by the static tire load, beam velocities by ``V_SCALE``).  The first
    iteration is the Jacobi step.  A step that reaches ``max_iter`` without converging is
    counted in ``not_converged`` (reported with the run's iterations).
    """

    name = "iterative"
    V_SCALE = 0.01  # nominal beam velocity [m/s]

    def __init__(self, extrapolation=0, rtol=1e-6, atol=1e-6, max_iter=10):
        super().__init__(extrapolation)
        self.rtol, self.atol, self.max_iter = float(rtol), float(atol), int(max_iter)

    def _step_impl(self, c, t, h, F_now):
        y_now = c.vehicle_in["y_beam"].copy()     # beam displacement at t_n (set by observe)
        v_bar = c.vehicle_in["v_beam"].copy()     # first guess: beam velocity at t_n
        F_bar = self.held_force(F_now)
        F_scale = c.F_static[:, None]
        s_v = c.vehicle.get_state()
        s_j = c.joint.get_state()
        try:
            for k in range(1, self.max_iter + 1):
                if k > 1:
                    c.vehicle.set_state(s_v)
                    c.joint.set_state(s_j)
                    c.vehicle_in["v_beam"][...] = v_bar
                    c.vehicle.set(c.vehicle_in)
                c.set_joint_forces(F_bar)
                c.vehicle.do_step(t, h)
                c.joint.do_step(t, h)
                c.joint.get(c.joint_out)
                c.vehicle.get(c.vehicle_out)
                y_new = c.joint_out["y"]
                F_new = c.vehicle_out["F_beam"]
                v_next = (y_new - y_now) / h
                F_next = 0.5 * (F_now + F_new)
                dv = (v_next - v_bar) / self.V_SCALE
                dF = (F_next - F_bar) / F_scale
                wv = self.atol + self.rtol * np.abs(v_next / self.V_SCALE)
                wF = self.atol + self.rtol * np.abs(F_next / F_scale)
                err = np.sqrt(np.mean(np.concatenate([((dv / wv) ** 2).ravel(), ((dF / wF) ** 2).ravel()])))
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
