"""The co-simulation's time loop in C between observation points (issue 26).

`simulate` runs a crossing as `master.coupling.crossing.simulate` runs it with the Jacobi algorithm,
but the communication steps run in ``c/pair_loop.c``'s ``fmi_loop_run``: one call exchanges, records
and steps the two FMUs over many points, calling the FMUs' own C functions (``fmi2GetReal``,
``fmi2SetReal``, ``fmi2DoStep``, or ``fmi3GetFloat64``, ``fmi3SetFloat64``, ``fmi3DoStep``) through
the pointers fmpy loaded, on the instances and the value-reference and value buffers the simulators
(`master.coupling.simulator.FMUSimulator`, `master.coupling.fmi3_simulator.FMU3Simulator`) prebuilt
from the model descriptions.  So the master still knows each FMU only through its model description,
the FMUs see the same calls in the same order with the same arguments, and the history is the Python
loop's to the bit (tests/test_fmi_loop.py); what the master's Python cost per communication step
(16 us, docs/performance.md) is gone.  The loop computes what the Python loop computes between the
calls, operation for operation (the beam values copied to the vehicle's inputs, the row, the
far-step rule of `FarSteps` with its parameters, the held force of `Algorithm.held_force`).

A call returns after a chunk of points, sized to take about `CHUNK_SECONDS` (the FMUs' cost differs
a thousandfold between a native and a PythonFMU joint), where the recording takes the chunk's rows
and the other observers are told its points (``observe_points``): a stop request (Ctrl-C) ends the
run after a chunk, as in the monolithic C loop.  A failed call ends it with the Python loop's message
(`FMUInstance._status`: the FMU's own logged messages), the rows up to it kept.

`why_not` says what keeps a run from this loop (another algorithm than Jacobi, an FMU whose calls are
not fmpy's C functions, a vehicle or joint without the outputs the rule reads, observers that take no
chunks); the engine then runs the Python loop.  ``$MBEJ_COSIM_LOOP`` = auto | c | python selects it
(`requested`), the library being the monolithic C loop's (`master.engines.pair_loop.KERNEL`).
"""
from __future__ import annotations

import ctypes
import os
import time

import numpy as np

from master.coupling.algorithms import Coupling, Jacobi
from master.coupling.contract import JOINT_OUT, JOINT_SIGMA, N_CB, VEHICLE_OUT
from master.coupling.crossing import FarSteps, recording
from master.coupling.execution import Outcome
from master.coupling.simulator import SimulatorError
from master.engines import pair_loop

ENV = "MBEJ_COSIM_LOOP"  # auto | c | python
LAYOUT_VERSION = 1
CHUNK_SECONDS = 0.02   # a call's wall time aimed at: Ctrl-C answers within a few of them [s]
CHUNK_FIRST, CHUNK_MAX = 16, 4096  # rows of the first call, and of any [-]
DONE, CHUNK, FAIL = 0, 2, 3  # fmi_loop_run's answers
NF = 4 * N_CB
_p, _i, _d = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double


class FmiSide(ctypes.Structure):
    _fields_ = [("comp", _p), ("get", _p), ("set", _p), ("do_step", _p), ("version", _i)]


class FmiBuf(ctypes.Structure):
    _fields_ = [("vr", _p), ("n", _i), ("v", _p)]


class FmiLoop(ctypes.Structure):
    """``c/pair_loop.c``'s FmiLoop: the two FMUs, the buffers of their calls, where the rule's values are,
    the run and its far-step rule (`pair_loop.PairLoop`'s fields of the same names), what is carried
    from call to call and what a call answers."""

    _fields_ = [("vehicle", FmiSide), ("joint", FmiSide), ("joint_out", FmiBuf), ("vehicle_in", FmiBuf),
                ("vehicle_out", FmiBuf), ("joint_in", FmiBuf), ("sigma", FmiBuf), ("beam_src", _p),
                ("o_fbeam", _i), ("o_ftire", _i), ("o_zf", _i), ("o_zr", _i), ("o_ymon", _i), ("n_sigma", _i),
                ("sigma_limit", _d), ("extrapolation", _i), ("h", _d), ("n_total", _i),
                ("far", _i), ("tire_peaks", _i), ("reach", _d), ("speed", _d), ("W", _d), ("y_tol", _d),
                ("window", _d), ("F_static", _d * 4), ("F_tol", _d * 4), ("tire_lo", _d), ("tire_hi", _d),
                ("n", _i), ("last_m", _i), ("n_hist", _i), ("observed", _i), ("steps", _i),
                ("y_peak", _d), ("loud_until", _d), ("F_hist", _d * (2 * NF)),
                ("rows", _i), ("fail_side", _i), ("fail_call", _i), ("fail_status", _i), ("fail_t", _d),
                ("fail_h", _d)]


def layout_text():
    """The layout the library must report (``fmi_loop_layout()``)."""
    items = [f"version={LAYOUT_VERSION}", f"size={ctypes.sizeof(FmiLoop)}", f"nf={NF}"]
    return " ".join(items + [f"{name}={getattr(FmiLoop, name).offset}" for name, _ in FmiLoop._fields_])


_BOUND = {}


def library():
    """The loaded library with ``fmi_loop_run`` bound, or None (`status` says why)."""
    lib = pair_loop.library()
    if lib is None:
        return None
    if id(lib) not in _BOUND:
        try:
            fn = lib.fmi_loop_layout
            fn.argtypes, fn.restype = [], ctypes.c_char_p
            text = fn().decode()
        except AttributeError:
            text = ""
        ok = text == layout_text()
        if ok:
            lib.fmi_loop_run.argtypes = [ctypes.POINTER(FmiLoop), ctypes.c_void_p, ctypes.c_long]
            lib.fmi_loop_run.restype = ctypes.c_long
        _BOUND[id(lib)] = ok
    return lib if _BOUND[id(lib)] else None


def status():
    """{"available": bool, "reason": str}: whether this process can run the C co-simulation loop."""
    if pair_loop.library() is None:
        return {"available": False, "reason": pair_loop.status()["reason"]}
    if library() is None:
        return {"available": False, "reason": "the C time loop's library has another co-simulation loop layout "
                                              "than this source's: rebuild it (python -m master.engines.pair_build)"}
    return {"available": True, "reason": ""}


def requested(impl=None):
    """auto | c | python: ``impl``, else ``$MBEJ_COSIM_LOOP``, else auto (ValueError naming a bad value)."""
    for value, where in ((impl, "time_loop"), (os.environ.get(ENV), ENV)):
        if value:
            value = value.strip().lower()
            if value not in ("auto", "c", "python"):
                raise ValueError(f"{where} = {value!r}: expected one of auto, c, python")
            return value
    return "auto"


def _raw_address(sim, name):
    """The address of an FMU's C function the simulator calls (None: not one of fmpy's C functions)."""
    fn = getattr(sim, "_raw", {}).get(name)
    return ctypes.cast(fn, ctypes.c_void_p).value if isinstance(fn, ctypes._CFuncPtr) else None


def _calls(sim):
    """(get, set, do_step, version) of a simulator's raw FMI calls, or None."""
    version = 3 if getattr(sim, "GET_REAL", "").startswith("fmi3") else 2
    names = (sim.GET_REAL, sim.SET_REAL, f"fmi{version}DoStep") if hasattr(sim, "GET_REAL") else ()
    addresses = [_raw_address(sim, n) for n in names]
    return (*addresses, version) if names and all(addresses) else None


def why_not(vehicle, joint, algorithm, observers):
    """Why the C loop cannot run this co-simulation ("" if it can)."""
    if library() is None:
        return f"the C time loop is unavailable: {status()['reason']}"
    if type(algorithm) is not Jacobi:
        return f"the {algorithm.name} algorithm runs in Python"
    for sim in (vehicle, joint):
        if _calls(sim) is None or getattr(sim, "failed", True):
            return f"{getattr(sim, 'name', 'a simulator')}: its calls are not an FMU's C functions"
    lacking = sorted(set().union(*(_names(vehicle, k) for k in ("z_front", "z_rear", "F_tire"))))
    if lacking:
        return f"the vehicle lacks outputs the loop reads ({', '.join(lacking)})"
    if _names(joint, "y_mon"):
        return "the joint lacks its monitor outputs (y_mon)"
    return pair_loop.without_chunks(observers)


def _names(sim, key):
    """{key} if the simulator lacks signal ``key``'s variables, else empty."""
    layout = VEHICLE_OUT if key in VEHICLE_OUT.keys else JOINT_OUT
    return {key} if set(layout[key].names) & set(getattr(sim, "missing", ())) else set()


def _buf(sig):
    """FmiBuf over a `contract.SignalBuffer` bound by a simulator (its value references and buffer)."""
    vr, n, values = sig._fmi[:3]
    return FmiBuf(ctypes.addressof(vr), n, ctypes.addressof(values))


def _offset(sig, key):
    return (sig[key].ctypes.data - sig.values.ctypes.data) // sig.values.itemsize


class FmiRun:
    """One crossing through the C loop (see the module); `run` -> (History, execution.Outcome).  The
    arguments as `master.coupling.crossing.simulate`'s (``algorithm`` a `Jacobi`), ``recording`` its
    `Recording`; ``coupling`` is there for the observers' ``started(execution)``."""

    def __init__(self, recording, vehicle, joint, algorithm, step, n_total, F_static, observers, far, far_limits,
                 tire_peaks, vehicle_out_keys, joint_out_keys):
        self.coupling = Coupling(vehicle, joint, F_static, vehicle_out_keys, joint_out_keys)
        self.algorithm, self.recording = algorithm, recording
        self.step, self.n_total = float(step), int(n_total)
        self.observers = [recording, *observers]
        last_sigma = recording.last_sigma if recording.n_xb else None
        self.rule = (FarSteps(far_limits, self.step, far, self.n_total, F_static, last_sigma, tire_peaks)
                     if far > 1 else None)

    def _loop_state(self):
        c, s = self.coupling, FmiLoop()
        for side, sim in ((s.vehicle, c.vehicle), (s.joint, c.joint)):
            get, set_, do_step, version = _calls(sim)
            side.comp, side.get, side.set, side.do_step, side.version = sim._comp, get, set_, do_step, version
        s.joint_out, s.vehicle_in = _buf(c.joint_out), _buf(c.vehicle_in)
        s.vehicle_out, s.joint_in = _buf(c.vehicle_out), _buf(c.joint_in)
        sigma = self.recording._sigma
        self._n_sigma = 0 if sigma is None else self.recording.n_xb * JOINT_SIGMA["sigma"].shape[1]
        if sigma is not None:
            s.sigma, s.n_sigma = _buf(sigma), self._n_sigma
        # per vehicle input, its joint output (Coupling.observe: y -> y_beam, ydot -> v_beam)
        jo, vi = c.joint_out, c.vehicle_in
        self._beam_src = np.empty(vi.values.size, np.int64)
        for name, key in (("y_beam", "y"), ("v_beam", "ydot")):
            a, b, size = _offset(vi, name), _offset(jo, key), vi[name].size
            self._beam_src[a:a + size] = np.arange(b, b + size)
        s.beam_src = self._beam_src.ctypes.data
        vo = c.vehicle_out
        s.o_fbeam, s.o_ftire, s.o_zf, s.o_zr = (_offset(vo, k) for k in ("F_beam", "F_tire", "z_front", "z_rear"))
        s.o_ymon = _offset(jo, "y_mon")
        s.extrapolation, s.h, s.n_total = self.algorithm.extrapolation, self.step, self.n_total
        pair_loop.set_rule(s, self.rule)
        limit = None if self.rule is None else self.rule.sigma_limit
        s.sigma_limit = -1.0 if limit is None else float(limit)
        s.n, s.last_m = 0, 1
        self._width = 1 + vo.values.size + jo.values.size + self._n_sigma
        return s

    def run(self):
        c, lib = self.coupling, library()
        out = Outcome()
        t0 = time.perf_counter()
        s = None
        try:
            self.algorithm.initialise(c)
            for o in self.observers:
                o.started(self)
            s = self._loop_state()
            budget = CHUNK_FIRST
            rows = np.empty((CHUNK_MAX, self._width))
            while True:
                t_call = time.perf_counter()
                answer = lib.fmi_loop_run(ctypes.byref(s), rows.ctypes.data, budget)
                elapsed = time.perf_counter() - t_call
                k = int(s.rows)
                out.points += k
                stop = self._tell(rows[:k])
                if answer == DONE:
                    break
                if answer == FAIL:
                    self._fail(s)
                if answer != CHUNK:
                    raise RuntimeError(f"fmi_loop_run returned {answer}")
                if stop:
                    out.stopped = True
                    break
                budget = int(min(CHUNK_MAX, max(CHUNK_FIRST, k * CHUNK_SECONDS / max(elapsed, 1e-6))))
        except SimulatorError as exc:
            out.error = str(exc)
        steps = 0 if s is None else int(s.steps)
        out.steps = steps
        out.iterations = {"total": steps, "mean": steps / max(steps, 1), "max": int(steps > 0), "not_converged": 0}
        out.wall_time = time.perf_counter() - t0
        for o in self.observers:
            o.finished(out)
        return self.recording.history(steps=out.steps, wall_time=out.wall_time, error=out.error,
                                      interrupted=out.stopped), out

    def _tell(self, rows):
        """The recording takes the chunk's rows, the other observers its points; True if one asks to stop."""
        if not len(rows):
            return False
        c = self.coupling
        nv, nj = c.vehicle_out.values.size, c.joint_out.values.size
        sigma = None if not self._n_sigma else rows[:, 1 + nv + nj:].reshape(len(rows), self.recording.n_xb, -1)
        self.recording.observe_rows(rows[:, 0], (c.vehicle_out, rows[:, 1:1 + nv]),
                                    (c.joint_out, rows[:, 1 + nv:1 + nv + nj]), sigma)
        stop = False
        for o in self.observers[1:]:
            if o.observe_points(rows[:, 0]):
                stop = True
        return stop

    def _fail(self, s):
        """Raise the Python loop's FMUError for the failed call (`FMUInstance._status`)."""
        sim = (self.coupling.vehicle, self.coupling.joint)[int(s.fail_side)]
        call, t, h = int(s.fail_call), float(s.fail_t), float(s.fail_h)
        version = 3 if sim.GET_REAL.startswith("fmi3") else 2
        what = (sim.GET_REAL, sim.SET_REAL, f"fmi{version}DoStep(t={t!r}, h={h!r})")[call]
        sim._status(what, int(s.fail_status))


def simulate(sc, vehicle, joint, algorithm, step, n_total, F_static, weld_stresses=False, observers=(), far=1,
             tire_peaks=True, far_limits=None):
    """One co-simulated crossing through the C loop, with `master.coupling.crossing.simulate`'s arguments
    (``algorithm`` a `Jacobi`; `why_not` says ""); returns (History, execution.Outcome) as it does."""
    if far > 1 and far_limits is None:
        raise ValueError("far steps need their limits (far_limits)")
    rec, keys_v, keys_j = recording(sc, vehicle, joint, n_total, F_static, weld_stresses)
    return FmiRun(rec, vehicle, joint, algorithm, step, n_total, F_static, observers, far, far_limits, tire_peaks,
                  keys_v, keys_j).run()
