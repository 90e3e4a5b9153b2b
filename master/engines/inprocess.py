"""The physics in this process behind the `simulator.Simulator` protocol: the monolithic engine's
two simulators.

`VehicleSimulator` wraps a `vehicle_fmu.model.Vehicle`, `JointSimulator` a
`mbej_fmu.model.ModalStepper`; they exchange the same signals as the FMUs (`master.coupling.contract`:
``y_beam``/``v_beam`` in and ``F_beam``, ``F_tire`` ... out of the vehicle; ``F`` and ``x`` in and
``y``, ``ydot``, ``y_mon``, ``sigma`` out of the joint), so the monolithic run goes through the
same time loop and coupling algorithm as the co-simulation (`master.coupling.execution`): the plain Jacobi
exchange at every internal step with the force extrapolated to the step's mean (docs/model.md §5).
A step of any length is taken as the FMUs take it: n steps of dt and a shorter last one.

A numerical failure of the physics (ArithmeticError, ValueError) raises
`simulator.SimulatorError` naming the time; the simulator is failed from then on.  The C time loop
(`master.engines.pair_loop`) steps the compiled physics of these simulators itself between
observation points, and goes through them for the wheel paths, the far steps and its failures'
messages (`fail`).
"""
from __future__ import annotations

from master.coupling.contract import SignalBuffer
from master.coupling.simulator import SimulatorError

_STEP_TOL = 1e-9  # relative tolerance of "h is n dt" (as the FMU slaves' split) [-]


def split_step(h, dt):
    """(n, last) of a step h > 0 [s]: n steps of dt, then one of ``last`` (0 <= last < dt)."""
    n = round(h / dt)
    if n >= 1 and abs(n * dt - h) <= _STEP_TOL * h:
        return n, 0.0
    n = int(h // dt)
    last = h - n * dt
    if last >= dt:
        n, last = n + 1, h - (n + 1) * dt
    return n, max(last, 0.0)


class _Physics:
    """What both in-process simulators share: no FMU, nothing missing, failure bookkeeping."""

    name = "physics"

    def __init__(self):
        self.failed = False
        self.missing = []
        self.missing_parameters = []
        self.messages = []

    physics = None  # the wrapped physics object (its ``t`` is the time in messages)
    READING = "its outputs"  # what a failed get was doing (messages)

    def bind(self, layout):
        sig = SignalBuffer(layout)
        sig._fill = [(sig[key], self.OUTPUTS[key]) for key in layout.keys if key in self.OUTPUTS]
        return sig

    def _before_get(self):
        """What must happen before the outputs are read (the vehicle's contact evaluation)."""

    def get(self, sig):
        obj = self.physics
        try:
            self._before_get()
            for view, value in sig._fill:
                view[...] = value(obj)
        except (ArithmeticError, ValueError) as exc:
            self.fail(self.READING, obj.t, exc)
        return sig.values

    def fail(self, what, t, exc):
        """Mark the simulator failed and raise `SimulatorError` for ``exc`` met while doing ``what`` at
        time t [s] (the message of every numerical failure of a monolithic run)."""
        self.failed = True
        raise SimulatorError(f"the monolithic run failed at t = {t!r} s ({self.name}, {what}): {exc}") from None

    def free_state(self, state):
        pass

    def free(self):
        pass


class VehicleSimulator(_Physics):
    """A `vehicle_fmu.model.Vehicle` as a simulator (inputs y_beam, v_beam; direct feedthrough:
    the outputs read after `set` are the contact at the same instant)."""

    name = "vehicle"
    OUTPUTS = {
        "F_beam": lambda v: v.F_beam, "F_tire": lambda v: v.F_tire, "y_w": lambda v: v.X[3:7],
        "acc_w": lambda v: v.acc_w, "a_patch": lambda v: v.a_patch, "z_front": lambda v: v.z_front,
        "z_rear": lambda v: v.z_rear, "x_wheels": lambda v: v.x_wheels, "F_static": lambda v: v.F_static,
    }

    READING = "evaluating the contact"

    def __init__(self, vehicle):
        super().__init__()
        self.vehicle = self.physics = vehicle

    def _before_get(self):
        self.vehicle.evaluate()

    def set(self, sig):
        if "y_beam" in sig:
            self.vehicle.set_beam(sig["y_beam"], sig["v_beam"])

    def do_step(self, t, h):
        v = self.vehicle
        try:
            if h == v.rp.dt:
                v.advance_span(1)
            else:
                v.advance_span(*split_step(h, v.rp.dt))
        except (ArithmeticError, ValueError) as exc:
            self.fail(f"the step of {h!r} s", t, exc)

    def get_state(self):
        return self.vehicle.get_state()

    def set_state(self, state):
        self.vehicle.set_state(state)


class JointSimulator(_Physics):
    """A `mbej_fmu.model.ModalStepper` as a simulator (inputs F, the wheel forces held over a
    step, and x, the wheel paths; no direct feedthrough)."""

    name = "mbej"
    OUTPUTS = {"y": lambda s: s.y, "ydot": lambda s: s.ydot, "y_mon": lambda s: s.y_monitor}

    def __init__(self, stepper):
        super().__init__()
        self.stepper = self.physics = stepper
        self._F = None

    def bind(self, layout):
        sig = super().bind(layout)
        if "sigma" in sig:
            n_xb = self.stepper.model.p.n_xb
            sig._fill.append((sig["sigma"][:n_xb], lambda s: s.weld_stresses()))
        return sig

    def set(self, sig):
        if "F" in sig:
            self._F = sig["F"]  # the buffer's view: the algorithm writes the held force into it
        if "x" in sig:
            x = sig["x"]
            if (x != self.stepper.x_wheels).any():
                self.stepper.set_wheel_paths(x.copy())

    def do_step(self, t, h):
        s = self.stepper
        try:
            if h == s.dt:
                s.step(self._F)
            else:
                n, last = split_step(h, s.dt)
                if last:
                    s.step_h(self._F, n * s.dt + last)
                else:
                    s.step_n(self._F, n)
        except (ArithmeticError, ValueError) as exc:
            self.fail(f"the step of {h!r} s", t, exc)

    def get_state(self):
        return self.stepper.get_state()

    def set_state(self, state):
        self.stepper.set_state(state)
