"""An FMI 3.0 co-simulation FMU behind the master's simulator interface (`master.coupling.simulator.Simulator`).

`FMU3Simulator` offers exactly what `master.coupling.simulator.FMUSimulator` offers (``bind``, ``get``,
``set``, ``do_step``, ``get_state``, ``set_state``, ``free_state``, ``failed``, ``free``,
``instantiate``, ``missing``, ``missing_parameters``, ``messages``) over fmpy's ``FMU3Slave``, so a
coupling algorithm runs an FMI 3.0 FMU as it runs an FMI 2.0 one: Float64 variables by name,
checked against the causality and unit the master expects, exchanged through prebuilt ctypes
arrays, one call per `master.coupling.contract.SignalBuffer` per communication point; no event mode, no early
return (the master steps with fixed communication points).  `open_simulator` picks the class by
the model description's ``fmiVersion``.

Failure rules as for FMI 2.0: a call that returns error or fatal raises `FMUError` with the FMU's
logged messages, after which the instance is only freed.
"""
from __future__ import annotations

import copy
import ctypes

from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

from master.coupling import unpacked
from master.coupling.simulator import (FMUError, FMUInstance, FMUSimulator, InterfaceError, _RealBuffer, check_interface,
                        check_runnable, model_description, read_archive)

_STATUS = ["ok", "warning", "discard", "error", "fatal"]


def read_fmu3(path, label):
    """The model description of an FMI 3.0 FMU file this platform can run (`simulator.read_archive`,
    FMI 3.0, `simulator.check_runnable` for ``binaries/<platform tuple>/``); InterfaceError naming the
    file and what is wrong otherwise."""
    import fmpy

    what, names, md = read_archive(path, label)
    if md.fmiVersion != "3.0":
        raise InterfaceError(f"{what}: FMI version {md.fmiVersion} is not 3.0")
    check_runnable(what, names, md, fmpy.platform_tuple)
    return md


def check_interface3(md, expected, fmu_label):
    """`master.coupling.simulator.check_interface` for an FMI 3.0 model description: the same checks of names,
    causalities and units (they do not depend on the FMI version; only its version check does)."""
    if md.fmiVersion != "3.0":
        raise InterfaceError(f"{fmu_label}: FMI version {md.fmiVersion} is not 3.0")
    as_checked = copy.copy(md)
    as_checked.fmiVersion = "2.0"
    return check_interface(as_checked, expected, fmu_label)


class FMU3Simulator(FMUInstance):
    """An FMI 3.0 co-simulation FMU instance (a `master.coupling.simulator.Simulator`); the parameters as for
    `master.coupling.simulator.FMUSimulator`."""

    GET_REAL, SET_REAL = "fmi3GetFloat64", "fmi3SetFloat64"
    STATE_CALLS = {"get": ("fmi3GetFMUState", "getFMUState"), "set": ("fmi3SetFMUState", "setFMUState"),
                   "free": ("fmi3FreeFMUState", "freeFMUState")}

    def _value_args(self, buf):
        return buf.vr, buf.n, buf.buf, buf.n  # nValues: one value per scalar

    def __init__(self, path, name, expected):
        md = read_fmu3(path, name)
        super().__init__(name, md, *check_interface3(md, expected, name), path)

    # ------------------------------------------------------------------ lifecycle
    def _logger(self, env, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        self.messages.append(f"[{label}] {text}")

    def instantiate(self, parameters, start_time=0.0):
        """Load, instantiate (logging on, no event mode, no early return), set parameters by name,
        initialise."""
        try:
            self._tmp = unzip = unpacked.acquire(self._path, prefix=f"mbej-{self.name}-")
            self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=unzip,
                                 modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        except Exception as exc:  # noqa: BLE001 - fmpy raises OSError (dlopen: a garbage binary), zip errors, ...
            self.failed = True
            raise FMUError(self.name, "loading the FMU's binary", "failed",
                           self.messages + [f"{type(exc).__name__}: {exc}"]) from None
        try:
            self.fmu.instantiate(loggingOn=True, eventModeUsed=False, earlyReturnAllowed=False,
                                 logMessage=self._logger)
        except Exception as exc:
            self.failed = True
            raise FMUError(self.name, "fmi3InstantiateCoSimulation", "failed", self.messages + [str(exc)]) from None
        self._call("fmi3EnterInitializationMode", self.fmu.enterInitializationMode, None, start_time)
        self.set_parameters(parameters)
        n_before = len(self.messages)
        self._call("fmi3ExitInitializationMode", self.fmu.exitInitializationMode)
        errors = [m for m in self.messages[n_before:] if m.startswith(("[error]", "[fatal]"))]
        if errors:
            raise FMUError(self.name, "fmi3ExitInitializationMode", "error (logged)", errors)
        # the exchange calls of every communication point go to the C functions directly
        funcs = self.fmu._functions
        self._raw = {name: funcs[name] for name in ("fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep")}
        self._comp = self.fmu.component
        self._flags = [fmi3Boolean() for _ in range(3)]
        self._last = fmi3Float64()
        self._out = [ctypes.pointer(f) for f in self._flags] + [ctypes.pointer(self._last)]

    def set_parameters(self, parameters):
        """Set parameters by name (Float64, Int32, Boolean); one the FMU does not have is skipped and
        listed in ``missing_parameters``."""
        setters = {"Float64": (self.fmu.setFloat64, float), "Int32": (self.fmu.setInt32, int),
                   "Boolean": (self.fmu.setBoolean, bool)}
        for name, value in parameters.items():
            v = self.vars.get(name)
            if v is None:
                self.missing_parameters.append(name)
                continue
            if v.causality not in ("parameter", "input"):
                raise InterfaceError(f"{self.name}: {name!r} is not a parameter (causality {v.causality!r})")
            if v.type not in setters:
                raise InterfaceError(f"{self.name}: parameter {name!r} has unsupported type {v.type}")
            fn, conv = setters[v.type]
            self._call(f"fmi3Set{v.type}({name})", fn, [v.valueReference], [conv(value)])

    # ------------------------------------------------------------------ exchange and step
    def do_step(self, t, h):
        if self.failed:
            self._call(f"fmi3DoStep(t={t!r}, h={h!r})", None)
        o = self._out
        res = self._raw["fmi3DoStep"](self._comp, t, h, True, o[0], o[1], o[2], o[3])
        if res > 1:
            self._status(lambda: f"fmi3DoStep(t={t!r}, h={h!r})", res)

    def _free_instance(self):
        self.fmu.fmi3FreeInstance(self.fmu.component)
