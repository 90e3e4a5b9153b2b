"""A scenario's [road] (issue 28, master/inputs/road.py): flat is today's run to the bit, a rough road
reaches the monolithic engine's vehicle, the profile a run used is written, bad roads are refused
naming the key or the file before anything runs, and the co-simulation says it has no road yet."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from cosim_common.parameters import ParameterError
from master.engines.monolithic import Monolithic, make_vehicle
from master.evaluation.impact import peaks
from master.inputs.scenario import build_scenario
from tests.cli_helpers import cli

ROUGH = {"road": {"profile": "B", "seed": 11, "length_before": 12.0, "length_after": 4.0},
         "run": {"d_in": 12.0}}


def _summary_numbers(sc):
    h = Monolithic().run(sc)
    p = peaks(h, sc.W, None)
    return h, p


def test_a_flat_road_or_one_of_zero_amplitude_is_today_s_run_to_the_bit():
    base = build_scenario({})
    for table in ({"profile": "flat"}, {"profile": "custom", "Gd_n0": 0.0}, {}):
        sc = build_scenario({"road": table})
        assert not sc.road.rough and sc.road.profile(sc.W) is None
        veh = make_vehicle(sc)
        assert veh.road is None   # nothing set: today's code path
    h0, p0 = _summary_numbers(base)
    h1, p1 = _summary_numbers(build_scenario({"road": {"profile": "custom", "Gd_n0": 0.0, "seed": 5}}))
    assert np.array_equal(h0.F_tire, h1.F_tire) and np.array_equal(h0.y_mon, h1.y_mon)
    assert np.array_equal(p0.F_tire, p1.F_tire)


def test_a_rough_road_reaches_the_vehicle_and_moves_the_tire_loads_before_the_joint():
    sc = build_scenario(ROUGH)
    prof = sc.road.profile(sc.W)
    veh = make_vehicle(sc)
    assert veh.road is not None and veh.road[0] == prof.x0 and np.array_equal(veh.road[2], prof.left)
    h = Monolithic().run(sc)
    flat = Monolithic().run(build_scenario({"run": {"d_in": 12.0}}))
    before = h.z_front < -2.0   # on the rough stretch, before the joint, past the run-in
    assert before.sum() > 100
    F, F0 = h.F_tire[before, 0], flat.F_tire[flat.z_front < -2.0, 0]
    assert np.all(np.isfinite(F))
    # the flat approach: the truck in equilibrium, constant tire loads; the rough one: loads that vary
    # by a part of the static load (class B at 60 km/h: several percent), not by nothing
    assert np.ptp(F0) < 1e-6 * F0[0]
    assert np.ptp(F) > 0.01 * F0[0]
    # the reference run is on flat decks from the default start (y_s: the static loads' response)
    ref = sc.at_reference_speed()
    assert not ref.road.rough and ref.d_in == build_scenario({}).d_in


def test_run_out_writes_the_profile_it_used_and_the_summary_records_its_road(tmp_path):
    scen = tmp_path / "rough.toml"
    scen.write_text('[road]\nprofile = "B"\nseed = 11\nlength_before = 12.0\nlength_after = 4.0\n'
                    '[run]\nd_in = 12.0\n')
    out = tmp_path / "out"
    rc, _, err, _ = cli("run", "--monolithic", "--scenario", str(scen), "--out", str(out), "--json", "--no-fatigue")
    assert rc == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["road"]["profile"] == "B" and summary["road"]["seed"] == 11
    assert summary["road"]["generator"] == "splitmix64"
    with open(out / "road_profile.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["z_m", "left_m", "right_m"]
    prof = build_scenario({"road": ROUGH["road"], "run": ROUGH["run"]}).road.profile(0.76)
    z = np.array([float(r[0]) for r in rows[1:]])
    left = np.array([float(r[1]) for r in rows[1:]])
    assert z.size == prof.left.size and np.array_equal(left, prof.left)
    assert all(math.isfinite(float(v)) for r in rows[1:] for v in r)


@pytest.mark.parametrize("table, key", [
    ({"profile": "Q"}, "road.profile"),                        # unknown class
    ({"profile": "custom", "Gd_n0": -1e-6}, "road.Gd_n0"),     # negative Gd
    ({"profile": "B", "seed": -1}, "road.seed"),
    ({"profile": "B", "seed": 1.5}, "road.seed"),
    ({"profile": "B", "n_min": 3.0}, "road.n_min"),
])
def test_bad_roads_are_refused_naming_the_key(table, key):
    with pytest.raises(ParameterError) as err:
        build_scenario({"road": table, "run": {"d_in": 20.0}})
    assert key in str(err.value)


def test_an_unknown_road_key_and_a_start_inside_the_rough_stretch_are_refused():
    with pytest.raises(ParameterError, match=r"unknown scenario key \[road\] 'clas'"):
        build_scenario({"road": {"clas": "B"}})
    with pytest.raises(ParameterError, match=r"d_in = 1.*length_before = 20 m"):
        build_scenario({"road": {"profile": "B"}})


def _profile_text(z, e_mm):
    return "z_m,elevation_mm\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(z, e_mm))


_Z = np.round(np.arange(-20.0, 11.0001, 0.05), 6)   # the stretch the run needs, on 5 cm


@pytest.mark.parametrize("text, problem", [
    (_profile_text(_Z, np.where(np.arange(_Z.size) == 40, np.nan, 0.0)), "non-finite"),   # NaN in a file
    (_profile_text(_Z[_Z > -5.0], np.zeros(_Z.size)), "too short"),                     # shorter than the run
    (_profile_text(np.r_[_Z[:50], _Z[48], _Z[50:]], np.zeros(_Z.size + 1)), "increas"),  # non-monotone
])
def test_bad_profile_files_are_refused_naming_the_file(tmp_path, text, problem):
    path = tmp_path / "road.csv"
    path.write_text(text)
    with pytest.raises(ParameterError) as err:
        build_scenario({"road": {"file": str(path), "length_before": 20.0, "length_after": 10.0, "dx": 0.05},
                        "run": {"d_in": 20.0}})
    assert str(path) in str(err.value) and problem in str(err.value)


def test_a_fit_s_optimum_file_keeps_the_road():
    """`fit`'s optimum.toml (`master.fit.report.scenario_toml`) builds the same scenario, its road too."""
    import tomllib

    from master.fit.report import scenario_toml

    for tables in (ROUGH, {}):
        sc = build_scenario(tables)
        assert build_scenario(tomllib.loads(scenario_toml(sc))) == sc


def test_on_a_rough_road_mu_counts_the_peaks_of_the_basic_crossing_s_stretch_only():
    """A tire's peak on the rough stretch far before the joint is the road's, not the joint's: μ takes
    each tire's peak while its axle is within the basic run's stretch (Scenario.tire_window)."""
    assert build_scenario({}).tire_window is None
    found = False
    for seed in range(12):
        sc = build_scenario({"road": {**ROUGH["road"], "seed": seed}, "run": ROUGH["run"]})
        lo, hi = sc.tire_window
        assert (lo, hi) == (-1.0, sc.W + 3.0)
        h = Monolithic().run(sc)
        whole, windowed = peaks(h, sc.W, None), peaks(h, sc.W, None, sc.tire_window)
        assert np.all(windowed.F_tire <= whole.F_tire)
        assert np.all((windowed.z_tire >= lo) & (windowed.z_tire <= hi))
        found |= bool(np.any((whole.z_tire < lo) | (whole.z_tire > hi)))
    assert found  # some profile's peak lies outside: the window decides something
