"""A step depends on the inputs' values alone, not on how often a host sets them (issue 29).

The vehicle extrapolates its beam inputs (displacement and velocity under each wheel) over a step
from the time they were applied, and re-evaluates its contact when they are; a host that set an
unchanged value again at every step re-applied them, one that did not kept extrapolating from an
older time, and their trajectories parted by up to 7.7e-12.  Now, in the native FMUs
(``fmu_build/fmi/fmu_core.c``) and the PythonFMU ones (``cosim_common/fmi_slave.py``,
``slave_exchange.py``, ``vehicle_fmu/slave.py``) alike, every step applies the inputs as they are at
its start, applied once at that time (a read of the outputs in between applies them already), and
only a new value makes the outputs read next be evaluated again: the hosts get the same bits.
"""
from __future__ import annotations

import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

WHEELS = ("FL", "FR", "RL", "RR")
STEPS, H = 240, 2e-4


def _run(path, every_step, bulk, read_first=False):
    """The vehicle alone from z = -0.2 m: beam inputs that change every 12th step and hold between;
    set at every step (``every_step``) or only when they change; one call for all (``bulk``) or one a
    value; with ``read_first`` the outputs are also read between the set and the step (a feedthrough
    host's order).  Returns the outputs at every step."""
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="v")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["z_start"]], [-0.2])
    fmu.exitInitializationMode()
    ins = [vr[f"{q}_beam_{w}_{i}"] for q in ("y", "v") for w in WHEELS for i in range(1, 6)]
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    rows, last = [], None
    for k in range(STEPS):
        hold = k // 12
        values = list(np.concatenate([-1e-3 * (1 + 0.1 * np.sin(hold + np.arange(20))),
                                      1e-2 * np.cos(hold + np.arange(20))]))
        if every_step or values != last:
            if bulk:
                fmu.setReal(ins, values)
            else:
                for r, v in zip(ins, values):
                    fmu.setReal([r], [v])
            last = values
        if read_first:
            fmu.getReal(outs)
        fmu.doStep(k * H, H)
        rows.append(fmu.getReal(outs))
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return np.array(rows)


@pytest.mark.parametrize("which", ["native", "pythonfmu"])
def test_setting_an_unchanged_input_again_changes_nothing(which, native_fmus, fmus_built):
    path = native_fmus["fmi2"] if which == "native" else fmus_built["vehicle"]
    once = _run(path, every_step=False, bulk=True)
    np.testing.assert_array_equal(_run(path, every_step=True, bulk=True), once)
    np.testing.assert_array_equal(_run(path, every_step=True, bulk=False), once)
    np.testing.assert_array_equal(_run(path, every_step=True, bulk=True, read_first=True), once)
    np.testing.assert_array_equal(_run(path, every_step=False, bulk=True, read_first=True), once)
    # the criterion can fail: inputs held longer do move the trajectory
    assert np.abs(once).max() > 0 and not np.array_equal(once[:, :4], np.repeat(once[:1, :4], STEPS, axis=0))
