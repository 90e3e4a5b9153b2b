"""Issue 17: the bad inputs and faults of a new user's ~500 tries that ended in a crash, a traceback,
a hang, lost data or an exit 0 with nonsense - one test (or a table row) per case found.

Each refused input ends with exit 2 and a message naming the input and what is allowed, within
seconds, nothing loaded or simulated (``--dry-run`` where the command would run); the faults during
work end with exit 1 and their reason.  The companion of tests/test_robust.py (issue 14).
"""
from __future__ import annotations

import errno
import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import ENV, call, cli, short  # noqa: F401  (short: a fixture)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def broken_fmus(fmus_built, tmp_path_factory):
    """Copies of the vehicle FMU damaged one way each."""
    d = tmp_path_factory.mktemp("broken")
    src = fmus_built["vehicle"]
    with zipfile.ZipFile(src) as z:
        slave = z.read("resources/slavemodule.txt").decode().strip()

    def make(name, keep=lambda n: True, patch=lambda n, data: data, extra=None):
        with zipfile.ZipFile(src) as z, zipfile.ZipFile(d / name, "w") as out:
            for info in z.infolist():
                if keep(info.filename):
                    out.writestr(info, patch(info.filename, z.read(info)))
            if extra:
                out.writestr(*extra)
        return d / name

    return {
        "no_resources": make("nores.fmu", keep=lambda n: not n.startswith("resources/")),
        "garbage_binary": make("garbage.fmu", patch=lambda n, b: b"\x7fELF garbage" * 50
                               if n == "binaries/linux64/MbejVehicle.so" else b),
        "absolute_member": make("abs.fmu", extra=("/tmp/mbej-evil.txt", "x")),
        "parent_member": make("parent.fmu", extra=("resources/../../evil.txt", "x")),
        "broken_slave": make("slave.fmu", patch=lambda n, b: b"this is not python(\n" + b
                             if n == f"resources/{slave}.py" else b),
    }


# --------------------------------------------------------------------------- input files
@pytest.mark.parametrize("what, words", [
    ("/dev/zero", ["/dev/zero", "not a regular file"]),
    ("{fifo}", ["fifo.toml", "not a regular file"]),
    ("{deep}", ["deep.toml", "nested too deeply"]),
    ("", ["empty path"]),
    ("{big}", ["big.toml", "bytes"]),
])
def test_a_scenario_file_that_is_no_regular_toml_file_is_refused_at_once(what, words, tmp_path):
    """/dev/zero and a FIFO were read until the kernel killed the process (24 GB) or for ever; 400
    nested inline tables gave a RecursionError traceback; '' was taken for no file."""
    os.mkfifo(tmp_path / "fifo.toml")
    (tmp_path / "deep.toml").write_text("a = " + "{b = " * 400 + "1" + "}" * 400 + "\n")
    (tmp_path / "big.toml").write_text("# " + "x" * (2 << 20) + "\n")
    path = what.format(fifo=tmp_path / "fifo.toml", deep=tmp_path / "deep.toml", big=tmp_path / "big.toml")
    rc, out, err = call("run", "--dry-run", "--monolithic", "--scenario", path)
    assert rc == 2 and all(w in err for w in words), err
    assert "Traceback" not in err
    rc, out, err = call("fit", "--targets", path, "--free", "bridging")
    assert rc == 2 and "targets file" in err and "scenario file" not in err, err


@pytest.mark.parametrize("argv, word", [
    (["run", "--monolithic", "--dry-run", "--out", ""], "--out: an empty path"),
    (["run", "--dry-run", "--fmu-dir", "", "--vehicle-fmu", "{v}"], "--fmu-dir: an empty path"),
    (["study", "speed", "--monolithic", "--out", ""], "--out: an empty path"),
    (["export-ssp", "--out", "/dev/full"], "not a regular file"),
    (["export-ssp", "--out", ""], "--out: an empty path"),
    (["check-ssp", "{dir}"], "is a directory"),
])
def test_output_paths_and_archives_that_cannot_be_what_they_are_named_are_refused(argv, word, tmp_path,
                                                                                   fmus_built, monkeypatch):
    """--out '' wrote nothing and said nothing, --fmu-dir '' built into the current folder,
    export-ssp --out /dev/full read the device until killed, check-ssp on a folder said 'does not
    exist'."""
    monkeypatch.chdir(tmp_path)
    argv = [a.format(v=fmus_built["vehicle"], dir=tmp_path) for a in argv]
    rc, out, err = call(*argv)
    assert rc == 2 and word in err, err
    assert not list(tmp_path.glob("*.fmu"))


# --------------------------------------------------------------------------- FMU files
@pytest.mark.parametrize("kind, words, status", [
    ("no_resources", ["without its resources/", "crash"], 2),
    ("absolute_member", ["outside its folder", "/tmp/mbej-evil.txt"], 2),
    ("parent_member", ["outside its folder"], 2),
    ("garbage_binary", ["loading the FMU's binary failed"], 2),
    ("broken_slave", ["Python slave module", "could not be loaded", "SyntaxError"], 2),
])
def test_a_damaged_fmu_is_refused_by_the_dry_run_with_its_reason(kind, words, status, broken_fmus, fmus_built):
    """An FMU without resources/ crashed the process (SIGSEGV, no output); a member with an absolute
    path and a garbage binary gave fmpy's tracebacks; a broken slave gave '[ctor] findClass'.  The
    dry run now loads what it says it checks, so the run would not fail after it said 'checked'."""
    rc, out, err, _ = cli("run", "--dry-run", "--vehicle-fmu", broken_fmus[kind], "--joint-fmu", fmus_built["mbej"])
    assert rc == status and all(w in err for w in words), err
    assert "Traceback" not in err and "findClass" not in err


def test_the_dry_run_loads_and_initialises_the_fmus_it_checks(fmus_built):
    rc, out, err = call("run", "--dry-run", "--vehicle-fmu", fmus_built["vehicle"], "--joint-fmu", fmus_built["mbej"])
    assert rc == 0, err
    assert out.count("loaded and initialised with the scenario's parameters") == 2
    rc, out, err = call("run", "--dry-run", "--json", "--vehicle-fmu", fmus_built["vehicle"],
                        "--joint-fmu", fmus_built["mbej"])
    plan = json.loads(out)  # --dry-run --json printed text
    assert rc == 0 and plan["dry_run"] and plan["fmus"]["vehicle"]["loaded"] and plan["fmus"]["mbej"]["loaded"]
    assert plan["plan"]["parts"][0]["name"] == "crossing" and plan["plan"]["expected_wall_time_s"] > 0


# --------------------------------------------------------------------------- options that cannot act
@pytest.mark.parametrize("argv, words", [
    (["run", "--monolithic", "--algorithm", "iterative"], ["--algorithm", "monolithic"]),
    (["run", "--monolithic", "--step", "1e-3"], ["--step", "monolithic"]),
    (["run", "--monolithic", "--vehicle-fmu", "/nonexistent.fmu"], ["--vehicle-fmu", "monolithic"]),
    (["run", "--rtol", "1e-3"], ["--rtol", "iterative"]),
    (["run", "--algorithm", "jacobi", "--atol", "1e-3", "--max-iter", "4"], ["--atol", "--max-iter", "iterative"]),
    (["run", "--no-fatigue", "--detail-category", "90"], ["--detail-category", "--no-fatigue"]),
    (["study", "speed", "--monolithic", "--extrapolation", "2"], ["--extrapolation", "monolithic"]),
])
def test_an_option_that_would_do_nothing_is_refused(argv, words, tmp_path):
    """These ran with exit 0, the option ignored and nothing said."""
    rc, out, err = call(*argv, "--dry-run" if argv[0] == "run" else "--no-progress", "--fmu-dir", tmp_path / "f")
    assert rc == 2 and all(w in err for w in words), err
    assert not (tmp_path / "f").exists()


# --------------------------------------------------------------------------- validity of the model
@pytest.mark.parametrize("argv, words", [
    (["--gap", "999"], ["B = 0.999", "bridges", "(given as --gap 999 mm)"]),
    (["--exit-step", "119"], ["exit_step = 0.119", "static", "compression", "(given as --exit-step 119 mm)"]),
    (["--dh", "-119", "-119", "-119", "-119", "-119"], ["dh_1 = -0.119", "compression"]),
    (["--speed", "8"], ["ref_speed_kmh = 10.0", "<= the crossing's speed 8 km/h", "--reference static"]),
    (["--k1", "1e-9"], ["k1 = 0.001", "(given as --k1 1e-09 kN/mm)"]),
])
def test_physics_outside_the_model_s_validity_is_refused(argv, words):
    """--gap 999 gave mu 6-8 and 0.44 m deflections, --exit-step 119 mu 3.4, --dh -119 x 5 IM exactly
    -1 on every beam: accepted with exit 0.  A value given in the command line's units is shown as
    given beside its SI value (--k1 1e-9 was reported in N/m only, with the unit twice)."""
    rc, out, err = call("run", "--dry-run", "--monolithic", *argv)
    assert rc == 2 and all(w in err for w in words), err
    assert "N/m N/m" not in err and "np.float64" not in err


def test_a_tire_compressed_beyond_reason_and_dh_given_twice_are_refused(tmp_path):
    (tmp_path / "kt.toml").write_text("[vehicle]\nK_T1 = 1e-3\n")  # calibrated, then a math domain error at 0.25 ms
    rc, out, err = call("run", "--dry-run", "--monolithic", "--scenario", tmp_path / "kt.toml")
    assert rc == 2 and "K_T1" in err and "static compression" in err, err
    (tmp_path / "dh.toml").write_text("[run]\ndh = [0.001, 0, 0, 0, 0]\ndh_1 = 0.002\n")  # one silently won
    rc, out, err = call("run", "--dry-run", "--monolithic", "--scenario", tmp_path / "dh.toml")
    assert rc == 2 and "dh and dh_1 exclude each other" in err, err


def test_a_crossing_at_its_reference_speed_is_said_to_have_im_zero():
    rc, out, err = call("run", "--dry-run", "--monolithic", "--speed", "10")
    assert rc == 0 and "IM is 0 by definition" in err, err


# --------------------------------------------------------------------------- JSON
def test_impact_factors_that_cannot_be_computed_are_null_and_warn_nothing(recwarn):
    """A zero reference deflection gave -Infinity in --json (not JSON) and numpy RuntimeWarnings."""
    from master.evaluation.impact import Peaks, impact_factors
    from master.evaluation.summary import json_safe

    run = Peaks(np.full(4, 5e4), {"front": np.ones(5), "rear": np.ones(5)}, np.full(4, 4e4))
    ref = Peaks(np.full(4, np.nan), {"front": np.zeros(5), "rear": np.full(5, np.nan)}, np.full(4, 4e4))
    out = impact_factors(run, ref)
    assert out["IM"]["front"] == [None] * 5 and out["IM"]["rear"] == [None] * 5
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    assert json.loads(json.dumps(json_safe({"a": np.float64(-np.inf), "b": [np.nan, 1.0], "c": np.int64(3)}),
                                 allow_nan=False)) == {"a": None, "b": [None, 1.0], "c": 3}


# --------------------------------------------------------------------------- fit targets
@pytest.mark.parametrize("spec, word", [
    ("{value = 1e300, tol = 1e-300}", "mu_FL.value"),
    ("{value = 0.3, tol = 1e-300}", "mu_FL.tol"),
    ("{value = -2.0, tol = 0.03}", "mu_FL.value"),
])
def test_fit_targets_the_optimiser_cannot_use_are_refused(spec, word, tmp_path):
    """{value = 1e300, tol = 1e-300} ended in scipy's 'Residuals are not finite' traceback."""
    (tmp_path / "t.toml").write_text(f"[targets]\nmu_FL = {spec}\n")
    rc, out, err = call("fit", "--targets", tmp_path / "t.toml", "--free", "bridging", "--workers", "0")
    assert rc == 2 and word in err and "Traceback" not in err, err


# --------------------------------------------------------------------------- studies
def _study(short, out, *more):
    return ["study", "gap", "--values", "40", "80", "--scenario", short, "--dt", "5e-4", "--monolithic",
            "--workers", "0", "--out", out, "--no-plots", "--no-progress", "--json", *more]


def test_a_stored_study_is_neither_discarded_nor_overwritten_without_being_asked(short, tmp_path):
    """Rerunning a finished study into its --out without --resume truncated runs.jsonl and
    points.jsonl at once: Ctrl-C 4 s later left them empty."""
    rc, out, err = call(*_study(short, tmp_path))
    assert rc == 0, err
    before = (tmp_path / "runs.jsonl").read_bytes()
    rc, out, err = call(*_study(short, tmp_path))
    assert rc == 2 and "holds a study already (2 points and 4 crossings stored)" in err and "--overwrite" in err, err
    assert (tmp_path / "runs.jsonl").read_bytes() == before
    rc, out, err = call(*_study(short, tmp_path, "--resume", "--overwrite"))
    assert rc == 2 and "exclude each other" in err
    rc, out, err = call(*_study(short, tmp_path, "--overwrite"))
    assert rc == 0 and json.loads(out)["runs"] == {"computed": 4, "reused": 0, "unreadable_lines": 0}, err  # 2 points, 2 refs


def test_stored_lines_of_the_wrong_shape_are_recomputed_not_a_traceback(short, tmp_path):
    """--resume on runs.jsonl lines that are valid JSON with values "garbage", or with only a key,
    gave a traceback."""
    rc, out, err = call(*_study(short, tmp_path))
    assert rc == 0, err
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    first = json.loads(lines[0])
    garbage = {k: ("garbage" if k != "key" else v) for k, v in first.items()}
    (tmp_path / "runs.jsonl").write_text("\n".join([json.dumps(garbage), json.dumps({"key": first["key"]}),
                                                    *lines[1:]]) + "\n")
    points = (tmp_path / "points.jsonl").read_text().splitlines()
    p0 = json.loads(points[0])
    (tmp_path / "points.jsonl").write_text(json.dumps(dict(p0, IM="garbage")) + "\n" + "\n".join(points[1:]) + "\n")
    rc, out, err = call(*_study(short, tmp_path, "--resume"))
    assert rc == 0 and "Traceback" not in err, err
    res = json.loads(out)
    assert res["runs"] == {"computed": 1, "reused": 3, "unreadable_lines": 3} and all(p["status"] == "ok" for p in
                                                                                      res["points"])


def test_a_study_too_large_is_refused_with_its_count_and_estimate_before_planning(tmp_path):
    """A 1.64-million-point grid stored nothing for minutes (every point planned first); an
    11,651-point one started with a 7.7 h estimate."""
    speeds = [str(v) for v in range(10, 131)]
    gaps = [str(v) for v in range(20, 81)]
    ks = [str(v) for v in range(20, 240)]
    rc, out, err = call("study", "--param", "speed", "--values", *speeds, "--param", "gap", "--values", *gaps,
                        "--param", "k1", "--values", *ks, "--monolithic", "--out", tmp_path / "s")
    assert rc == 2 and f"{121 * 61 * 220:,} points" in err and "expected wall time" in err and "--force" in err, err
    assert not (tmp_path / "s").exists()


# --------------------------------------------------------------------------- SSP
def test_an_ssd_whose_step_is_no_number_is_refused_naming_it(fmus_built, short, tmp_path):
    from master.inputs.scenario import ScenarioInput
    from master.ssp import export_ssp

    path = export_ssp(ScenarioInput.from_file(short).build(), tmp_path / "a.ssp", fmus_built)
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(path) as z, zipfile.ZipFile(bad, "w") as out:
        for info in z.infolist():
            data = z.read(info)
            if info.filename == "SystemStructure.ssd":
                data = re.sub(rb'baseStepSize="[^"]*"', b'baseStepSize="abc"', data)
            out.writestr(info, data)
    rc, out, err = call("check-ssp", bad)
    assert rc == 2 and "baseStepSize='abc'" in err and "Traceback" not in err, err


def test_run_ssp_does_not_present_a_run_before_the_joint_as_the_crossing_s_peaks(fmus_built, short, tmp_path):
    """--stop 0.1 printed the peaks of a run that ended before the truck reached the joint."""
    from master.inputs.scenario import ScenarioInput
    from master.ssp import export_ssp

    path = export_ssp(ScenarioInput.from_file(short).build(), tmp_path / "a.ssp", fmus_built, step=5e-4)
    rc, out, err = call("run-ssp", path, "--stop", "0.01", "--json")
    res = json.loads(out)
    assert rc == 0 and "F_tire_max_N" not in res and "before any tire reaches the joint" in res["note"], err
    assert res["crossing_complete"] is False


def test_an_export_that_fails_leaves_no_temporary_file_and_names_its_file(fmus_built, short, tmp_path, monkeypatch):
    """A full disk left .x.ssp.tmp behind and was reported without the file's name."""
    from master.inputs.scenario import ScenarioInput
    from master.ssp import export_ssp

    def full(self, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(zipfile.ZipFile, "write", full)
    with pytest.raises(OSError) as exc:
        export_ssp(ScenarioInput.from_file(short).build(), tmp_path / "x.ssp", fmus_built)
    assert "x.ssp" in str(exc.value) and "No space left" in str(exc.value)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- temporary folders
def test_temporary_folders_are_removed_after_a_failed_load_and_after_a_killed_study(broken_fmus, short, tmp_path):
    """22 mbej-* and 3 mbej_basis_* folders were left in the temp folder by interrupted studies,
    tracebacks and failed loads.  Every command's temporary folders live under one root it removes at
    exit; a root whose process died (SIGKILL) is removed by the next command."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(ENV, TMPDIR=str(tmp))
    env.pop("MBEJ_TMP_ROOT", None)
    run = subprocess.run([sys.executable, "-m", "master.cli", "run", "--dry-run", "--vehicle-fmu",
                          broken_fmus["garbage_binary"]], env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 2 and list(tmp.iterdir()) == [], (run.stderr[-500:], list(tmp.iterdir()))
    argv = ["study", "speed", "--values", "30", "40", "50", "60", "--scenario", short, "--dt", "5e-4", "--monolithic",
            "--workers", "2", "--out", tmp_path / "s", "--no-plots", "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-m", "master.cli", *map(str, argv)], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 600
    runs = tmp_path / "s" / "runs.jsonl"
    while time.monotonic() < deadline and not (list(tmp.glob("mbej-cosim-*")) and runs.is_file()
                                               and runs.read_text().count("\n") >= 1):
        time.sleep(0.1)  # the pool's root made, its workers at work
    assert list(tmp.glob("mbej-cosim-*")), "the study made no temporary root"
    os.kill(proc.pid, signal.SIGKILL)  # the study only: its workers die with it (PR_SET_PDEATHSIG)
    proc.wait(timeout=900)
    time.sleep(1.0)
    run = subprocess.run([sys.executable, "-m", "master.cli", "run", "--dry-run", "--monolithic"], env=env,
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0 and list(tmp.iterdir()) == [], list(tmp.iterdir())


def test_a_monolithic_step_far_is_its_own_not_a_multiple_of_the_communication_step():
    """--step-far 3e-4 was refused with --monolithic as 'a multiple of step = 0.0002 s', a step a
    monolithic run does not have; there it bounds the far steps (the most internal steps within it)."""
    rc, out, err = call("run", "--monolithic", "--step-far", "3e-4", "--dry-run")
    assert rc == 0 and "steps expected" in out, err
    rc, _, err = call("run", "--step-far", "3e-4", "--dry-run")
    assert rc == 2 and "multiple of step" in err
    rc, _, err = call("run", "--monolithic", "--step-far", "-1", "--dry-run")
    assert rc == 2 and "step_far" in err
