"""What test_fmus.py and test_fmus_state.py share."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2CallbackFunctions,  # noqa: E402
                       fmi2CallbackLoggerTYPE)

from mbej_fmu import interface as mbej_if  # noqa: E402
from vehicle_fmu import interface as veh_if  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
H = 1e-4          # communication step [s] (2 internal steps of 5e-5 s)
RTOL = 1e-12      # FMU vs physics called directly, relative to each output's max |value|
FAST_MBEJ = {"f_cut": 1500.0}  # fewer modes where the MBEJ is only a test object [Hz]


@pytest.fixture(scope="session")
def fmus(fmus_built, tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus_x")
    return {k: {"path": p, "md": read_model_description(str(p)),
                "dir": extract(str(p), str(out / f"{k}_x"))} for k, p in fmus_built.items()}


class Instance:
    """One fmpy FMU2Slave instance with a log collector and name-based access."""

    def __init__(self, fmu, name="inst"):
        md = fmu["md"]
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.log = []

        def logger(env, instance, status, category, message):
            self.log.append((status, message.decode(errors="replace")))

        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(logger)
        self._cb.allocateMemory = defaultCallbacks.allocateMemory
        self._cb.freeMemory = defaultCallbacks.freeMemory
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmu["dir"],
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._cb, loggingOn=True)

    def init(self, **params):
        f = self.fmu
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        for k, v in params.items():
            ref = [self.vr[k]]
            {"Real": f.setReal, "Integer": f.setInteger, "Boolean": f.setBoolean}[self.types[k]](ref, [v])
        f.exitInitializationMode()
        return self

    def refs(self, names):
        return [self.vr[n] for n in names]

    def messages(self):
        return " | ".join(m for _, m in self.log)

    def free(self):
        self.fmu.freeInstance()


def _vehicle_sources(v):
    v.evaluate()
    return {"F_beam": v.F_beam, "F_tire": v.F_tire, "z_front": v.z_front, "z_rear": v.z_rear,
            "x_wheels": v.x_wheels, "y_C": v.y_C, "theta_C": v.theta_C, "phi_C": v.phi_C,
            "y_w": v.y_w, "acc_w": v.acc_w, "a_patch": v.a_patch, "f_b": v.f_b}


def _mbej_sources(s):
    F_H, F_0 = s.bearing_forces()
    pad_H = np.zeros((mbej_if.N_XB_OUT, 5))
    pad_0 = np.zeros((mbej_if.N_XB_OUT, 2))
    pad_H[:len(F_H)], pad_0[:len(F_0)] = F_H, F_0
    pad_M, pad_s = np.zeros((mbej_if.N_XB_OUT, 5)), np.zeros((mbej_if.N_XB_OUT, 5))
    pad_M[:len(F_H)], pad_s[:len(F_H)] = s.weld_moments(), s.weld_stresses()
    return {"y": s.y, "ydot": s.ydot, "y_mon": s.y_monitor, "F_H": pad_H, "F_box": pad_0,
            "M": pad_M, "sigma": pad_s}


def _moving_load(n):
    """A prescribed moving load (4, 5) [N] at step n: each axle's wheels cross CB 1..5."""
    F = np.zeros((4, 5))
    z = -0.1 + 16.67 * n * H                  # a front-axle position [m]
    tops = np.array([(i * 0.06 + (i - 1) * 0.08, i * 0.14) for i in range(1, 6)])
    for w, zw in enumerate((z, z, z - 0.3, z - 0.3)):
        on = (zw > tops[:, 0] - 0.1) & (zw < tops[:, 1] + 0.1)
        F[w, on] = (3e4 if w < 2 else 5.6e4) * (1 + 0.2 * np.sin(40 * n * H + w))
    return F


def _beam_signal(n):
    """Small prescribed beam motion (y (4, 5) [m], v (4, 5) [m/s]) at step n."""
    t = n * H
    k = np.arange(20).reshape(4, 5)
    return 1e-3 * np.sin(60 * t + k), 60e-3 * np.cos(60 * t + k)


def _drive(inst, kind, n_from, n_to):
    f = inst.fmu
    iface = veh_if.INTERFACE if kind == "vehicle" else mbej_if.INTERFACE
    outs = inst.refs(r.name for r in iface.outputs)
    if kind == "vehicle":
        ins = inst.refs(r.name for r in iface.inputs)
    else:
        ins = inst.refs(r.name for r in iface.inputs[:20])
    rows = []
    for n in range(n_from, n_to):
        if kind == "vehicle":
            y, v = _beam_signal(n)
            f.setReal(ins, list(np.concatenate([y.ravel(), v.ravel()]) * 0.5))
        else:
            f.setReal(ins, list(_moving_load(n).ravel()))
        f.doStep(n * H, H)
        rows.append(f.getReal(outs))
    return np.array(rows)
