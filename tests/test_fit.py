"""`mbej-cosim fit`: known parameters are recovered, bounds hold, an immovable target is reported,
and bad input is refused before anything runs.

The fits run a cheap crossing: the short scenario (d_out = 0.6 m), a coarse road resolution
(dz = 2 mm: 1.2e-4 s steps at 60 km/h) and the static reference (no reference run), monolithic,
in this process.  What is tested is the identification, which needs a smooth model, not an
accurate one: the synthetic targets are computed with the same model.
"""
import json
import math

import numpy as np
import pytest

from master import fit
from master import study
from master.cli import main
from master.evaluation.summary import crossing_summary
from master.engines.monolithic import Monolithic
from master.run.job import run_crossing
from master.inputs.scenario import ScenarioInput
from master.study.plan import point_input

CHEAP = {"run": {"d_out": 0.6, "dz": 2e-3, "reference": "static"}}
NAMES = ["mu_FL", "mu_RL", "IM_front_CB1", "IM_rear_CB1", "IM_front_CB2"]


def _truth(base, params):
    sc = point_input(base, params).build()
    return crossing_summary(run_crossing(sc, Monolithic()))


def _targets(summary, names, tol, condition=fit.BASE):
    return [fit.Target(n, fit.target_value(summary, n), tol, condition) for n in names]


def _fit(targets, frees, base, conditions=None):
    engine, fmus = study.engine_spec(True)
    store = study.Store(None, False)
    results, info = fit.run_fit(targets, frees, base, engine, fmus, study.SerialExecutor(), store,
                                progress=False, log=lambda m: None, conditions=conditions)
    return results[0], info


def test_two_known_parameters_are_fitted_back_from_targets_at_three_conditions():
    # a resolution of 5 mm (196 exchanges while a patch is on the joint): a smooth model is what is tested
    base = ScenarioInput({"run": {**CHEAP["run"], "dz": 5e-3}}, {})
    true = {"bridging": 0.4, "dh_1": 1.5}                     # [-], [mm]
    conditions = {fit.BASE: fit.Condition(fit.BASE), "fast": fit.Condition("fast", (("speed", 90),)),
                  "wide": fit.Condition("wide", (("gap", 40),))}
    targets = []
    for c in conditions.values():  # the synthetic targets: the model's values at the truth, at each condition
        targets += _targets(_truth(base, {**true, **dict(c.params)}), NAMES, 0.01, c.name)
    frees = [fit.parse_free("bridging=0:1", base), fit.parse_free("dh_1=-3:3", base)]
    r, info = _fit(targets, frees, base, conditions)          # starts from the base: 0 and 0 mm
    print(f"\nfitted {r.x} +- {r.standard_error}, cost {r.cost:.2e}, {r.evaluations} points, "
          f"{info['crossings_computed']} crossings")
    for name, value in true.items():
        # exact synthetic targets: the optimum is the truth up to the optimiser's tolerance, far
        # inside one standard error (which the 0.01 tolerances set)
        assert abs(r.x[name] - value) < r.standard_error[name], (name, r.x[name], r.standard_error[name])
        assert r.standard_error[name] > 0 and math.isfinite(r.standard_error[name])
    assert r.cost < 1e-2 and all(t["met"] and t["movable"] for t in r.targets)
    assert -1.0 <= r.correlation[0][1] <= 1.0 and r.correlation[0][0] == pytest.approx(1.0)
    assert set(r.cost_by_condition) == set(conditions) and sum(r.cost_by_condition.values()) == pytest.approx(r.cost)
    # one crossing per condition per parameter point (the static reference: no reference runs)
    assert info["crossings_computed"] == len(conditions) * r.evaluations


def test_bounds_hold_and_a_target_no_parameter_can_move_is_reported():
    base = ScenarioInput(CHEAP, {})
    summary = _truth(base, {"bridging": 0.8})
    # the target needs bridging 0.8; the bound stops it at 0.5: the fit ends on the bound, unmet
    r, _ = _fit(_targets(summary, ["mu_FL"], 0.005), [fit.parse_free("bridging=0:0.5", base)], base)
    assert 0.0 <= r.x["bridging"] <= 0.5 and r.x["bridging"] == pytest.approx(0.5, abs=1e-3)
    assert not r.targets[0]["met"] and r.targets[0]["movable"]
    # the monitor point moves IM but not a tire's load: mu_FL is reported as immovable
    r, _ = _fit(_targets(summary, ["mu_FL", "IM_front_CB1"], 0.01), [fit.parse_free("x_monitor=5:7", base)], base)
    rows = {t["name"]: t for t in r.targets}
    assert rows["mu_FL"]["movable"] is False and rows["IM_front_CB1"]["movable"] is True
    assert "no parameter can move it" in fit.format_fit([r], None)


@pytest.mark.parametrize("content,free,word", [
    ('[targets]\nmu_FL = {value = 0.2, tol = 0.03}\n', ["bogus"], "bogus"),                  # unknown parameter
    ('[targets]\nmu_FL = {value = 0.2, tol = 0.03}\n', ["bridging=0:2"], "bridging"),          # bound outside range
    ('[targets]\nmu_FL = {value = 0.2, tol = 0.03}\n', ["vehicle.m_C=-1:5"], "m_C"),
    ('[targets]\nmu_XX = {value = 0.2, tol = 0.03}\n', ["bridging"], "mu_XX"),                 # unknown target
    ('[targets]\nmu_FL = {value = 0.2, tol = 0.03, tolerance = 1}\n', ["bridging"], "tolerance"),  # unknown key
    ('[targets]\nmu_FL = {value = 0.2}\n', ["bridging"], "tol"),                               # missing tolerance
    ('[targets]\nmu_FL = {value = nan, tol = 0.03}\n', ["bridging"], "mu_FL.value"),           # NaN
    ('[targets]\nmu_FL = {value = 0.2, tol = 0.0}\n', ["bridging"], "mu_FL.tol"),
    ('[target]\nmu_FL = {value = 0.2, tol = 0.03}\n', ["bridging"], "target"),                 # unknown table
])
def test_bad_fit_input_is_refused_naming_it_before_anything_runs(tmp_path, capsys, content, free, word):
    targets = tmp_path / "t.toml"
    targets.write_text(content)
    out = tmp_path / "out"
    argv = ["fit", "--targets", str(targets), "--out", str(out), "--workers", "0", "--no-check"]
    for f in free:
        argv += ["--free", f]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert word in err and "error" in err
    assert not out.exists()  # no evaluation was stored: nothing ran


def test_the_cli_writes_the_fit_and_an_optimum_scenario_that_reproduces_it(tmp_path, capsys):
    base = ScenarioInput(CHEAP, {})
    summary = _truth(base, {"bridging": 0.3})
    targets = tmp_path / "t.toml"
    targets.write_text("[scenario.run]\nd_out = 0.6\ndz = 2e-3\nreference = \"static\"\n[targets]\n"
                       f"mu_FL = {{value = {summary['mu']['FL']!r}, tol = 0.01}}\n")
    out = tmp_path / "out"
    assert main(["fit", "--targets", str(targets), "--free", "bridging", "--out", str(out), "--workers", "0",
                 "--no-check", "--json", "--no-progress"]) == 0
    report = json.loads(capsys.readouterr().out)
    best = report["results"][0]
    assert best["fitted"]["bridging"] == pytest.approx(0.3, abs=0.02)
    assert (out / "fit.json").is_file() and (out / "runs.jsonl").is_file()
    # the optimum scenario file builds the optimum: its run gives the fitted model value
    assert main(["run", "--monolithic", "--json", "--scenario", str(out / "optimum.toml")]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["mu"]["FL"] == pytest.approx(best["targets"][0]["model"], rel=1e-12)
    # resuming computes nothing new
    assert main(["fit", "--targets", str(targets), "--free", "bridging", "--out", str(out), "--workers", "0",
                 "--no-check", "--json", "--no-progress", "--resume"]) == 0
    resumed = json.loads(capsys.readouterr().out)
    assert resumed["crossings_computed"] == 0 and resumed["results"][0]["fitted"] == best["fitted"]
    assert np.isfinite(best["cost"])
