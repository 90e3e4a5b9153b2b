"""Issue 29: a hostile user's tries on a fresh clone - archive members that escape their folder,
special files where a file is read, parameters whose magnitudes break the model, FMI calls out of
order.  Each ends in a clean refusal (exit 2 with a message naming the input) or a valid run.
"""
from __future__ import annotations

import math
import os
import stat
import uuid
import zipfile
from pathlib import Path

import pytest

from test_robust import SHORT, call  # noqa: E402  (tests/ is on the path)

from master.input_files import member_problem


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = tmp_path_factory.mktemp("robust29") / "short.toml"
    path.write_text(SHORT)
    return str(path)


@pytest.fixture(scope="module")
def ssp_file(fmus_built, tmp_path_factory, short):
    from master.scenario import ScenarioInput
    from master.ssp import export_ssp

    sc = ScenarioInput.from_file(short).build()
    return export_ssp(sc, tmp_path_factory.mktemp("ssp29") / "short.ssp", fmu_paths=fmus_built)


def _copy_with(src, dst, extra=(), replace=None):
    """``src`` (a zip) copied to ``dst`` with members ``extra`` ((ZipInfo or name, bytes) pairs)
    added and the members named in ``replace`` {name: function(bytes) -> bytes} rewritten."""
    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dst, "w") as out:
        for info in z.infolist():
            data = z.read(info)
            if replace and info.filename in replace:
                data = replace[info.filename](data)
            out.writestr(info, data)
        for member, data in extra:
            out.writestr(member, data)
    return dst


def _symlink(name, target):
    info = zipfile.ZipInfo(name)
    info.create_system = 3
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info, target


def _with_member(fmu, member, tmp_path):
    """An FMU with one more member ``member`` (a name or a ZipInfo) holding a few bytes."""
    return _copy_with(fmu, tmp_path / "evil.fmu", [(member, b"x")])


# --------------------------------------------------------------------------- A. archive members
@pytest.mark.parametrize("name, reason", [
    ("/etc/x", "absolute"), ("\\windows\\x", "absolute"), ("C:/x.dll", "drive letter"), ("c:x", "drive letter"),
    ("../../../../tmp/x.txt", "'..'"), ("resources/../../x", "'..'"), ("resources\\..\\..\\x", "'..'"),
    ("resources/a:b", "colon"), ("resources/CON", "device"), ("resources/nul.txt", "device"),
    ("binaries/win64/COM1.dll", "device"), ("lpt9", "device"), ("resources/aux .txt", "device"),
])
def test_an_archive_member_that_escapes_its_folder_is_named_unsafe(name, reason):
    assert reason in member_problem(zipfile.ZipInfo(name))


@pytest.mark.parametrize("name", ["resources/console.txt", "binaries/linux64/MbejVehicle.so", "resources/nul_x.py",
                                  "documentation/index.html", "resources/a..b", "resources/..hidden"])
def test_ordinary_members_are_safe(name):
    assert member_problem(zipfile.ZipInfo(name)) is None


def test_a_symbolic_link_or_device_member_is_unsafe():
    assert "symbolic link" in member_problem(_symlink("resources/x", b"/etc/passwd")[0])
    info = zipfile.ZipInfo("resources/tty")
    info.external_attr = (stat.S_IFCHR | 0o666) << 16
    assert "device" in member_problem(info)
    info.external_attr = (stat.S_IFREG | 0o644) << 16
    assert member_problem(info) is None


def test_every_member_of_our_own_fmus_and_archive_is_safe(fmus_built, ssp_file):
    for path in [*fmus_built.values(), ssp_file]:
        with zipfile.ZipFile(path) as z:
            assert [i.filename for i in z.infolist() if member_problem(i)] == []


@pytest.mark.parametrize("member", ["resources/CON", "../../evil-{uid}.txt", "symlink"])
def test_an_fmu_with_an_unsafe_member_is_refused_before_it_is_loaded(member, fmus_built, tmp_path):
    uid = uuid.uuid4().hex
    m = _symlink("resources/link", b"../../../../tmp") [0] if member == "symlink" else member.format(uid=uid)
    fmu = _with_member(fmus_built["vehicle"], m, tmp_path)
    rc, out, err = call("run", "--vehicle-fmu", fmu, "--dry-run", "--fmu-dir", tmp_path / "fmus")
    shown = m.filename if isinstance(m, zipfile.ZipInfo) else m
    assert rc == 2 and repr(shown) in err and "evil.fmu" in err, err
    assert "Traceback" not in err and not (tmp_path / "fmus").exists()


@pytest.mark.parametrize("command", [["check-ssp"], *[["run-ssp", "--tool", t] for t in
                                                      ("libcosim", "ecos", "ecos-cli", "fmpy")]])
def test_an_ssp_archive_whose_member_escapes_is_refused_by_check_and_every_runner(command, ssp_file, tmp_path):
    """The issue's security hole: ``../../../../tmp/x.txt`` in an SSP passed check-ssp, and libcosim
    wrote it outside its temporary folder, exit 0."""
    target = Path("/tmp") / f"mbej-escape-{uuid.uuid4().hex}.txt"
    member = f"../../../../../../..{target}"
    evil = _copy_with(ssp_file, tmp_path / "evil.ssp", [(member, b"written outside")])
    argv = [command[0], evil, *command[1:]]
    cwd = os.getcwd()
    os.chdir(tmp_path)  # a runner that unpacked in the working folder would write in here
    try:
        rc, out, err = call(*argv)
    finally:
        os.chdir(cwd)
    assert rc == 2 and repr(member) in err and "evil.ssp" in err, err
    assert not target.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["evil.ssp"]


@pytest.mark.parametrize("member", ["../../x-{uid}.txt", "symlink"])
def test_an_fmu_inside_an_ssp_with_an_unsafe_member_is_refused(member, ssp_file, tmp_path):
    from master.ssp.read import read_ssp

    m = _symlink("resources/link", b"/") [0] if member == "symlink" else member.format(uid=uuid.uuid4().hex)
    inner = tmp_path / "inner.fmu"
    with zipfile.ZipFile(ssp_file) as z:
        inner.write_bytes(z.read("resources/mbej.fmu"))
    evil_fmu = _with_member(inner, m, tmp_path).read_bytes()
    evil = _copy_with(ssp_file, tmp_path / "evil.ssp", replace={"resources/mbej.fmu": lambda _: evil_fmu})
    read_ssp(ssp_file)  # the original reads
    for argv in (["check-ssp", evil], ["run-ssp", evil, "--tool", "libcosim"]):
        rc, out, err = call(*argv)
        shown = m.filename if isinstance(m, zipfile.ZipInfo) else m
        assert rc == 2 and repr(shown) in err and "resources/mbej.fmu" in err, err


# --------------------------------------------------------------------------- B. every path read
@pytest.fixture
def special(tmp_path):
    """Paths that are no regular file: {kind: path}."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    (tmp_path / "folder").mkdir()
    return {"zero": "/dev/zero", "urandom": "/dev/urandom", "fifo": str(fifo), "folder": str(tmp_path / "folder")}


class _Hang(Exception):
    pass


def _guarded(*argv):
    """`call` with a guard against a hang (the FIFO cases blocked for ever): 600 s, far beyond a refusal."""
    import signal

    def alarm(*_):
        raise _Hang(f"mbej-cosim {' '.join(map(str, argv))} hung")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(600)
    try:
        return call(*argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


KINDS = {"zero": "character device", "urandom": "character device", "fifo": "FIFO", "folder": "directory"}


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("argv, label", [
    (["run", "--dry-run", "--vehicle-fmu", "{path}"], "--vehicle-fmu"),
    (["run", "--dry-run", "--joint-fmu", "{path}"], "--joint-fmu"),
    (["export-ssp", "--out", "{tmp}/x.ssp", "--joint-fmu", "{path}"], "--joint-fmu"),
    (["run", "--dry-run", "--scenario", "{path}"], "--scenario file"),
    (["fit", "--targets", "{path}", "--free", "k1"], "--targets file"),
    (["check-ssp", "{path}"], "SSP file"),
    (["run-ssp", "{path}"], "SSP file"),
])
def test_a_special_file_where_a_file_is_read_is_refused_naming_the_option(argv, label, kind, special, tmp_path):
    path = special[kind]
    argv = [a.format(path=path, tmp=tmp_path) for a in argv]
    rc, out, err = _guarded(*argv, *(["--fmu-dir", tmp_path / "fmus"] if argv[0] in ("run", "export-ssp") else []))
    assert rc == 2 and f"{label} {path!r} is a {KINDS[kind]}, not a regular file" in err, err
    assert "Traceback" not in err and not (tmp_path / "fmus").exists()


@pytest.mark.parametrize("kind", ["fifo", "zero", "folder", "dangling"])
@pytest.mark.parametrize("store", ["runs.jsonl", "points.jsonl"])
@pytest.mark.parametrize("mode", [["--resume"], ["--overwrite"], []])
def test_a_study_store_that_is_no_regular_file_is_refused_before_anything_runs(store, kind, mode, special, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    if kind == "fifo":
        os.mkfifo(out / store)
    elif kind == "folder":
        (out / store).mkdir()
    else:
        os.symlink("/dev/zero" if kind == "zero" else tmp_path / "gone", out / store)
    rc, stdout, err = _guarded("study", "speed", "--values", "30", "--monolithic", "--workers", "0", "--out", out,
                               *mode)
    words = {"fifo": "is a FIFO", "zero": "is a character device", "folder": "is a directory",
             "dangling": "is a dangling symbolic link"}[kind]
    assert rc == 2 and f"--out store {str(out / store)!r} {words}" in err, err
    assert sorted(p.name for p in out.iterdir()) == [store]


def test_a_dangling_symbolic_link_as_out_is_refused_before_the_run(tmp_path):
    link = tmp_path / "out"
    os.symlink(tmp_path / "gone" / "deeper", link)
    for argv in (["run", "--monolithic", "--out", link], ["run", "--monolithic", "--out", link / "sub"],
                 ["study", "speed", "--values", "30", "--monolithic", "--out", link]):
        rc, out, err = _guarded(*argv)
        assert rc == 2 and f"{str(link)!r} is a dangling symbolic link" in err, err
    assert not (tmp_path / "gone").exists()


# --------------------------------------------------------------------------- C. physical ranges
def _scenario_keys():
    import dataclasses

    from mbej_fmu.params import MBEJParams
    from vehicle_fmu.params import VehicleParams
    return ([("vehicle", f.name) for f in dataclasses.fields(VehicleParams)]
            + [("joint", f.name) for f in dataclasses.fields(MBEJParams)]
            + [("run", k) for k in ("speed_kmh", "wheel_x", "dz", "dt", "d_in", "d_out", "x_monitor", "ref_speed_kmh",
                                    "bridging", "dh_1", "exit_step")])


# values of magnitude 1e-300 that are a physical limit, not nonsense: no damping, no offset, XB 1 at the end
TINY_VALID = {("vehicle", k) for k in ("k_s1", "k_s2", "c_s1", "c_s2", "C_T1", "C_T2")} | {
    ("joint", k) for k in ("x_xb1", "c_box", "c1", "c2", "zeta_s", "f_cut")} | {
    ("run", k) for k in ("bridging", "dh_1", "exit_step")}
HUGE_VALID = {("joint", "f_cut")}  # every mode kept


@pytest.mark.parametrize("table, key", _scenario_keys(), ids=[f"[{t}] {k}" for t, k in _scenario_keys()])
@pytest.mark.parametrize("value", ["1e308", "-1e308", "1e-300"])
def test_an_extreme_magnitude_of_any_key_is_refused_naming_it_or_is_a_valid_limit(table, key, value, tmp_path):
    """k_s1 = 1e308 gave a LinAlgError, L_Z and n_el_cb = 1e308 an OverflowError, rhoA_Z = 1e308 exit 0
    with IM -0.976, BZ = 1e-300 exit 0 with every IM null."""
    path = tmp_path / "s.toml"
    path.write_text(f"[{table}]\n{key} = {value}\n")
    rc, out, err = call("run", "--dry-run", "--monolithic", "--scenario", path)
    if (table, key) in (TINY_VALID if value == "1e-300" else HUGE_VALID if value == "1e308" else ()):
        assert rc == 0, err
    else:
        assert rc == 2 and "Traceback" not in err, err
        assert key.split("_kmh")[0] in err, err


@pytest.mark.parametrize("text, words", [
    ("[vehicle]\nk_s1 = 1e308\n", ["k_s1", "(0, 1e+10] N/m"]),
    ("[joint]\nL_Z = 1e308\n", ["L_Z", "(0, 100] m"]),
    ("[joint]\nn_el_cb = 1e308\n", ["n_el_cb", "an integer in [1, 1000]"]),
    ("[joint]\nrhoA_Z = 1e308\n", ["rhoA_Z", "kg/m"]),
    ("[joint]\nBZ = 1e-300\n", ["BZ", "[0.001, 1] m"]),
    ("[run]\nx_monitor = 0.0\n", ["x_monitor", "[0.6, 11.4] m", "free end"]),
    ("[run]\nx_monitor = 11.9\n", ["x_monitor", "between the first and the last crossbeam"]),
    ("[joint]\nW_Z = 1e-9\n", ["W_Z", "I_Z / HZ"]),
])
def test_the_issue_s_parameters_are_refused_with_their_physical_range(text, words, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(text)
    for argv in (["run", "--dry-run", "--monolithic"], ["run", "--dry-run", "--fmu-dir", tmp_path / "fmus"]):
        rc, out, err = call(*argv, "--scenario", path)
        assert rc == 2 and all(w in err for w in words), err
    assert not (tmp_path / "fmus").exists()


def test_a_monitor_point_between_the_crossbeams_is_accepted(tmp_path):
    for x in (0.6, 3.0, 11.4):
        path = tmp_path / "s.toml"
        path.write_text(f"[run]\nx_monitor = {x}\n")
        rc, out, err = call("run", "--dry-run", "--monolithic", "--scenario", path)
        assert rc == 0, err


@pytest.mark.parametrize("argv, words", [
    (["run", "--step", "1e-300"], ["step", ">= 1e-09 s"]),
    (["run", "--dt", "1e-300"], ["dt", "[1e-12, 0.001] s"]),
    (["run", "--dz", "1e-300"], ["dz", "[1e-09, 0.01] m"]),
    (["export-ssp", "--out", "{tmp}/x.ssp", "--step", "1e-300"], ["step"]),
    (["study", "--param", "vehicle.k_s1", "--values", "1e308", "--monolithic", "--workers", "0"], ["k_s1", "1e+10"]),
    (["fit", "--targets", "scenarios/study_basic.toml", "--free", "vehicle.k_s1=1e300:1e308", "--engine", "monolithic"],
     ["k_s1", "1e+10"]),
])
def test_steps_and_swept_or_freed_magnitudes_are_refused_without_a_traceback(argv, words, tmp_path):
    rc, out, err = call(*[a.format(tmp=tmp_path) for a in argv], "--fmu-dir", tmp_path / "fmus")
    assert "Traceback" not in err
    if argv[0] == "study":  # a point out of range fails with its message (docs/studies.md), exit 1
        assert rc == 1 and all(w in out for w in words) and "1 failed" in out, out
    else:
        assert rc == 2 and all(w in err for w in words), err
    assert not (tmp_path / "fmus").exists()


def _cli(*argv, env=None, **kw):
    """``mbej-cosim ARGV`` in a subprocess with ``env`` added: (exit status, stdout, stderr)."""
    import subprocess
    import sys

    from test_robust import ENV
    p = subprocess.run([sys.executable, "-m", "master.cli", *map(str, argv)], capture_output=True, text=True,
                       timeout=600, env={**ENV, **(env or {})}, stdin=subprocess.DEVNULL, **kw)
    return p.returncode, p.stdout, p.stderr


@pytest.mark.parametrize("variable", ["MBEJ_JOINT_KERNEL", "MBEJ_VEHICLE_KERNEL"])
def test_a_bogus_kernel_variable_is_refused_naming_it_and_its_values(variable, monkeypatch, tmp_path):
    """MBEJ_JOINT_KERNEL=bogus gave a traceback, MBEJ_VEHICLE_KERNEL=bogus 'the front tires cannot be
    calibrated'."""
    monkeypatch.setenv(variable, "bogus")
    for argv in (["run", "--monolithic", "--dry-run"], ["run", "--dry-run", "--fmu-dir", tmp_path / "fmus"],
                 ["build", "--fmu-dir", tmp_path / "fmus"]):
        rc, out, err = call(*argv)
        assert rc == 2 and f"{variable} = 'bogus'" in err and "auto, c, python" in err, err
        assert "calibrated" not in err and not (tmp_path / "fmus").exists()


def test_a_compiler_that_fails_is_a_clear_error_not_a_traceback(short, tmp_path):
    for argv in (["build"], ["run", "--scenario", short]):  # run builds the FMUs it lacks
        rc, out, err = _cli(*argv, "--fmu-dir", tmp_path / "fmus", env={"CC": "/bin/false"})
        assert rc == 1 and "Traceback" not in err, err
        assert "compiling the FMU loader for C hosts failed" in err and "$CC = '/bin/false'" in err, err


def test_a_unicode_out_on_an_ascii_terminal_is_written_and_shown_escaped(short, tmp_path):
    out = tmp_path / "r\u00e9sultats"
    rc, stdout, err = _cli("run", "--monolithic", "--no-fatigue", "--scenario", short, "--out", out,
                           env={"PYTHONIOENCODING": "ascii"})
    assert rc == 0 and "Traceback" not in err, err
    assert "r\\xe9sultats" in stdout and (out / "summary.json").is_file()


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

    from test_robust import ENV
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

    import test_robust
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setitem(test_robust.ENV, "TMPDIR", str(tmp))
    slow_ref = tmp_path / "slow_ref.toml"
    slow_ref.write_text(SHORT.replace("ref_speed_kmh = 20.0", "ref_speed_kmh = 5.0"))
    out = tmp_path / "out"
    t = test_robust.Terminal("run", "--monolithic", "--scenario", slow_ref, "--dt", "1e-4", "--step-far", "0",
                             "--out", out)
    assert t.wait_for(rb"reference run \(5 km/h\): +[1-9][0-9]?%"), t.err.decode(errors="replace")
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

    import test_robust
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "master.cli", "study", "speed", "--values", "20", "30", "40", "50",
                             "60", "--monolithic", "--workers", "0", "--scenario", short, "--out", out],
                            env={**test_robust.ENV, "TMPDIR": str(tmp)}, start_new_session=True,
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
