"""The C-host loader of the pythonfmu FMUs (``fmi_loader/loader.c``): configuration, compiling and
the record it checks.

pythonfmu's Linux library does not link libpython, so a host without Python fails at
``dlopen``.  Where a C compiler is found (``$CC``, ``cc``, ``gcc``), the loader is compiled into
``binaries/linux64/<modelIdentifier>.so`` and pythonfmu's library is shipped beside it as
``libpythonfmu-export.so``; the loader loads libpython when the process has none
(``$MBEJ_LIBPYTHON``, else the build's shared libpython) and forwards every fmi2 function.
Without a compiler the FMU keeps pythonfmu's library (Python hosts only) and the build warns.

The loader checks at ``fmi2Instantiate`` what the build recorded in the archive
(:func:`write_record`, ``resources/fmu_loader.txt``): the GUID pythonfmu wrote into the model
description (a host passing another is refused) and the Python modules the FMU imports from the
host's interpreter (one that does not import is named, with the Python it was looked for in).
"""
from __future__ import annotations

import os
import platform
import subprocess
import sys
import sysconfig
import warnings
from pathlib import Path

from cosim_common.ckernel import compiler_command, tool_version

HERE = Path(__file__).resolve()
LOADER_SOURCE = HERE.parent / "fmi_loader" / "loader.c"
LOADER_PARTS = tuple(LOADER_SOURCE.with_name(f) for f in ("loader_python.c", "loader_load.c"))  # included by loader.c


REAL_LIBRARY = "libpythonfmu-export.so"  # pythonfmu's library beside the loader (loader.c)


LIBPYTHON_ENV = "MBEJ_LIBPYTHON"          # run-time override of the libpython path (loader.c)


RECORD = "resources/fmu_loader.txt"      # what the loader checks at fmi2Instantiate (loader.c, RECORD_FILE)


class NoCompilerWarning(UserWarning):
    """The FMUs were built without the C-host loader (no C compiler)."""


def libpython():
    """(path, soname) of this Python's shared libpython; ("", "") if it has none."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return "", ""
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    for name in (soname, sysconfig.get_config_var("LDLIBRARY") or ""):
        if name.endswith(".so") or ".so." in name:
            if (libdir / name).exists():
                return str(libdir / name), soname
    return "", soname


def loader_config():
    """What the C-host loader is built with (part of the source hash); None without a compiler
    or off Linux x86-64 (the only platform the loader is for)."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return None
    cc = compiler_command()
    if cc is None:
        return None
    path, soname = libpython()
    return {"cc": cc, "cc_version": tool_version((*cc, "--version")), "libpython": path, "soname": soname,
            "python": build_python()}


def build_python():
    """The build's Python executable as the loader names it to an embedded interpreter (which
    finds its ``sys.prefix``, a venv's site-packages included, from it): one spelling per
    installation, ``<prefix>/bin/python3.X`` where it exists, so that ``venv/bin/python`` and
    ``venv/bin/python3`` (a console script's) make the same FMUs instead of rebuilding each
    other's (issue 17)."""
    for name in (f"python{sys.version_info[0]}.{sys.version_info[1]}", f"python{sys.version_info[0]}"):
        candidate = Path(sys.prefix) / "bin" / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    return sys.executable


# ------------------------------------------------------------------------------------------
# The C-host loader
# ------------------------------------------------------------------------------------------
def _c_string(text):
    out = []
    for b in text.encode("utf-8"):
        c = chr(b)
        out.append(c if 32 <= b < 127 and c not in '"\\?' else f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def compile_loader(out_dir, config):
    """Compile ``loader.c`` into ``out_dir/loader.so`` as ``config`` (:func:`loader_config`)
    says; returns its path, or None (with a ``NoCompilerWarning``) if ``config`` is None (no
    compiler, or not Linux x86-64).  A compiler that fails raises ``cosim_common.ckernel.BuildError``."""
    if config is None:
        warnings.warn("no C compiler found (set CC, or install cc/gcc): the FMUs are built without "
                      "the loader for C hosts; they run in Python hosts (fmpy, libcosimpy) only, "
                      "a host without Python fails to load them ('undefined symbol: _Py_NoneStruct')",
                      NoCompilerWarning, stacklevel=3)
        return None
    out_dir = Path(out_dir)
    header = out_dir / "loader_config.h"
    header.write_text(
        f"#define LOADER_DEFAULT_LIBPYTHON {_c_string(config['libpython'])}\n"
        f"#define LOADER_DEFAULT_LIBPYTHON_SONAME {_c_string(config['soname'])}\n"
        f"#define LOADER_DEFAULT_PYTHON {_c_string(config['python'])}\n")
    so = out_dir / "loader.so"
    cmd = [*config["cc"], "-shared", "-fPIC", "-O2", "-Wall",
           "-fvisibility=hidden", "-include", str(header), "-o", str(so), str(LOADER_SOURCE),
           "-ldl", "-lpthread"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0 or not so.exists():
        from cosim_common.ckernel import _failed
        raise _failed("FMU loader for C hosts", cmd, run)
    if not config["libpython"]:
        warnings.warn(f"this Python has no shared libpython: in a host without Python the FMUs need "
                      f"{LIBPYTHON_ENV}=/path/to/libpython3.X.so", RuntimeWarning, stacklevel=3)
    return so


# ------------------------------------------------------------------------------------------
# The record the loader checks
# ------------------------------------------------------------------------------------------
def record_text(model, guid, modules):
    """Text of ``resources/fmu_loader.txt``: one ``key value`` per line (``loader.c``, ``read_record``)."""
    for what, value in (("model name", model), ("GUID", guid), *(("module", m) for m in modules)):
        if not value or any(c.isspace() for c in value) or len(value) > 255:
            raise ValueError(f"{what} {value!r} cannot be recorded for the loader: 1 to 255 characters, no spaces")
    head = "# written by fmu_build (fmu_build/loader_build.py): checked by binaries/linux64/<model>.so at fmi2Instantiate"
    return f"{head}\nmodel {model}\nguid {guid}\n" + "".join(f"module {m}\n" for m in modules)


def write_record(fmu, modules):
    """Add ``resources/fmu_loader.txt`` to the FMU archive ``fmu``: its model name and the GUID of its
    ``modelDescription.xml`` (as pythonfmu wrote it), and ``modules``, the Python modules the FMU imports
    from the host's interpreter.  Returns the text written."""
    import zipfile
    from xml.etree import ElementTree as ET

    with zipfile.ZipFile(fmu) as z:
        if RECORD in z.namelist():
            raise RuntimeError(f"{fmu} already holds {RECORD}")
        root = ET.fromstring(z.read("modelDescription.xml"))
    text = record_text(root.get("modelName", ""), root.get("guid", ""), modules)
    with zipfile.ZipFile(fmu, "a", zipfile.ZIP_DEFLATED) as z:
        z.writestr(RECORD, text)
    return text
