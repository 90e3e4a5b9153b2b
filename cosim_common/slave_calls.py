"""The order of FMI calls a `fmi_slave.TableSlave` accepts, and what it does after fmi2Fatal
(runtime: shipped in both FMUs).

FMI 2.0's co-simulation state machine, as far as the slave needs it (issue 29: the PythonFMU FMUs
accepted doStep after fmi2Terminate, initialisation twice, doStep at t = NaN, and stepped on after
returning fmi2Fatal):

* ``fmi2SetupExperiment`` and ``fmi2EnterInitializationMode`` only once instantiated (a second
  initialisation silently reset the clock), ``fmi2ExitInitializationMode`` only in Initialization
  Mode, ``fmi2DoStep`` only once initialised and before ``fmi2Terminate``, ``fmi2Terminate`` once;
  the setters not after ``fmi2Terminate`` (the getters are: a master reads the final values).
  A call out of order is refused: logged at error level, fmi2Error through the FMU's loader, the
  instance as it was (`order_problem`).
* an exception that leaves an FMI call is fmi2Fatal in pythonfmu (and damages its host); the
  slave then is in mode `FATAL`: every later call is refused with fmi2Error and its message
  (`guard`), nothing runs the physics again.  A host may then only free the instance.
"""
from __future__ import annotations

import functools
import math

from pythonfmu.enums import Fmi2Status

INSTANTIATED, INIT, STEP, TERMINATED = "instantiated", "initialization", "step", "terminated"
FATAL = "fatal"  # an exception left an FMI call (pythonfmu answered it fmi2Fatal)

# call -> the modes it is allowed in (None: any but FATAL)
_ALLOWED = {
    "setup_experiment": (INSTANTIATED,),
    "enter_initialization_mode": (INSTANTIATED,),
    "exit_initialization_mode": (INIT,),
    "do_step": (STEP,),
    "terminate": (INSTANTIATED, INIT, STEP),
    "set_real": (INSTANTIATED, INIT, STEP), "set_integer": (INSTANTIATED, INIT, STEP),
    "set_boolean": (INSTANTIATED, INIT, STEP), "set_string": (INSTANTIATED, INIT, STEP),
}
_WHY = {INSTANTIATED: "the instance is not initialised yet", INIT: "the instance is in Initialization Mode",
        STEP: "the instance is initialised already (a second initialisation is not allowed: free it and "
              "instantiate anew, or set an FMU state)",
        TERMINATED: "the instance was terminated (fmi2Terminate): only fmi2FreeInstance may follow"}
_FMI_NAMES = {"setup_experiment": "fmi2SetupExperiment", "enter_initialization_mode": "fmi2EnterInitializationMode",
              "exit_initialization_mode": "fmi2ExitInitializationMode", "do_step": "fmi2DoStep",
              "terminate": "fmi2Terminate", "get_real": "fmi2GetReal", "get_integer": "fmi2GetInteger",
              "get_boolean": "fmi2GetBoolean", "get_string": "fmi2GetString", "set_real": "fmi2SetReal",
              "set_integer": "fmi2SetInteger", "set_boolean": "fmi2SetBoolean", "set_string": "fmi2SetString",
              "_get_fmu_state": "fmi2GetFMUstate", "_set_fmu_state": "fmi2SetFMUstate"}
GUARDED = tuple(_FMI_NAMES)


def order_problem(slave, call, *args):
    """Why ``call`` (a method name) is out of order now, or None.  doStep's current time must be
    finite too (t = NaN passed the clock check: every comparison with NaN is false)."""
    allowed = _ALLOWED.get(call)
    if allowed is not None and slave._mode not in allowed:
        return _WHY.get(slave._mode, f"mode {slave._mode}")
    if call == "setup_experiment" and not (isinstance(args[0], (int, float)) and math.isfinite(args[0])):
        return f"the start time {args[0]!r} s is not a finite number"
    if call == "do_step" and not math.isfinite(args[0]):
        return f"the current time {args[0]!r} s is not a finite number"
    return None


def refuse_out_of_order(slave, call, reason):
    slave._refuse(f"{slave.instance_name}: {_FMI_NAMES.get(call, call)} refused: {reason}")


def _refused_result(call, args):
    """What a refused call returns to pythonfmu (which copies getter results into the host's array)."""
    if call == "do_step":
        return False
    n = len(args[0]) if args else 0
    return {"get_real": [math.nan] * n, "get_integer": [0] * n, "get_boolean": [False] * n,
            "get_string": [""] * n}.get(call)


def _guarded(call, fn):
    @functools.wraps(fn)
    def method(self, *args):
        if self._mode is FATAL:
            refuse_out_of_order(self, call, f"the instance returned fmi2Fatal before ({self.fatal_reason}): only "
                                            f"fmi2FreeInstance may follow")
            if call == "_get_fmu_state":
                from .slave_state import RefusedState
                return RefusedState(f"the instance returned fmi2Fatal before ({self.fatal_reason})", b"")
            return _refused_result(call, args)
        try:
            return fn(self, *args)
        except Exception as exc:  # pythonfmu answers fmi2Fatal: the instance stays failed for good
            self._mode = FATAL
            self.fatal_reason = f"{_FMI_NAMES[call]} raised {type(exc).__name__}: {exc}"
            self.failed = True
            self.log(f"{self.instance_name}: {self.fatal_reason}; every later call is refused", Fmi2Status.fatal)
            raise
    method.__wrapped_fmi__ = True
    return method


def guard(cls):
    """Wrap the FMI calls of slave class ``cls`` (`GUARDED`, where ``cls`` or a base defines them)
    so that an instance that answered fmi2Fatal refuses every later call; returns ``cls``."""
    for call in GUARDED:
        fn = getattr(cls, call, None)
        if fn is not None and not getattr(fn, "__wrapped_fmi__", False):
            setattr(cls, call, _guarded(call, fn))
    return cls
