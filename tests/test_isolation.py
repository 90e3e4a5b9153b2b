"""Module isolation of the FMUs (issue 10, item 6).

An FMU runs in its host's interpreter, whose ``sys.modules`` is shared with the host and every
other FMU, and pythonfmu puts each FMU's ``resources/`` first on ``sys.path``: the first module
loaded under a name wins.  ``fmu_build`` therefore ships every module of an FMU, its copy
of pythonfmu included, under names carrying the build's digest.  These tests run their FMUs in
fresh interpreters (a subprocess each: what a process has imported is the point), check the
exit status (a damaged interpreter dies with a signal: conftest's rule, ``gc.collect()`` after
the failure, is applied inside the subprocess) and use one BLAS thread.
"""
from __future__ import annotations

import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from fmu_build.isolation import check_isolated, rewrite_imports

pytestmark = pytest.mark.slow  # every check runs fresh interpreters loading FMUs (and one valgrind)

ROOT = Path(__file__).resolve().parents[1]
SOURCE_NAMES = ("pythonfmu", "vehicle_fmu", "mbej_fmu", "cosim_common", "mbej_cosim_vehicle_slave",
                "mbej_cosim_joint_slave")


def _python(script, *args, cwd=None, timeout=900):
    """Run ``script`` in a fresh interpreter (repository on PYTHONPATH); returns its stdout.
    Fails on a non-zero exit status, a signal (a damaged interpreter) included."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    run = subprocess.run([sys.executable, "-c", textwrap.dedent(script), *map(str, args)], capture_output=True,
                         text=True, env=env, cwd=cwd, timeout=timeout)
    assert run.returncode == 0, f"exit status {run.returncode}\n{run.stdout[-2000:]}\n{run.stderr[-4000:]}"
    return run.stdout


def _last_json(stdout):
    return json.loads(stdout.strip().splitlines()[-1])


def _shipped(fmu):
    """Top-level names shipped in an FMU's resources/ (folders and .py files)."""
    with zipfile.ZipFile(fmu) as z:
        names = {n.split("/")[1] for n in z.namelist() if n.startswith("resources/") and n.count("/") >= 1}
    return {n[:-3] if n.endswith(".py") else n for n in names if n and not n.endswith((".txt", ".md"))}


# Steps each FMU given on the command line alone (default parameters, inputs at their start
# values) for 50 communication steps of 2e-4 s, all instances interleaved in one process;
# prints the outputs of each, and the top-level modules the process imported.
_STEP_FMUS = """
    import gc, json, sys, tempfile
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    before = set(sys.modules)
    runs = []
    for k, path in enumerate(sys.argv[1:]):
        md = read_model_description(path)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, tempfile.mkdtemp()),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"i{k}")
        fmu.instantiate(loggingOn=True)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        outs = [v for v in md.modelVariables if v.causality == "output" and not v.name.startswith(("F_H", "F_box"))]
        runs.append((path, fmu, [v.valueReference for v in outs], [v.name for v in outs], []))
    for n in range(51):
        for path, fmu, vrs, names, rows in runs:
            rows.append(fmu.getReal(vrs))
            if n < 50:
                fmu.doStep(n * 2e-4, 2e-4)
    result = {}
    for path, fmu, vrs, names, rows in runs:
        fmu.terminate()
        fmu.fmi2FreeInstance(fmu.component)
        # a plain pythonfmu 0.7 FMU (the partner) corrupts the heap at exit unless its host releases
        # its interpreter state (PythonFMU issue #229; ours do it themselves and export no such symbol)
        release = getattr(fmu.dll, "finalizePythonInterpreter", None)
        if release is not None:
            release()
        fmu.freeLibrary()
        a = np.array(rows)
        assert np.isfinite(a).all()
        result[path] = {"names": names, "first": a[0].tolist(), "rows": a.tolist()}
    gc.collect()
    result["modules"] = sorted({m.split(".")[0] for m in set(sys.modules) - before})
    print(json.dumps(result))
"""


def test_loading_both_fmus_imports_none_of_the_source_names(fmus_built):
    """In a process that imports nothing of ours, our FMUs load only names of their own builds."""
    out = _last_json(_python(_STEP_FMUS, fmus_built["vehicle"], fmus_built["mbej"]))
    clashing = sorted(set(out["modules"]) & set(SOURCE_NAMES))
    assert not clashing, f"the FMUs imported modules under their source names: {clashing}"
    for k in ("vehicle", "mbej"):
        shipped = _shipped(fmus_built[k])
        assert shipped and all(re.fullmatch(r"\w+_[0-9a-f]{8}", n) for n in shipped), shipped
        assert shipped <= set(out["modules"]), (shipped, out["modules"])  # ... and did run those


def test_two_builds_with_other_defaults_keep_their_own_results_in_one_process(fmus_built, tmp_path):
    """A copy of the sources with another default start position (z_start -2 m instead of -1 m),
    built into another folder, run in one process beside the session's build."""
    src = tmp_path / "src"
    for pkg in ("vehicle_fmu", "mbej_fmu", "cosim_common", "master"):
        shutil.copytree(ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    params = src / "vehicle_fmu" / "params.py"
    text = params.read_text()
    assert '    z_start: float = parameter(-1.0, "m"' in text
    params.write_text(text.replace('    z_start: float = parameter(-1.0, "m"', '    z_start: float = parameter(-2.0, "m"', 1))
    env = dict(os.environ, PYTHONPATH=str(src))
    subprocess.run([sys.executable, "-c", "import sys; from fmu_build import build_fmus; "
                    "build_fmus(sys.argv[1], only=('vehicle',))", str(tmp_path / "other")],
                   check=True, env=env, cwd=src, capture_output=True, text=True, timeout=900)  # cwd: sys.path[0]
    a, b = str(fmus_built["vehicle"]), str(tmp_path / "other" / "vehicle.fmu")
    assert _shipped(a).isdisjoint(_shipped(b))          # other sources, other names
    both = _last_json(_python(_STEP_FMUS, a, b))          # a loaded first, then b
    alone_b = _last_json(_python(_STEP_FMUS, b))
    alone_a = _last_json(_python(_STEP_FMUS, a))
    z = both[a]["names"].index("z_front")
    assert both[a]["first"][z] == -1.0 and both[b]["first"][z] == -2.0   # each its own default
    assert both[a]["rows"] == alone_a[a]["rows"]                          # bit for bit
    assert both[b]["rows"] == alone_b[b]["rows"]
    assert both[a]["rows"] != both[b]["rows"]


def _without_model(fmu, dest):
    """A copy of ``fmu`` without its vehicle package's model.py; returns the deleted entry."""
    with zipfile.ZipFile(fmu) as zin:
        (victim,) = [n for n in zin.namelist() if re.fullmatch(r"resources/vehicle_fmu[^/]*/model\.py", n)]
        with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                if item.filename != victim:
                    zout.writestr(item, zin.read(item.filename))
    return victim


def test_an_fmu_runs_its_own_code_although_the_master_imported_the_package(fmus_built, tmp_path):
    """``--vehicle-fmu X`` must run X's code: with X's model.py deleted the crossing fails at
    instantiation, although the master has ``vehicle_fmu.model`` imported (and a copy of it on
    its path).  After the failure the interpreter stays sound: garbage collected, the joint FMU
    then instantiates and steps in the same process.  (Not the intact vehicle FMU: it has the
    broken copy's names, whose half-imported package stays in ``sys.modules``; a build's names
    stand for its code, and an FMU edited after the build keeps them.)"""
    broken = tmp_path / "broken.fmu"
    victim = _without_model(fmus_built["vehicle"], broken)
    script = """
        import gc, sys
        from master.coupling.contract import expected_variables, joint_parameters
        from master.engines.cosim import CoSimulation
        from master.inputs.scenario import build_scenario
        from master.coupling.simulator import FMUSimulator
        assert "vehicle_fmu.model" in sys.modules   # the master's own copy
        sc = build_scenario(d_out=0.6, ref_speed_kmh=30.0)
        for attempt in range(3):   # the failure path, repeated, each followed by a collection
            run = CoSimulation(fmus={"vehicle": sys.argv[1], "mbej": sys.argv[2]}).run(sc)
            print("ERROR", run.error)
            gc.collect()
        with FMUSimulator(sys.argv[2], "mbej", expected_variables("mbej")) as j:
            j.instantiate(joint_parameters(sc))
            for n in range(5):
                j.do_step(n * 2e-4, 2e-4)
        gc.collect()
        print("SOUND")
    """
    out = _python(script, broken, fmus_built["mbej"])
    module = victim[len("resources/"):-len(".py")].replace("/", ".")
    assert out.count("ERROR FMU 'vehicle'") == 3, out
    assert re.search(rf"ERROR FMU 'vehicle': fmi2Instantiate failed: .*No module named '{module}'",
                     out, re.S), out
    assert "SOUND" in out


def _installed_pythonfmu():
    """The installed pythonfmu package directory, found from its distribution rather than from
    ``import pythonfmu``: a foreign pythonfmu FMU loaded earlier in this process (test_foreign)
    leaves its own ``resources/pythonfmu`` in sys.modules, deleted with its temporary directory."""
    d = Path(importlib.metadata.distribution("pythonfmu").locate_file("pythonfmu"))
    assert (d / "fmi2slave.py").is_file(), d
    return d


def test_a_foreign_pythonfmu_in_the_host_is_not_used(fmus_built, tmp_path):
    """A host that imported another pythonfmu (here 0.6.9, instrumented) before loading our
    FMUs: they run on their own copy and never touch the host's."""
    installed = _installed_pythonfmu()
    foreign = tmp_path / "foreign" / "pythonfmu"
    shutil.copytree(installed, foreign, ignore=shutil.ignore_patterns("__pycache__", "resources"))
    (foreign / "_version.py").write_text('__version__ = "0.6.9"\n')
    with open(foreign / "fmi2slave.py", "a") as fh:
        fh.write("\nUSED_BY = []\n_init = Fmi2Slave.__init__\n\n\n"
                 "def _recording_init(self, **kw):\n    USED_BY.append(type(self).__name__)\n    _init(self, **kw)\n\n\n"
                 "Fmi2Slave.__init__ = _recording_init\n")
    script = f"""
        import sys
        sys.path.insert(0, {str(foreign.parent)!r})
        import pythonfmu, pythonfmu.fmi2slave
        assert pythonfmu.__version__ == "0.6.9"
        exec(compile({textwrap.dedent(_STEP_FMUS)!r}, "step_fmus", "exec"))
        print(json.dumps({{"foreign_used_by": pythonfmu.fmi2slave.USED_BY,
                           "ours": sorted(m for m in sys.modules if m.startswith("pythonfmu_") and "." not in m),
                           "versions": sorted({{sys.modules[m].__version__ for m in sys.modules
                                               if m.startswith("pythonfmu_") and "." not in m}})}}))
    """
    out = _last_json(_python(script, fmus_built["vehicle"], fmus_built["mbej"]))
    assert out["foreign_used_by"] == [], f"our FMUs ran on the host's pythonfmu: {out['foreign_used_by']}"
    assert len(out["ours"]) == 2 and out["versions"] == [importlib.metadata.version("pythonfmu")]


_PARTNER = '''
import pythonfmu
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class IsoPartner(Fmi2Slave):
    """A partner FMU of another vendor: reports the pythonfmu it runs on."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.t = 0.0
        self.register_variable(Real("t", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.t = current_time + step_size
        return True
'''


def test_a_partner_loaded_after_ours_gets_its_own_pythonfmu(fmus_built, tmp_path):
    """A partner FMU with its own pythonfmu (built here, its copy marked as version 0.6.9),
    loaded after ours in one process, runs on its own copy, not on ours."""
    (tmp_path / "iso_partner_slave.py").write_text(_PARTNER)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "iso_partner_slave.py", "-d", "out"],
                   cwd=tmp_path, check=True, capture_output=True, text=True, timeout=900,
                   env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"))
    built, partner = tmp_path / "out" / "IsoPartner.fmu", tmp_path / "partner.fmu"
    with zipfile.ZipFile(built) as zin, zipfile.ZipFile(partner, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "resources/pythonfmu/_version.py":
                data = b'__version__ = "0.6.9"\n'
            zout.writestr(item, data)
    script = """
        import sys
        exec(compile(STEP, "step_fmus", "exec"))
        mod = sys.modules["iso_partner_slave"]
        print(json.dumps({"partner_pythonfmu": [mod.pythonfmu.__version__, mod.pythonfmu.__file__],
                          "t": result[sys.argv[-1]]["rows"][-1]}))
    """.replace("STEP", repr(textwrap.dedent(_STEP_FMUS)))
    out = _last_json(_python(script, fmus_built["vehicle"], partner))
    version, where = out["partner_pythonfmu"]
    assert version == "0.6.9", f"the partner runs on pythonfmu {version} from {where}"
    assert out["t"] == [pytest.approx(50 * 2e-4)]


def test_a_foreign_module_under_our_pythonfmu_name_is_refused_naming_the_clash(fmus_built, tmp_path):
    """Our FMU refuses to instantiate on anything but the pythonfmu it ships: here a pythonfmu
    0.6.9 imported under the shipped name.  fmi2Instantiate fails (NULL) with a message saying
    which pythonfmu, from where and which version was expected; the failure leaves the
    interpreter sound (garbage collected, then the other FMU runs in the same process)."""
    (name,) = [n for n in _shipped(fmus_built["vehicle"]) if n.startswith("pythonfmu")]
    assert name != "pythonfmu", "the FMU ships pythonfmu under its source name"
    fake = tmp_path / "fake" / name
    shutil.copytree(_installed_pythonfmu(), fake, ignore=shutil.ignore_patterns("__pycache__", "resources"))
    (fake / "_version.py").write_text('__version__ = "0.6.9"\n')
    script = f"""
        import gc, sys
        sys.path.insert(0, {str(fake.parent)!r})
        import {name}
        from master.coupling.contract import expected_variables, joint_parameters, vehicle_parameters
        from master.inputs.scenario import build_scenario
        from master.coupling.simulator import FMUError, FMUSimulator
        sc = build_scenario()
        for attempt in range(5):   # the refusal path, repeated, each followed by a collection
            try:
                with FMUSimulator(sys.argv[1], "vehicle", expected_variables("vehicle")) as v:
                    v.instantiate(vehicle_parameters(sc))
            except FMUError as exc:
                print("REFUSED", exc)
            gc.collect()
        with FMUSimulator(sys.argv[2], "mbej", expected_variables("mbej")) as j:
            j.instantiate(joint_parameters(sc))
            for n in range(5):
                j.do_step(n * 2e-4, 2e-4)
        gc.collect()
        print("SOUND")
    """
    out = _python(script, fmus_built["vehicle"], fmus_built["mbej"])
    assert out.count("REFUSED FMU 'vehicle': fmi2Instantiate failed:") == 5, out
    assert "refuses to run on a foreign pythonfmu" in out
    version = importlib.metadata.version("pythonfmu")
    assert f"it ships pythonfmu {version} as package '{name}'" in out
    assert f"pythonfmu version '0.6.9' loaded from '{fake / '__init__.py'}'" in out
    assert "SOUND" in out


# --------------------------------------------------------------------------- the rewriting
def test_rewrite_imports_renames_absolute_imports_only():
    names = {"pkg": "pkg_1", "mod": "mod_1"}
    src = ("from pkg.a import b\nfrom .pkg import c\nimport pkg\nimport pkg.a\nimport pkg.a as q\n"
           "import os, mod\nfrom pkgx import y\nx = 'pkg.a'  # a string stays\n"
           "if True:\n    from mod import (\n        z)\n")
    assert rewrite_imports(src, names) == (
        "from pkg_1.a import b\nfrom .pkg import c\nimport pkg_1 as pkg\nimport pkg_1.a; pkg = pkg_1\n"
        "import pkg_1.a as q\nimport os; import mod_1 as mod\nfrom pkgx import y\nx = 'pkg.a'  # a string stays\n"
        "if True:\n    from mod_1 import (\n        z)\n")


def test_check_isolated_refuses_old_imports_and_module_names_in_strings():
    names = {"pkg": "pkg_1"}
    check_isolated({"resources/pkg_1/a.py": '"""Docs may say pkg.a."""\nfrom pkg_1 import a\nx = "pkg (prose)"\n'},
                   names)
    for bad in ("from pkg.a import b\n", "import pkg\n", "m = importlib.import_module('pkg.a')\n",
                "m = __import__('pkg')\n"):
        with pytest.raises(ValueError, match="unisolated"):
            check_isolated({"resources/pkg_1/a.py": bad}, names)


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_our_fmus_leave_no_freed_memory_to_touch_at_process_exit(fmus_built, tmp_path):
    """pythonfmu 0.7's library resets its destroyed interpreter state in _dl_fini (a write into a
    freed 128-byte block: "corrupted double-linked list" at exit, about 1 run in 50).  Our loader
    releases that state in an exit handler that runs first (loader.c, guard_exit).  Under valgrind
    a plain fmpy host running the vehicle FMU (no workaround of its own; the joint has the same
    loader and takes minutes under valgrind for its eigen-solution) reports no invalid access by
    pythonfmu's library, our loader or the exit path.  Fails on FMUs built without the guard
    (measured: one "Invalid read of size 4 at finalizePythonInterpreter ... _dl_fini")."""
    log = tmp_path / "valgrind.log"
    # (pymalloc stays: the block in question is C++'s operator new, which valgrind sees anyway;
    # PYTHONMALLOC=malloc only made the run 20 % slower).  The interpreter is sys.executable as
    # spelled: a venv's python is a link to the base one, and only through the link's folder does
    # it find the venv's site-packages (fmpy) - its real path is a Python without them (issue 17)
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    run = subprocess.run(["valgrind", "--undef-value-errors=no", "--leak-check=no", "--error-limit=no",
                          f"--log-file={log}", sys.executable, "-c", textwrap.dedent(_STEP_FMUS),
                          str(fmus_built["vehicle"])],
                         capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert '"modules"' in run.stdout
    errors = re.split(r"\n==\d+== \n", log.read_text())
    bad = [e for e in errors if re.search(r"Invalid (read|write)", e)
           and re.search(r"finalizePythonInterpreter|_dl_fini|libpythonfmu-export|Mbej\w+\.so", e)]
    assert not bad, "\n\n".join(bad[:3])
