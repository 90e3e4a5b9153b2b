"""Targets at their own conditions (master.fit.fitter: Condition, read_targets, Fitter): a targets file with
conditions is read and checked (bad ones refused with exit 2, naming them, before anything runs), and
a parameter point is evaluated with one crossing per condition point, counted on a fake engine.

The fake engine runs no physics: its crossing is a few rows whose peaks follow the scenario's
bridging and speed, so the count and the bookkeeping are tested in milliseconds.
"""
from dataclasses import dataclass

import numpy as np
import pytest

from master import fit
from master import study
from master.cli import main
from master.coupling.history import History
from master.inputs.scenario import ScenarioInput
from master.study import EngineSpec
from master.study.plan import STUDIES

GOOD = """
[scenario.run]
d_out = 0.6
[conditions.basic]
[conditions.fast]
speed = 90
[conditions.speeds]
largest_over = "speed"
values = [30, 50]
[conditions.over_positions]
largest_over = "positions"
[conditions.stiff]
joint.k1 = 1.2e8
[targets]
mu_FL = {value = 0.2, tol = 0.03}
[targets.fast]
mu_FL = {value = 0.3, tol = 0.03}
IM_front_CB1 = {value = 0.5, tol = 0.05}
[targets.speeds]
mu_RL = {value = 0.25, tol = 0.03}
[targets.over_positions]
IM_rear_CB1 = {value = 0.28, tol = 0.05}
[targets.stiff]
mu_FL = {value = 0.2, tol = 0.03}
"""


def test_a_targets_file_with_conditions_is_read(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(GOOD)
    targets, tables, conditions = fit.read_targets(path)
    assert tables == {"run": {"d_out": 0.6}}
    assert [t.label for t in targets] == ["mu_FL", "mu_FL@fast", "IM_front_CB1@fast", "mu_RL@speeds",
                                          "IM_rear_CB1@over_positions", "mu_FL@stiff"]
    # only the conditions a target names are kept (basic has none); the base is the implicit one
    assert list(conditions) == ["base", "fast", "speeds", "over_positions", "stiff"]
    assert conditions["fast"].points() == [{"speed": 90}]
    assert conditions["speeds"].points() == [{"speed": 30}, {"speed": 50}]
    assert conditions["over_positions"].points() == [{"position": p} for p in STUDIES["positions"][1]]
    assert conditions["stiff"].points() == [{"joint.k1": 1.2e8}]  # a TOML dotted key is the parameter's name
    fit.check_conditions(conditions, ScenarioInput(tables, {}))  # every point builds


def test_the_shipped_table_is_16_figures_at_4_conditions():
    targets, _, conditions = fit.read_targets("scenarios/study_all.toml")
    assert len(targets) == 16 and list(conditions) == ["basic", "positions", "speed_120", "gap_80"]
    assert sum(len(c.points()) for c in conditions.values()) == 11  # crossings per parameter point (+ references)


@pytest.mark.parametrize("content,word", [
    (GOOD.replace("[targets.fast]", "[targets.fats]"), "unknown condition 'fats'"),
    (GOOD.replace('largest_over = "speed"', 'largest_over = "sped"'), "'sped' is not a study"),
    (GOOD.replace("{value = 0.3, tol = 0.03}", "{value = 0.3, tol = nan}"), "fast.mu_FL.tol"),
    (GOOD.replace("{value = 0.2, tol = 0.03}", "{value = 0.2, tol = inf}", 1), "mu_FL.tol"),
    (GOOD.replace("speed = 90", "sped = 90"), "unknown study parameter 'sped'"),
    (GOOD.replace("speed = 90", "speed = 500"), "condition 'fast' (speed = 500)"),
    (GOOD.replace("speed = 90", "speed = nan"), "condition 'fast'"),
    (GOOD.replace('values = [30, 50]', 'values = ["fast"]'), "'fast' is not a number"),
    (GOOD.replace("[conditions.fast]", "[conditions.mu_FL]"), "may not be named 'mu_FL'"),
    (GOOD.replace("IM_front_CB1 = {", "IM_front_CB9 = {"), "unknown target 'IM_front_CB9' in [targets.fast]"),
    (GOOD + '[conditions.both]\nspeed = 30\nlargest_over = "speed"\n[targets.both]\nmu_FL = {value = 0.2, tol = 0.1}\n',
     "speed is both set and swept"),
])
def test_a_bad_condition_is_refused_naming_it_before_anything_runs(tmp_path, capsys, content, word):
    path = tmp_path / "t.toml"
    path.write_text(content)
    out = tmp_path / "out"
    assert main(["fit", "--targets", str(path), "--free", "bridging", "--out", str(out), "--workers", "0",
                 "--no-check", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert word in err and "error" in err, err
    assert not out.exists()  # nothing ran, nothing stored


# ------------------------------------------------------------------------------------- a fake engine
RUNS = []  # the scenarios the fake engine ran, in order


class FakeEngine:
    """A crossing in 40 rows: the tires' peak grows with bridging and speed, the beams' with speed."""

    label = "fake"

    def run(self, sc, observers=()):
        RUNS.append(sc)
        n = 40
        t = np.linspace(0.0, sc.stop_time, n)
        z_front = -sc.d_in + sc.v * t
        F_static = np.array([3.2e4, 3.2e4, 5.6e4, 5.6e4])
        bump = np.sin(np.linspace(0.0, np.pi, n))[:, None]
        F_tire = F_static * (1.0 + (0.1 + 0.2 * sc.bridging + 1e-3 * sc.speed_kmh) * bump)
        y_mon = -1e-3 * (1.0 + 5e-3 * sc.speed_kmh + 0.1 * sc.joint.k1 / 6e7) * np.ones((n, 5)) * bump
        return History(t=t, z_front=z_front, z_rear=z_front - sc.wheelbase, F_tire=F_tire,
                       F_beam=np.full((n, 4, 5), np.nan), y_w=np.zeros((n, 4)), acc_w=np.zeros((n, 4)),
                       a_patch=np.zeros((n, 4)), y_mon=y_mon, F_static=F_static, steps=n, missing=["F_beam"])


@dataclass(frozen=True)
class FakeSpec(EngineSpec):
    monolithic: bool = True

    @property
    def fingerprint(self):
        return {"engine": "fake"}

    def check(self, sc):
        sc.check_reference()

    def make(self, fmus=None):
        return FakeEngine()


def test_a_point_is_one_crossing_per_condition_point_and_references_are_shared(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(GOOD)
    targets, tables, conditions = fit.read_targets(path)
    base = ScenarioInput(tables, {})
    store = study.Store(tmp_path / "out", False)
    fitter = fit.Fitter(targets, [fit.parse_free("bridging=0:1", base)], {}, base, FakeSpec(), None,
                        study.SerialExecutor(), store, progress=False, log=lambda m: None, conditions=conditions)
    RUNS.clear()
    us = [np.array([0.2]), np.array([0.7])]
    r = fitter.residuals_at(us)
    # per point: base 1, fast 1, speeds 2, over_positions 8, stiff 1 crossing = 13; references at 10 km/h: one
    # for base, fast and speeds (they differ only in speed), one per position, one for stiff = 10
    crossings = [sc for sc in RUNS if sc.speed_kmh != 10.0]
    references = [sc for sc in RUNS if sc.speed_kmh == 10.0]
    assert len(crossings) == 2 * 13 and len(references) == 2 * 10
    assert len({repr(sc) for sc in RUNS}) == len(RUNS)  # no crossing ran twice
    for u in (0.2, 0.7):
        mine = [sc for sc in crossings if sc.bridging == pytest.approx(u)]
        assert sorted(sc.speed_kmh for sc in mine) == [30.0, 50.0, 60.0] + [60.0] * 8 + [60.0, 90.0]
    assert fitter.computed == 46 and len(r) == 2 and r[0].shape == (len(targets),)
    # the largest over a study is the largest of its points: mu_RL over 30 and 50 km/h is the 50 km/h one's
    _, values, points = fitter.cache[(0.2,)]
    k = [t.label for t in targets].index("mu_RL@speeds")
    assert values[k] == max(p["mu"]["RL"] for p in points["speeds"]) == points["speeds"][1]["mu"]["RL"]
    # the condition's speed overrides a free speed; evaluated again, a point costs nothing (cached), and a
    # new fitter on the stored crossings (a resumed fit) computes none
    RUNS.clear()
    fitter.residuals_at(us)
    store.close()
    again = fit.Fitter(targets, fitter.free, {}, base, FakeSpec(), None, study.SerialExecutor(),
                       study.Store(tmp_path / "out", True), progress=False, log=lambda m: None,
                       conditions=conditions)
    assert np.array_equal(again.residuals_at(us)[1], r[1])
    assert RUNS == [] and again.computed == 0


def test_a_condition_overrides_a_free_parameter_of_the_same_name(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(GOOD)
    targets, tables, conditions = fit.read_targets(path)
    base = ScenarioInput(tables, {})
    fitter = fit.Fitter(targets, [fit.parse_free("speed=40:80", base)], {}, base, FakeSpec(), None,
                        study.SerialExecutor(), study.Store(None, False), progress=False, log=lambda m: None,
                        conditions=conditions)
    RUNS.clear()
    fitter.residuals_at([np.array([0.25])])  # speed 50 km/h
    assert sorted({sc.speed_kmh for sc in RUNS}) == [10.0, 30.0, 50.0, 90.0]
