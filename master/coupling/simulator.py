"""One FMU instance behind the small simulator interface the coupling algorithms use.

`Simulator` is that interface (a protocol: ``bind``, ``get``, ``set``, ``do_step``, ``get_state``,
``set_state``, ``free_state``, ``failed``); `FMUSimulator` implements it over fmpy's
``FMU2Slave``.  The master knows an FMU only through its model description: variables are
looked up by name, checked against the causality and unit the master expects, and exchanged
through prebuilt ctypes arrays (one get or set call per `contract.SignalBuffer` per communication
point).

Failure rules (FMI 2.0's status rules; pythonfmu's behaviour in tests/test_fmus.py): any call
that returns error or fatal raises `FMUError` with the FMU's own logged messages; after that the instance is only ever freed
(another call on a failed pythonfmu instance can crash the host).
"""
from __future__ import annotations

import os
from typing import Protocol

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Real,
                       fmi2ValueReference)

from master.coupling import unpacked
from master.coupling.contract import Layout, SignalBuffer

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


class InterfaceError(ValueError):
    """An FMU does not offer the interface the master expects (the message names the variable)."""


class SimulatorError(RuntimeError):
    """A simulator failed during a run (an FMU's error status, the in-process physics' numerical
    failure): the run ends with this message, the points so far kept."""


class FMUError(SimulatorError):
    """An FMI call failed; ``messages`` holds what the FMU logged."""

    def __init__(self, name, call, status, messages):
        text = "; ".join(_plain(m) for m in messages[-5:]) or "(the FMU logged nothing)"
        super().__init__(f"FMU {name!r}: {call} {'failed' if status == 'failed' else f'returned {status}'}: {text}")
        self.fmu_name, self.call, self.status, self.messages = name, call, status, list(messages)

    def __reduce__(self):  # picklable across a process pool (cls(*args) would lack arguments)
        return type(self), (self.fmu_name, self.call, self.status, self.messages)


# pythonfmu's words for a slave it cannot load -> what they mean to a user
_PLAIN = {"Fatal py exception encountered: [ctor] findClass": "the FMU's Python slave module (resources/) could "
                                                               "not be loaded: pythonfmu's import of it raised"}


def _plain(message):
    for jargon, plain in _PLAIN.items():
        message = message.replace(jargon, plain)
    return message


def _unit(v):
    return v.unit if v.unit is not None else (v.declaredType.unit if v.declaredType is not None else None)


def _release_pythonfmu_state(dll):
    """A foreign FMU built with pythonfmu 0.7 corrupts the heap at process exit (PythonFMU issue
    #229: its static interpreter state is destroyed by the exit handlers, then reset again by its
    destructor function ``finalizePythonInterpreter``, which decrements the freed block; ~1 run
    in 50 then aborts with "corrupted double-linked list" after the results were printed).
    Calling that function once after freeing the instance releases the state properly (its
    thread is joined; in a Python host nothing else happens) and leaves nothing for exit.  Our
    own FMUs' loader does this itself (fmu_build/fmi_loader/loader.c) and exports no such symbol."""
    try:
        release = dll.finalizePythonInterpreter
    except AttributeError:
        return
    release.restype = None
    release.argtypes = []
    release()


_PARSED = {}  # (file identity) -> fmpy ModelDescription: `model_description`
_PARSED_MAX = 16


def model_description(path):
    """fmpy's ``read_model_description(path, validate=False)``, parsed once per file: a study's
    worker opens the same two FMUs for every crossing, and each was parsed twice per crossing
    (its FMI version, then its variables: 16 ms a parse under the profiler).  Keyed by the
    file's identity (device, inode, size, modification time), so a rebuilt FMU is parsed again.
    The object is shared: the master only reads it."""
    st = os.stat(path)
    key = (os.path.realpath(path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
    md = _PARSED.get(key)
    if md is None:
        md = read_model_description(str(path), validate=False)
        if len(_PARSED) >= _PARSED_MAX:
            _PARSED.clear()
        _PARSED[key] = md
    return md


def read_archive(path, label):
    """(``what``, member names, model description) of an FMU file, after the checks every FMI
    version shares: a regular file of bounded size, a zip archive, a modelDescription.xml that
    parses, no member an unpacker could write outside its folder or onto a device
    (`master.inputs.files`).  InterfaceError naming the file (``what``: "<label> FMU '<path>'") and
    what is wrong otherwise; reads the archive's directory and the model description only."""
    import zipfile

    from master.inputs.files import MAX_ARCHIVE_BYTES, InputFileError, check_input_file, check_members

    path = str(path)
    what = f"{label} FMU {path!r}"
    try:
        check_input_file(path, f"{label} FMU", MAX_ARCHIVE_BYTES, "an FMU file")  # no FIFO, device, folder
        with zipfile.ZipFile(path) as zf:
            names = set(check_members(zf, what))  # no member outside the folder it is unpacked into
    except InputFileError as exc:
        raise InterfaceError(str(exc)) from None
    except (zipfile.BadZipFile, EOFError):
        raise InterfaceError(f"{what} is not an FMU: not a zip archive (or a truncated one)") from None
    except OSError as exc:
        raise InterfaceError(f"{what} cannot be read: {exc.strerror or exc}") from None
    if "modelDescription.xml" not in names:
        raise InterfaceError(f"{what} is not an FMU: the archive has no modelDescription.xml")
    try:
        md = model_description(path)
    except Exception as exc:  # noqa: BLE001 - fmpy raises zip, XML and plain errors alike
        raise InterfaceError(f"{what}: its modelDescription.xml cannot be read: {type(exc).__name__}: {exc}") from None
    return what, names, md


def check_runnable(what, names, md, platform_folder):
    """InterfaceError unless the FMU has a co-simulation part, its binary in
    ``binaries/<platform_folder>/`` and, built with pythonfmu, its resources/."""
    import fmpy

    if md.coSimulation is None:
        raise InterfaceError(f"{what}: {md.modelName!r} is not a co-simulation FMU")
    binary = f"binaries/{platform_folder}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    if binary not in names:
        raise InterfaceError(f"{what} has no binary for this platform ({binary} is missing)")
    if "PythonFMU" in (md.generationTool or "") and "resources/slavemodule.txt" not in names:
        # pythonfmu's library dereferences what it reads from resources/ unchecked: a SIGSEGV, no message
        raise InterfaceError(f"{what} is a PythonFMU FMU without its resources/ (resources/slavemodule.txt is "
                             f"missing): its binary would crash the host; rebuild it")


def read_fmu(path, label):
    """The model description of an FMU file this platform can run (`read_archive`, `check_runnable`
    for ``binaries/linux64/<modelIdentifier>.so`` here); InterfaceError naming the file and what is
    wrong otherwise."""
    import fmpy

    what, names, md = read_archive(path, label)
    check_runnable(what, names, md, fmpy.platform)
    return md


def check_interface(md, expected, fmu_label):
    """Check a model description against the variables the master exchanges.

    Parameters
    ----------
    md : fmpy.model_description.ModelDescription
    expected : dict
        name -> (causality, unit or None, required).  A required variable that is missing is an
        error; an optional one is only reported.
    fmu_label : str
        Name for messages.

    Returns
    -------
    by_name : dict
        name -> ScalarVariable of every variable of the FMU.
    missing : list of str
        The optional variables the FMU does not have.
    """
    if md.coSimulation is None:
        raise InterfaceError(f"{fmu_label}: {md.modelName!r} is not a co-simulation FMU")
    if md.fmiVersion != "2.0":
        raise InterfaceError(f"{fmu_label}: FMI version {md.fmiVersion} is not 2.0")
    by_name = {v.name: v for v in md.modelVariables}
    missing = []
    for name, (causality, unit, required) in expected.items():
        v = by_name.get(name)
        if v is None:
            if required:
                raise InterfaceError(f"{fmu_label} ({md.modelName}): variable {name!r} is missing")
            missing.append(name)
            continue
        if v.causality != causality:
            raise InterfaceError(f"{fmu_label} ({md.modelName}): variable {name!r} has causality "
                                 f"{v.causality!r}, expected {causality!r}")
        # an FMU that declares no unit is taken to exchange SI values (as FMI's default unit is
        # "no unit given"); a unit declared must be the one the master exchanges
        if unit is not None and _unit(v) is not None and _unit(v) != unit:
            raise InterfaceError(f"{fmu_label} ({md.modelName}): variable {name!r} has unit {_unit(v)!r}, "
                                 f"expected {unit!r}")
    return by_name, missing


class Simulator(Protocol):
    """What a coupling algorithm needs of a simulator (an FMU instance, or a fake in the tests).

    ``bind(layout)`` returns the `contract.SignalBuffer` whose flat buffer ``get`` fills and ``set``
    writes, in one call each; ``do_step(t, h)`` advances from t to t + h; ``get_state`` /
    ``set_state`` / ``free_state`` save and restore the whole state; ``failed`` is true once a
    call failed (after that only freeing is allowed).  Every call that fails raises `FMUError`.
    """

    name: str
    failed: bool

    def bind(self, layout: Layout) -> SignalBuffer: ...
    def get(self, signals: SignalBuffer): ...
    def set(self, signals: SignalBuffer): ...
    def do_step(self, t: float, h: float): ...
    def get_state(self): ...
    def set_state(self, state): ...
    def free_state(self, state): ...


class _RealBuffer:
    """Prebuilt value references and a ctypes value buffer for a list of Real variables."""

    def __init__(self, variables):
        n = len(variables)
        self.n = n
        self.vr = (fmi2ValueReference * n)(*[v.valueReference for v in variables])
        self.buf = (fmi2Real * n)()
        self.values = np.ctypeslib.as_array(self.buf)  # numpy view of the buffer (no copy)


class FMUInstance:
    """What an FMU instance of either FMI version does alike: calls that mark it failed and raise
    `FMUError` with what it logged (`_call`, `_status`), the temporary folder it is unpacked into,
    and `free` (terminate if healthy, free the instance, unload the library, remove the folder;
    never raises).  Subclasses set ``fmu`` and give `_free_instance`."""

    def __init__(self, name, md, vars_, missing, path):
        self.name, self.md, self.vars, self.missing = name, md, vars_, missing
        self.missing_parameters = []
        self.messages = []
        self.failed = False
        self.fmu = None
        self._tmp = None   # the folder it is unpacked into (`unpacked.acquire`), shared by the file's instances
        self._path = str(path)

    def _call(self, what, fn, *args):
        if self.failed:
            raise FMUError(self.name, what, "refused", self.messages + ["instance failed before; not called again"])
        try:
            return fn(*args)
        except FMICallException as exc:
            self.failed = True
            status = str(exc).rsplit("(", 1)[-1].rstrip(").")
            raise FMUError(self.name, what, status, self.messages) from None
        except Exception as exc:  # a failure of fmpy itself: treat the instance as failed
            self.failed = True
            raise FMUError(self.name, what, type(exc).__name__, self.messages + [str(exc)]) from None

    def _status(self, what, res):
        """After a raw call returned ``res`` > warning: the instance failed (FMUError)."""
        self.failed = True
        label = _STATUS[res] if 0 <= res < len(_STATUS) else str(res)
        raise FMUError(self.name, what() if callable(what) else what, label, self.messages)

    # the calls that differ by FMI version (the FMI 2.0 ones here; FMU3Simulator sets its own)
    GET_REAL, SET_REAL = "fmi2GetReal", "fmi2SetReal"  # the raw calls that read and write the Real signals
    STATE_CALLS = {"get": ("fmi2GetFMUstate", "getFMUstate"), "set": ("fmi2SetFMUstate", "setFMUstate"),
                   "free": ("fmi2FreeFMUstate", "freeFMUstate")}  # name in messages, fmpy's method

    def _value_args(self, buf):
        """The arguments after the instance of a raw get or set of ``buf`` (FMI 3.0 adds nValues)."""
        return buf.vr, buf.n, buf.buf

    def bind(self, layout: Layout) -> SignalBuffer:
        """`SignalBuffer` of a layout over a prebuilt ctypes buffer (one get/set call each)."""
        buf = _RealBuffer([self.vars[n] for n in layout.names])  # (FMI 3.0's value references, Float64: the same C types)
        sig = SignalBuffer(layout, buf.values)
        sig._fmi = self._value_args(buf)
        return sig

    def get(self, sig: SignalBuffer):
        """Read the signals into their buffer; returns the flat values."""
        if self.failed:
            self._call(self.GET_REAL, None)
        res = self._raw[self.GET_REAL](self._comp, *sig._fmi)
        if res > 1:
            self._status(self.GET_REAL, res)
        return sig.values

    def set(self, sig: SignalBuffer):
        """Write the signals from their buffer."""
        if self.failed:
            self._call(self.SET_REAL, None)
        res = self._raw[self.SET_REAL](self._comp, *sig._fmi)
        if res > 1:
            self._status(self.SET_REAL, res)

    def _state_call(self, which, *args):
        name, method = self.STATE_CALLS[which]
        return self._call(name, getattr(self.fmu, method), *args)

    def get_state(self):
        return self._state_call("get")

    def set_state(self, state):
        self._state_call("set", state)

    def free_state(self, state):
        self._state_call("free", state)

    def _free_instance(self):
        raise NotImplementedError

    def free(self):
        """Terminate (if healthy) and free the instance; never raises, never calls a failed instance
        other than freeInstance."""
        if self.fmu is not None:
            if not self.failed:
                try:
                    self.fmu.terminate()
                except Exception as exc:  # noqa: BLE001 - report and go on freeing
                    self.messages.append(f"[master] terminate failed: {exc}")
            try:
                self._free_instance()
            except Exception as exc:  # noqa: BLE001
                self.messages.append(f"[master] freeInstance failed: {exc}")
            try:
                self.fmu.freeLibrary()
            except Exception as exc:  # noqa: BLE001
                self.messages.append(f"[master] unloading the FMU's library failed: {exc}")
            self.fmu = None
        if self._tmp is not None:
            unpacked.release(self._tmp)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()
        return False


class FMUSimulator(FMUInstance):
    """An FMU instance: instantiate, parameterise, step, exchange, save/restore, free (a `Simulator`).

    Parameters
    ----------
    path : str or Path
        The .fmu file.
    name : str
        Instance name (also used in messages).
    expected : dict
        name -> (causality, unit, required) the master exchanges (`contract.expected_variables`);
        checked before anything is loaded.  ``missing`` lists the optional ones the FMU lacks.
    """

    def __init__(self, path, name, expected):
        md = read_fmu(path, name)
        super().__init__(name, md, *check_interface(md, expected, name), path)

    # ------------------------------------------------------------------ lifecycle
    def _logger(self, env, instance, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        self.messages.append(f"[{label}] {text}")

    def instantiate(self, parameters, start_time=0.0):
        """Load, instantiate (logging on), set parameters by name, initialise."""
        cs = self.md.coSimulation
        try:
            self._tmp = unzip = unpacked.acquire(self._path, prefix=f"mbej-{self.name}-")
            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip, modelIdentifier=cs.modelIdentifier,
                                 instanceName=self.name)
        except Exception as exc:  # noqa: BLE001 - fmpy raises OSError (dlopen: a garbage binary), zip errors, ...
            self.failed = True
            raise FMUError(self.name, "loading the FMU's binary", "failed",
                           self.messages + [f"{type(exc).__name__}: {exc}"]) from None
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._logger)
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        self._callbacks = cb  # keep the ctypes callbacks alive
        try:
            self.fmu.instantiate(callbacks=cb, loggingOn=True)
        except Exception as exc:
            self.failed = True
            raise FMUError(self.name, "fmi2Instantiate", "failed", self.messages + [str(exc)]) from None
        self._call("fmi2SetupExperiment", self.fmu.setupExperiment, None, start_time)
        self._call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)
        self.set_parameters(parameters)
        n_before = len(self.messages)
        self._call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)
        # a pythonfmu FMU cannot fail this call without damaging the host (see FMI_NOTES): ours
        # log the error and refuse to step, so an error logged here is a failed initialisation
        errors = [m for m in self.messages[n_before:] if m.startswith(("[error]", "[fatal]"))]
        if errors:
            raise FMUError(self.name, "fmi2ExitInitializationMode", "error (logged)", errors)
        # the exchange calls of every communication point go to the C functions directly (fmpy's
        # wrapper around each costs a few microseconds a call); statuses are checked here
        funcs = self.fmu._functions
        self._raw = {name: funcs[name] for name in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep")}
        self._comp = self.fmu.component

    def set_parameters(self, parameters):
        """Set parameters by name; one the FMU does not have is skipped and listed in
        ``missing_parameters`` (a foreign FMU may lack ours)."""
        for name, value in parameters.items():
            v = self.vars.get(name)
            if v is None:
                self.missing_parameters.append(name)
                continue
            if v.causality not in ("parameter", "input"):
                raise InterfaceError(f"{self.name}: {name!r} is not a parameter (causality {v.causality!r})")
            vr = [v.valueReference]
            if v.type == "Real":
                self._call(f"fmi2SetReal({name})", self.fmu.setReal, vr, [float(value)])
            elif v.type == "Integer":
                self._call(f"fmi2SetInteger({name})", self.fmu.setInteger, vr, [int(value)])
            elif v.type == "Boolean":
                self._call(f"fmi2SetBoolean({name})", self.fmu.setBoolean, vr, [bool(value)])
            else:
                raise InterfaceError(f"{self.name}: parameter {name!r} has unsupported type {v.type}")

    def do_step(self, t, h):
        if self.failed:
            self._call(f"fmi2DoStep(t={t!r}, h={h!r})", None)
        res = self._raw["fmi2DoStep"](self._comp, t, h, 1)
        if res > 1:
            self._status(lambda: f"fmi2DoStep(t={t!r}, h={h!r})", res)

    def _free_instance(self):
        try:
            self.fmu.fmi2FreeInstance(self.fmu.component)
        finally:
            _release_pythonfmu_state(self.fmu.dll)
