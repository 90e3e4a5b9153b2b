"""The one time loop of every run, libcosim-style: the execution owns the loop, an algorithm
moves values and steps the simulators, observers watch.  (Two exceptions, with the same results to the
bit: the monolithic engine's runs on two compiled kernels take the internal steps in C between
observation points, `master.engines.pair_loop`, and the co-simulation's Jacobi runs take the
communication steps in C through the FMUs' own FMI functions, `master.engines.fmi_loop`; both tell
their observers the points a chunk at a time.)

`Execution` runs a `algorithms.Coupling` (two simulators behind the `simulator.Simulator`
protocol: FMUs, the in-process physics of the monolithic engine, or fakes in the tests) with an
`algorithms.Algorithm` over communication points on the integer grid t_n = n h (never a running
sum).  Call order:

1. ``algorithm.initialise(c)`` once (the wheel paths go to the joint), then every observer's
   ``started(execution)``;
2. at every point t_n: ``c.observe()`` (joint outputs -> vehicle inputs -> vehicle outputs, all
   at t_n), then every observer's ``observe(n, t_n, c)`` - the recorder, the progress report and
   the stop request are observers; one that returns True ends the run after this point;
3. unless the run ends there, ``algorithm.step(c, t_n, m h)`` with m from ``schedule`` (1, or
   more while no tire is near the joint: an event-aware run's long steps);
4. at the end (the last point, a stop, or a simulator's failure) every observer's
   ``finished(outcome)``.

A simulator's failure (`simulator.SimulatorError`: an FMU's error status, the in-process
physics' numerical failure) ends the loop: the points observed so far stay with the observers and
the `Outcome` says why.  Nothing here is global: what stops a run is an observer the caller
passes (`StopOnRequest`, fed by Ctrl-C through `master.process.interrupt`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

from master.coupling.simulator import InterfaceError, SimulatorError


class Observer(Protocol):
    """What an `Execution` calls: ``started`` once after initialisation, ``observe`` at every
    communication point (True: end the run after this point), ``finished`` at the end."""

    def started(self, execution: "Execution") -> None: ...
    def observe(self, n: int, t: float, c) -> bool | None: ...
    def finished(self, outcome: "Outcome") -> None: ...


@dataclass
class Outcome:
    """How an execution ended: ``steps`` taken (communication steps), ``points`` observed, the
    algorithm's iterations, ``error`` (a simulator's failure, else None), ``stopped`` (an observer
    ended it before the last point) and the loop's wall time [s]."""

    steps: int = 0
    points: int = 0
    iterations: dict = field(default_factory=lambda: {"total": 0, "mean": 0.0, "max": 0, "not_converged": 0})
    error: str | None = None
    stopped: bool = False
    wall_time: float = 0.0


class Execution:
    """The time loop over a coupling.

    Parameters
    ----------
    coupling : algorithms.Coupling
    algorithm : algorithms.Algorithm
    step : float
        Base communication step h [s]; the points are t_n = n h.
    n_total : int
        The last point's n (the run covers [0, n_total h]).
    observers : sequence of Observer
    schedule : callable, optional
        ``schedule(n, t, c) -> m``: how many base steps the next step spans (default 1; the
        event-aware run's long steps while no tire is near the joint).  ``n + m`` must not pass
        ``n_total``.
    """

    def __init__(self, coupling, algorithm, step, n_total, observers=(), schedule=None):
        self.coupling, self.algorithm = coupling, algorithm
        self.step, self.n_total = float(step), int(n_total)
        self.observers = list(observers)
        self.schedule = schedule

    def run(self) -> Outcome:
        c, algo, h, n_total = self.coupling, self.algorithm, self.step, self.n_total
        observers, schedule = self.observers, self.schedule
        out = Outcome()
        t0 = time.perf_counter()
        steps = iterations = max_it = 0
        try:
            algo.initialise(c)
            for o in observers:
                o.started(self)
            n = 0
            last_m = 1
            while True:
                c.observe()
                t = n * h
                stop = False
                for o in observers:
                    if o.observe(n, t, c):
                        stop = True
                out.points += 1
                if n >= n_total:
                    break
                if stop:
                    out.stopped = True
                    break
                m = 1 if schedule is None else schedule(n, t, c)
                k = algo.step(c, t, m * h, equal_steps=(m == last_m))
                last_m = m
                n += m
                steps += 1
                iterations += k
                if k > max_it:
                    max_it = k
        except (SimulatorError, InterfaceError) as exc:
            out.error = str(exc)
        out.steps = steps
        out.iterations = {"total": iterations, "mean": iterations / max(steps, 1), "max": max_it,
                          "not_converged": algo.not_converged}
        out.wall_time = time.perf_counter() - t0
        for o in observers:
            o.finished(out)
        return out
