"""Fake simulators for the coupling and execution tests (no FMU is built).

The fakes implement the `master.coupling.simulator.Simulator` protocol over dicts of named values and log
every call.  The fake system is linear: the vehicle's force on each beam is
F = F0 (1 + t) - k y_beam(t) (with y_beam extrapolated over a step by its velocity, as the vehicle
FMU does); the joint is first order, dy/dt = -F / c, integrated exactly for a force held over the
step.
"""
from __future__ import annotations

import numpy as np
import pytest

from master.coupling.contract import SignalBuffer

F0, K, C = 1000.0, 2e5, 5e3  # fake force scale [N], contact stiffness [N/m], joint damping [N s/m]


class Fake:
    """A simulator over named values; ``log`` receives (name, call, detail) of every call."""

    def __init__(self, name, log):
        self.name, self.log = name, log
        self.values = {}   # variable name -> float (inputs and outputs)
        self.t = 0.0
        self.failed = False
        self.states = {}

    def bind(self, layout):
        return SignalBuffer(layout)

    def get(self, sig):
        self.outputs()
        sig.values[:] = [self.values.get(n, 0.0) for n in sig.layout.names]
        self.log.append((self.name, "get", tuple(sig.layout.keys)))
        return sig.values

    def set(self, sig):
        self.values.update(zip(sig.layout.names, sig.values.tolist()))
        self.log.append((self.name, "set", tuple(sig.layout.keys), sig.values.copy()))

    def do_step(self, t, h):
        assert t == pytest.approx(self.t, abs=1e-15), (self.name, t, self.t)
        self.log.append((self.name, "do_step", t, h))
        self.advance(h)
        self.t = t + h

    def get_state(self):
        key = len(self.states)
        self.states[key] = (self.t, dict(self.values), self.state())
        self.log.append((self.name, "get_state"))
        return key

    def set_state(self, key):
        self.t, values, state = self.states[key]
        self.values = dict(values)
        self.restore(state)
        self.log.append((self.name, "set_state"))

    def free_state(self, key):
        del self.states[key]
        self.log.append((self.name, "free_state"))


def _names(prefix):
    return [f"{prefix}_{w}_{i}" for w in ("FL", "FR", "RL", "RR") for i in range(1, 6)]


class FakeVehicle(Fake):
    def __init__(self, log):
        super().__init__("vehicle", log)
        self.t_set = 0.0
        self.values.update({f"x_{w}": x for w, x in zip(("FL", "FR", "RL", "RR"), (5.93, 7.93, 6.0, 7.86))})

    def set(self, sig):
        super().set(sig)
        self.t_set = self.t

    def outputs(self):
        y = np.array([self.values.get(n, 0.0) for n in _names("y_beam")])
        v = np.array([self.values.get(n, 0.0) for n in _names("v_beam")])
        F = F0 * (1 + self.t) - K * (y + v * (self.t - self.t_set))
        self.values.update(zip(_names("F"), F.tolist()))

    def advance(self, h):
        pass

    def state(self):
        return self.t_set

    def restore(self, s):
        self.t_set = s


class FakeJoint(Fake):
    def __init__(self, log):
        super().__init__("mbej", log)
        self.y = np.zeros(20)
        self.ydot = np.zeros(20)

    def outputs(self):
        self.values.update(zip(_names("y_beam"), self.y.tolist()))
        self.values.update(zip(_names("v_beam"), self.ydot.tolist()))

    def advance(self, h):
        F = np.array([self.values.get(n, 0.0) for n in _names("F")])
        self.ydot = -F / C
        self.y = self.y + self.ydot * h

    def state(self):
        return self.y.copy(), self.ydot.copy()

    def restore(self, s):
        self.y, self.ydot = s[0].copy(), s[1].copy()


class DiesInAnotherProcess:
    """An engine: the monolithic one in the process that made it, ``os._exit(3)`` in any other
    (a reference run's worker that crashes, as an FMU's segfault would end it)."""

    label = "monolithic"

    def __init__(self):
        import os

        from master.engines.monolithic import Monolithic
        self.pid, self.inner = os.getpid(), Monolithic(step_far=0)

    @property
    def fingerprint(self):
        return {"engine": "dies-in-another-process"}

    def cost(self, sc):
        return self.inner.cost(sc)

    def run(self, sc, observers=()):
        import os
        if os.getpid() != self.pid:
            os._exit(3)
        return self.inner.run(sc, observers=observers)
