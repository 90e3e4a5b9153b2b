"""Issue 29, while commands run: the PythonFMU slaves called out of FMI's order, an FMU lacking what
the master needs, ecos's leftovers, two studies on one --out, SIGTERM and SIGHUP, memory limits.
Each ends in a clean refusal or a valid, marked result; nothing is left behind.  The inputs refused
before anything runs: tests/test_robust29.py.
"""
from __future__ import annotations

import math
import os

import pytest

from cli_helpers import SHORT, call  # noqa: E402  (tests/ is on the path)
from test_robust29 import _cli, _copy_with, short, ssp_file  # noqa: F401  (fixtures used here)


# --------------------------------------------------------------------------- D. FMI misuse
@pytest.fixture(scope="module")
def fmus(fmus_built, tmp_path_factory):
    from fmpy import extract, read_model_description
    out = tmp_path_factory.mktemp("fmus29")
    return {k: {"path": p, "md": read_model_description(str(p)), "dir": extract(str(p), str(out / f"{k}_x"))}
            for k, p in fmus_built.items()}


H = 2e-4


def _instance(fmus, kind):
    from test_fmus import FAST_MBEJ, Instance
    return Instance(fmus[kind], "misuse").init(**({} if kind == "vehicle" else FAST_MBEJ))


def _status(inst, call, *args):
    """The status of an FMI call (0 ok ... 4 fatal) and the messages it logged."""
    from fmpy.fmi1 import FMICallException
    n = len(inst.log)
    try:
        getattr(inst.fmu, call)(*args)
        status = 0
    except FMICallException as exc:
        status = exc.status
    return status, " | ".join(m for _, m in inst.log[n:])


def _outputs(inst, kind):
    from mbej_fmu import interface as mbej_if
    from vehicle_fmu import interface as veh_if
    iface = veh_if.INTERFACE if kind == "vehicle" else mbej_if.INTERFACE
    return inst.fmu.getReal(inst.refs(r.name for r in iface.outputs if r.source[0] not in ("F_H", "F_box", "M",
                                                                                             "sigma")))


@pytest.mark.parametrize("kind", ["vehicle", "mbej"])
def test_calls_out_of_order_are_refused_with_fmi2error_and_change_nothing(fmus, kind):
    inst = _instance(fmus, kind)
    assert _status(inst, "doStep", 0.0, H)[0] == 0
    before = _outputs(inst, kind)
    for call, args, words in [("setupExperiment", (None, 0.0), "initialised already"),
                              ("enterInitializationMode", (), "initialised already"),
                              ("exitInitializationMode", (), "initialised already"),
                              ("doStep", (float("nan"), H), "current time nan s is not a finite number")]:
        status, text = _status(inst, call, *args)
        assert status == 3 and words in text, (call, status, text)
    assert _outputs(inst, kind) == before
    assert _status(inst, "doStep", H, H)[0] == 0  # the clock was not reset by the refused initialisation
    assert _status(inst, "terminate")[0] == 0
    final = _outputs(inst, kind)  # the values stay readable after fmi2Terminate
    for call, args in [("doStep", (2 * H, H)), ("terminate", ()), ("setReal", (inst.refs([
            "y_beam_FL_1" if kind == "vehicle" else "F_FL_1"]), [1.0]))]:
        status, text = _status(inst, call, *args)
        assert status == 3 and "terminated" in text, (call, status, text)
    assert _outputs(inst, kind) == final
    inst.free()


@pytest.mark.parametrize("kind", ["vehicle", "mbej"])
@pytest.mark.parametrize("h", [1e-300, 1e-20])
def test_a_step_too_short_to_advance_is_refused_and_the_instance_steps_on_as_before(fmus, kind, h):
    """doStep(h = 1e-300) returned OK and the next step failed with non-finite contact forces."""
    ref = _instance(fmus, kind)
    inst = _instance(fmus, kind)
    for k in range(3):
        ref.fmu.doStep(k * H, H)
        inst.fmu.doStep(k * H, H)
        if k == 0:
            status, text = _status(inst, "doStep", H, h)
            assert status >= 2 and "too short to advance" in text, text
    assert _outputs(inst, kind) == _outputs(ref, kind)
    ref.free()
    inst.free()


def _python_slave(kind):
    """The slave class itself, in this process (no pythonfmu library): its own FMI methods."""
    if kind == "vehicle":
        from vehicle_fmu.slave import MbejVehicle as cls
    else:
        from mbej_fmu.slave import MbejJoint as cls
    s = cls(instance_name="py")
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    if kind == "mbej":
        s.set_real([next(k for k, r in enumerate(s.INTERFACE.rows) if r.name == "f_cut")], [1500.0])
    s.exit_initialization_mode()
    return s


@pytest.mark.parametrize("kind", ["vehicle", "mbej"])
def test_after_an_fmi2fatal_every_call_is_refused_and_the_physics_never_runs_again(kind, monkeypatch):
    """An exception out of an FMI call is fmi2Fatal in pythonfmu; the slave stepped on after it."""
    s = _python_slave(kind)
    assert s.do_step(0.0, H)

    def broken(*args):
        raise RuntimeError("a bug in the physics")

    monkeypatch.setattr(s, "_advance", broken)
    with pytest.raises(RuntimeError):
        s.do_step(H, H)  # pythonfmu turns this into fmi2Fatal
    monkeypatch.undo()  # the physics would work again: the instance must not use it
    calls = 0

    def counted(*args):
        nonlocal calls
        calls += 1

    monkeypatch.setattr(s, "_advance", counted)
    n = len(s.log_queue)
    out = [k for k, r in enumerate(s.INTERFACE.rows) if r.causality == "output"][:3]
    assert s.do_step(H, H) is False
    assert all(math.isnan(v) for v in s.get_real(out))
    s.set_real(out[:1], [1.0])
    s.terminate()
    assert s._get_fmu_state().__class__.__name__ == "RefusedState"
    logged = [m.msg if hasattr(m, "msg") else str(m) for m in s.log_queue[n:]]
    assert calls == 0 and len(logged) == 5 and all("fmi2Fatal before" in m and "a bug in the physics" in m
                                                   for m in logged), logged


def test_a_vehicle_fmu_without_the_tire_forces_mu_needs_is_refused_at_open(fmus_built, tmp_path):
    """A vehicle lacking the output F_FL ran to exit 0 with mu n/a and nothing said."""
    def rename(xml):
        return xml.replace(b'name="F_FL"', b'name="F_FL_renamed"')

    fmu = _copy_with(fmus_built["vehicle"], tmp_path / "no_F_FL.fmu", replace={"modelDescription.xml": rename})
    for argv in (["run", "--dry-run"], ["export-ssp", "--out", tmp_path / "x.ssp"]):
        rc, out, err = call(*argv, "--vehicle-fmu", fmu, "--fmu-dir", tmp_path / "fmus")
        assert rc == 2 and "variable 'F_FL' is missing" in err and "no_F_FL.fmu" in err, err
    assert not (tmp_path / "x.ssp").exists()


# --------------------------------------------------------------------------- F. leftovers, locks, signals
@pytest.mark.parametrize("tool", ["ecos", "ecos-cli"])
def test_ecos_leaves_no_unpacked_archive_behind(tool, ssp_file, tmp_path):
    """ecos unpacks an archive into $TMPDIR/ecos_ssp_<uuid> and left it there, even on success."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    rc, out, err = _cli("run-ssp", ssp_file, "--tool", tool, env={"TMPDIR": str(tmp)}, cwd=tmp_path)
    assert rc == 0 and "peak tire force" in out, err
    assert list(tmp.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["tmp"]


def _holder(out):
    """A process holding ``out``'s lock, as a running study does (started and waited for)."""
    import subprocess
    import sys

    from cli_helpers import ENV
    code = ("import sys, time; from master.study.lock import lock_out; lock_out(sys.argv[1], 'study'); "
            "print('locked', flush=True); time.sleep(900)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(out)], env=ENV, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_a_second_study_or_fit_on_one_out_is_refused_naming_the_first_and_a_dead_one_s_lock_taken_over(tmp_path):
    """Two studies started 0.5 s apart on one --out both exited 0 and left unreadable lines."""
    out = tmp_path / "out"
    out.mkdir()
    proc = _holder(out)
    try:
        for argv in (["study", "speed", "--values", "30", "--monolithic", "--workers", "0"],
                     ["fit", "--targets", "scenarios/study_basic.toml", "--free", "bridging", "--engine",
                      "monolithic", "--workers", "0"]):
            for mode in ([], ["--resume"], ["--overwrite"]):
                rc, stdout, err = call(*argv, *mode, "--out", out)
                assert rc == 2 and f"is in use by another mbej-cosim study (pid {proc.pid}" in err, err
        assert sorted(p.name for p in out.iterdir()) == [".mbej-cosim.lock"]  # nothing written by the refused
    finally:
        proc.kill()
        proc.wait()
    assert (out / ".mbej-cosim.lock").read_text().split() == [str(proc.pid), "study"]  # left by the killed one
    rc, stdout, err = call("study", "speed", "--values", "30", "--monolithic", "--workers", "0", "--out", out)
    assert rc == 0 and f"from pid {proc.pid}, which no longer runs" in err, err
    assert not (out / ".mbej-cosim.lock").exists() and (out / "runs.jsonl").is_file()  # released at its end


@pytest.mark.parametrize("signame, status", [("SIGTERM", 143), ("SIGHUP", 129)])
def test_sigterm_and_sighup_end_a_run_as_ctrl_c_does(signame, status, short, tmp_path, monkeypatch):
    """SIGTERM or SIGHUP into run left its temporary folders and no marked partial results."""
    import json
    import signal

    import cli_helpers
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setitem(cli_helpers.ENV, "TMPDIR", str(tmp))
    slow_ref = tmp_path / "slow_ref.toml"
    # a reference still under way when its bar has moved: 1 km/h, ~250 000 steps (see test_robust.py)
    slow_ref.write_text(SHORT.replace("ref_speed_kmh = 20.0", "ref_speed_kmh = 1.0"))
    out = tmp_path / "out"
    t = cli_helpers.Terminal("run", "--monolithic", "--scenario", slow_ref, "--dt", "1e-4", "--step-far", "0",
                             "--out", out)
    assert t.wait_for(rb"reference run \(1 km/h\): +[1-9][0-9]?%"), t.err.decode(errors="replace")
    os.kill(t.proc.pid, getattr(signal, signame))  # the command only, as a service manager or a closed terminal
    rc, _, stderr = t.finish()
    assert rc == status and "Traceback" not in stderr and f"interrupted ({signame})" in stderr, (rc, stderr[-2000:])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["interrupted_part"] == "reference run"
    assert (out / "crossing.csv").is_file() and list(tmp.iterdir()) == []


@pytest.mark.parametrize("signame, status", [("SIGTERM", 143), ("SIGHUP", 129)])
def test_sigterm_and_sighup_end_a_study_with_what_finished_stored(signame, status, short, tmp_path, monkeypatch):
    import signal
    import subprocess
    import sys
    import time

    import cli_helpers
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "master.cli", "study", "speed", "--values", "20", "30", "40", "50",
                             "60", "--monolithic", "--workers", "0", "--scenario", short, "--out", out],
                            env={**cli_helpers.ENV, "TMPDIR": str(tmp)}, start_new_session=True,
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    runs = out / "runs.jsonl"
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and proc.poll() is None and not (runs.is_file() and runs.read_text().count("\n")):
        time.sleep(0.05)  # a crossing stored: the study is under way
    os.kill(proc.pid, getattr(signal, signame))
    err = proc.communicate(timeout=900)[1].decode()
    assert proc.returncode == status and "Traceback" not in err and "--resume" in err, (proc.returncode, err)
    assert list(tmp.iterdir()) == [] and not (out / ".mbej-cosim.lock").exists()
    rc, stdout, err = call("study", "speed", "--values", "20", "30", "40", "50", "60", "--monolithic", "--workers",
                           "0", "--scenario", short, "--out", out, "--resume")
    assert rc == 0 and "reused" in stdout, err


def test_a_memory_limit_too_low_is_said_at_once_not_minutes_of_silence(tmp_path):
    """ulimit -v 300000; mbej-cosim run printed nothing for 100-300 s (scipy's BLAS retrying)."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (300000 * 1024, resource.getrlimit(resource.RLIMIT_AS)[1]))

    rc, out, err = _cli("run", "--out", tmp_path / "o", "--fmu-dir", tmp_path / "fmus", preexec_fn=limit)
    assert rc == 1 and "memory limit is too low" in err and "ulimit -v 300000" in err, err
    assert "Traceback" not in err and not (tmp_path / "o").exists() and not (tmp_path / "fmus").exists()


def test_out_of_memory_during_a_command_is_not_blamed_on_the_size_limits(monkeypatch):
    import master.cli.run

    def starved(args):
        raise MemoryError

    monkeypatch.setattr(master.cli.run, "cmd_run", starved)
    rc, out, err = call("run", "--monolithic")
    assert rc == 1 and "out of memory" in err and "ulimit -v" in err and "unless --force" not in err, err


def test_a_study_refused_after_its_out_was_locked_leaves_no_folder(tmp_path):
    out = tmp_path / "out"
    rc, stdout, err = call("study", "speed", "--values", "30", "--monolithic", "--workers", "0", "--out", out,
                           "--scheduler", "nonsense")
    assert rc == 2 and "--scheduler" in err, err
    assert not out.exists()


def test_a_command_run_in_process_gives_the_signal_handlers_back(monkeypatch):
    import signal

    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    rc, out, err = call("run", "--monolithic", "--dry-run")
    assert rc == 0 and {s: signal.getsignal(s) for s in before} == before
