"""Fatigue in the runs and studies: ``mbej-cosim run`` reports it (table, JSON, plots), a study
carries the governing damage, the options are checked before anything runs, and the weld
stresses of a co-simulated run equal the monolithic ones (the FMU's outputs, read every step).

The physics of the stresses, the rainflow counting and the S-N curves are tested in
tests/test_fatigue.py; this file tests their use by the master."""
import json

import numpy as np
import pytest

from master.cli import main
from master.engines.cosim import CoSimulation, CosimOptions
from master.engines.monolithic import Monolithic
from master.inputs.scenario import build_scenario

SHORT = ["--scenario", "tests/data/golden_0dec72c/short.toml"]


def test_run_reports_the_fatigue_of_the_crossing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--monolithic", *SHORT, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Fatigue of the CB/XB welds" in text and "governing weld: XB" in text
    s = json.loads((out / "summary.json").read_text())
    fat = s["fatigue"]
    n_xb = s["scenario"]["joint"]["n_xb"]
    for key in ("max_stress_range", "n_cycles", "damage", "crossings_to_failure", "below_threshold"):
        assert len(fat[key]) == n_xb and all(len(row) == 5 for row in fat[key]), key
    g = fat["governing"]
    dmg = np.array(fat["damage"])
    assert g["damage"] == dmg.max() > 0 and dmg[g["xb"] - 1, g["cb"] - 1] == g["damage"]
    assert g["crossings_to_failure"] == pytest.approx(1 / g["damage"], rel=1e-12)
    assert fat["options"]["detail_category"] == 71 and fat["options"]["aashto_category"] == "C"
    for png in ("fatigue_damage.png", "fatigue_governing_stress.png"):
        assert (out / png).stat().st_size > 10_000
    # without the weld stresses: no fatigue, and the rest unchanged
    assert main(["run", "--monolithic", *SHORT, "--json", "--no-fatigue"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert "fatigue" not in plain and plain["mu"] == s["mu"] and plain["IM"] == s["IM"]


def test_a_lower_detail_category_gives_more_damage(capsys):
    res = {}
    for cat in ("71", "36"):
        # the static reference: the fatigue is the crossing's, the 10 km/h run would only cost time
        assert main(["run", "--monolithic", *SHORT, "--reference", "static", "--json", "--detail-category", cat]) == 0
        res[cat] = json.loads(capsys.readouterr().out)["fatigue"]["governing"]["damage"]
    # N ~ (delta_sigma_C)^3 above the constant-amplitude limit: (71/36)^3 = 7.7 times the damage
    # where every range is there, more where ranges fall below category 71's limit only
    assert res["36"] > 7.0 * res["71"]


@pytest.mark.parametrize("args,toml,word", [
    (["--detail-category", "75"], "", "detail_category"),
    (["--detail-category", "0"], "", "detail_category"),
    (["--aashto-category", "F"], "", "aashto_category"),
    ([], "[joint]\nW_Z = -1e-4\n", "W_Z"),
    ([], "[joint]\nA_weld = -1.0\n", "A_weld"),
    ([], "[fatigue]\ngamma_Mf = 0.0\n", "gamma_Mf"),
    ([], "[fatigue]\nslope = 3\n", "slope"),
])
def test_bad_fatigue_input_is_refused_naming_it(tmp_path, capsys, args, toml, word):
    sc = tmp_path / "s.toml"
    sc.write_text(toml)
    fmu_dir = tmp_path / "fmus"
    assert main(["run", "--scenario", str(sc), "--fmu-dir", str(fmu_dir), *args]) == 2
    err = capsys.readouterr().err
    assert word in err and "error" in err
    assert not fmu_dir.exists()


def test_a_study_carries_the_governing_damage(tmp_path, capsys):
    assert main(["study", "speed", "--values", "30", "60", "--monolithic", *SHORT, "--workers", "0",
                 "--out", str(tmp_path), "--no-progress", "--json"]) == 0
    pts = json.loads(capsys.readouterr().out)["points"]
    assert all(p["fatigue"]["governing"]["damage"] > 0 for p in pts)
    header = (tmp_path / "study.csv").read_text().splitlines()[0]
    assert "fatigue_damage" in header and "fatigue_weld" in header


def test_the_fmus_weld_stresses_equal_the_monolithic_ones_at_step_dt(fmus_built):
    """Co-simulated at communication step = dt with first-order extrapolation, the coupling is the
    monolithic one (the forces agree to ~1e-13); the joint FMU's sigma outputs, read at every
    point, then equal the monolithic engine's weld stresses to 1e-12 of their largest value."""
    sc = build_scenario(d_out=0.6, dt=1e-4, speed_kmh=60.0)
    mono = Monolithic(weld_stresses=True).run(sc)
    co = CoSimulation(CosimOptions(step=1e-4, extrapolation=1), fmus_built, weld_stresses=True).run(sc)
    assert co.error is None, co.error
    n = min(len(mono.t), len(co.t))
    scale = np.abs(mono.sigma[:n]).max()
    diff = np.abs(co.sigma[:n] - mono.sigma[:n]).max() / scale
    print(f"\nco-simulated vs monolithic weld stresses: {diff:.2e} of {scale / 1e6:.1f} MPa")
    assert scale > 1e7 and diff < 1e-12
