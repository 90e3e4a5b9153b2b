"""FMU states of a `fmi_slave.TableSlave` (runtime: shipped in both FMUs).

``_get_fmu_state`` copies everything (the physics' own state included); serialised, a state is
named numeric arrays behind a header with the model name, the build digest and a SHA-256
checksum (``cosim_common.fmi_state``): nothing in it is executed when it is read, and a state of
another model or build, or changed bytes, is refused with the reason (`RefusedState`: the call
returns fmi2Error through the FMU's loader and the reason is logged).
"""
from __future__ import annotations

import numpy as np
from pythonfmu.enums import Fmi2Status

from . import fmi_state
from .blas_threads import single_blas_thread

try:  # written into an FMU's copy of this package by fmu_build; absent in the source tree
    from . import _fmu_build
except ImportError:
    _fmu_build = None

BUILD = _fmu_build.DIGEST if _fmu_build is not None else "source"  # build digest, in FMU states


class RefusedState:
    """What ``fmi2DeSerializeFMUstate`` gives for bytes it cannot restore: the reason and the bytes
    (``fmi2SetFMUstate`` with it is refused with the reason; serialised again it is the bytes)."""

    def __init__(self, reason, blob):
        self.reason = reason
        self.blob = bytes(blob)


class FmuStateMixin:
    """The FMU-state calls of a `fmi_slave.TableSlave` (its attributes: ``u``, ``y``, ``c``,
    ``par``, the clock, the FMI mode ``_mode`` (one of ``_MODES``), ``physics`` and the hooks
    ``_physics_state`` / ``_set_physics_state``)."""

    def _get_fmu_state(self):
        return {
            "u": self.u.copy(), "y": self.y.copy(), "c": self.c.copy(), "par": dict(self.par),
            "t0": self.t0, "n_done": self.n_done, "t_part": self.t_part,
            "stale": self.stale, "failed": self.failed, "mode": self._mode,
            "built_par": None if self._built_par is None else dict(self._built_par),
            "physics": None if self.physics is None else self._physics_state(),
        }

    def _set_fmu_state(self, state):
        if isinstance(state, RefusedState):
            self.failed = True
            self.fail_reason = f"fmi2SetFMUstate was given a state that was refused ({state.reason})"
            self._refuse(f"{self.instance_name}: fmi2SetFMUstate refused: {state.reason}; steps are "
                         f"refused until a valid state is set")
            return
        with single_blas_thread():
            if state["physics"] is not None and (self.physics is None
                                                 or self._built_par != state["built_par"]):
                self.par = dict(state["built_par"])
                ok = self._construct()   # the state comes from an instance with other parameters
                if not ok:
                    self.fail_reason = self.init_error
                    self._report(Fmi2Status.error)
                    return
            problem = self._state_mismatch(state)
            if problem:
                self.failed = True
                self.fail_reason = f"fmi2SetFMUstate was given a state that does not fit ({problem})"
                self._refuse(f"{self.instance_name}: fmi2SetFMUstate refused: {problem}")
                return
            self.par = dict(state["par"])
            self.u[:] = state["u"]
            self.y[:] = state["y"]
            self.c[:] = state["c"]
            self.t0, self.n_done = float(state["t0"]), int(state["n_done"])
            self.t_part = tuple(float(v) for v in state["t_part"])
            self.stale, self.failed = bool(state["stale"]), bool(state["failed"])
            self.fail_reason = None
            self._lazy_done = set()
            self._mode = state["mode"]  # a state from before initialisation: steps refused until initialised
            if state["physics"] is not None:
                self._set_physics_state(state["physics"])
            else:  # and the next initialisation builds the physics for the parameters then
                self.physics, self._built_par = None, None

    def _state_mismatch(self, state):
        """Why ``state`` does not fit this instance (None if it does): keys and array shapes."""
        if np.shape(state["u"]) != self.u.shape or np.shape(state["y"]) != self.y.shape \
                or np.shape(state["c"]) != self.c.shape:
            return (f"inputs/outputs/calculated parameters of shapes {np.shape(state['u'])}/{np.shape(state['y'])}/"
                    f"{np.shape(state['c'])}, this FMU has {self.u.shape}/{self.y.shape}/{self.c.shape}")
        if set(state["par"]) != set(self.par):
            return "its parameters are not this FMU's"
        phys = state["physics"]
        if phys is None or self.physics is None:
            return None
        own = self._physics_state()
        if set(phys) != set(own):
            return f"physics state keys {sorted(set(phys) ^ set(own))} differ"
        for k, v in phys.items():
            if own[k] is not None and v is not None and np.shape(v) != np.shape(own[k]):
                return f"physics state {k!r} has shape {np.shape(v)}, this instance {np.shape(own[k])}"
        return None

    # serialised: named numeric arrays (cosim_common.fmi_state); pythonfmu calls these two on the
    # class, without an instance
    @classmethod
    def _flatten(cls, state):
        names = [r.name for r in cls.INTERFACE.params]
        flat = {k: state[k] for k in ("u", "y", "c", "t0", "n_done", "t_part", "stale", "failed")}
        flat["mode"] = float(cls._MODES.index(state["mode"]))
        flat["par"] = np.array([state["par"][n] for n in names], float)
        bp = state["built_par"]
        flat["built_par"] = None if bp is None else np.array([bp[n] for n in names], float)
        phys = state["physics"]
        flat["physics"] = None if phys is None else True
        for k, v in (phys or {}).items():
            flat[f"physics.{k}"] = v
        return flat

    @classmethod
    def _unflatten(cls, flat):
        rows = cls.INTERFACE.params
        need = ("u", "y", "c", "par", "built_par", "t0", "n_done", "t_part", "stale", "failed", "mode", "physics")
        missing = [k for k in need if k not in flat]
        if missing:
            raise fmi_state.StateError(f"entries {missing} are missing")
        extra = [k for k in flat if k not in need and not k.startswith("physics.")]
        if extra:
            raise fmi_state.StateError(f"unknown entries {extra}")

        def params(a):
            a = np.asarray(a, float)
            if a.shape != (len(rows),):
                raise fmi_state.StateError(f"{a.size} parameter values, this FMU has {len(rows)}")
            return {r.name: {"Real": float, "Integer": int, "Boolean": bool}[r.type](v)
                    for r, v in zip(rows, a.tolist())}

        state = {k: fmi_state.scalar(flat[k]) for k in ("u", "y", "c", "t0", "n_done", "t_part", "stale", "failed")}
        if np.shape(state["t_part"]) != (2,):
            raise fmi_state.StateError("entry t_part must hold 2 values")
        mode = fmi_state.scalar(flat["mode"])
        if not (isinstance(mode, float) and mode in range(len(cls._MODES))):
            raise fmi_state.StateError(f"entry mode = {mode!r} is not one of this FMU's modes")
        state["mode"] = cls._MODES[int(mode)]
        state["par"] = params(flat["par"])
        state["built_par"] = None if flat["built_par"] is None else params(flat["built_par"])
        physics = {k[len("physics."):]: fmi_state.scalar(v) for k, v in flat.items() if k.startswith("physics.")}
        if flat["physics"] is None:
            if physics:
                raise fmi_state.StateError("physics entries in a state without physics")
            state["physics"] = None
        else:
            if state["built_par"] is None:
                raise fmi_state.StateError("a state with physics but without the parameters it was built with")
            state["physics"] = physics
        return state

    @classmethod
    def _fmu_state_to_bytes(cls, state):
        if isinstance(state, RefusedState):
            return state.blob
        return fmi_state.encode(cls.INTERFACE.model_name, BUILD, cls._flatten(state))

    @classmethod
    def _fmu_state_from_bytes(cls, blob):
        """The state in ``blob``, or a :class:`RefusedState` with the reason: the call returns
        fmi2Error (with the loader) and the reason is logged.  pythonfmu calls this on the class,
        so the message goes to every live instance of this FMU in the process (normally one: the
        caller, whose log pythonfmu passes on at once; others at their next call)."""
        model = cls.INTERFACE.model_name
        try:
            return cls._unflatten(fmi_state.decode(blob, model, BUILD))
        except (fmi_state.StateError, ValueError, TypeError) as e:
            reason = str(e)
        msg = f"{model}: fmi2DeSerializeFMUstate refused the state: {reason}"
        for inst in list(cls.__dict__.get("_live", ())):
            inst.log(msg, Fmi2Status.error)
            if inst._channel is not None:  # the caller's loader is one of the live instances'
                inst._channel(Fmi2Status.error.value)
        return RefusedState(reason, blob)
