"""The native FMUs' input digest is kept between processes (`fmu_build.native_models.inputs_digest`): a
warm command need not import the joint's basis module, with scipy, to know its FMUs are fresh.  The
file is keyed by the source tree's stamp, so an edited source computes it again, and a cache that is
off or a damaged file only costs the computation."""
from __future__ import annotations

import pytest

from fmu_build import native_models as nm
from fmu_build.platforms import plan


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MBEJ_BASIS_CACHE", str(tmp_path))
    monkeypatch.setattr(nm, "_DIGESTS", {})
    return tmp_path


def _refuse(*_):
    raise AssertionError("computed, not read")


def test_a_digest_is_read_back_and_a_source_edit_computes_it_again(cache, monkeypatch):
    built = plan(host_only=True)[0]
    digest = nm.inputs_digest(nm.VEHICLE, built)
    assert len(list((cache / "native-digests").glob("*.txt"))) == 1
    monkeypatch.setattr(nm, "_DIGESTS", {})                # a new process
    monkeypatch.setattr(nm, "_inputs_digest", _refuse)
    assert nm.inputs_digest(nm.VEHICLE, built) == digest
    stamp = nm._tree_stamp()
    monkeypatch.setattr(nm, "_tree_stamp", lambda: stamp + (("x", "edited.c", 1, 1),))
    with pytest.raises(AssertionError, match="computed"):
        nm.inputs_digest(nm.VEHICLE, built)


def test_a_damaged_file_or_no_cache_computes_it(cache, monkeypatch):
    built = plan(host_only=True)[0]
    digest = nm.inputs_digest(nm.VEHICLE, built)
    for f in (cache / "native-digests").glob("*.txt"):
        f.write_text("not a digest\n")
    monkeypatch.setattr(nm, "_DIGESTS", {})
    assert nm.inputs_digest(nm.VEHICLE, built) == digest   # computed again (and the file repaired)
    monkeypatch.setenv("MBEJ_BASIS_CACHE", "off")
    monkeypatch.setattr(nm, "_DIGESTS", {})
    assert nm.inputs_digest(nm.VEHICLE, built) == digest


def test_the_cache_keeps_the_most_recent_digests_only(cache, monkeypatch):
    import os
    import time
    monkeypatch.setattr(nm, "DIGESTS_KEPT", 3)
    base = time.time_ns() - 100 * 10 ** 9
    for k in range(5):
        nm._store_digest(("key", k), "0" * 64)
        path = nm._digest_file(("key", k))
        if path.exists():   # the order of writing, whatever the clock's granularity: k seconds after base
            os.utime(path, ns=(base + k * 10 ** 9, base + k * 10 ** 9))
    assert len(list((cache / "native-digests").glob("*.txt"))) == 3
    assert nm._stored_digest(("key", 4)) == "0" * 64 and nm._stored_digest(("key", 0)) is None
