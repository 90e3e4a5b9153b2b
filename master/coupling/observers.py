"""The observers an `execution.Execution` is given: recording, progress, the stop request.

Each is told every communication point (``observe(n, t, c)``, `execution.Observer`); none is a
global the loop reads.

* `Recording` keeps the rows of a run's `history.History`: the exchanged outputs of both
  simulators, the axle positions (the scenario's kinematics stand in for a vehicle without them),
  the weld stresses when asked for and the joint has them.
* `ProgressReport` tells a progress sink (`master.process.progress`) the simulated time now and then.
* `StopOnRequest` ends the run after the current point once its request is set (Ctrl-C through
  `master.process.interrupt`, or a caller).

A loop that runs many points at a time (the monolithic engine's C loop, `master.engines.pair_loop`)
tells its observers the points of each chunk at once, ``observe_points(t)`` (t: the chunk's times
[s], in order; True: end the run after the chunk's last point); `ProgressReport` and `StopOnRequest`
have it, and that loop runs only where every observer has it.
"""
from __future__ import annotations

from master.coupling.contract import JOINT_SIGMA
from master.coupling.history import Recorder


class Recording:
    """Records a row at every point into a `history.Recorder`.

    Parameters
    ----------
    n_rows : int
        Most rows the run can record (its points without far steps); the recorder grows to them.
    F_static : array (4,)
        The static tire loads [N] the history carries.
    kinematics : callable
        ``kinematics(t) -> (z_front, z_rear)`` [m]: the axle positions of a vehicle that does not
        output them.
    n_xb : int or None
        Record the weld stresses ``sigma`` (n_xb, 5) of the joint at every point (None: not).
    """

    def __init__(self, n_rows, F_static, kinematics, n_xb=None):
        self.kinematics, self.n_xb = kinematics, n_xb
        self.recorder = Recorder(n_rows, F_static, None if n_xb is None else (n_xb, JOINT_SIGMA["sigma"].shape[1]))
        self._sigma = None
        self._positions = False

    def started(self, execution):
        c = execution.coupling
        self._sigma = None if self.n_xb is None else c.joint.bind(JOINT_SIGMA)
        self._positions = "z_front" not in c.vehicle_out

    def observe(self, n, t, c):
        stress = None
        if self._sigma is not None:
            c.joint.get(self._sigma)
            stress = self._sigma["sigma"][:self.n_xb]
        if self._positions:
            zf, zr = self.kinematics(t)
            self.recorder.record(t, c.vehicle_out, c.joint_out, {"z_front": zf, "z_rear": zr}, sigma=stress)
        else:
            self.recorder.record(t, c.vehicle_out, c.joint_out, sigma=stress)

    def finished(self, outcome):
        pass

    def observe_rows(self, t, vehicle_rows, joint_rows, sigma=None):
        """A chunk of points at once (a loop that runs many per call, `master.engines.fmi_loop`): their
        times t (k,), (the vehicle's output buffer, its rows (k, size)), the same of the joint, and the weld
        stresses (k, n_xb, 5) when recorded; the rows `observe` would have recorded (a vehicle with
        the axle positions)."""
        self.recorder.record_rows(t, vehicle_rows, joint_rows, sigma=sigma)

    def last_sigma(self):
        """The weld stresses of the last point recorded (n_xb, 5) [Pa], or None (none recorded yet)."""
        rec = self.recorder
        return rec.sigma[rec.n - 1] if rec.n and rec.sigma is not None else None

    def history(self, **meta):
        """The rows so far as a `history.History` (``meta``: steps, wall_time, error, ...)."""
        return self.recorder.history(**meta)


class ProgressReport:
    """Tells ``sink.update(t)`` the simulated time every ``every`` points (a function call and a
    test per point: nothing when nobody listens, as the sink is then None and this observer is
    not given)."""

    def __init__(self, sink, every=64):
        self.sink, self.every = sink, int(every)
        self._k = 0

    def started(self, execution):
        self._k = 0

    def observe(self, n, t, c):
        if not self._k % self.every:
            self.sink.update(t)
        self._k += 1

    def observe_points(self, t):
        """A chunk of points at times t [s]: the sink is told the last of those `observe` would have told it."""
        k, count = self._k, len(t)
        last = (k + count - 1) // self.every * self.every - k  # the chunk's last point with (k + i) % every == 0
        if last >= 0:
            self.sink.update(float(t[last]))
        self._k = k + count

    def finished(self, outcome):
        pass


class StopOnRequest:
    """Ends the run after the current point once ``request.requested`` is true
    (`master.process.interrupt.StopRequest`)."""

    def __init__(self, request):
        self.request = request

    def started(self, execution):
        pass

    def observe(self, n, t, c):
        return self.request.requested

    def observe_points(self, t):
        return self.request.requested

    def finished(self, outcome):
        pass
