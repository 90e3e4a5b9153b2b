"""FMU files unpacked once per process (`master.coupling.unpacked`): instances of one file share its
folder while any is alive, a few unused folders are kept for the next instance and the others
removed, a file rebuilt in place is unpacked again, and a file that is no zip leaves nothing behind."""
from __future__ import annotations

import os
import zipfile

import pytest

from master.coupling import unpacked


def _fmu(path, text="a"):
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", f"<fmiModelDescription>{text}</fmiModelDescription>")
    return path


def test_instances_share_a_folder_and_unused_ones_are_kept_up_to_keep(tmp_path, monkeypatch):
    monkeypatch.setattr(unpacked, "KEEP", 2)
    files = [_fmu(tmp_path / f"m{k}.fmu", str(k)) for k in range(4)]
    a, b = unpacked.acquire(files[0]), unpacked.acquire(files[0])
    assert a == b and (tmp_path / "m0.fmu").exists() and os.path.isfile(os.path.join(a, "modelDescription.xml"))
    unpacked.release(a)
    assert os.path.isdir(a)                      # the other instance still uses it
    unpacked.release(b)
    assert os.path.isdir(a) and unpacked.acquire(files[0]) == a   # kept, and found again
    unpacked.release(a)
    others = [unpacked.acquire(f) for f in files[1:]]
    for f in others:
        unpacked.release(f)
    kept = [os.path.isdir(f) for f in [a, *others]]
    assert kept == [False, False, True, True], kept   # the two released last stay


def test_a_file_rebuilt_in_place_is_unpacked_again(tmp_path):
    path = _fmu(tmp_path / "m.fmu", "old")
    a = unpacked.acquire(path)
    unpacked.release(a)
    st = os.stat(path)
    _fmu(path, "new, longer")
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10 ** 9))
    b = unpacked.acquire(path)
    assert b != a and "new" in open(os.path.join(b, "modelDescription.xml")).read()
    unpacked.release(b)


def test_a_file_that_is_no_zip_raises_and_leaves_no_folder(tmp_path):
    path = tmp_path / "bad.fmu"
    path.write_bytes(b"not a zip")
    from master.process import tempdirs
    before = set(os.listdir(tempdirs.root()))
    with pytest.raises(zipfile.BadZipFile):
        unpacked.acquire(path)
    assert set(os.listdir(tempdirs.root())) == before
