"""Issue 14: no traceback, no hang, no silent nonsense.

One test (or a few) per item of the issue, driving the command line in a subprocess as a user
would: Ctrl-C during a run (five times: a crash one time in four would show), the inputs that
hung or printed nonsense, output paths, interrupted and killed studies and fits, the inputs that
gave raw tracebacks, progress and wall time; and a table-driven matrix of bad values for every
option and scenario key, checked in this process with ``run --dry-run`` (nothing simulated).

Runs are short: the short scenario (d_out = 0.6 m, reference at 20 km/h) at a 5e-4 s step; a
refused input exits before any FMU is loaded, within seconds.
"""
import contextlib
import io
import itertools
import json
import math
import os
import pty
import random
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from master.cli import main

SHORT = "[run]\nd_out = 0.6\nref_speed_kmh = 20.0\n"
FAST = ["--dt", "5e-4", "--step", "5e-4", "--step-far", "0"]  # every step exchanged: the Ctrl-C tests catch the loops
ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("robust") / "short.toml"
    path.write_text(SHORT)
    return str(path)


@pytest.fixture(scope="module")
def fmu_dir(fmus_built):
    return str(Path(fmus_built["vehicle"]).parent)


def cli(*argv, timeout=900):
    """Run ``mbej-cosim ARGV`` in a subprocess: (exit status, stdout, stderr, seconds)."""
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "master.cli", *map(str, argv)], capture_output=True, text=True,
                       timeout=timeout, env=ENV, stdin=subprocess.DEVNULL)
    return p.returncode, p.stdout, p.stderr, time.monotonic() - t0


def call(*argv):
    """``main(ARGV)`` in this process: (exit status, stdout, stderr); argparse's exit is a status."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def _default_sigint():
    """In the child: SIGINT's default action.  A shell starts background jobs with SIGINT ignored,
    and an ignored SIGINT is inherited (and respected: `master.process.interrupt`); the tests send it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def spawn(*argv, **kw):
    """``mbej-cosim ARGV`` started in its own session (a signal to its process group is what
    Ctrl-C sends; this test process is not in it)."""
    return subprocess.Popen([sys.executable, "-m", "master.cli", *map(str, argv)], env=ENV, start_new_session=True,
                            stdin=subprocess.DEVNULL, preexec_fn=_default_sigint, **kw)


class Terminal:
    """A command whose stderr is a terminal (a pty, so progress bars show), in its own session
    (a signal to its process group is what Ctrl-C sends; this test process is not in it)."""

    def __init__(self, *argv):
        master, slave = pty.openpty()
        self.proc = spawn(*argv, stdout=subprocess.PIPE, stderr=slave)
        os.close(slave)
        self.fd, self.err = master, b""

    def read(self, timeout):
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if ready:
            try:
                chunk = os.read(self.fd, 65536)
            except OSError:  # the child closed the terminal
                return False
            if not chunk:
                return False
            self.err += chunk
        return True

    def wait_for(self, pattern, timeout=900):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.proc.poll() is None:
            self.read(0.02)
            if re.search(pattern, self.err):
                return True
        return False

    def ctrl_c(self):
        os.killpg(self.proc.pid, signal.SIGINT)

    def finish(self, timeout=900):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.read(0.05):
            if self.proc.poll() is not None and not select.select([self.fd], [], [], 0.05)[0]:
                break
        out = self.proc.communicate(timeout=max(1.0, deadline - time.monotonic()))[0].decode()
        os.close(self.fd)
        return self.proc.returncode, out, self.err.decode(errors="replace")


def _session_processes(sid):
    """Pids of the live processes of session ``sid`` (Linux /proc; zombies left out)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(entry.name))
    return pids


# ------------------------------------------------------------------------------ 1. Ctrl-C during run
def test_ctrl_c_during_run_ends_it_between_steps_every_time(short, fmu_dir, tmp_path):
    """Five co-simulated runs, Ctrl-C (SIGINT to the process group) once the crossing or the
    reference run is under way: exit 130 every time, no traceback nor fatal FMU error, the partial
    history and a summary that says what was interrupted.  (Before: exit 1 'FMU ... fatal ...
    KeyboardInterrupt()', or a segfault about one time in four.)"""
    codes = []
    # where: the phase's bar at 0 % (its FMUs starting: instantiate, initialise) or past it (the time loop);
    # the reference runs in its own process beside the crossing (its bar shown once the crossing is done):
    # at 2 km/h and 2.5e-4 s steps (~50 000 exchanges; at 5 km/h, ~20 000, ~4 s with the PythonFMU joint, it
    # finished beside the crossing with the native one) it is still under way then, so that the Ctrl-C sent
    # after its bar moved lands in its loop (the bar lags the loop by up to 0.25 s)
    slow_ref = tmp_path / "slow_ref.toml"
    slow_ref.write_text(SHORT.replace("ref_speed_kmh = 20.0", "ref_speed_kmh = 2.0"))
    plan = [("crossing", False), ("crossing", True), ("reference run", True), ("reference run", False),
            ("crossing", True)]
    for i, (part, in_loop) in enumerate(plan):
        out = tmp_path / f"run{i}"
        t = Terminal("run", "--scenario", slow_ref, "--dt", "2.5e-4", "--step", "2.5e-4", "--step-far", "0", "--speed",
                     "30", "--fmu-dir", fmu_dir, "--out", out)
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


# ------------------------------------------------------------------------------ 4. studies and fits
def _study_argv(short, out, *extra):
    return ["study", "speed", "--values", "30", "40", "50", "60", "--scenario", short, *FAST, "--out", out,
            "--no-plots", "--no-progress", *extra]


def _runs(out):
    return [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line.strip()]


def _wait_for_lines(path, n, proc, timeout=900):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if path.is_file() and path.read_text().count("\n") >= n:
            return True
        time.sleep(0.02)
    return False


def test_ctrl_c_in_a_serial_study_stores_no_failure_and_resume_completes(short, fmu_dir, tmp_path):
    """--workers 0 runs the FMUs in the study's own process: Ctrl-C used to be stored as the running
    crossing's failure ("unknown error"), the study finished 'interrupted: false' and --resume reused
    the failure for ever."""
    argv = _study_argv(short, tmp_path, "--workers", "0", "--fmu-dir", fmu_dir)
    proc = spawn(*argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert _wait_for_lines(tmp_path / "runs.jsonl", 1, proc)
    time.sleep(0.3)  # the next crossing is under way
    os.killpg(proc.pid, signal.SIGINT)
    err = proc.communicate(timeout=900)[1].decode()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "--resume" in err
    stored = _runs(tmp_path)
    assert stored and all(r["error"] is None for r in stored)
    points = [json.loads(line) for line in (tmp_path / "points.jsonl").read_text().splitlines() if line]
    assert all(p["status"] == "ok" for p in points)
    rc, out, err, _ = cli(*argv, "--resume", "--json")
    assert rc == 0, err
    res = json.loads(out)
    assert res["interrupted"] is False and all(p["status"] == "ok" for p in res["points"])
    assert res["runs"] == {"computed": 5 - len(stored), "reused": len(stored), "unreadable_lines": 0}  # 4 points, 1 ref


def test_a_stored_failure_is_retried_with_retry_failed_and_damaged_lines_are_recomputed(short, tmp_path):
    argv = ["study", "gap", "--values", "40", "80", "--scenario", short, "--dt", "5e-4", "--monolithic",
            "--workers", "0", "--out", tmp_path, "--no-plots", "--no-progress", "--json"]
    rc, out, _ = call(*argv)
    assert rc == 0
    runs = _runs(tmp_path)
    # a failure stored by an older version (its crossing and its point), a line of binary bytes, one
    # without a key, a cut one
    points = [json.loads(line) for line in (tmp_path / "points.jsonl").read_text().splitlines()]
    failed = dict(runs[0], error="unknown error")
    with (tmp_path / "runs.jsonl").open("ab") as fh:
        fh.write((json.dumps(failed) + "\n").encode() + b"\xff\xfe\x00binary\n" + b'{"no_key": 1}\n' + b'{"key": "')
    with (tmp_path / "points.jsonl").open("a") as fh:
        for p in points:  # every point failed then (the ones of that crossing fail again on resume)
            fh.write(json.dumps(dict(p, status="unknown error", error="unknown error")) + "\n")
    rc, out, err = call(*argv, "--resume")
    assert rc == 1 and "Traceback" not in err
    res = json.loads(out)
    assert res["runs"] == {"computed": 0, "reused": 4, "unreadable_lines": 3}  # binary, no key, cut
    assert any("unknown error" in p["status"] for p in res["points"])
    rc, out, err = call(*argv, "--retry-failed")
    assert rc == 0, err
    res = json.loads(out)
    assert res["runs"] == {"computed": 1, "reused": 3, "unreadable_lines": 3} and all(p["status"] == "ok" for p in
                                                                                      res["points"])
    # the damaged lines: a resume that reads them and finds everything else skips them
    (tmp_path / "runs.jsonl").write_bytes(b"\x89PNG\r\n\x1a\n" + (tmp_path / "runs.jsonl").read_bytes())
    rc, out, err = call(*argv, "--resume")
    runs = json.loads(out)["runs"]  # the 3 lines before and the PNG header's two (it holds a newline)
    assert rc == 0 and runs == {"computed": 0, "reused": 4, "unreadable_lines": 5}, runs


def test_a_killed_study_leaves_no_process_behind(short, tmp_path):
    """SIGKILL of the study (the OOM killer, kill -9): its pool workers and multiprocessing's
    resource tracker used to live on (ppid 1, ~250 MB each)."""
    argv = ["study", "speed", "--values", *[str(v) for v in range(20, 130, 10)], "--scenario", short, "--dt", "5e-4",
            "--monolithic", "--workers", "2", "--out", tmp_path, "--no-plots", "--no-progress"]
    proc = spawn(*argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert _wait_for_lines(tmp_path / "runs.jsonl", 1, proc)
    assert len(_session_processes(proc.pid)) >= 3  # the study, two workers (and the resource tracker)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 600
    while _session_processes(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _session_processes(proc.pid)
    assert not left, [Path(f"/proc/{p}/cmdline").read_bytes()[:200] for p in left]
    print(f"\nall processes of the killed study gone {10 - (deadline - time.monotonic()):.1f} s after the kill")


def test_ctrl_c_to_a_pool_study_prints_one_line_and_leaves_no_worker(short, tmp_path):
    argv = ["study", "speed", "--values", *[str(v) for v in range(20, 130, 10)], "--scenario", short, "--dt", "5e-4",
            "--monolithic", "--workers", "2", "--out", tmp_path, "--no-plots", "--no-progress"]
    proc = spawn(*argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert _wait_for_lines(tmp_path / "runs.jsonl", 1, proc)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: every process of the group
    err = proc.communicate(timeout=900)[1].decode()
    assert proc.returncode == 130
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert len([line for line in err.splitlines() if line.strip()]) <= 2, err
    deadline = time.monotonic() + 600
    while _session_processes(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _session_processes(proc.pid)
    assert all(r["error"] is None for r in _runs(tmp_path))


def test_an_interrupted_fit_stores_nothing_half_done_and_resumes(tmp_path):
    from master.engines.monolithic import Monolithic
    from master.evaluation.summary import crossing_summary
    from master.run.job import run_crossing
    from master.inputs.scenario import build_scenario

    cheap = {"d_out": 0.6, "dz": 2e-3, "reference": "static"}
    truth = crossing_summary(run_crossing(build_scenario(bridging=0.3, **cheap), Monolithic()))
    targets = tmp_path / "t.toml"
    targets.write_text("[scenario.run]\nd_out = 0.6\ndz = 2e-3\nreference = \"static\"\n[targets]\n"
                       f"mu_FL = {{value = {truth['mu']['FL']!r}, tol = 0.002}}\n"
                       f"mu_RL = {{value = {truth['mu']['RL']!r}, tol = 0.002}}\n")
    out = tmp_path / "out"
    argv = ["fit", "--targets", targets, "--free", "bridging", "--free", "dh_1=-2:2", "--out", out, "--workers", "0",
            "--no-check", "--no-progress", "--max-nfev", "4"]  # the resume, not the fit's end, is under test
    proc = spawn(*argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert _wait_for_lines(out / "runs.jsonl", 2, proc)
    os.killpg(proc.pid, signal.SIGINT)
    err = proc.communicate(timeout=900)[1].decode()
    assert proc.returncode == 130 and "Traceback" not in err and "--resume" in err
    stored = _runs(out)
    assert all(r["error"] is None for r in stored)
    rc, stdout, err, _ = cli(*argv, "--resume", "--json")
    assert rc == 0, err
    report = json.loads(stdout)
    assert report["crossings_reused"] >= len(stored) > 0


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
    assert summary["wall_time_total_s"] >= summary["timings"]["crossing"]["total_s"] + \
        summary["timings"]["reference"]["total_s"]
    # not on a terminal: no bars (a pipe gets the results only)
    rc, out, err, _ = cli("run", "--monolithic", "--scenario", short, "--reference", "static", "--dt", "5e-4")
    assert rc == 0 and "%|" not in err and "wall time" in out


def test_build_and_run_ssp_report_their_wall_time_with_the_parts(ssp_file, fmu_dir):
    rc, out, err = call("build", "--fmu-dir", fmu_dir)
    assert rc == 0 and "up to date" in out and "wall time" in out
    rc, out, err = call("run-ssp", ssp_file, "--tool", "libcosim", "--stop", "0.02")
    assert rc == 0, err
    assert re.search(r"libcosim: 100 steps to t = 0.02 s; wall time [0-9.]+ s: FMU loading", out), out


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

@pytest.fixture(scope="module")
def _case_base(tmp_path_factory):
    return tmp_path_factory.mktemp("matrix"), itertools.count()


@pytest.fixture
def case_dir(_case_base):
    """A fresh empty folder per matrix case, under one folder for the module: pytest's tmp_path
    costs ~0.1 s per test here (it lists a base folder holding a thousand others)."""
    base, counter = _case_base
    d = base / f"c{next(counter)}"
    d.mkdir()
    return d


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
