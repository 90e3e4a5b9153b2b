"""The native vehicle FMUs at the FMI boundary (issue 19): parameters out of range, a wrong GUID,
calls out of order and bad steps, state bytes of another build, edited or foreign, null instances
and callbacks, FMI 3.0 modes it does not have: each the status FMI prescribes and the message the
FMU logs, never a crash.
"""
from __future__ import annotations

import ctypes
import math
import struct
from pathlib import Path

import pytest

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Slave



from native_fmu_helpers import ERROR, Inst, _status, unpacked  # noqa: F401  (unpacked: a fixture)


# --------------------------------------------------------------------------- errors at the boundary
@pytest.mark.parametrize("key", ["fmi2", "fmi3"])
@pytest.mark.parametrize("params,text", [
    ({"m_C": -1.0}, "parameter m_C = -1.0 is out of range: it must be > 0 kg"),
    ({"dt": 2e-3}, "parameter dt = 0.002 is out of range: it must be in (0, 0.001] s"),
    ({"a_s": 0.6}, "parameter a_s = 0.6 is out of range: it must be < r0 = 0.5425 m"),
    ({"bridging": 1.5}, "parameter bridging = 1.5 is out of range: it must be in [0, 1]"),
])
def test_a_parameter_out_of_range_fails_exit_initialization_mode(native_fmus, unpacked, key, params, text):
    """fmi2/3ExitInitializationMode returns Error and logs the parameter with its allowed range (the
    pythonfmu FMU could only log it and refuse the steps); the instance is then in the Error state."""
    inst = Inst(native_fmus[key], unpacked[key])
    with pytest.raises(FMICallException) as e:
        inst.init(**params)
    assert _status(e) == ERROR
    assert any(cat == "logStatusError" and text in m for cat, m in inst.errors()), inst.log
    with pytest.raises(FMICallException) as e:
        inst.step(0.0, 1e-4)
    assert _status(e) == ERROR and "not allowed in the Error state" in inst.errors()[-1][1]
    inst.free()


@pytest.mark.parametrize("key", ["fmi2", "fmi3"])
def test_a_wrong_guid_gets_no_instance_and_a_message(native_fmus, unpacked, key):
    """fmi2Instantiate / fmi3InstantiateCoSimulation with another GUID (instantiation token): NULL, and
    one error message, with a category, naming both tokens."""
    md = read_model_description(str(native_fmus[key]))
    log = []
    logger = lambda *a: log.append((a[-3], a[-2], a[-1].decode()))  # noqa: E731  (..., status, category, message)
    args = dict(guid="{wrong}", unzipDirectory=unpacked[key], modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName="veh")
    if key == "fmi3":
        fmu = FMU3Slave(**args)
        with pytest.raises(Exception, match="Failed to instantiate"):
            fmu.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg: logger(status, cat, msg))
    else:
        fmu = FMU2Slave(**args)
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: logger(status, cat, msg))
        cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
        with pytest.raises(Exception, match="Failed to instantiate"):
            fmu.instantiate(callbacks=cb, loggingOn=True)
    assert len(log) == 1 and log[0][0] == ERROR and log[0][1] == b"logStatusError", log
    assert "'{wrong}'" in log[0][2] and md.guid in log[0][2], log


@pytest.mark.parametrize("key", ["fmi2", "fmi3"])
def test_calls_out_of_order_and_bad_steps_are_errors(native_fmus, unpacked, key):
    inst = Inst(native_fmus[key], unpacked[key])
    with pytest.raises(FMICallException) as e:   # before initialisation
        inst.step(0.0, 1e-4)
    assert _status(e) == ERROR and "not allowed in the Instantiated state" in inst.errors()[-1][1]
    with pytest.raises(FMICallException) as e:
        inst.fmu.exitInitializationMode()
    assert _status(e) == ERROR and "ExitInitializationMode: not allowed" in inst.errors()[-1][1]
    with pytest.raises(FMICallException) as e:   # an output has no value yet
        inst.get(["F_FL"])
    assert _status(e) == ERROR
    inst.init(z_start=-0.2)
    for h in (0.0, -1e-4, math.nan, math.inf):
        with pytest.raises(FMICallException) as e:
            inst.step(0.0, h)
        assert _status(e) == ERROR and "it must be a positive finite number" in inst.errors()[-1][1]
    with pytest.raises(FMICallException) as e:   # not the FMU's time
        inst.step(1e-3, 1e-4)
    assert _status(e) == ERROR and "the FMU is at t = 0 s" in inst.errors()[-1][1]
    with pytest.raises(FMICallException) as e:   # a fixed parameter after initialisation
        inst.set(m_C=1.0)
    assert _status(e) == ERROR and "parameter m_C is fixed" in inst.errors()[-1][1]
    with pytest.raises(FMICallException) as e:   # an output
        inst.set(F_FL=1.0)
    assert _status(e) == ERROR and "F_FL is an output" in inst.errors()[-1][1]
    with pytest.raises(FMICallException) as e:   # a Boolean through the Real call
        inst.set_many(["belt"], [0.0])
    assert _status(e) == ERROR and "is not a" in inst.errors()[-1][1]
    assert inst.get(["m_C"])[0] == 15600.0
    n_errors = len(inst.errors())
    inst.step(0.0, 1e-4)   # nothing of the refused calls changed the instance
    assert len(inst.errors()) == n_errors
    assert all(cat is not None for cat, _ in inst.errors())
    inst.free()


def _fnv1a(data):
    h = 1469598103934665603
    for b in data:
        h = ((h ^ b) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


@pytest.mark.parametrize("key", ["fmi2", "fmi3"])
def test_state_bytes_of_another_build_changed_or_foreign_are_refused(native_fmus, unpacked, fmus_built, key):
    inst = Inst(native_fmus[key], unpacked[key]).init()
    f = inst.fmu
    blob = f.serializeFMUState(f.getFMUState()) if inst.v3 else f.serializeFMUstate(f.getFMUstate())
    deser = f.deserializeFMUState if inst.v3 else f.deSerializeFMUstate
    assert blob[:8] == b"MBEJNATV"
    other_build = bytearray(blob)
    other_build[80:96] = b"0badc0de0badc0de"                            # the build id field
    other_build[-8:] = struct.pack("<Q", _fnv1a(bytes(other_build[:-8])))  # with a valid checksum
    changed = bytearray(blob)
    changed[len(blob) // 2] ^= 1
    py = Inst(fmus_built["vehicle"], extract(str(fmus_built["vehicle"]))) if key == "fmi2" else None
    foreign = py.fmu.serializeFMUstate(py.fmu.getFMUstate()) if py else b"MBEJSTAT" + bytes(100)
    for what, data, text in (("another build", other_build, "saved by MbejVehicleNative build '0badc0de0badc0de', "
                                                              "this is build"),
                             ("one bit changed", changed, "checksum does not match"),
                             ("truncated", blob[:-9], "truncated"),
                             ("pythonfmu's", foreign, "no MBEJNATV header")):
        with pytest.raises(FMICallException) as e:
            deser(bytes(data))
        assert _status(e) == ERROR, what
        assert text in inst.errors()[-1][1], (what, inst.errors()[-1])
    deser(blob)  # the bytes themselves are fine
    if py:
        py.free()
    inst.free()


@pytest.mark.parametrize("key", ["fmi2", "fmi3"])
@pytest.mark.parametrize("field,value,text", [("NSEG", 99.0, "its surface has 99 segments"),
                                              ("DT", 0.0, "its internal step is 0 s")])
def test_state_bytes_edited_with_a_valid_checksum_are_refused_by_the_models_check(native_fmus, unpacked, key, field,
                                                                                   value, text):
    """The checksum tells accidents, not edits: a state whose segment count indexes past the model's
    arrays (a stack overflow in the contact) or whose step is 0 is refused by the model's structure
    check, and the host's state object is left as it was."""
    from vehicle_fmu import layout

    inst = Inst(native_fmus[key], unpacked[key]).init()
    f = inst.fmu
    get, ser = (f.getFMUState, f.serializeFMUState) if inst.v3 else (f.getFMUstate, f.serializeFMUstate)
    deser = f.deserializeFMUState if inst.v3 else f.deSerializeFMUstate
    live = get()
    blob = ser(live)
    head = 8 + 4 + 4 + 64 + 64 + 16
    n_par, n_pub = struct.unpack("<II", blob[152:160])[1], struct.unpack("<I", blob[152:156])[0]
    values = head + (4 * 4 + 8 + 8 + 1024) + 8 * (n_par + n_pub)  # Saved after its magic: ints, t0, applied_at, reason, arrays
    at = values + 8 * layout.OFFSET[field]
    edited = bytearray(blob)
    edited[at:at + 8] = struct.pack("<d", value)
    edited[-8:] = struct.pack("<Q", _fnv1a(bytes(edited[:-8])))
    with pytest.raises(FMICallException) as e:
        deser(bytes(edited))
    assert _status(e) == ERROR and text in inst.errors()[-1][1], inst.errors()[-1]
    assert ser(live) == blob  # (a refused state did not overwrite one)
    inst.free()


def _raw(unzipped, key):
    md = read_model_description(str(Path(unzipped) / "modelDescription.xml"))
    import fmpy
    folder = fmpy.platform if key == "fmi2" else fmpy.platform_tuple
    return ctypes.CDLL(str(Path(unzipped) / "binaries" / folder / f"{md.coSimulation.modelIdentifier}.so")), md


def test_null_instance_and_null_callbacks_do_not_crash(native_fmus, unpacked):
    """Every call on a NULL instance returns Error; fmi2Instantiate without callbacks (nothing to log
    with) and with callbacks lacking allocateMemory (logged, with a category) returns NULL."""
    lib, md = _raw(unpacked["fmi2"], "fmi2")
    lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_void_p,
                                    ctypes.c_int, ctypes.c_int]
    lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    vr = (ctypes.c_uint * 1)(0)
    val = (ctypes.c_double * 1)()
    assert lib.fmi2DoStep(None, 0.0, 1e-4, 1) == ERROR
    assert lib.fmi2GetReal(None, vr, 1, val) == ERROR
    assert lib.fmi2SetReal(None, vr, 1, val) == ERROR
    assert lib.fmi2ExitInitializationMode(None) == ERROR
    assert lib.fmi2Terminate(None) == ERROR
    assert lib.fmi2GetFMUstate(None, ctypes.byref(ctypes.c_void_p())) == ERROR
    lib.fmi2FreeInstance(None)
    guid = md.guid.encode()
    assert lib.fmi2Instantiate(b"v", 1, guid, b"", None, 0, 1) is None
    log = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: log.append((status, cat, msg.decode())))
    cb.freeMemory = defaultCallbacks.freeMemory   # no allocateMemory
    assert lib.fmi2Instantiate(b"v", 1, guid, b"", ctypes.byref(cb), 0, 1) is None
    assert log and log[-1][1] == b"logStatusError" and "allocateMemory" in log[-1][2], log
    log.clear()
    assert lib.fmi2Instantiate(None, 1, guid, b"", ctypes.byref(cb), 0, 1) is None   # no instance name
    assert log and log[-1][1] == b"logStatusError"
    lib3, _ = _raw(unpacked["fmi3"], "fmi3")
    lib3.fmi3DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool] + \
        [ctypes.c_void_p] * 4
    assert lib3.fmi3DoStep(None, 0.0, 1e-4, True, None, None, None, None) == ERROR
    assert lib3.fmi3GetFloat64(None, vr, 1, val, 1) == ERROR
    lib3.fmi3FreeInstance(None)


def test_fmi3_refuses_event_mode_and_arrays_it_does_not_have(native_fmus, unpacked):
    md = read_model_description(str(native_fmus["fmi3"]))
    log = []
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unpacked["fmi3"], modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="veh")
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate(loggingOn=True, eventModeUsed=True,
                        logMessage=lambda env, status, cat, msg: log.append((status, cat, msg.decode())))
    assert log and log[-1][0] == ERROR and b"logStatusError" == log[-1][1] and "no event mode" in log[-1][2]
    inst = Inst(native_fmus["fmi3"], unpacked["fmi3"]).init()
    vr = (ctypes.c_uint * 2)(inst.vr["F_FL"], inst.vr["F_FR"])
    val = (ctypes.c_double * 2)()
    assert inst.fmu._functions["fmi3GetFloat64"](inst.fmu.component, vr, 2, val, 1) == ERROR  # 1 value for 2
    assert "every variable of this FMU is a scalar" in inst.errors()[-1][1]
    with pytest.raises(FMICallException):
        inst.fmu.enterEventMode()
    inst.free()


