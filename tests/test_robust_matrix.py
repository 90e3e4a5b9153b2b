"""Issue 14's table-driven matrix of bad values: every option of ``run`` and every scenario key with
0, a negative, NaN, inf, a huge value and a wrong type, and the other commands' options, each
checked in this process with ``--dry-run`` (nothing simulated): exit 2 with a message naming the
input, or 0 where the value is valid.
"""
import math

import pytest

from cli_helpers import _case_base, call, case_dir  # noqa: F401  (fixtures)

# ------------------------------------------------------------------------------ the bad-input matrix
# Every option of `run` and every scenario key, with 0, a negative, NaN, inf, a huge value and a
# wrong type; each row: (arguments, expected exit status, a fragment of the message).  A new option
# or key joins by adding its row(s).  Valid values are checked with --dry-run: nothing is simulated.
BAD_NUMBERS = ["0", "-1", "nan", "inf", "1e30", "abc"]
# option -> (number of values, {value: exit status} where it differs from 2, fragment of the message)
RUN_OPTIONS = {
    "--speed": (1, {}, "speed"), "--gap": (1, {}, "gap"), "--k1": (1, {}, "k1"),
    "--wheel-x": (1, {}, "wheel"), "--position": (1, {}, "position"), "--dz": (1, {}, "dz"),
    "--dt": (1, {}, "dt"), "--bridging": (1, {"0": 0}, "bridging"), "--exit-step": (1, {"0": 0, "-1": 0}, "exit"),
    "--dh": (5, {"0": 0, "-1": 0}, "dh"), "--detail-category": (1, {}, "detail"),
    "--aashto-category": (1, {}, "aashto"), "--step": (1, {}, "step"), "--extrapolation": (1, {"0": 0}, "extrapolation"),
    "--rtol": (1, {}, "rtol"), "--atol": (1, {}, "atol"), "--max-iter": (1, {}, "max"), "--step-far": (1, {"0": 0}, "step"),  # 0: no far steps
    "--belt": (1, {}, "belt"), "--patch": (1, {}, "patch"), "--reference": (1, {}, "reference"),
    "--patch-length": (1, {}, "patch-length"), "--algorithm": (1, {}, "algorithm"),
}
MATRIX = []
for _opt, (_n, _ok, _word) in RUN_OPTIONS.items():
    for _v in BAD_NUMBERS:
        _extra = ["--algorithm", "iterative"] if _opt in ("--rtol", "--atol", "--max-iter") else []
        MATRIX.append(([_opt, *[_v] * _n, *_extra], _ok.get(_v, 2), _word))
MATRIX += [
    (["--speed", "1", "--reference", "static"], 0, ""), (["--speed", "1"], 2, "ref_speed_kmh"),  # issue 17
    (["--speed", "200"], 0, ""), (["--speed", "201"], 2, "speed"),
    (["--step", "1e-3"], 0, ""), (["--step", "1.2e-3"], 2, "step"), (["--speed", "120", "--step", "6e-4"], 2, "step"),
    (["--max-iter", "100", "--algorithm", "iterative"], 0, ""), (["--max-iter", "101", "--algorithm", "iterative"], 2, "max_iter"),
    (["--rtol", "1", "--algorithm", "iterative"], 0, ""), (["--step-far", "1"], 2, "step_far"),
    (["--position", "8"], 0, ""), (["--position", "1", "--wheel-x", "5"], 2, "wheel-x"),
    (["--k1", "20"], 0, ""), (["--k1", "160"], 0, ""), (["--gap", "1000"], 2, "gap"), (["--gap", "80"], 0, ""),
    (["--fmu-dir", "{file}"], 2, "fmu-dir"), (["--vehicle-fmu", "/nonexistent.fmu"], 2, "vehicle_fmu"),
    (["--joint-fmu", "{file}"], 2, "not an FMU"), (["--vehicle-fmu", "{dir}"], 2, "directory"),
    (["--scenario", "/nonexistent.toml"], 2, "does not exist"), (["--scenario", "{dir}"], 2, "directory"),
    (["--scenario", "{file}"], 2, "not valid TOML"), (["--out", "{file}"], 2, "--out"),
    (["--out", "{file}/x"], 2, "--out"), (["--dz", "1e-9"], 2, "too large"), (["--dz", "1e-9", "--force"], 0, ""),
]

def _fill(argv, tmp_path):
    """{file}: a text file (never a system file: root may write anywhere), {dir}: a folder."""
    (tmp_path / "a_file").write_text("hello\n")
    (tmp_path / "a_dir").mkdir(exist_ok=True)
    return [a.format(file=tmp_path / "a_file", dir=tmp_path / "a_dir") for a in argv]


VALUES = {"0": 0, "-1": -1.0, "nan": float("nan"), "inf": float("inf"), "1e30": 1e30, "abc": "abc", "true": True}


def _scenario_keys():
    import dataclasses

    from master.evaluation.fatigue import FatigueOptions
    from mbej_fmu.params import MBEJParams
    from vehicle_fmu.params import VehicleParams
    keys = [("vehicle", f.name) for f in dataclasses.fields(VehicleParams)]
    keys += [("joint", f.name) for f in dataclasses.fields(MBEJParams)]
    keys += [("fatigue", f.name) for f in dataclasses.fields(FatigueOptions)]
    keys += [("run", k) for k in ("speed_kmh", "wheel_x", "position", "belt", "patch", "dz", "dt", "d_in", "d_out",
                                  "x_monitor", "ref_speed_kmh", "reference", "bridging", "patch_length", "dh_1",
                                  "exit_step")]
    return keys


# (table, key) -> the values that are valid (exit 0); every other value of VALUES must exit 2 naming the key.
# Huge values accepted where they do not break the physics but give its limit (every mode kept).  Issue 29
# bounds the rest physically (master.inputs.checks): an inertia beyond m_C (l1 + l2)^2, a beam heavier than
# osmium filling 1 m^2, a section modulus or weld area beyond the section's, a monitor point on an overhang
# (x_monitor = 0: IM 7.41) are refused.
VALID = {
    **{("vehicle", k): {"0"} for k in ("c_s1", "c_s2", "C_T1", "C_T2")},      # no damping
    ("joint", "x_xb1"): {"0"}, ("joint", "c_box"): {"0"}, ("joint", "c1"): {"0"}, ("joint", "c2"): {"0"},
    ("joint", "zeta_s"): {"0"}, ("joint", "f_cut"): {"1e30"},                # every mode
    ("joint", "W_Z"): {"0"}, ("joint", "A_weld"): {"0"},                     # 0: the defaults
    ("fatigue", "repeating"): {"true"},
    ("run", "belt"): {"true"}, ("run", "bridging"): {"0"}, ("run", "dh_1"): {"0"},
    ("run", "exit_step"): {"0"},
}
FRAGMENT = {("run", "speed_kmh"): "speed", ("run", "ref_speed_kmh"): "ref_speed", ("run", "dh_1"): "dh_1"}


def _toml(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return repr(v)


SCENARIO_MATRIX = [(t, k, v, 0 if v in VALID.get((t, k), ()) else 2, FRAGMENT.get((t, k), k))
                   for t, k in _scenario_keys() for v in VALUES]


@pytest.mark.parametrize("argv, status, word", MATRIX, ids=[" ".join(r[0]) for r in MATRIX])
def test_bad_input_matrix_options(argv, status, word, case_dir):
    tmp_path = case_dir
    argv = _fill(argv, tmp_path)
    rc, out, err = call("run", "--dry-run", "--fmu-dir", tmp_path / "fmus", *argv)  # the row's options last: they win
    assert rc == status, err
    if status:
        assert word in err and "error" in err, err
        assert "Traceback" not in err
    else:
        assert "nothing simulated" in out
    assert not (tmp_path / "fmus").exists()


@pytest.mark.parametrize("table, key, value, status, word", SCENARIO_MATRIX,
                         ids=[f"[{t}] {k} = {v}" for t, k, v, _, _ in SCENARIO_MATRIX])
def test_bad_input_matrix_scenario_keys(table, key, value, status, word, case_dir):
    path = case_dir / "s.toml"
    path.write_text(f"[{table}]\n{key} = {_toml(VALUES[value])}\n")
    rc, out, err = call("run", "--dry-run", "--monolithic", "--scenario", path)
    assert rc == status, err
    if status:
        assert word in err and "error" in err, err


OTHER_COMMANDS = [
    (["study", "speed", "--monolithic", "--workers", "-1"], "workers"),
    (["study", "speed", "--monolithic", "--workers", "abc"], "workers"),
    (["study", "speed", "--monolithic", "--values", "nan", "--workers", "x"], "workers"),
    (["study", "--param", "vehicle.m_C", "--values", "abc", "--monolithic"], "abc"),
    (["study", "--param", "belt", "--values", "1", "--monolithic"], "belt"),
    (["study", "speed", "--monolithic", "--scheduler", "nonsense"], "--scheduler"),
    (["study", "speed", "--monolithic", "--resume"], "--out"),
    (["study", "speed", "--monolithic", "--step", "inf"], "step"),
    (["fit", "--targets", "/nonexistent.toml", "--free", "bridging"], "does not exist"),
    (["fit", "--targets", "{dir}", "--free", "bridging"], "directory"),
    (["export-ssp", "--out", "x.ssp", "--step", "inf"], "step"),
    (["export-ssp", "--out", "x.ssp", "--step", "0"], "step"),
    (["export-ssp", "--out", "x.ssp", "--step", "0.05"], "step"),
    (["export-ssp", "--out", "x.ssp", "--step", "abc"], "step"),
    (["run-ssp", "/nonexistent.ssp"], "nonexistent.ssp"),
    (["run-ssp", "{file}"], "a_file"),
    (["check-ssp", "{dir}"], "a_dir"),
    (["build", "--fmu-dir", "{file}"], "fmu-dir"),
]


@pytest.mark.parametrize("argv, word", OTHER_COMMANDS, ids=[" ".join(r[0]) for r in OTHER_COMMANDS])
def test_bad_input_matrix_other_commands(argv, word, case_dir, monkeypatch):
    tmp_path = case_dir
    monkeypatch.chdir(tmp_path)  # export-ssp's relative output and fmus/ land here, and must not
    rc, out, err = call(*_fill(argv, tmp_path))
    assert rc == 2, err
    assert word in err and "Traceback" not in err, err
    assert not (tmp_path / "fmus").exists() and not (tmp_path / "x.ssp").exists()
