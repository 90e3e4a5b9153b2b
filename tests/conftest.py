"""Shared test set-up."""
import atexit
import gc
import os
import shutil
import signal
import tempfile

import fmpy.fmi2
import numpy  # noqa: F401  (threadpool_limits limits only the BLAS libraries already loaded:
import pytest
import scipy.linalg  # noqa: F401  numpy's and scipy's, loaded here first)
from threadpoolctl import threadpool_limits

# A shell starts a background job with SIGINT ignored (`pytest &`, a CI script's `&`), and the master
# respects an ignored SIGINT (master.process.interrupt: a background job is not for Ctrl-C).  The tests
# of Ctrl-C need it as a terminal's foreground job has it, in this process and in the commands they
# start (a handler, unlike SIG_IGN, is not inherited across exec).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# the tests host FMUs in this process and run small matrix products: BLAS threads only fight over
# the cores (measured 10-40x slower while another process loads the machine).  The FMUs run their
# BLAS on one thread whatever the host set, so references computed here must too to match them.
threadpool_limits(limits=1)

# the joint's modal bases are kept on disk by default (mbej_fmu/basis_cache.py, the user's cache
# folder): the tests, and the FMUs and processes they start, keep theirs in a folder of this session
# instead, so that they neither fill the user's cache nor read what another checkout left there
if "MBEJ_BASIS_CACHE" not in os.environ:
    os.environ["MBEJ_BASIS_CACHE"] = tempfile.mkdtemp(prefix="mbej_basis_")
    atexit.register(shutil.rmtree, os.environ["MBEJ_BASIS_CACHE"], True)


def _session_kernel(kernel, kernel_build):
    """A compiled kernel (the vehicle's, the joint's, the monolithic time loop) for this session, as an
    installed package has it: a source tree (a fresh clone, whose own packages the tests import) has
    none until it is built, so build it into a temporary folder when there is a compiler.  Returns a
    line for the report header."""
    if kernel.status()["available"] or kernel.requested() == "python":
        return kernel.describe(kernel.select())
    if kernel_build.find_compiler() is None:
        return kernel.describe("python")
    tmp = tempfile.mkdtemp(prefix="mbej_kernel_")
    atexit.register(shutil.rmtree, tmp, True)
    kernel.load(kernel_build.compile_kernel(f"{tmp}/{kernel_build.LIBRARY}"))
    return kernel.describe(kernel.select()) + " (built for this session)"


def _session_kernels():
    from master.engines import pair_build, pair_loop
    from mbej_fmu import kernel as joint_kernel
    from mbej_fmu import kernel_build as joint_kernel_build
    from vehicle_fmu import kernel, kernel_build
    return [_session_kernel(kernel, kernel_build), _session_kernel(joint_kernel, joint_kernel_build),
            _session_kernel(pair_loop, pair_build)]  # the monolithic engine's C time loop (it calls the two)


KERNEL = _session_kernels()


def pytest_report_header(config):
    return KERNEL


_FMU_CALLED = [False]
_instantiate = fmpy.fmi2.FMU2Slave.instantiate


def _instantiate_noted(self, *args, **kwargs):
    _FMU_CALLED[0] = True
    return _instantiate(self, *args, **kwargs)


fmpy.fmi2.FMU2Slave.instantiate = _instantiate_noted  # every fmpy host here: ours, the tests', fmpy's


def _fmu_libraries():
    """How many FMU binaries this process maps (libcosim and C code load FMUs without fmpy)."""
    with open("/proc/self/maps") as fh:
        return sum("/binaries/linux64/" in line for line in fh)


@pytest.fixture(autouse=True)
def _collect_garbage_after_fmu_tests():
    """After a test that ran an FMU in this process, collect, so that memory corrupted by an FMU
    call (pythonfmu turns a Python exception into fmi2Fatal and leaves the interpreter damaged)
    crashes in the test that did it, not somewhere later.  Other tests skip it: a full
    collection costs ~30 ms here, a thousand times per run."""
    _FMU_CALLED[0] = False
    before = _fmu_libraries()
    yield
    if _FMU_CALLED[0] or _fmu_libraries() != before:
        gc.collect()


@pytest.fixture(scope="session")
def fmus_built(tmp_path_factory):
    """Both FMUs, built once per test run: {"vehicle": Path, "mbej": Path}."""
    from fmu_build import build_fmus
    return build_fmus(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="session")
def native_fmus(request, tmp_path_factory):
    """The native vehicle FMUs (fmu_build.native_models), built once and kept between sessions in pytest's
    cache folder (rebuilt only when their inputs change: the build's own stamp; a temporary folder
    with ``-p no:cacheprovider``): {"fmi2": Path, "fmi3": Path, "stamp": dict of the FMI 3.0 one
    (platforms built, left out)}.  Skips without a C compiler."""
    import json

    from fmu_build.native_models import build_native_fmus
    from vehicle_fmu import kernel_build
    if kernel_build.find_compiler() is None:
        pytest.skip("no C compiler: no native FMU")
    cache = getattr(request.config, "cache", None)
    out = cache.mkdir("mbej_native_fmus") if cache is not None else tmp_path_factory.mktemp("native_fmus")
    fmus = build_native_fmus(out)
    return {"fmi2": fmus["vehicle-native"], "fmi3": fmus["vehicle-native-fmi3"],
            "stamp": json.loads(fmus["vehicle-native-fmi3"].with_name("vehicle-native-fmi3.fmu.sha256").read_text())}


@pytest.fixture(scope="session")
def native_joint(request, tmp_path_factory):
    """The native joint FMUs of the default design (fmu_build.native_models, model JOINT), every platform zig
    builds, kept between sessions in pytest's cache folder like the native vehicle's: {"fmi2": Path,
    "fmi3": Path, "stamp": dict of the FMI 3.0 one}.  Skips without a C compiler."""
    import json

    from fmu_build.native_models import JOINT, build_native_fmus
    from vehicle_fmu import kernel_build
    if kernel_build.find_compiler() is None:
        pytest.skip("no C compiler: no native FMU")
    cache = getattr(request.config, "cache", None)
    out = cache.mkdir("mbej_native_fmus") if cache is not None else tmp_path_factory.mktemp("native_fmus")
    fmus = build_native_fmus(out, model=JOINT)
    return {"fmi2": fmus["mbej-native"], "fmi3": fmus["mbej-native-fmi3"],
            "stamp": json.loads(fmus["mbej-native-fmi3"].with_name("mbej-native-fmi3.fmu.sha256").read_text())}
