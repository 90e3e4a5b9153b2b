"""Issue 29: a hostile user's tries on a fresh clone - archive members that escape their folder,
special files where a file is read, parameters whose magnitudes break the model, a bogus
environment.  Each ends in a clean refusal (exit 2 with a message naming the input, 1 for a fault
of the machine) or a valid run.  FMI misuse, leftovers, locks, signals and memory limits:
tests/test_robust29_runs.py.
"""
from __future__ import annotations

import os
import stat
import uuid
import zipfile
from pathlib import Path

import pytest

from cli_helpers import call, short  # noqa: F401  (short: a fixture)

from master.inputs.files import member_problem


@pytest.fixture(scope="module")
def ssp_file(fmus_built, tmp_path_factory, short):
    from master.inputs.scenario import ScenarioInput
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


# values of magnitude 1e-300 that are a physical limit, not nonsense: no damping, no offset (x_xb1 = 1e-300 is
# not XB 1 at the end, 0 is: it made a 1e-300 m element, test_a_crossbeam_next_to_a_beam_end_makes_no_element_too_short)
TINY_VALID = {("vehicle", k) for k in ("k_s1", "k_s2", "c_s1", "c_s2", "C_T1", "C_T2")} | {
    ("joint", k) for k in ("c_box", "c1", "c2", "zeta_s", "f_cut")} | {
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

    from cli_helpers import ENV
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


def test_the_kernel_variables_the_master_checks_are_the_ones_the_physics_reads():
    from master.cli.options import KERNEL_VARIABLES
    from mbej_fmu import kernel as joint_kernel
    from vehicle_fmu import kernel as vehicle_kernel
    assert KERNEL_VARIABLES == (joint_kernel.ENV, vehicle_kernel.ENV)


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


def test_a_build_that_cannot_make_the_native_vehicle_although_a_compiler_exists_fails(monkeypatch, tmp_path):
    """ulimit -n 20; mbej-cosim build exited 0 without the native vehicle (zig could not spawn its
    processes; how many it needs depends on its cache, so the failure is given here)."""
    import fmu_build
    import fmu_build.native_models
    from cosim_common import ckernel

    def fails(*args, **kwargs):
        raise RuntimeError("compiling MbejVehicleNative for x86_64-linux failed (1): ProcessFdQuotaExceeded")

    monkeypatch.setattr(fmu_build, "build_fmus", lambda *a, **k: {})
    monkeypatch.setattr(fmu_build.native_models, "build_native_fmus", fails)
    monkeypatch.setattr(ckernel, "find_compiler", lambda: "/usr/bin/cc")
    rc, out, err = call("build", "--fmu-dir", tmp_path / "fmus")
    assert rc == 1 and "error: the native vehicle FMUs were not built" in err and "ProcessFdQuotaExceeded" in err, err
    monkeypatch.setattr(ckernel, "find_compiler", lambda: None)  # without a compiler: the documented warning
    rc, out, err = call("build", "--fmu-dir", tmp_path / "fmus")
    assert rc == 0 and "error" not in err and "were not built" in err, err


def test_a_crossbeam_next_to_a_beam_end_makes_no_element_too_short():
    """[joint] x_xb1 = 1e-300 made a 1e-300 m element: a traceback from the eigen-solution (issue 29's
    fault matrix, benchmarks/fault_matrix.py); now refused naming x_xb1, 0 (a crossbeam at the end)
    still allowed."""
    from master.inputs.checks import check_joint
    from cosim_common.parameters import ParameterError
    from mbej_fmu.params import MBEJParams
    with pytest.raises(ParameterError, match="x_xb1 = 1e-300 .* stretch between the CB end x = 0 and XB 1"):
        check_joint(MBEJParams(x_xb1=1e-300))
    check_joint(MBEJParams(x_xb1=0.0))
    check_joint(MBEJParams())


@pytest.mark.slow  # about 25 fresh processes
def test_a_sample_of_the_fault_matrix_ends_cleanly(tmp_path):
    """benchmarks/fault_matrix.py --fast --sample 24: options, scenario keys and special files, each a
    clean refusal, a valid run or a failure found while running; no traceback, crash or hang."""
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location(
        "fault_matrix", Path(__file__).resolve().parents[1] / "benchmarks" / "fault_matrix.py")
    fm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fm)
    assert fm.main(["--fast", "--sample", "24", "--jobs", "2", "--fmu-dir", str(tmp_path / "fmus")]) == 0
