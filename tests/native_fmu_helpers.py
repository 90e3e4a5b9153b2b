"""What the native vehicle FMU tests share: the constants, the unpacked FMUs, an instance driven
through fmpy (`Inst`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Slave

from vehicle_fmu.interface import INTERFACE
from vehicle_fmu.params import RunParams

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "data" / "golden_0dec72c"
OK, WARNING, DISCARD, ERROR, FATAL = range(5)
DT = RunParams().dt
RTOL = 1e-12  # the bound (see the module docstring)
WHEELS = ("FL", "FR", "RL", "RR")
BEAM_IN = [f"{q}_{w}_{i}" for q in ("y_beam", "v_beam") for w in WHEELS for i in range(1, 6)]
OUTPUTS = [r.name for r in INTERFACE.outputs]


@pytest.fixture(scope="module")
def unpacked(native_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("native")
    return {k: extract(str(native_fmus[k]), str(out / k)) for k in ("fmi2", "fmi3")}


class Inst:
    """One instance of an FMU in fmpy (FMI 2.0 or 3.0), logging on, messages collected, values by name."""

    def __init__(self, path, unzip, name="veh", guid=None):
        self.md = read_model_description(str(path))
        self.v3 = self.md.fmiVersion == "3.0"
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log = []
        cls = FMU3Slave if self.v3 else FMU2Slave
        self.fmu = cls(guid=guid or self.md.guid, unzipDirectory=unzip,
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if self.v3:
            self.fmu.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg: self.log.append(
                (status, cat.decode() if cat else None, msg.decode())))
        else:
            self._cb = fmi2CallbackFunctions()
            self._cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: self.log.append(
                (status, cat.decode() if cat else None, msg.decode())))
            self._cb.allocateMemory, self._cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
            self.fmu.instantiate(callbacks=self._cb, loggingOn=True)

    def init(self, **params):
        if self.v3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.set(**params)
        self.fmu.exitInitializationMode()
        return self

    def set(self, **values):
        for k, v in values.items():
            if isinstance(v, bool):
                self.fmu.setBoolean([self.vr[k]], [v])
            elif self.v3:
                self.fmu.setFloat64([self.vr[k]], [float(v)])
            else:
                self.fmu.setReal([self.vr[k]], [float(v)])

    def set_many(self, names, values):
        (self.fmu.setFloat64 if self.v3 else self.fmu.setReal)([self.vr[n] for n in names], list(values))

    def get(self, names):
        return np.array((self.fmu.getFloat64 if self.v3 else self.fmu.getReal)([self.vr[n] for n in names]))

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def errors(self):
        return [(cat, m) for s, cat, m in self.log if s >= ERROR]

    def free(self):
        self.fmu.freeInstance()


def _status(exc_info):
    return exc_info.value.status


