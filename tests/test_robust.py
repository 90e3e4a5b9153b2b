"""Issue 14: no traceback, no hang, no silent nonsense.

One test (or a few) per item of the issue, driving the command line in a subprocess as a user
would: Ctrl-C during a run (five times: a crash one time in four would show), the inputs that
hung or printed nonsense, output paths, interrupted and killed studies and fits, the inputs that
gave raw tracebacks, progress and wall time; and a table-driven matrix of bad values for every
option and scenario key (tests/test_robust_matrix.py).

Runs are short: the short scenario (d_out = 0.6 m, reference at 20 km/h) at a 5e-4 s step; a
refused input exits before any FMU is loaded, within seconds.
"""
import json
import os
import random
import re
import time
from pathlib import Path

import pytest

from cli_helpers import (FAST, SHORT, Terminal, _case_base, call, case_dir, cli, fmu_dir,  # noqa: F401  (fixtures)
                         short)

# ------------------------------------------------------------------------------ 1. Ctrl-C during run
def test_ctrl_c_during_run_ends_it_between_steps_every_time(short, fmu_dir, tmp_path):
    """Five co-simulated runs, Ctrl-C (SIGINT to the process group) once the crossing or the
    reference run is under way: exit 130 every time, no traceback nor fatal FMU error, the partial
    history and a summary that says what was interrupted.  (Before: exit 1 'FMU ... fatal ...
    KeyboardInterrupt()', or a segfault about one time in four.)"""
    codes = []
    # where: the phase's bar at 0 % (its FMUs starting: instantiate, initialise) or past it (the time loop);
    # the crossing at 10 km/h and the reference at 2 km/h in 5e-5 s steps (~50 000 and ~250 000 exchanges:
    # ~1.2 s with the weld stresses and ~2.5 s without through the C loop here; at 30 km/h and 2.5e-4 s the
    # crossing's 3 400 took 30 ms, done before its bar showed it under way), so that the Ctrl-C sent after a
    # bar moved lands in its loop (the bar lags the loop by up to 0.25 s); the reference runs beside the
    # crossing (`job.reference_beside`: expected longer than a worker's start) and is still under way once
    # the crossing and the static reference are done
    slow_ref = tmp_path / "slow_ref.toml"
    slow_ref.write_text(SHORT.replace("ref_speed_kmh = 20.0", "ref_speed_kmh = 2.0"))
    plan = [("crossing", False), ("crossing", True), ("reference run", True), ("reference run", False),
            ("crossing", True)]
    for i, (part, in_loop) in enumerate(plan):
        out = tmp_path / f"run{i}"
        t = Terminal("run", "--scenario", slow_ref, "--dt", "5e-5", "--step", "5e-5", "--step-far", "0", "--speed",
                     "10", "--fmu-dir", fmu_dir, "--out", out)
        percent = rb"[1-9][0-9]?%" if in_loop else rb"0%"
        assert t.wait_for(part.encode() + rb"[^:]*: +" + percent), t.err.decode(errors="replace")
        time.sleep(random.Random(i).uniform(0.0, 0.2))
        t.ctrl_c()
        rc, stdout, stderr = t.finish()
        codes.append(rc)
        assert rc == 130, (rc, stderr[-2000:])
        assert "Traceback" not in stderr and "fatal" not in stderr.lower(), stderr[-2000:]
        assert "interrupted (Ctrl-C)" in stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["interrupted"] is True and summary["interrupted_part"] in ("crossing", "static reference",
                                                                                   "reference run")
        assert "mu" not in summary  # no impact factors from a part of a run
        rows = (out / "crossing.csv").read_text().splitlines()
        assert len(rows) >= 2  # header and at least the first instant
        if summary["interrupted_part"] == "reference run" and summary["interrupted_at_s"] is not None:
            assert (out / "reference.csv").is_file()
    print(f"\nexit codes of {len(plan)} interrupted runs: {codes}")


def test_ctrl_c_during_a_monolithic_run_too(tmp_path):
    # the reference (in its own process beside the crossing) at 1 km/h in 1e-4 s steps: ~250 000 steps,
    # still under way when the crossing's 4 000 are done and its bar has moved (at 5 km/h, ~50 000 steps
    # took the monolithic engine's C loop 0.3 s, and the bar sometimes never showed them under way)
    slow_ref = tmp_path / "slow_ref.toml"
    slow_ref.write_text(SHORT.replace("ref_speed_kmh = 20.0", "ref_speed_kmh = 1.0"))
    t = Terminal("run", "--monolithic", "--scenario", slow_ref, "--dt", "1e-4", "--step-far", "0", "--out", tmp_path)
    assert t.wait_for(rb"reference run \(1 km/h\): +[1-9][0-9]?%")
    t.ctrl_c()
    rc, _, stderr = t.finish()
    assert rc == 130 and "Traceback" not in stderr
    assert json.loads((tmp_path / "summary.json").read_text())["interrupted_part"] == "reference run"
    assert (tmp_path / "reference.csv").is_file()


# ------------------------------------------------------------------------------ 2. hangs and nonsense
@pytest.mark.parametrize("argv, words", [
    (["--step", "1e9"], ["step", "exchanges"]),             # hung for ever in one doStep
    (["--step", "0.05"], ["step", "<= 0.001176 s"]),          # mu_FL 0.04 instead of 0.29
    (["--speed", "1e9"], ["speed", "[1, 200] km/h"]),         # crossed in one step, mu = -0.000
    (["--speed", "0.01"], ["speed", "[1, 200] km/h"]),        # hours without output
    (["--dz", "1e-9"], ["too large", "internal steps"]),      # 1e10 internal steps
    (["--monolithic", "--dt", "1e-7"], ["too large", "GiB"]),  # 28 GiB of histories
])
def test_runs_that_hung_or_gave_nonsense_are_refused_within_seconds(argv, words, tmp_path):
    rc, out, err, seconds = cli("run", *argv, "--fmu-dir", tmp_path / "fmus")
    assert rc == 2, err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "fmus").exists()  # refused before any FMU was built or loaded
    assert "Traceback" not in err


def test_force_passes_the_size_limit_and_dry_run_states_the_plan(tmp_path):
    rc, out, _ = call("run", "--dz", "1e-9", "--force", "--dry-run", "--fmu-dir", tmp_path / "fmus")
    assert rc == 0 and "internal steps" in out and "expected wall time" in out and "nothing simulated" in out
    rc, out, _ = call("run", "--monolithic", "--dry-run")
    assert rc == 0
    assert re.search(r"crossing +60 km/h, 0.5676 s simulated: [\d,]+ steps expected \(11,352 of 5e-05 s without far "
                     r"steps\)", out), out
    assert "reference run  10 km/h" in out and "MiB of histories" in out and "peak memory about" in out
    rc, out, _ = call("run", "--monolithic", "--dry-run", "--step-far", "0")
    assert rc == 0 and re.search(r"crossing +60 km/h, 0.5676 s simulated: 11,352 steps of 5e-05 s", out), out


# ------------------------------------------------------------------------------ 3. output paths
def _unwritable_dir(tmp_path):
    if os.geteuid() != 0:
        d = tmp_path / "ro"
        d.mkdir()
        d.chmod(0o555)
        return d
    try:  # root ignores permission bits: a folder of a read-only file system
        fd = os.open("/sys/.mbej-probe", os.O_CREAT | os.O_WRONLY)
    except OSError:
        return Path("/sys")
    os.close(fd)
    pytest.skip("no unwritable folder here")


@pytest.mark.parametrize("command", ["run", "study", "fit", "export-ssp"])
def test_an_unusable_output_path_is_refused_before_any_work(command, tmp_path):
    targets = tmp_path / "t.toml"
    targets.write_text("[targets]\nmu_FL = {value = 0.2, tol = 0.03}\n")
    extra = {"run": ["--monolithic"], "study": ["speed", "--monolithic"],
             "fit": ["--targets", targets, "--free", "bridging"], "export-ssp": []}[command]
    ro = _unwritable_dir(tmp_path)
    a_file = tmp_path / "a_file"  # never a system file: root may write anywhere
    a_file.write_text("not an archive\n")
    bad = [ro / "sub", a_file / "sub"] + ([tmp_path, a_file] if command == "export-ssp" else [a_file])
    for path in bad:
        rc, out, err, seconds = cli(command, *extra, "--out", path, "--fmu-dir", tmp_path / "fmus")
        assert rc == 2 and "--out" in err and str(path) in err, (path, err)
        assert "Traceback" not in err and not (tmp_path / "fmus").exists()
    assert a_file.read_text() == "not an archive\n"  # export-ssp does not overwrite a file that is no SSP archive


def test_when_writing_fails_anyway_the_results_are_printed_and_the_missing_file_named(short, tmp_path):
    out = tmp_path / "out"
    (out / "summary.json").mkdir(parents=True)  # a folder where the file should go
    rc, stdout, err, _ = cli("run", "--monolithic", "--scenario", short, "--reference", "static", "--dt", "5e-4",
                             "--out", out)
    assert rc == 1
    assert "Impact factors" in stdout and "mu" in stdout  # the table is printed
    assert "could not write summary.json" in err and "Traceback" not in err
    assert (out / "crossing.csv").is_file() and (out / "tire_loads.png").is_file()


# ------------------------------------------------------------------------------ 5. tracebacks before
@pytest.fixture(scope="module")
def bad_files(tmp_path_factory, fmus_built):
    import zipfile

    d = tmp_path_factory.mktemp("bad")
    files = {"dir.toml": None, "latin1.toml": b"[run]\nspeed_kmh = 6\xff0\n", "text.fmu": b"hello\n"}
    (d / "dir.toml").mkdir()
    for name, data in files.items():
        if data is not None:
            (d / name).write_bytes(data)
    with zipfile.ZipFile(d / "plain.zip", "w") as z:
        z.writestr("a.txt", "x")
    blob = Path(fmus_built["vehicle"]).read_bytes()
    (d / "truncated.fmu").write_bytes(blob[: len(blob) // 3])
    with zipfile.ZipFile(fmus_built["vehicle"]) as src, zipfile.ZipFile(d / "nobinary.fmu", "w") as dst:
        for info in src.infolist():
            if not info.filename.startswith("binaries/"):
                dst.writestr(info, src.read(info))
    for name, text in {"belt.toml": "[run]\nbelt = 3\n", "Btrue.toml": "[joint]\nB = true\n",
                       "both.toml": "[run]\nwheel_x = 5.0\nposition = 2\n", "dout.toml": "[run]\nd_out = 1e9\n",
                       "din.toml": "[run]\nd_in = inf\n", "mC.toml": "[vehicle]\nm_C = inf\n",
                       "cs1.toml": "[vehicle]\nc_s1 = nan\n"}.items():
        (d / name).write_text(text)
    return d


def _free_port():
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("argv, words", [
    (["run", "--step", "inf"], ["step"]),
    (["run", "--step-far", "nan"], ["step_far"]),
    (["run", "--step-far", "inf"], ["step_far"]),
    (["run", "--speed", "1e-6"], ["speed"]),
    (["run", "--scenario", "{bad}/dout.toml"], ["d_out"]),
    (["run", "--scenario", "{bad}/din.toml"], ["d_in"]),
    (["run", "--scenario", "{bad}/dir.toml"], ["dir.toml", "directory"]),
    (["run", "--scenario", "{bad}/latin1.toml"], ["latin1.toml", "UTF-8"]),
    (["run", "--vehicle-fmu", "{bad}/text.fmu"], ["text.fmu", "not an FMU"]),
    (["run", "--vehicle-fmu", "{bad}/plain.zip"], ["plain.zip", "modelDescription.xml"]),
    (["run", "--joint-fmu", "{bad}/truncated.fmu"], ["truncated.fmu", "not an FMU"]),
    (["run", "--vehicle-fmu", "{bad}/nobinary.fmu"], ["nobinary.fmu", "no binary"]),
    (["run", "--scenario", "{bad}/belt.toml"], ["belt"]),
    (["run", "--scenario", "{bad}/Btrue.toml"], ["B = True"]),
    (["run", "--scenario", "{bad}/both.toml"], ["position", "wheel_x"]),
    (["run", "--k1", "1e30"], ["k1"]),
    (["run", "--scenario", "{bad}/mC.toml"], ["m_C"]),
    (["run", "--scenario", "{bad}/cs1.toml"], ["c_s1"]),
    (["study", "speed", "--values", "abc"], ["speed", "abc"]),
    (["study", "speed", "--values", "30", "--scheduler", "tcp://127.0.0.1:{port}"], ["--scheduler", "cannot connect"]),
    (["run-ssp", "{ssp}", "--step", "inf"], ["--step"]),
    (["run-ssp", "{ssp}", "--step", "1e9"], ["--step"]),
    (["run-ssp", "{ssp}", "--step", "0.01"], ["--step", "exchanges"]),
    (["run-ssp", "{ssp}", "--stop", "inf"], ["--stop"]),
])
def test_inputs_that_gave_a_traceback_are_refused_naming_them(argv, words, bad_files, ssp_file, case_dir):
    tmp_path = case_dir
    fill = {"bad": bad_files, "port": _free_port(), "ssp": ssp_file}
    argv = [a.format(**fill) for a in argv]
    if argv[0] in ("run", "study"):
        argv += ["--fmu-dir", str(tmp_path / "fmus"), "--monolithic"] if argv[0] == "study" else \
            ["--fmu-dir", str(tmp_path / "fmus")]
    rc, out, err = call(*argv)
    assert rc == 2, err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "fmus").exists()


@pytest.fixture(scope="module")
def ssp_file(fmus_built, tmp_path_factory, short):
    from master.inputs.scenario import ScenarioInput
    from master.ssp import export_ssp

    sc = ScenarioInput.from_file(short).build()
    return str(export_ssp(sc, tmp_path_factory.mktemp("ssp") / "short.ssp", fmu_paths=fmus_built))


def test_a_refused_input_exits_2_in_a_subprocess_too(bad_files, tmp_path):
    rc, out, err, seconds = cli("run", "--scenario", bad_files / "din.toml", "--fmu-dir", tmp_path / "f")
    assert rc == 2 and "d_in" in err and "Traceback" not in err


def test_a_scheduler_that_does_not_answer_fails_fast():
    """A port that accepts the connection but never speaks Dask: the connection timeout of 5 s, not
    distributed's 30 (a refused port fails at once: see the test above)."""
    import socket

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(4)
        rc, _, err = call("study", "speed", "--values", "30", "--monolithic", "--scheduler",
                          f"tcp://127.0.0.1:{server.getsockname()[1]}")
    assert rc == 2 and "no Dask scheduler answered within 5 s" in err, err  # our 5 s, not distributed's 30


# ------------------------------------------------------------------------------ 6. telling the user
def test_a_run_on_a_terminal_shows_its_progress_and_its_wall_time_with_the_parts(short, fmu_dir, tmp_path):
    t = Terminal("run", "--scenario", short, *FAST, "--fmu-dir", fmu_dir, "--out", tmp_path)
    rc, out, err = t.finish(timeout=900)
    assert rc == 0, err
    assert re.search(r"crossing: +\d+%", err) and re.search(r"reference run \(20 km/h\): +\d+%", err), err
    line = next(line for line in out.splitlines() if "wall time" in line)
    for part in ("crossing", "FMU start-up", "reference run", "static reference", "outputs", "other"):
        assert part in line, line
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["timings"]) >= {"crossing", "reference", "static_reference", "outputs", "other"}
    # each part's wall time reported as a number (no comparison of durations: the reference runs beside
    # the crossing, and a loaded machine moves them all)
    import math
    assert all(math.isfinite(summary["timings"][part]["total_s"]) for part in ("crossing", "reference"))
    assert math.isfinite(summary["wall_time_total_s"])
    # not on a terminal: no bars (a pipe gets the results only)
    rc, out, err, _ = cli("run", "--monolithic", "--scenario", short, "--reference", "static", "--dt", "5e-4")
    assert rc == 0 and "%|" not in err and "wall time" in out


def test_build_and_run_ssp_report_their_wall_time_with_the_parts(ssp_file, fmus_built, native_fmus, native_joint,
                                                                tmp_path):
    import shutil
    built = tmp_path / "fmus"   # every FMU build makes, up to date (their stamps beside them): nothing to compile
    built.mkdir()
    for path in (*fmus_built.values(), native_fmus["fmi2"], native_fmus["fmi3"], native_joint["fmi2"],
                 native_joint["fmi3"]):
        for f in (Path(path), Path(f"{path}.sha256")):
            if f.is_file():
                shutil.copy2(f, built / f.name)
    rc, out, err = call("build", "--fmu-dir", built)
    assert rc == 0 and "up to date" in out and "wall time" in out
    rc, out, err = call("run-ssp", ssp_file, "--tool", "libcosim", "--stop", "0.02")
    assert rc == 0, err
    assert re.search(r"libcosim: 100 steps to t = 0.02 s; wall time [0-9.]+ s: FMU loading", out), out
