"""The monolithic engine's time loop in C between observation points (issue 26).

`simulate` runs a crossing as `master.coupling.crossing.simulate` runs it with the plain Jacobi
exchange of extrapolation 1 (`master.engines.monolithic`'s docstring: per internal step the joint's
outputs to the vehicle, the contact at t_n recorded, the held force 1.5 F_n - 0.5 F_{n-1} over the
step), but the internal steps run in ``c/pair_loop.c``: one call advances the coupled pair by up to
`CHUNK` points and records each into rows this module owns.  The library holds no physics: it calls
the two compiled kernels' exported functions (``vk_evaluate``, ``vk_advance_span``,
``mbej_joint_step``, ``mbej_joint_rows``) through function pointers taken here from their loaded
libraries, on the vehicle's state array and the joint's plan, so the arithmetic is the compiled code
the Python loop calls, and the histories are the Python loop's to the bit (tests/test_monolithic_c.py).
One library of our own that calls the kernels, rather than one built from both kernels' sources: each
kernel stays built, hashed and loaded once, by its own package, and this loop cannot run other code
than the one the Python loop runs.

A call returns at a point where the far-step rule (`master.coupling.crossing.FarSteps`, repeated in C
with its parameters from a `FarSteps` made here) takes a far step: the far step is taken here, in
Python, through the two simulators as the Python loop takes it; at a failure of the vehicle (the
rows up to it kept, the message the Python loop's); or after `CHUNK` points (10-25 ms at the
defaults, docs/performance.md), where the observers are told the chunk's points
(``observe_points``): a stop request (Ctrl-C) ends the run within one chunk, after its last point.

With the weld stresses, each point records the joint's weld rows too (``mbej_joint_rows``'s weld
block), made stresses here a chunk at a time (`CompiledModalStepper.weld_stresses_of`: the numpy
arithmetic of ``weld_stresses``, elementwise), and the rule's last test, of those stresses
(`FarSteps.stresses_quiet`), is made here where the C rule takes a far step.

`why_not` says what keeps a run from this loop (it needs both compiled kernels, no static correction
of the joint's outputs, observers that take chunks); the engine then runs the Python loop.  The
library is built by `master.engines.pair_build` and loaded by `KERNEL` (`cosim_common.ckernel.Kernel`:
its source hash, flags and this struct's layout checked); ``$MBEJ_PAIR_LOOP`` = auto | c | python
selects it as the kernels' variables select them, and a spawned worker takes its parent's
(`master.process.side.kernel_choices`).
"""
from __future__ import annotations

import ctypes
import time

import numpy as np

from cosim_common.ckernel import Kernel
from mbej_fmu import kernel as joint_kernel
from vehicle_fmu import kernel as vehicle_kernel
from vehicle_fmu import layout as vehicle_layout

from master.coupling.algorithms import Coupling
from master.coupling.contract import N_CB
from master.coupling.crossing import FarSteps
from master.coupling.execution import Outcome
from master.coupling.history import CHANNELS, History
from master.coupling.simulator import SimulatorError
from master.engines.pair_build import BUILD

ENV = "MBEJ_PAIR_LOOP"  # auto | c | python
LAYOUT_VERSION = 2
CHUNK = 2048  # points per call at most: 10-25 ms over the joint, so that Ctrl-C answers within 0.1 s [-]
_MSG = 1024   # message buffer [bytes]
DONE, FAR, MORE, FAIL_CONTACT, FAIL_STEP, EKERNEL = range(6)  # pair_loop_run's answers
NF = 4 * N_CB

# the row: t, then the recorded channels in the order of CHANNELS (c/pair_loop.c COL_*)
COLUMNS = {"t": (0, ())}
_start = 1
for _key, _shape in CHANNELS.items():
    COLUMNS[_key] = (_start, _shape)
    _start += int(np.prod(_shape, dtype=int))
ROW = _start

# the vehicle array's blocks the loop reads and writes: struct field -> vehicle_fmu.layout block
_VEHICLE_BLOCKS = {"o_dt": "DT", "o_zstart": "ZSTART", "o_speed": "SPEED", "o_wheelbase": "WHEELBASE",
                   "o_nsteps": "NSTEPS", "o_stale": "STALE", "o_tset": "TSET", "o_tpart": "TPART", "o_x": "X",
                   "o_acc": "ACC", "o_by": "BY", "o_bv": "BV", "o_fbeam": "FBEAM", "o_ftire": "FTIRE",
                   "o_apatch": "APATCH"}
_p, _i, _d = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double


class PairLoop(ctypes.Structure):
    """``c/pair_loop.c``'s PairLoop: the kernels' functions, the vehicle's array and offsets, the joint's
    plan and arrays, the run and its far-step rule, what is carried from call to call (the point n, the
    joint's step count, the last step's length, the force of the point before, the rule's running peak
    and loud window) and what a call answers (rows, the vehicle's error code and message)."""

    _fields_ = [("evaluate", _p), ("advance_span", _p), ("joint_step", _p), ("joint_rows", _p), ("V", _p),
                *[(name, _i) for name in _VEHICLE_BLOCKS],
                ("plan", _p), ("f", _p), ("out", _p), ("n_out", _i), ("flush_every", _i), ("tiny", _d),
                ("wout", _p), ("n_weld", _i),
                ("h", _d), ("n_total", _i), ("far", _i), ("tire_peaks", _i), ("reach", _d), ("speed", _d),
                ("W", _d), ("y_tol", _d), ("window", _d), ("F_static", _d * 4), ("F_tol", _d * 4),
                ("tire_lo", _d), ("tire_hi", _d),
                ("n", _i), ("joint_n", _i), ("last_m", _i), ("has_prev", _i), ("observed", _i), ("steps", _i),
                ("y_peak", _d), ("loud_until", _d), ("F_prev", _d * NF),
                ("rows", _i), ("rc", _i), ("msg", _p), ("msg_len", _i)]


def layout_text():
    """The layout the library must report (``pair_loop_layout()``): version, the struct's size, N_CB, the
    row and its columns, every field's byte offset."""
    items = [f"version={LAYOUT_VERSION}", f"size={ctypes.sizeof(PairLoop)}", f"n_cb={N_CB}", f"row={ROW}"]
    items += [f"{key}={start}" for key, (start, _) in COLUMNS.items()]
    items += [f"{name}={getattr(PairLoop, name).offset}" for name, _ in PairLoop._fields_]
    return " ".join(items)


def _bind(lib):
    lib.pair_loop_run.argtypes = [ctypes.POINTER(PairLoop), ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long]
    lib.pair_loop_run.restype = ctypes.c_long
    lib.pair_loop_far_rule.argtypes = [ctypes.POINTER(PairLoop), ctypes.c_void_p]  # (the rule alone: tests)
    lib.pair_loop_far_rule.restype = ctypes.c_long


KERNEL = Kernel(BUILD, "pair_loop", ENV, layout_text, _bind)
load, library, status = KERNEL.load, KERNEL.library, KERNEL.status
requested, select, set_default = KERNEL.requested, KERNEL.select, KERNEL.set_default


def describe(impl):
    """One line for logs: whether the monolithic runs may take the C time loop, and where from."""
    return KERNEL.describe(impl, "monolithic time loop")


def why_not(vehicle, joint, observers):
    """Why the C loop cannot run this run ("" if it can): ``vehicle``, ``joint`` the in-process
    simulators (`master.engines.inprocess`)."""
    if library() is None:
        return f"the C time loop is unavailable: {status()['reason']}"
    if getattr(vehicle.vehicle, "impl", None) != "c":
        return "the vehicle runs in Python"
    stepper = joint.stepper
    if getattr(stepper, "impl", None) != "c":
        return "the joint runs in numpy"
    if stepper.static_correction:
        return "the joint's outputs have the static correction"
    return without_chunks(observers)


def without_chunks(observers):
    """Why a C loop cannot tell these observers its points ("" if each has ``observe_points``)."""
    lacking = [type(o).__name__ for o in observers if not hasattr(o, "observe_points")]
    return f"observers that take no chunks ({', '.join(lacking)})" if lacking else ""


def set_rule(s, rule):
    """Put the far-step rule ``rule`` (a `FarSteps`, as it is now; None: no far steps) into the struct s:
    its parameters, from the object itself, so that the C rule decides with the Python rule's numbers."""
    s.far, s.tire_peaks = 1, 0
    if rule is not None:
        s.far, s.tire_peaks = rule.far, int(rule.F_tol is not None)
        s.h, s.n_total = rule.h, rule.n_total
        s.reach, s.speed, s.W, s.y_tol, s.window = rule.reach, rule.v, rule.W, rule.Y_TOL, rule.WINDOW
        s.F_static[:] = rule.F_static
        s.F_tol[:] = rule.F_tol if rule.F_tol is not None else np.zeros(4)
        s.tire_lo, s.tire_hi = rule.tire_lo, rule.tire_hi
        s.y_peak, s.loud_until = rule.y_peak, rule.loud_until


def _address(fn):
    return ctypes.cast(fn, ctypes.c_void_p).value


def _vehicle_exception(rc, text, stepping):
    """The exception the vehicle's compiled backend raises for code rc (vehicle_fmu/compiled.py): returned
    where the in-process simulator turns it into its failure, raised (a RuntimeError) where it does not."""
    if stepping and rc == 5:
        return ValueError(text)
    if rc in (1, 2):
        return FloatingPointError(text)
    raise RuntimeError(f"vehicle kernel returned {rc}: {text}")


class ChunkedRun:
    """One crossing through the C loop (see the module); `run` -> (History, execution.Outcome).

    ``vehicle``, ``joint``: the in-process simulators (both on their compiled kernels); ``step``: the
    base step h [s]; ``n_total``: the last point's n; ``F_static`` (4,) [N]; ``observers``: each with
    ``observe_points``; ``weld_stresses``, ``far``, ``tire_peaks``, ``far_limits``: as
    `master.coupling.crossing.simulate`.  ``coupling`` is there for an observer's
    ``started(execution)``, as an `Execution`'s is."""

    def __init__(self, vehicle, joint, step, n_total, F_static, observers=(), weld_stresses=False, far=1,
                 tire_peaks=True, far_limits=None):
        if far > 1 and far_limits is None:
            raise ValueError("far steps need their limits (far_limits)")
        self.coupling = Coupling(vehicle, joint, F_static)
        self.step, self.n_total = float(step), int(n_total)
        self.F_static = np.asarray(F_static, float)
        self.observers = list(observers)
        self.n_xb = joint.stepper.model.p.n_xb if weld_stresses else None
        last_sigma = self._last_sigma if weld_stresses else None
        self.rule = FarSteps(far_limits, self.step, far, self.n_total, self.F_static, last_sigma, tire_peaks) \
            if far > 1 else None
        cap = min(self.n_total + 1, 4096)
        self.rows = np.empty((cap, ROW))
        self.sigma = np.empty((cap, self.n_xb, N_CB)) if weld_stresses else None
        self.used = 0
        self._msg = ctypes.create_string_buffer(_MSG)

    def _last_sigma(self):
        """The weld stresses of the last point recorded (n_xb, N_CB) [Pa] (`FarSteps`' last_sigma)."""
        return self.sigma[self.used - 1] if self.used else None

    def _loop_state(self):
        """The C loop's struct for the pair as it is now (after the wheel paths were given)."""
        c, s = self.coupling, PairLoop()
        vlib, jlib = vehicle_kernel.library(), joint_kernel.library()
        s.evaluate, s.advance_span = _address(vlib.vk_evaluate), _address(vlib.vk_advance_span)
        s.joint_step, s.joint_rows = _address(jlib.mbej_joint_step), _address(jlib.mbej_joint_rows)
        veh, stepper = c.vehicle.vehicle, c.joint.stepper
        s.V = veh.state.array.ctypes.data
        for name, block in _VEHICLE_BLOCKS.items():
            setattr(s, name, vehicle_layout.OFFSET[block])
        k = stepper.kernel_handles()
        self._keep = (k["f"], k["out"], k["wout"])  # (the stepper's own arrays: kept alive with the struct)
        s.plan, s.f, s.out, s.n_out = k["plan"], k["f"].ctypes.data, k["out"].ctypes.data, k["n_out"]
        s.flush_every, s.tiny = k["flush_every"], k["tiny"]
        s.wout, s.n_weld = k["wout"].ctypes.data, (k["n_weld"] if self.sigma is not None else 0)
        self._weld_rows = np.empty((CHUNK, max(int(s.n_weld), 1)))  # one call's weld rows, made stresses after it
        s.h, s.n_total = self.step, self.n_total
        set_rule(s, self.rule)
        s.n, s.joint_n, s.last_m = 0, stepper.n_steps, 1
        s.msg, s.msg_len = ctypes.addressof(self._msg), _MSG
        return s

    def _budget(self):
        """Rows the next call may record: a chunk, within the rows allocated (doubled when full)."""
        cap = self.rows.shape[0]
        if self.used == cap:
            def grown(a):
                new = np.empty((min(2 * cap, self.n_total + 1), *a.shape[1:]))
                new[:self.used] = a[:self.used]
                return new
            self.rows = grown(self.rows)
            self.sigma = None if self.sigma is None else grown(self.sigma)
            cap = self.rows.shape[0]
        return min(CHUNK, cap - self.used, self._weld_rows.shape[0])

    def _call(self, lib, s):
        """One call of the C loop from the current point: its answer; the rows it recorded kept (with
        their weld stresses), the joint told its steps."""
        first, budget = self.used, self._budget()  # (the budget first: it may move the rows)
        where = self.rows.ctypes.data + 8 * ROW * first
        try:
            return lib.pair_loop_run(ctypes.byref(s), where, self._weld_rows.ctypes.data, budget)
        finally:
            k = int(s.rows)
            self.used += k
            stepper = self.coupling.joint.stepper
            stepper.kernel_stepped(s.joint_n)
            if self.sigma is not None and k:
                self.sigma[first:first + k] = stepper.weld_stresses_of(self._weld_rows[:k, :s.n_weld])

    def _far_step(self, s):
        """The far step of s.far base steps from point s.n, as Jacobi.step takes it: the held force
        (F_n alone after a step of another length, else extrapolated), both simulators' do_step."""
        c, h, m = self.coupling, self.step, int(s.far)
        t = s.n * h
        F_now = c.vehicle.vehicle.state.F_beam.copy()
        F_prev = np.ctypeslib.as_array(s.F_prev).reshape(F_now.shape)
        held = 1.5 * F_now + -0.5 * F_prev if (s.has_prev and s.last_m == m) else 1.0 * F_now
        c.set_joint_forces(held)
        c.vehicle.do_step(t, m * h)
        c.joint.do_step(t, m * h)
        F_prev[...] = F_now
        s.has_prev, s.last_m, s.n, s.steps, s.observed = 1, m, s.n + m, s.steps + 1, 0
        s.joint_n = c.joint.stepper.n_steps

    def _tell(self, first):
        """The observers are told the points recorded since row ``first``; True if one asks to stop."""
        if self.used == first:
            return False
        t = self.rows[first:self.used, 0]
        stop = False
        for o in self.observers:
            if o.observe_points(t):
                stop = True
        return stop

    def run(self):
        c, lib = self.coupling, library()
        out = Outcome()
        t0 = time.perf_counter()
        s = None
        try:
            c.connect_paths()  # as Algorithm.initialise: the wheel paths to the joint (a new path: a new plan)
            for o in self.observers:
                o.started(self)
            s = self._loop_state()
            while True:
                first = self.used
                answer = self._call(lib, s)
                stop = self._tell(first)
                if answer == DONE:
                    break
                if answer in (FAIL_CONTACT, FAIL_STEP):
                    self._fail(answer, s)
                if answer == EKERNEL:
                    raise RuntimeError("joint kernel: plan of another layout")
                if answer not in (FAR, MORE):
                    raise RuntimeError(f"pair_loop_run returned {answer}")
                if stop:
                    out.stopped = True
                    break
                if answer == FAR and self.rule.stresses_quiet():  # (else a step of one: the C loop takes it)
                    self._far_step(s)
        except SimulatorError as exc:
            out.error = str(exc)
        steps = 0 if s is None else int(s.steps)
        out.steps, out.points = steps, self.used
        out.iterations = {"total": steps, "mean": float(steps > 0), "max": int(steps > 0), "not_converged": 0}
        out.wall_time = time.perf_counter() - t0
        for o in self.observers:
            o.finished(out)
        return self.history(steps=out.steps, wall_time=out.wall_time, error=out.error, interrupted=out.stopped), out

    def _fail(self, answer, s):
        """Raise the Python loop's SimulatorError for the vehicle's failure in the last call."""
        text = self._msg.value.decode("utf-8", "replace")
        vehicle = self.coupling.vehicle
        if answer == FAIL_CONTACT:
            vehicle.fail(vehicle.READING, vehicle.vehicle.t, _vehicle_exception(int(s.rc), text, False))
        vehicle.fail(f"the step of {1 * self.step!r} s", s.n * self.step, _vehicle_exception(int(s.rc), text, True))

    def history(self, **meta):
        """The rows recorded as a `History` (``meta``: steps, wall_time, error, interrupted); the rows
        are released."""
        n, rows = self.used, self.rows
        arrays = {key: np.ascontiguousarray(rows[:n, start:start + int(np.prod(shape, dtype=int))]).reshape(n, *shape)
                  for key, (start, shape) in COLUMNS.items() if key != "t"}
        t = rows[:n, 0].copy()
        sigma = None if self.sigma is None else self.sigma[:n].copy()
        self.rows, self.sigma, self.used = np.empty((0, ROW)), None, 0
        return History(t, F_static=self.F_static, missing=[], sigma=sigma, **arrays, **meta)


def simulate(vehicle, joint, step, n_total, F_static, observers=(), weld_stresses=False, far=1, tire_peaks=True,
             far_limits=None):
    """One crossing through the C loop: `ChunkedRun`'s arguments; returns (History, execution.Outcome)
    as `master.coupling.crossing.simulate` does for the Python loop."""
    return ChunkedRun(vehicle, joint, step, n_total, F_static, observers, weld_stresses, far, tire_peaks,
                      far_limits).run()
