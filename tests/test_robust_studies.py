"""Issue 14, studies and fits: Ctrl-C in a serial study and a pool study, a killed study, stored
failures retried, an interrupted fit: nothing half done stored, no process left behind, ``--resume``
completes.  Driven as a user would, in subprocesses (`cli_helpers`).
"""
import json
import os
import signal
import subprocess
import time
from pathlib import Path

from cli_helpers import FAST, _session_processes, call, cli, fmu_dir, short, spawn  # noqa: F401  (fmu_dir, short: fixtures)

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


