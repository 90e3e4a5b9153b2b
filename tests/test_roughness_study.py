"""The roughness study's statistics (master/study/roughness.py, issue 28) against independent answers,
and its command (`study roughness`) end to end on a few profiles."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats as sps

from master.study.plan import roughness_input, roughness_specs
from master.study.roughness import characteristics, fractile_interval, k_n, stats
from master.inputs.scenario import ScenarioError, ScenarioInput
from tests.cli_helpers import cli


def test_the_fractile_interval_covers_the_fractile_as_often_as_it_says():
    """Distribution-free: over many samples of a known distribution the interval holds the true 95 %
    fractile in at least 90 % of them (binomial coverage), and not far more (it is not just wide)."""
    g = np.random.default_rng(3)
    true = sps.norm.ppf(0.95)
    hits = total = 0
    for _ in range(2000):
        lo, hi = fractile_interval(g.normal(size=200))
        assert lo is not None and hi is not None and lo < hi
        hits += lo <= true <= hi
        total += 1
    assert 0.90 <= hits / total <= 0.96, hits / total


def test_few_profiles_have_no_upper_end_and_k_n_follows_en1990():
    lo, hi = fractile_interval(np.arange(20.0))
    assert hi is None and lo is not None            # 20 < 45: no order statistic reaches 90 % above
    assert k_n(2) is None and k_n(3) == 3.37 and k_n(10) == 1.92 and k_n(30) == 1.73
    assert 1.64 < k_n(1000) < 1.73
    s = stats([1.0, 2.0, 3.0, 4.0])
    assert s["mean"] == 2.5 and s["std"] == pytest.approx(np.std([1, 2, 3, 4], ddof=1), rel=1e-15)
    assert s["characteristic_en1990"] == pytest.approx(2.5 + 2.63 * s["std"], rel=1e-15)


def test_characteristics_group_by_the_other_parameters_and_count_what_exceeds_the_codes():
    pts = []
    for speed in (40, 80):
        for seed in range(10):
            mu = seed / 10 + (0.0 if speed == 40 else 0.5)
            pts.append({"status": "ok", "params": {"speed": speed, "road.seed": seed},
                        "mu": {w: mu for w in ("FL", "FR", "RL", "RR")},
                        "IM": {"front": [mu] * 5, "rear": [mu] * 5}})
    pts.append({"status": "failed", "params": {"speed": 40, "road.seed": 99}})
    ch = characteristics(pts)
    assert set(ch) == {"speed=40", "speed=80"}
    a = ch["speed=40"]
    assert a["profiles"] == 10 and a["mu_FL"]["mean"] == pytest.approx(0.45)
    assert a["mu_FL"]["above_code"]["JTG D60 / EN 1991-2"] == pytest.approx(0.6)  # 0.4 .. 0.9 above 0.3
    assert ch["speed=80"]["IM_rear_CB3"]["above_code"]["AASHTO LRFD"] == pytest.approx(0.7)


def test_the_study_s_axes_and_base():
    (spec,) = roughness_specs(4, None, [("speed", ["40", "60"])])
    assert spec.axes == (("speed", (40, 60)), ("road.seed", (0, 1, 2, 3)))
    with pytest.raises(ScenarioError, match="--samples"):
        roughness_specs(4, ["1"])
    base = roughness_input(ScenarioInput({}, {}), "C")
    sc = base.build()
    assert sc.road.spec.profile == "C" and sc.d_in == sc.road.spec.length_before
    assert roughness_input(ScenarioInput({}, {}), None).build().road.spec.profile == "B"
    with pytest.raises(ScenarioError, match="measured"):
        roughness_input(ScenarioInput({"road": {"file": "x.csv"}}, {}), None)


def test_study_roughness_runs_profiles_shares_one_reference_and_writes_its_statistics(tmp_path):
    out = tmp_path / "out"
    rc, stdout, err, _ = cli("study", "roughness", "--class", "A", "--samples", "3", "--monolithic", "--workers", "0",
                             "--out", str(out), "--json", "--no-progress", "--no-fatigue")
    assert rc == 0, err
    res = json.loads(stdout)
    assert [p["status"] for p in res["points"]] == ["ok"] * 3
    assert res["runs"]["computed"] == 4                  # three profiles, one flat reference
    mus = [p["mu"]["RL"] for p in res["points"]]
    assert len(set(mus)) == 3                            # three profiles, three answers
    ch = json.loads((out / "roughness.json").read_text())["all"]
    assert ch["profiles"] == 3 and ch["mu_RL"]["mean"] == pytest.approx(np.mean(mus), rel=1e-12)
    assert (out / "roughness.png").stat().st_size > 0
