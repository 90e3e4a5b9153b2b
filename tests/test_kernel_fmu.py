"""The compiled vehicle kernel inside the pythonfmu vehicle FMU (issue 12): the FMU ships it and uses
it, and equals its pure-Python fallback; an FMU built without a compiler runs on Python and says so.
"""
from __future__ import annotations

import shutil
import time


import numpy as np
import pytest

from vehicle_fmu import kernel
from vehicle_fmu.params import G

RTOL = 1e-12  # the bound, relative to each quantity's scale (accelerations: to g)


# --------------------------------------------------------------------------- in the FMU
def _output_names(path):
    from fmpy import read_model_description
    return [v.name for v in read_model_description(str(path)).modelVariables if v.causality == "output"]


def _vehicle_fmu_run(path, n_steps, logs):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path))

    def logger(env, instance, status, category, message):
        logs.append(message.decode(errors="replace"))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
    t0 = time.perf_counter()
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="veh")
    fmu.instantiate(callbacks=cb, loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr["z_start"]], [-0.2])
    fmu.exitInitializationMode()
    t_init = time.perf_counter() - t0
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    ins = [vr[f"y_beam_{w}_{i}"] for w in ("FL", "FR", "RL", "RR") for i in range(1, 6)]
    rows = []
    h = 1e-4
    t0 = time.perf_counter()
    for k in range(n_steps):
        fmu.setReal(ins, list(-1e-3 * (1 + np.sin(60 * k * h + np.arange(20)))))
        rows.append(fmu.getReal(outs))
        fmu.doStep(k * h, h)
    t_steps = time.perf_counter() - t0
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return np.array(rows), t_init, t_steps


def test_vehicle_fmu_runs_on_the_compiled_kernel_and_equals_its_python_fallback(fmus_built, monkeypatch):
    """The vehicle FMU built on this machine ships the kernel and uses it (its log says which, with
    the library's path inside the FMU's resources); forced to pure Python by the environment it
    gives the same outputs to 1e-12 of each output's largest magnitude."""
    import json
    stamp = json.loads(fmus_built["vehicle"].with_name("vehicle.fmu.sha256").read_text())
    logs_c, logs_py = [], []
    monkeypatch.delenv(kernel.ENV, raising=False)
    out_c, init_c, steps_c = _vehicle_fmu_run(fmus_built["vehicle"], 400, logs_c)
    monkeypatch.setenv(kernel.ENV, "python")
    out_py, init_py, steps_py = _vehicle_fmu_run(fmus_built["vehicle"], 400, logs_py)
    said = [m for m in logs_c if "vehicle physics:" in m]
    print(f"\nvehicle FMU: instantiate+initialise {init_c * 1e3:.0f} ms (compiled) / {init_py * 1e3:.0f} ms (Python); "
          f"400 steps of 1e-4 s {steps_c * 1e3:.0f} ms / {steps_py * 1e3:.0f} ms; log: {said}")
    assert any("pure Python (asked for)" in m for m in logs_py), logs_py
    if not stamp["compiled_kernel"]:
        pytest.skip("the FMUs were built without a compiler: no kernel to use")
    assert len(said) == 1 and "compiled kernel" in said[0] and "resources" in said[0] \
        and f"vehicle_fmu_{stamp['sha256'][:8]}" in said[0], said
    scale = np.maximum(np.abs(out_py).max(axis=0), 1e-300)
    # an acceleration is the small rest of forces of the static load's size (a wheel at rest: ~1e-2
    # m/s^2 out of terms of ~10 g): its round-off is that of g, not of its own largest value
    acc = np.array([n.startswith("acc_") for n in _output_names(fmus_built["vehicle"])])
    scale[acc] = np.maximum(scale[acc], G)
    worst = float(np.max(np.abs(out_c - out_py) / scale))
    print(f"FMU compiled vs Python: worst difference / max(|output|, g for accelerations) {worst:.1e}")
    assert worst <= RTOL


def test_an_fmu_built_without_a_compiler_runs_on_python_and_says_so(tmp_path, monkeypatch):
    """No compiler at build time (or a platform without the kernel): the FMU ships no kernel, its
    physics runs in pure Python, and its log says why."""
    import json
    import zipfile

    from fmu_build import NoCompilerWarning, build_fmus
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.warns(NoCompilerWarning):
        path = build_fmus(tmp_path / "fmus", only=("vehicle",))["vehicle"]
    monkeypatch.delenv("CC")
    monkeypatch.delenv(kernel.ENV, raising=False)
    with zipfile.ZipFile(path) as z:
        assert not [n for n in z.namelist() if n.endswith(".so") and "/resources/" in f"/{n}"]
    assert json.loads(path.with_name("vehicle.fmu.sha256").read_text())["compiled_kernel"] is False
    logs = []
    out, _, _ = _vehicle_fmu_run(path, 20, logs)
    said = [m for m in logs if "vehicle physics:" in m]
    assert len(said) == 1 and "pure Python (no compiled kernel beside" in said[0], said
    assert np.isfinite(out).all()
