"""Issue 29: a hostile user's tries on a fresh clone - archive members that escape their folder,
special files where a file is read, parameters whose magnitudes break the model, FMI calls out of
order.  Each ends in a clean refusal (exit 2 with a message naming the input) or a valid run.
"""
from __future__ import annotations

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
    """`call` with a guard against a hang (the FIFO cases blocked for ever): 300 s, far beyond a refusal."""
    import signal

    def alarm(*_):
        raise _Hang(f"mbej-cosim {' '.join(map(str, argv))} hung")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(300)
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
