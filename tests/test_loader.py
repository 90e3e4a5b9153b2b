"""The FMUs' linux64 loader (``fmu_build/fmi_loader/loader.c``) where C++ hosts tripped over it
(issue 20): a Python lacking a module, a wrong GUID, calls with a NULL instance, log messages
without a category, the cost of a call from a thread without Python, and what the FMUs need from
the host's Python (numpy and scipy: threadpoolctl ships inside them).

The C host is ``tests/c_host/host.c`` (compiled here, as in tests/test_c_host.py, whose config
writer and fmpy twin this module uses); a module is hidden from the embedded interpreter by a
path shim: a folder on ``PYTHONPATH`` whose ``scipy`` (or ``threadpoolctl``) raises
ModuleNotFoundError, checked to hide it from a plain Python first.
"""
from __future__ import annotations

import ctypes
import re
import statistics
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import test_c_host as ch   # the module, not its names: its tests stay collected there only

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="linux64 binaries only")

ERROR = 3  # fmi2Error


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    """tests/c_host/host.c compiled (as tests/test_c_host.py does)."""
    import os
    import shutil
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("c_host") / "host"
    subprocess.run([cc, "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(ch.HERE / "c_host" / "host.c"),
                    "-ldl"], check=True, capture_output=True, text=True)
    return exe


@pytest.fixture(scope="module")
def unzipped(fmus_built, tmp_path_factory):
    out = tmp_path_factory.mktemp("unzipped")
    for k, p in fmus_built.items():
        with zipfile.ZipFile(p) as z:
            z.extractall(out / k)
    return {k: out / k for k in fmus_built}


def _shim(folder, module):
    """A folder that hides ``module`` when first on sys.path; checked on a plain Python."""
    pkg = Path(folder) / module
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text(f"raise ModuleNotFoundError(\"No module named '{module}' (hidden by a test "
                                     f"shim)\", name={module!r})\n")
    probe = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True,
                           env=_env(PYTHONPATH=str(folder)))
    assert probe.returncode != 0 and "hidden by a test shim" in probe.stderr, "the shim hides nothing"
    return Path(folder)


def _config(path, fmus_built, unzipped, joint_alone=False, extra=(), guid=None, stop=0.002):
    """A host config: both FMUs, coupled (or the joint alone, as FMU 0), ``extra`` lines appended;
    ``guid`` replaces the joint's GUID."""
    ch.write_config(path, fmus_built, unzipped, stop=stop)
    lines = Path(path).read_text().splitlines()
    if guid is not None:
        lines = [re.sub(r"^(fmu 1 \S+ \S+) \S+", rf"\1 {guid}", x) for x in lines]
    if joint_alone:   # its fmu line as FMU 0, and the time line
        lines = [x.replace("fmu 1 ", "fmu 0 ") for x in lines if x.startswith(("fmu 1 ", "time "))]
    Path(path).write_text("\n".join(lines + list(extra)) + "\n")
    return path


def _env(**extra):
    """tests/test_c_host.py's clean environment (one BLAS thread), ``extra`` set over it."""
    env = ch._env()
    env.update(extra)
    return env


def _run(host, cfg, tmp_path, **env):
    return subprocess.run([str(host), str(cfg), str(tmp_path / "out.txt")], capture_output=True, text=True,
                          env=_env(**env), timeout=900)


# ----------------------------------------------------------------------- refusals, with the reason
SAID = r"MbejJoint needs the Python module 'scipy', which does not import in the Python this FMU runs in"


@pytest.mark.slow
def test_a_c_host_whose_python_lacks_scipy_gets_null_naming_scipy_the_python_and_the_remedy(host, fmus_built,
                                                                                           unzipped, tmp_path):
    """The joint as the C host's first instance (pythonfmu starts the interpreter, then the loader
    checks): NULL; stderr and the logger name scipy, that Python and the remedy; no log message
    has a NULL category (pythonfmu's own, of status fmi2Fatal, comes as logStatusFatal); the calls
    a host makes anyway with the NULL return fmi2Error."""
    shim = _shim(tmp_path / "shim", "scipy")
    cfg = _config(tmp_path / "c.cfg", fmus_built, unzipped, joint_alone=True, extra=["null_calls"])
    run = _run(host, cfg, tmp_path, PYTHONPATH=str(shim))
    assert run.returncode == 2 and "fmi2Instantiate returned NULL (FMU 0)" in run.stderr, run.stderr[-3000:]
    assert re.search(rf"^mbej: {SAID}: ModuleNotFoundError: No module named 'scipy' \(hidden by a test shim\) "
                     rf"\(Python 3\.\d+\.\d+; sys\.executable \S+; sys\.prefix \S+; libpython \S+", run.stderr, re.M)
    logged = re.search(rf"^\[log 3\] mbej \(logStatusError\): {SAID}.*", run.stderr, re.M)
    assert logged, run.stderr[-3000:]
    assert "MBEJ_LIBPYTHON" in logged[0] and "PYTHONPATH" in logged[0] and "pip install numpy scipy" in logged[0]
    categories = re.findall(r"^\[log \d\] \S+ \(([^)]*)\)", run.stderr, re.M)
    assert categories and "NULL" not in categories, categories
    assert re.search(r"^\[log 4\] mbej \(logStatusFatal\): Fatal py exception", run.stderr, re.M)
    null = dict(re.findall(r"^null_(\w+) (\S+)$", run.stdout, re.M))
    assert null.pop("fmi2FreeInstance") == "done"
    assert len(null) == 7 and set(null.values()) == {str(ERROR)}, null
    assert "fmi2SetupExperiment: called with a NULL instance" in run.stderr


_PYTHON_HOST = r"""
import ctypes, sys, tempfile
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks
log = []
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: log.append((status, cat, msg)))
cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
path = sys.argv[1]
md = read_model_description(path)
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, tempfile.mkdtemp()),
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="mbej")
try:
    f.instantiate(callbacks=cb, loggingOn=True)
    print("instantiated")
except Exception as exc:
    print("refused", type(exc).__name__)
print("slave imported", any(m.startswith("mbej_cosim_joint_slave_") for m in sys.modules))
for status, cat, msg in log:
    print("log", status, cat.decode() if cat else "NULL", msg.decode())
f.dll.fmi2SetupExperiment.restype = ctypes.c_int
print("setup_null", f.dll.fmi2SetupExperiment(None, 0, ctypes.c_double(0.0), ctypes.c_double(0.0), 0,
                                              ctypes.c_double(0.0)))
"""


@pytest.mark.slow
def test_a_python_host_without_scipy_is_refused_before_pythonfmu_runs(fmus_built, tmp_path):
    """In a Python host the interpreter runs already: the loader checks before pythonfmu imports
    the FMU's code (no slave module gets imported), says the module is missing in the host's own
    interpreter and how to give it one (PYTHONPATH; MBEJ_LIBPYTHON does not apply)."""
    shim = _shim(tmp_path / "shim", "scipy")
    run = subprocess.run([sys.executable, "-c", _PYTHON_HOST, str(fmus_built["mbej"])], capture_output=True,
                         text=True, env=_env(PYTHONPATH=str(shim)), timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "refused" in run.stdout and "slave imported False" in run.stdout, run.stdout
    logged = re.search(rf"^log 3 logStatusError {SAID}, the host's own interpreter: ModuleNotFoundError.*",
                       run.stdout, re.M)
    assert logged and "PYTHONPATH" in logged[0] and "applies only to a host without Python" in logged[0], run.stdout
    assert not re.search(r"^log \d NULL ", run.stdout, re.M)
    assert re.search(rf"^mbej: {SAID}", run.stderr, re.M)
    assert "setup_null 3" in run.stdout


@pytest.mark.slow
def test_a_wrong_guid_gives_null_with_the_reason(host, fmus_built, unzipped, tmp_path):
    from fmpy import read_model_description
    guid = read_model_description(str(fmus_built["mbej"])).guid
    cfg = _config(tmp_path / "c.cfg", fmus_built, unzipped, guid="{00000000-0000-0000-0000-000000000000}")
    run = _run(host, cfg, tmp_path)
    assert run.returncode == 2 and "fmi2Instantiate returned NULL (FMU 1)" in run.stderr, run.stderr[-3000:]
    assert re.search(rf"^\[log 3\] mbej \(logStatusError\): fmuGUID '\{{00000000-0000-0000-0000-000000000000\}}' "
                     rf"is not the GUID of this FMU \(MbejJoint {re.escape(guid)}, recorded in \S+fmu_loader.txt",
                     run.stderr, re.M), run.stderr[-3000:]
    # ... and the right one is taken (the criterion can pass): the vehicle, FMU 0, instantiated
    assert "time_instantiate_0" in run.stdout


def _fmi2_functions(path):
    out = subprocess.run(["nm", "-D", "--defined-only", str(path)], capture_output=True, text=True, check=True).stdout
    return sorted({line.split()[-1] for line in out.splitlines() if line.split() and line.split()[-1].startswith("fmi2")})


def test_every_fmi2_function_refuses_a_null_or_foreign_instance(unzipped, capfd):
    """Called with NULL, or with a pointer that is no instance of this FMU, every fmi2 function
    that takes an instance returns fmi2Error and says why on stderr (the loader alone: no Python
    is loaded for this); fmi2FreeInstance(NULL) does nothing.  The other arguments are left
    unset: the loader refuses before it reads them."""
    lib_path = unzipped["mbej"] / "binaries" / "linux64" / "MbejJoint.so"
    names = [n for n in _fmi2_functions(lib_path)
             if n not in ("fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2Instantiate", "fmi2FreeInstance")]
    assert len(names) >= 28, names
    lib = ctypes.CDLL(str(lib_path))
    foreign = ctypes.create_string_buffer(64)   # zeros: not an instance's magic number
    for name in names:
        fn = getattr(lib, name)
        fn.restype = ctypes.c_int
        assert fn(None) == ERROR, name
        assert fn(ctypes.cast(foreign, ctypes.c_void_p)) == ERROR, name
    lib.fmi2FreeInstance(None)
    err = capfd.readouterr().err
    for name in names:
        assert f"{name}: called with a NULL instance" in err and f"{name}: 0x" in err, name


# ----------------------------------------------------------------------- the cost of a call
@pytest.mark.slow
def test_a_thousand_calls_from_a_c_host_thread_work_as_from_python(host, fmus_built, unzipped, tmp_path):
    """7 x 1000 fmi2GetReal of 20 joint outputs in the C host and in fmpy (raw calls on prebuilt ctypes
    arrays), after the same initialisation: every call returns fmi2OK in both (the host stops at the
    first that does not) and each reports its 7 repeats.  What they cost is measured by
    ``benchmarks/bench_hosts.py`` (issue 20's bound: the C host at most 3 us above fmpy; the loader
    used to make and drop a Python thread state per call, 13.8 us against 5.6 us), not compared here:
    a duration compared in a test failed on a loaded machine (issue 29)."""
    from fmpy import read_model_description
    vr = {v.name: v.valueReference for v in read_model_description(str(fmus_built["mbej"])).modelVariables}
    vrs = [vr[f"y_beam_{w}_{i}"] for w in ch.WHEELS for i in range(1, 6)]
    cfg = _config(tmp_path / "c.cfg", fmus_built, unzipped, extra=[f"bench 1 1000 7 20 {' '.join(map(str, vrs))}"])
    c = _run(host, cfg, tmp_path)
    assert c.returncode == 0, c.stderr[-3000:]
    py = subprocess.run([sys.executable, ch.__file__, str(cfg), str(tmp_path / "py.txt")], capture_output=True,
                        text=True, env=_env(PYTHONPATH=str(ch.ROOT)), timeout=900)
    assert py.returncode == 0, py.stderr[-3000:]
    medians = {}
    for name, out in (("C host", c.stdout), ("fmpy", py.stdout)):
        values = [float(x) for x in re.findall(r"^bench_getreal_\d+ (\S+)$", out, re.M)]
        assert len(values) == 7 and all(v > 0 for v in values), out
        medians[name] = f"{1e6 * statistics.median(values):.2f} us"
    print(f"\nfmi2GetReal of 20 values per call (medians of 7 x 1000; benchmarks/bench_hosts.py compares them): "
          f"{medians}")


# ----------------------------------------------------------------------- what the FMUs need
def _top_level_imports(source):
    """Top-level module names a source imports, except where the import is optional (inside a
    ``try`` whose handler catches ImportError, as threadpoolctl's Pyodide branch)."""
    import ast
    tree = ast.parse(source)
    optional = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(
                h.type is not None and any(isinstance(n, ast.Name) and n.id in ("ImportError", "ModuleNotFoundError")
                                           for n in ast.walk(h.type)) for h in node.handlers):
            optional |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    for node in ast.walk(tree):
        if id(node) in optional:
            continue
        if isinstance(node, ast.Import):
            yield from (a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split(".")[0]


def test_the_record_holds_the_guid_and_every_module_the_fmu_takes_from_the_host(fmus_built):
    """resources/fmu_loader.txt: the model description's GUID, and as modules exactly what the
    shipped sources import that is neither shipped nor in the standard library (read from the
    archive: the declaration in fmu_build cannot drift from the code): numpy and scipy."""
    from fmpy import read_model_description
    from fmu_build import SPECS
    for spec in SPECS:
        path = fmus_built[spec.name]
        md = read_model_description(str(path))
        with zipfile.ZipFile(path) as z:
            record = z.read("resources/fmu_loader.txt").decode()
            sources = {n: z.read(n).decode() for n in z.namelist() if n.startswith("resources/") and n.endswith(".py")}
        fields = [line.split(" ", 1) for line in record.splitlines() if line and not line.startswith("#")]
        assert ["model", md.modelName] in fields and ["guid", md.guid] in fields
        modules = [v for k, v in fields if k == "module"]
        shipped = {Path(n).parts[1].removesuffix(".py") for n in sources}
        taken = set()
        for n, text in sources.items():
            if "/pythonfmu_" in n:   # pythonfmu's build tools (builder, csvbuilder) never run in an FMU
                continue
            taken |= {m for m in _top_level_imports(text) if m not in shipped and m not in sys.stdlib_module_names}
        assert sorted(modules) == sorted(taken) == ["numpy", "scipy"], (spec.name, modules, taken)
        assert any(re.fullmatch(r"threadpoolctl_[0-9a-f]{8}", s) for s in shipped), shipped
        assert "resources/threadpoolctl-LICENSE.txt" in zipfile.ZipFile(path).namelist()


@pytest.mark.slow
def test_without_threadpoolctl_in_the_host_the_fmus_still_limit_their_blas(host, fmus_built, unzipped, tmp_path):
    """threadpoolctl hidden from the host's Python (a path shim), in a Python host (fmpy, BLAS at
    2 threads) and in the C host: no FMU warns that it cannot limit BLAS (the warning
    cosim_common/fmi_slave.py logs when threadpoolctl does not import); in fmpy the guard found
    numpy's and scipy's OpenBLAS through the copy the FMU ships, and the host has its 2 threads
    back outside the FMUs' calls (inside them: tests/test_fmu_host.py's BLAS test)."""
    shim = _shim(tmp_path / "shim", "threadpoolctl")
    script = r"""
import sys, tempfile
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
log = []
for k, path in enumerate(sys.argv[1:]):
    md = read_model_description(path)
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, tempfile.mkdtemp()),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"i{k}")
    f.instantiate(loggingOn=True, callbacks=None)
    f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode(); f.doStep(0.0, 2e-4)
g = sys.modules["_mbej_cosim_blas_guard_1"]
print("threadpoolctl copies", sorted(m for m in sys.modules if m.startswith("threadpoolctl_")))
print("libraries limited", len(g.libs), "unavailable", g.unavailable)
print("host threads", sorted({get() for get, _ in g.libs}))
"""
    run = subprocess.run([sys.executable, "-c", script, str(fmus_built["vehicle"]), str(fmus_built["mbej"])],
                         capture_output=True, text=True, timeout=900,
                         env=_env(PYTHONPATH=f"{shim}:{ch.ROOT}", OPENBLAS_NUM_THREADS="2"))
    assert run.returncode == 0, run.stderr[-3000:]
    assert "threadpoolctl is not importable" not in run.stdout + run.stderr
    assert re.search(r"threadpoolctl copies \['threadpoolctl_[0-9a-f]{8}'", run.stdout), run.stdout
    assert "libraries limited 2 unavailable None" in run.stdout, run.stdout   # numpy's and scipy's OpenBLAS
    assert "host threads [2]" in run.stdout   # the host's count outside the calls: restored
    cfg = _config(tmp_path / "c.cfg", fmus_built, unzipped, stop=0.01)
    c = _run(host, cfg, tmp_path, PYTHONPATH=str(shim))
    assert c.returncode == 0, c.stderr[-3000:]
    assert "threadpoolctl is not importable" not in c.stderr
