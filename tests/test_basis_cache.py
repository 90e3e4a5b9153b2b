"""The modal bases on disk (mbej_fmu/basis_cache.py): where, what key, what a later process reads,
damaged files, concurrent writers, the bound, and a cache that cannot be written.

Most checks use a coarse joint (n_el_cb = 4, n_el_xb = 1, f_cut 2 kHz: ~0.1 s per basis) in
folders of their own; bit-for-bit reading of the default basis is in tests/test_mbej_physics.py.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mbej_fmu import basis, basis_cache
from mbej_fmu.model import MBEJModel
from mbej_fmu.params import MBEJParams

ROOT = Path(__file__).resolve().parents[1]
COARSE = MBEJParams(n_el_cb=4, n_el_xb=1)
F_CUT = 2000.0


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder for this test, and no basis in this process."""
    folder = tmp_path / "bases"
    monkeypatch.setenv(basis_cache.ENV, str(folder))
    monkeypatch.setattr(basis, "_BASES", {})
    return folder


@pytest.fixture(scope="module")
def coarse():
    return MBEJModel(COARSE)


def _bits(b):
    """One digest of every array of a basis (names, types, shapes, bytes)."""
    return basis_cache._checksum({k: v for k, v in b.items() if isinstance(v, np.ndarray)})


def _files(folder):
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


def test_the_folder_default_override_and_off(monkeypatch, tmp_path):
    monkeypatch.delenv(basis_cache.ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert basis_cache.folder() == str(tmp_path / "xdg" / "mbej-cosim")
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")   # not absolute: ignored (XDG spec)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert basis_cache.folder() == str(tmp_path / "home" / ".cache" / "mbej-cosim")
    monkeypatch.setenv(basis_cache.ENV, "")                  # empty: as unset
    assert basis_cache.folder() == str(tmp_path / "home" / ".cache" / "mbej-cosim")
    monkeypatch.setenv(basis_cache.ENV, str(tmp_path / "mine"))
    assert basis_cache.folder() == str(tmp_path / "mine")
    for off in ("off", "OFF", " off ", "0", "none"):
        monkeypatch.setenv(basis_cache.ENV, off)
        assert basis_cache.folder() is None and basis_cache.path_of((COARSE, F_CUT, "auto")) is None


def test_off_writes_nothing(coarse, tmp_path, monkeypatch):
    monkeypatch.setenv(basis_cache.ENV, "off")
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setattr(basis, "_BASES", {})
    basis.modal_basis(coarse, F_CUT)
    assert not list(tmp_path.rglob("*.npz"))


def test_the_key_names_everything_the_bits_depend_on():
    k = (COARSE, F_CUT, "auto")
    text = json.loads(basis_cache.key_text(k))
    assert text["params"] == repr(COARSE) and text["f_cut"] == repr(F_CUT) and text["method"] == "auto"
    assert text["code"] == basis_cache._CODE_DIGEST and len(text["code"]) == 64
    assert text["numpy"] == np.__version__ and text["blas"]
    names = {basis_cache.path_of(k), basis_cache.path_of((COARSE, F_CUT, "dense")),
             basis_cache.path_of((COARSE, 2001.0, "auto")),
             basis_cache.path_of((COARSE.replace(k1=6.1e7), F_CUT, "auto")),
             basis_cache.path_of((COARSE.replace(E=np.nextafter(COARSE.E, 1e12)), F_CUT, "auto"))}
    assert len(names) == 5   # each changed input, down to the last bit of a parameter, is another file


def test_the_key_digests_every_module_of_the_package_that_a_basis_depends_on():
    """The key's CODE lacked params.py, whose derived geometry (x_xb, z_axes, z_box) sets the mesh: a
    change there would have kept serving the old basis from every warm cache.  Every module of
    mbej_fmu that a CODE module imports (relative imports) must be in CODE (but the cache itself)."""
    import ast

    here = Path(basis_cache.__file__).parent
    needed = set()
    for name in basis_cache.CODE:
        for node in ast.walk(ast.parse((here / name).read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                mods = [node.module] if node.module else [a.name for a in node.names]
                needed.update(f"{m}.py" for m in mods if (here / f"{m}.py").is_file())
    assert needed - {"basis_cache.py"} <= set(basis_cache.CODE), needed - set(basis_cache.CODE)
    assert "params.py" in needed


def test_a_later_process_reads_the_basis_instead_of_solving(cache):
    """A second process with the same joint pays nothing for the basis: its eigen-solver is
    replaced by one that fails, and its stepper is built all the same, with the first one's bits."""
    script = textwrap.dedent(f"""
        import json, sys, time
        sys.path.insert(0, {str(ROOT)!r})
        import scipy.linalg
        from mbej_fmu import basis, basis_cache
        from mbej_fmu.model import MBEJModel, modal_stepper
        from mbej_fmu.params import MBEJParams
        if sys.argv[1] == "warm":
            def no(*a, **k):
                raise AssertionError("the eigen-solver ran")
            scipy.linalg.eigh = scipy.linalg.eig = no
        model = MBEJModel(MBEJParams(n_el_cb=4, n_el_xb=1))
        t0 = time.perf_counter()
        s = modal_stepper(model, 5e-5, [5.93, 7.93, 6.0, 7.86], 6.0, f_cut={F_CUT!r})
        t = time.perf_counter() - t0
        b = basis.modal_basis(model, {F_CUT!r})
        print(json.dumps({{"bits": basis_cache._checksum({{k: v for k, v in b.items() if hasattr(v, "dtype")}}),
                           "build_s": t}}))
    """)
    out = {}
    for run in ("cold", "warm"):
        r = subprocess.run([sys.executable, "-c", script, run], capture_output=True, text=True,
                           env=dict(os.environ), timeout=900)
        assert r.returncode == 0, r.stderr
        out[run] = json.loads(r.stdout.splitlines()[-1])
    assert out["warm"]["bits"] == out["cold"]["bits"]
    assert len([n for n in _files(cache) if n.endswith(".npz")]) == 1


def test_damaged_files_are_computed_again(coarse, cache):
    computed = basis.modal_basis(coarse, F_CUT)
    (path,) = cache.glob("basis_*.npz")
    good = path.read_bytes()
    damages = {
        "truncated": good[:len(good) // 2],
        "empty": b"",
        "a byte changed": good[:len(good) // 2] + bytes([good[len(good) // 2] ^ 1]) + good[len(good) // 2 + 1:],
        "not a basis": b"not a basis",
    }
    for what, data in damages.items():
        path.write_bytes(data)
        assert basis_cache.load(path, (COARSE, F_CUT, "auto")) is None, what
        basis._BASES.clear()
        again = basis.modal_basis(coarse, F_CUT)
        assert _bits(again) == _bits(computed), what
        assert path.read_bytes() == good, what    # and written again, whole
    # a valid file of another basis under this name (a digest collision): its key is not this one
    other = basis_cache.path_of((COARSE, 3000.0, "auto"))
    basis.modal_basis(coarse, 3000.0)
    os.replace(other, path)
    assert basis_cache.load(path, (COARSE, F_CUT, "auto")) is None
    assert basis_cache.load(path, (COARSE, 3000.0, "auto")) is not None   # the check can pass


def test_two_processes_building_at_once_get_the_same_bits_and_leave_one_file(cache, tmp_path):
    """Two real processes start the same eigen-solution at the same moment (a file both wait for):
    both compute (neither finds the other's file), both write, and one valid file remains."""
    go = tmp_path / "go"
    script = textwrap.dedent(f"""
        import json, os, sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from mbej_fmu import basis, basis_cache
        from mbej_fmu.model import MBEJModel
        from mbej_fmu.params import MBEJParams
        model = MBEJModel(MBEJParams(n_el_cb=4, n_el_xb=1))
        solved = []
        solve = basis._solve
        def counted(*a):
            solved.append(time.time())
            return solve(*a)
        basis._solve = counted
        open(sys.argv[1], "w").close()          # ready
        while not os.path.exists({str(go)!r}):
            time.sleep(0.001)
        b = basis.modal_basis(model, {F_CUT!r})
        print(json.dumps({{"bits": basis_cache._checksum({{k: v for k, v in b.items() if hasattr(v, "dtype")}}),
                           "solved": len(solved)}}))
    """)
    ready = [tmp_path / f"ready{k}" for k in range(2)]
    procs = [subprocess.Popen([sys.executable, "-c", script, str(r)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=dict(os.environ)) for r in ready]
    deadline = time.monotonic() + 600
    while not all(r.exists() for r in ready) and time.monotonic() < deadline:   # both imported and waiting
        time.sleep(0.01)
    go.touch()
    results = []
    for p in procs:
        out, err = p.communicate(timeout=900)
        assert p.returncode == 0, err
        results.append(json.loads(out.splitlines()[-1]))
    assert [r["solved"] for r in results] == [1, 1], "the two did not build at the same time"
    assert results[0]["bits"] == results[1]["bits"]
    names = _files(cache)
    assert len(names) == 1 and names[0].startswith("basis_"), names   # no temporary file left
    b = basis_cache.load(cache / names[0], (COARSE, F_CUT, "auto"))
    assert b is not None
    assert _bits(basis._complete(MBEJModel(COARSE), b)) == results[0]["bits"]


def test_the_folder_keeps_the_most_recently_used(coarse, cache, monkeypatch):
    monkeypatch.setattr(basis_cache, "MAX_FILES", 2)
    cuts = (1500.0, 2000.0, 2500.0)
    paths = {f: Path(basis_cache.path_of((COARSE, f, "auto"))) for f in cuts}
    basis.modal_basis(coarse, 1500.0)
    basis.modal_basis(coarse, 2000.0)
    old = time.time() - 100
    os.utime(paths[1500.0], (old, old))
    os.utime(paths[2000.0], (old - 10, old - 10))   # 2000 used before 1500 ...
    basis._BASES.clear()
    basis.modal_basis(coarse, 2000.0)              # ... and now after it: a hit is a use
    dead = cache / f".{paths[1500.0].name}.12345.0123abcd.tmp"   # a writer killed long ago
    fresh = cache / f".{paths[1500.0].name}.12346.0123abcd.tmp"  # one writing now
    dead.write_bytes(b"x")
    fresh.write_bytes(b"x")
    os.utime(dead, (old - basis_cache.STALE_TMP_S, old - basis_cache.STALE_TMP_S))
    basis.modal_basis(coarse, 2500.0)              # a third: the least recently used (1500) goes
    assert not paths[1500.0].exists() and paths[2000.0].exists() and paths[2500.0].exists()
    assert not dead.exists() and fresh.exists()


def test_a_cache_that_cannot_be_written_is_no_error(coarse, tmp_path, monkeypatch):
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(basis_cache.ENV, str(blocker / "bases"))   # cannot be made, even by root
    monkeypatch.setattr(basis, "_BASES", {})
    b = basis.modal_basis(coarse, F_CUT)
    assert b["w2"].size > 0 and basis_cache.load(blocker / "bases" / "x.npz", (COARSE, F_CUT, "auto")) is None


def test_the_fmu_shares_the_source_tree_basis_and_runs_without_a_cache(fmus_built, tmp_path, monkeypatch):
    """The joint FMU (its modules renamed by the build) keeps its basis under the same name as the
    source tree (the code digest ignores the build's names); with a cache folder that cannot be
    made it initialises and steps all the same."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu = str(fmus_built["mbej"])
    md = read_model_description(fmu)
    unzipped = extract(fmu, str(tmp_path / "unzipped"))
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def run(folder, k1):
        monkeypatch.setenv(basis_cache.ENV, str(folder))
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="joint")
        s.instantiate()
        try:
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.setReal([vr["k1"]], [k1])
            s.exitInitializationMode()
            s.setReal([vr["F_RL_1"]], [5e4])
            s.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-4)
            return s.getReal([vr["y_beam_RL_1"]])[0]
        finally:
            s.terminate()
            s.freeInstance()

    # joints of this test alone: no FMU instance of this session has their basis in memory
    folder = tmp_path / "bases"
    assert run(folder, 6.05e7) < 0
    key = (MBEJParams(k1=6.05e7), float(MBEJParams().f_cut), "auto")
    assert _files(folder) == [Path(basis_cache.path_of(key)).name]
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    assert run(blocker / "bases", 6.1e7) < 0


def test_a_static_flexibility_is_kept_beside_the_bases_and_read_back_bit_for_bit(coarse, cache, monkeypatch):
    """`basis.static_flexibility` (the static reference's full FE check at the monitor) is computed
    once, written as flex_*.npz, and read back to the bit, for those positions only; the folder keeps
    `MAX_FLEX` of them apart from the bases' `MAX_FILES` (a fit's designs do not push bases out)."""
    x_in = [0.1, 0.2, 1.0, 1.3]
    computed = basis.static_flexibility(coarse, [0.5], x_in)
    expected = coarse.influence(np.array([0.5])) @ coarse.static_solve_columns(np.array(x_in))
    assert np.array_equal(computed, expected)
    flex = [n for n in _files(cache) if n.startswith("flex_")]
    assert len(flex) == 1
    calls = []
    monkeypatch.setattr(MBEJModel, "static_solve_columns", lambda self, x: calls.append(x))
    assert np.array_equal(basis.static_flexibility(coarse, [0.5], x_in), computed)   # read, not solved
    assert calls == []
    with pytest.raises(ValueError):
        basis.static_flexibility(coarse, [0.6], x_in)  # other positions: solved (the stub gives None)
    assert len(calls) == 1
    monkeypatch.undo()
    monkeypatch.setenv(basis_cache.ENV, str(cache))
    monkeypatch.setattr(basis_cache, "MAX_FLEX", 2)
    monkeypatch.setattr(basis_cache, "MAX_FILES", 1)
    basis.modal_basis(coarse, F_CUT)
    for x in (0.6, 0.7, 0.8):
        basis.static_flexibility(coarse, [x], x_in)
    names = _files(cache)
    assert sum(n.startswith("flex_") for n in names) == 2 and sum(n.startswith("basis_") for n in names) == 1
