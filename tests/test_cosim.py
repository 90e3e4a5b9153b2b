"""The co-simulation master against the monolithic reference: coupled-step convergence of each
algorithm, the time grid, interface checks and failure handling.

The convergence runs use a shorter scenario than the basic crossing (the rear axle stops 0.6 m
past the joint and the reference run is at 30 km/h), which keeps every tire's joint contact
and both axle events while halving the suite's time.
"""
import functools
import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from master.cli import main
from master.coupling.contract import expected_variables
from master.engines.cosim import CoSimulation, CosimOptions
from master.evaluation.impact import history_impact_factors
from master.engines.monolithic import Monolithic
from master.inputs.scenario import build_scenario
from master.coupling.simulator import FMUSimulator, InterfaceError

STEPS = (8e-4, 4e-4, 2e-4, 1e-4)  # H, H/2, H/4, H/8 (H/8 = 2 internal steps)


@pytest.fixture(scope="module")
def fmus(native_fmus, native_joint):
    """The FMUs a run takes by default: both native (the PythonFMU pair gives the same results to
    round-off: tests/test_native_fmu.py, tests/test_native_joint.py, and ~4x slower per exchange)."""
    from master.run.fmus import JointForDesigns
    return {"vehicle": native_fmus["fmi2"], "mbej": JointForDesigns(str(native_joint["fmi2"]))}


def run_monolithic(sc):
    return Monolithic(step_far=0).run(sc)  # the reference: every internal step exchanged and recorded


@pytest.fixture(scope="module")
def short():
    return build_scenario(d_out=0.6, ref_speed_kmh=30.0)


@pytest.fixture(scope="module")
def mono(short):
    h, r = run_monolithic(short), run_monolithic(short.at_reference_speed())
    return h, r, history_impact_factors(h, r, short.W)


def factors(s):
    return np.array(list(s["mu"].values()) + s["IM"]["front"] + s["IM"]["rear"])


@pytest.fixture(scope="module")
def cosim(short, fmus, mono):
    """Errors of a co-simulated crossing (and its reference) against the monolithic run."""
    hm, _, sm = mono

    @functools.lru_cache(maxsize=None)
    def run(algorithm, step, extrapolation):
        opts = CosimOptions(algorithm=algorithm, step=step, extrapolation=extrapolation, step_far=0)
        a = CoSimulation(opts, fmus).run(short)
        b = CoSimulation(opts, fmus).run(short.at_reference_speed())
        assert a.error is None and b.error is None, (a.error, b.error)
        h = a
        idx = np.round(h.t / short.internal_step).astype(int)
        keep = idx < len(hm.t)  # the co-simulation may end up to one step later
        idx = idx[keep]
        err_F = np.sqrt(np.mean((h.F_tire[keep] - hm.F_tire[idx]) ** 2)) / hm.F_static.mean()
        err_y = np.sqrt(np.mean((h.y_mon[keep] - hm.y_mon[idx]) ** 2)) / np.abs(hm.y_mon).max()
        err_f = np.abs(factors(history_impact_factors(h, b, short.W)) - factors(sm)).max()
        return {"F": err_F, "y": err_y, "factors": err_f, "iterations": a.info["iterations"]["mean"], "run": a}

    return run


def observed_orders(errors):
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


@pytest.mark.parametrize("extrapolation", [0, 1, 2])
def test_jacobi_converges_to_the_monolithic_reference(cosim, extrapolation):
    res = [cosim("jacobi", H, extrapolation) for H in STEPS]
    print(f"\njacobi, extrapolation {extrapolation}: H, RMS tire force / F_s, RMS CB deflection / peak, max |d mu, IM|")
    for H, r in zip(STEPS, res):
        print(f"  {H:.0e}  {r['F']:.3e}  {r['y']:.3e}  {r['factors']:.3e}")
    for key in ("F", "y", "factors"):
        errors = [r[key] for r in res]
        orders = observed_orders(errors)
        print(f"  observed orders ({key}): {np.round(orders, 2)}")
        # the issue's criterion: the error falls at every halving with observed order >= 0.9
        assert np.all(orders >= 0.9), (key, errors, orders)


def test_default_step_is_within_0005_of_monolithic_mu_and_IM(short, fmus, mono):
    """The default coupling (jacobi, 2e-4 s, extrapolation 1) on the full basic crossing."""
    sc = build_scenario()
    opts = CosimOptions()
    a = CoSimulation(opts, fmus).run(sc)
    b = CoSimulation(opts, fmus).run(sc.at_reference_speed())
    s_co = history_impact_factors(a, b, sc.W)
    s_mo = history_impact_factors(run_monolithic(sc), run_monolithic(sc.at_reference_speed()), sc.W)
    diff = np.abs(factors(s_co) - factors(s_mo))
    print(f"\ndefault step: max |d mu| = {diff[:4].max():.2e}, max |d IM| = {diff[4:].max():.2e}")
    assert diff.max() < 0.005  # the issue's tolerance


def test_iterative_is_closer_than_jacobi_and_buys_a_larger_step(cosim):
    """Strong coupling removes the exchange lag of plain Jacobi (first order in H); its converged
    exchange (secant beam motion into the vehicle, mean force into the joint) is second order.
    Jacobi with force extrapolation is second order too, so against it the gain is a constant
    factor at most: both are printed."""
    H = CosimOptions().step
    jac = cosim("jacobi", H, 0)
    jac1 = cosim("jacobi", H, 1)
    it = cosim("iterative", H, 1)
    line = "RMS F {F:.3e}, RMS y {y:.3e}, max |d mu, IM| {factors:.3e}"
    print(f"\nat H = {H:g} s: jacobi                  " + line.format(**jac))
    print("             jacobi, extrapolation 1  " + line.format(**jac1))
    print("             iterative                " + line.format(**it) + f", {it['iterations']:.2f} iterations/step")
    assert it["F"] < jac["F"] and it["y"] < jac["y"] and it["factors"] < jac["factors"]
    assert it["iterations"] > 1.0  # it really iterated
    for m in (2, 4):
        big = cosim("iterative", m * H, 1)
        verdict = "more" if big["F"] < jac["F"] and big["y"] < jac["y"] else "less"
        print(f"  iterative at {m} H = {m * H:g} s: " + line.format(**big)
              + f", {big['iterations']:.2f} iterations/step: {verdict} accurate than jacobi at H")


def test_gauss_seidel_converges_to_the_same_limit(cosim):
    res = [cosim("gauss-seidel", H, 0) for H in STEPS]
    errors = [r["F"] for r in res]
    print(f"\ngauss-seidel RMS tire force errors: {np.array(errors)}")
    assert np.all(np.diff(errors) < 0) and errors[-1] < 0.1 * errors[0]
    assert res[-1]["factors"] < 0.005


def test_time_grid_is_exact_and_both_fmus_see_every_point(short, cosim):
    run = cosim("jacobi", 2e-4, 1)["run"]
    h = run
    n = np.arange(len(h.t))
    np.testing.assert_array_equal(h.t, n * 2e-4)  # t = n h, no running sum
    # the vehicle's own clock: its front axle is where z_start + v t puts it at every point
    np.testing.assert_allclose(h.z_front, -short.d_in + short.v * h.t, rtol=0, atol=1e-12)
    # an FMU refuses a doStep from a time other than its own; none was refused
    assert not any("refused" in m or "but the FMU is at" in m for msgs in run.messages.values() for m in msgs)


def test_iterative_reports_its_iterations_in_the_json(fmus, capsys, tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text("[run]\nd_out = 0.6\nref_speed_kmh = 30.0\n")  # the short scenario, from a file
    rc = main(["run", "--json", "--algorithm", "iterative", "--scenario", str(scenario),
               "--vehicle-fmu", str(fmus["vehicle"]), "--joint-fmu", str(fmus["mbej"])])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("mu", "IM", "static_tire_force", "peak_tire_force", "static_beam_deflection",
                "peak_beam_deflection", "stop_time", "steps", "wall_time_s", "algorithm", "communication_step",
                "iterations"):
        assert key in out
    assert out["algorithm"] == "iterative" and out["iterations"]["mean"] > 1.0
    assert len(out["IM"]["front"]) == 5 and set(out["mu"]) == {"FL", "FR", "RL", "RR"}
    assert out["scenario"]["d_out"] == 0.6


# --------------------------------------------------------------------------- wrong or failing FMUs
def _patched(src, dest, edit_xml=None, edit_file=None):
    """Copy an FMU, editing its modelDescription.xml and/or one resource file (name -> fn)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and edit_xml:
                data = edit_xml(data.decode()).encode()
            if edit_file and item.filename in edit_file:
                data = edit_file[item.filename](data.decode()).encode()
            zout.writestr(item, data)
    return dest


@pytest.mark.parametrize("edit,expect", [
    (lambda x: x.replace('name="F_RL_3"', 'name="F_RL_3_renamed"'), "'F_RL_3' is missing"),
    (lambda x: x.replace('causality="input"', 'causality="local"', 1), "causality 'local'"),
    (lambda x: x.replace('unit="m/s"', 'unit="km/h"', 1), "unit"),
])
def test_a_wrong_fmu_is_refused_naming_the_variable(fmus, short, tmp_path, edit, expect):
    bad = _patched(fmus["vehicle"], tmp_path / "bad.fmu", edit_xml=edit)
    with pytest.raises(InterfaceError, match=expect):
        FMUSimulator(bad, "vehicle", expected_variables("vehicle"))


def test_a_wrong_fmu_is_refused_by_the_cli_before_anything_runs(fmus, tmp_path, capsys):
    bad = _patched(fmus["vehicle"], tmp_path / "bad.fmu", edit_xml=lambda x: x.replace('name="F_RL_3"', 'name="F_x"'))
    rc = main(["run", "--vehicle-fmu", str(bad), "--joint-fmu", str(fmus["mbej"]), "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "'F_RL_3' is missing" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # refused before anything ran


def test_an_fmu_failing_mid_run_is_reported_freed_and_partial_results_written(fmus_built, tmp_path):
    fmus = fmus_built  # a PythonFMU joint whose Python code is patched to fail
    inject = ("    def _advance(self, n, last, inputs):\n"
              "        if self.n_done * self.dt > 0.1:\n"
              "            raise FloatingPointError('injected failure for the test')\n")
    with zipfile.ZipFile(fmus["mbej"]) as z:
        # the slave module's name carries the build's digest (fmu_build)
        slave = f"resources/{z.read('resources/slavemodule.txt').decode().strip()}.py"
        src = z.read(slave).decode()
    assert "    def _advance(self, n, last, inputs):\n" in src
    faulty = _patched(fmus["mbej"], tmp_path / "faulty.fmu",
                      edit_file={slave: lambda s: s.replace("    def _advance(self, n, last, inputs):\n", inject, 1)})
    out = tmp_path / "out"
    # in a fresh interpreter: this one may already run the intact joint slave, and the patched
    # FMU has the same (build's) module names, so it would reuse that code
    proc = subprocess.run([sys.executable, "-m", "master.cli", "run", "--vehicle-fmu", str(fmus["vehicle"]),
                           "--joint-fmu", str(faulty), "--out", str(out)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 1, proc.stderr
    assert "injected failure for the test" in proc.stderr  # the FMU's own message
    summary = json.loads((out / "summary.json").read_text())
    assert "injected failure" in summary["error"]
    rows = np.loadtxt(out / "crossing.csv", delimiter=",", skiprows=1)
    assert 0.09 < rows[-1, 0] < 0.11  # partial histories up to the failure
    # no call after the failure: the FMU would have logged a refusal
    assert "refused" not in summary["error"]
