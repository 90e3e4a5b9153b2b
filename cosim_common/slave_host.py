"""What a `fmi_slave.TableSlave` knows of the FMU it runs in (runtime: shipped in both FMUs): the
loader's status channel (`status_channel`) and the pythonfmu it must run on (`check_own_pythonfmu`)."""
from __future__ import annotations

import sys
from pathlib import Path

from pythonfmu import Fmi2Slave

try:  # written into an FMU's copy of this package by fmu_build; absent in the source tree
    from . import _fmu_build
except ImportError:
    _fmu_build = None

_CHANNELS = {}


def status_channel(model, resources=None):
    """The loader's ``fmu_fmi2_report_status(int)`` (a ctypes function), or None.

    The loader is ``binaries/linux64/<model>.so`` of the FMU the instance was unpacked from: its
    ``resources`` folder's sibling (pythonfmu passes the instance its resources location).  Opening
    the file again with ctypes returns the library the host loaded for this instance (the dynamic
    linker knows the path).  Per unpacked location, not per model: two unpacked copies of one build
    share this module (its names are the build's) but each host library has its own status.  None
    in the source tree, off Linux, and in an FMU built without the loader (pythonfmu's own library
    has no such function).
    """
    if _fmu_build is None or not sys.platform.startswith("linux") or not resources:
        return None
    lib = Path(resources).resolve().parent / "binaries" / "linux64" / f"{model}.so"
    key = str(lib)
    if key in _CHANNELS:
        return _CHANNELS[key]
    fn = None
    if lib.is_file():
        try:
            import ctypes
            fn = ctypes.CDLL(key).fmu_fmi2_report_status
            fn.argtypes = [ctypes.c_int]
            fn.restype = None
        except (OSError, AttributeError):
            fn = None
    _CHANNELS[key] = fn
    return fn


def check_own_pythonfmu(model="this FMU"):
    """In a built FMU, raise ``RuntimeError`` unless the code runs on the pythonfmu it ships.

    The build ships every package of an FMU, pythonfmu's Python side included, under names
    carrying the build's digest (``pythonfmu_3f2a9c1e``; ``_fmu_build`` records them), so
    that no other FMU or host module can stand in for them.  This checks that the module
    ``Fmi2Slave`` came from is that copy: the expected name, the pythonfmu version the FMU's
    binary was built with, loaded from a folder of that name (an FMU's ``resources/``).  It
    runs in ``__init__``, where an exception is safe for the host: pythonfmu then fails
    ``fmi2Instantiate`` (NULL, the message logged as fmi2Fatal when logging is on) and keeps
    no reference to the half-made instance.  From the source tree (no ``_fmu_build``) it does
    nothing.
    """
    if _fmu_build is None:
        return
    expected, want = _fmu_build.PYTHONFMU_MODULE, _fmu_build.PYTHONFMU_VERSION
    pkg = sys.modules.get(expected)
    version = getattr(pkg, "__version__", None)
    where = getattr(pkg, "__file__", None)
    origin = Fmi2Slave.__module__
    if (version == want and where and Path(where).parent.name == expected
            and origin.split(".")[0] == expected and getattr(pkg, "Fmi2Slave", None) is Fmi2Slave):
        return
    raise RuntimeError(
        f"{model} (build {_fmu_build.DIGEST}) refuses to run on a foreign pythonfmu: it ships pythonfmu "
        f"{want} as package {expected!r} (resources/{expected}/), but the process has under that name "
        f"pythonfmu version {version!r} loaded from {where!r}, and its Fmi2Slave comes from module "
        f"{origin!r}; another FMU or the host put a different module under this FMU's name")
