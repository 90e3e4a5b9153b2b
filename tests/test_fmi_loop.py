"""The co-simulation's C time loop (master/engines/fmi_loop.py, c/pair_loop.c fmi_loop_run; issue 26)
against its Python loop (master/coupling/crossing.py simulate): the same histories to the bit, over
FMI 2.0 and 3.0 FMUs, native and PythonFMU, far steps, weld stresses and every extrapolation order;
a stop request ends it after a chunk with the points so far; a failing FMU ends it with the Python
loop's message and rows; where it cannot run, the Python loop runs.

The C loop makes the FMUs' own calls in the Python loop's order with the same arguments and computes
what it adds (the beam copy, the row, the far-step rule, the held force) operation for operation, so
nothing but bit-identity is accepted (`differences`, from the monolithic C loop's tests, sees any
difference of one bit in any channel).
"""
import json
import re
import subprocess
import sys
import zipfile
from dataclasses import replace

import numpy as np
import pytest

from master.coupling.algorithms import GaussSeidel, Iterative, Jacobi
from master.coupling.observers import StopOnRequest
from master.engines import fmi_loop
from master.engines.cosim import CoSimulation, CosimOptions
from master.inputs.scenario import build_scenario
from master.process.interrupt import StopRequest
from tests.test_monolithic_c import FIELDS, differences

pytestmark = pytest.mark.skipif(not fmi_loop.status()["available"], reason="the C time loop is not built")


@pytest.fixture(scope="module")
def native(native_fmus, native_joint):
    from master.run.fmus import JointForDesigns
    return {"vehicle": native_fmus["fmi2"], "mbej": JointForDesigns(str(native_joint["fmi2"]))}


@pytest.fixture(scope="module")
def short():
    return build_scenario(d_out=0.6)


def both(sc, fmus, observers=(), **engine):
    """(C loop's history, Python loop's history) of the same co-simulation."""
    hc = CoSimulation(fmus=fmus, time_loop="c", **engine).run(sc, observers)
    hp = CoSimulation(fmus=fmus, time_loop="python", **engine).run(sc, observers)
    assert hc.info["time_loop"] == "c" and hp.info["time_loop"] == "python"
    return hc, hp


def same(hc, hp):
    bad = differences(hc, hp)
    if hc.sigma is not None and not np.array_equal(hc.sigma, hp.sigma):
        bad.append("sigma differs")
    for key in ("iterations", "communication_step", "communication_step_far"):
        if hc.info.get(key) != hp.info.get(key):
            bad.append(f"info {key}: {hc.info.get(key)} != {hp.info.get(key)}")
    return bad


def test_the_basic_crossing_is_the_python_loop_s_to_the_bit(native):
    sc = build_scenario()
    hc, hp = both(sc, native)
    assert not same(hc, hp), same(hc, hp)
    assert hc.ok and hc.steps < len(hc.t) - 1 + 10 and len(hc.t) < sc.stop_time / 2e-4  # far steps were taken
    assert CoSimulation(fmus=native).run(sc).info["time_loop"] == "c"  # the default where it can run


@pytest.mark.parametrize("options, engine, speed", [
    (CosimOptions(step_far=0), {}, None),
    (CosimOptions(extrapolation=0), {}, None),
    (CosimOptions(extrapolation=2), {"weld_stresses": True}, None),
    (CosimOptions(step=1e-4), {"weld_stresses": True}, None),   # the stresses' rule: far steps refused while loud
    (CosimOptions(), {"tire_peaks": False}, 10.0),              # a reference run: far steps wherever quiet
])
def test_other_options_are_the_python_loop_s_to_the_bit(native, short, options, engine, speed):
    sc = short if speed is None else short.at_reference_speed()
    hc, hp = both(sc, native, options=options, **engine)
    assert not same(hc, hp), same(hc, hp)
    assert hc.ok and (hc.sigma is not None) == bool(engine.get("weld_stresses"))


def test_fmi3_fmus_are_the_python_loop_s_to_the_bit(native_fmus, native_joint, short):
    hc, hp = both(short, {"vehicle": native_fmus["fmi3"], "mbej": native_joint["fmi3"]})
    assert not same(hc, hp), same(hc, hp)
    h2 = CoSimulation(fmus={"vehicle": native_fmus["fmi2"], "mbej": native_joint["fmi2"]}).run(short)
    assert not differences(hc, h2)  # (and the FMI 2.0 pair's, as tests/test_native_fmu.py has it)


def test_the_pythonfmu_pair_is_the_python_loop_s_to_the_bit(fmus_built):
    sc = build_scenario(d_in=0.6, d_out=0.6)
    hc, hp = both(sc, fmus_built)
    assert not same(hc, hp), same(hc, hp)


@pytest.mark.parametrize("chunk", [1, 7])
def test_small_chunks_change_nothing(native, short, chunk, monkeypatch):
    hp = CoSimulation(fmus=native, time_loop="python").run(short)
    monkeypatch.setattr(fmi_loop, "CHUNK_FIRST", chunk)
    monkeypatch.setattr(fmi_loop, "CHUNK_MAX", chunk)
    hc = CoSimulation(fmus=native, time_loop="c").run(short)
    assert not same(hc, hp), same(hc, hp)


def test_a_stop_request_ends_the_run_after_a_chunk_with_the_points_so_far(native, short, monkeypatch):
    monkeypatch.setattr(fmi_loop, "CHUNK_FIRST", 37)
    monkeypatch.setattr(fmi_loop, "CHUNK_MAX", 37)
    full = CoSimulation(fmus=native, time_loop="python").run(short)
    request = StopRequest()

    class StopAt:  # asks to stop once a chunk reaches 100 points
        seen = 0

        def started(self, execution):
            pass

        def observe_points(self, t):
            StopAt.seen += len(t)
            if StopAt.seen >= 100:
                request.set()

        def finished(self, outcome):
            pass

    h = CoSimulation(fmus=native, time_loop="c").run(short, observers=[StopAt(), StopOnRequest(request)])
    assert h.info["time_loop"] == "c" and h.interrupted and h.error is None
    assert len(h.t) == 111 and h.steps == len(h.t) - 1  # three chunks of 37: stopped after the point, before its step
    cut = replace(full, **{k: getattr(full, k)[:len(h.t)] for k in FIELDS}, steps=h.steps, interrupted=True)
    assert not differences(h, cut), differences(h, cut)


FAILING = """
import json, sys
from master.engines import pair_loop
from master.engines.cosim import CoSimulation
from master.inputs.scenario import build_scenario
pair_loop.load(sys.argv[3])  # this session's library (a fresh clone's source tree has none beside its sources)
out = {}
for loop in ("c", "python"):
    h = CoSimulation(fmus={"vehicle": sys.argv[1], "mbej": sys.argv[2]}, time_loop=loop).run(build_scenario())
    out[loop] = {"error": h.error, "rows": len(h.t), "t": h.t.tolist(), "F": h.F_tire.tolist(), "steps": h.steps,
                 "loop": h.info["time_loop"]}
print(json.dumps(out))
"""


def test_a_failing_fmu_ends_the_run_with_the_python_loop_s_message_and_rows(native_fmus, fmus_built, tmp_path):
    from tests.test_cosim import _patched
    inject = ("    def _advance(self, n, last, inputs):\n"
              "        if self.n_done * self.dt > 0.05:\n"
              "            raise FloatingPointError('injected failure for the test')\n")
    with zipfile.ZipFile(fmus_built["mbej"]) as z:
        slave = f"resources/{z.read('resources/slavemodule.txt').decode().strip()}.py"
    faulty = _patched(fmus_built["mbej"], tmp_path / "faulty.fmu",
                      edit_file={slave: lambda s: s.replace("    def _advance(self, n, last, inputs):\n", inject, 1)})
    # a fresh interpreter: this one may run the intact joint slave, whose module names the patched one has
    from master.engines import pair_loop
    proc = subprocess.run([sys.executable, "-c", FAILING, str(native_fmus["fmi2"]), str(faulty),
                           pair_loop.status()["path"]], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    c, p = out["c"], out["python"]
    assert c["loop"] == "c" and p["loop"] == "python"
    assert "injected failure for the test" in c["error"] and "fmi2DoStep(t=" in c["error"]
    assert c == {**p, "loop": "c"}  # the same message, rows and steps
    assert 0.04 < c["t"][-1] < 0.06


class _Wrapped:
    """An observer without observe_points."""

    def started(self, execution):
        pass

    def observe(self, n, t, c):
        return False

    def finished(self, outcome):
        pass


@pytest.mark.parametrize("options, observers, why", [
    (CosimOptions(algorithm="iterative"), (), "iterative algorithm runs in Python"),
    (CosimOptions(algorithm="gauss-seidel"), (), "gauss-seidel algorithm runs in Python"),
    (CosimOptions(), (_Wrapped(),), "observers that take no chunks (_Wrapped)"),
])
def test_where_the_c_loop_cannot_run_the_python_loop_runs(native, short, options, observers, why):
    h = CoSimulation(options, native).run(short, list(observers))
    assert h.ok and h.info["time_loop"] == "python"
    with pytest.raises(RuntimeError, match=re.escape(why)):
        CoSimulation(options, native, time_loop="c").run(short, list(observers))


def test_why_not_names_what_keeps_a_run_from_the_c_loop():
    class Sim:
        name, failed, missing, GET_REAL, SET_REAL = "vehicle", False, [], "fmi2GetReal", "fmi2SetReal"
        _raw = {"fmi2GetReal": print, "fmi2SetReal": print, "fmi2DoStep": print}  # (a wrapper: bench_crossing's timer)
    assert "its calls are not an FMU's C functions" in fmi_loop.why_not(Sim(), Sim(), Jacobi(), [])
    assert "iterative" in fmi_loop.why_not(Sim(), Sim(), Iterative(), [])
    assert "gauss-seidel" in fmi_loop.why_not(Sim(), Sim(), GaussSeidel(), [])


def test_the_selection_takes_the_variable_and_refuses_a_bad_value(monkeypatch):
    monkeypatch.setenv(fmi_loop.ENV, "Python")
    assert fmi_loop.requested() == "python" and fmi_loop.requested("c") == "c"
    monkeypatch.setenv(fmi_loop.ENV, "fast")
    with pytest.raises(ValueError, match="MBEJ_COSIM_LOOP = 'fast': expected one of auto, c, python"):
        fmi_loop.requested()


def test_the_library_is_checked_against_this_source_and_struct():
    lib = fmi_loop.library()
    assert lib.fmi_loop_layout().decode() == fmi_loop.layout_text()
    assert "size=" in fmi_loop.layout_text() and " F_hist=" in fmi_loop.layout_text()
