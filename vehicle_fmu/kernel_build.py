"""How the compiled kernel (``_kernel.c``) is built: one place for the compiler flags.

Used by ``setup.py`` (``pip install .`` builds it as an optional extension, a plain C library
that ``vehicle_fmu.kernel`` loads with ctypes), by ``mbej_build`` (compiled into the vehicle
FMU's resources), by the tests (a source tree has none) and by hand in a source tree::

    python -m vehicle_fmu.kernel_build          # writes vehicle_fmu/_kernel.so beside the source

No import of numpy or of the rest of the package: ``setup.py`` runs this in a bare build
environment.

The flags matter for the results: ``-ffp-contract=off`` keeps every multiply and add a
separately rounded IEEE operation (no fused multiply-add, which would change the last bits
where the hardware has it), and nothing like ``-ffast-math`` may be added (reassociation).
``-fno-math-errno`` only drops the ``errno`` bookkeeping of ``sqrt`` and friends.

Every build path runs :func:`compile_kernel` (setup.py's build step calls it instead of
setuptools' compiler, whose flags come from the Python build: ``-O3 -g -fwrapv ...``), so there
is one set of flags; they are compiled into the library (``mbej_build_flags()``) and
``vehicle_fmu.kernel`` refuses a library built with other flags (issue 17).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

SOURCE = Path(__file__).resolve().with_name("_kernel.c")
LIBRARY = "_kernel.so"  # name of the library in a source tree and in an FMU's resources
CFLAGS = ["-O2", "-fPIC", "-ffp-contract=off", "-fno-fast-math", "-fno-math-errno", "-fvisibility=hidden",
          "-Wall"]
LDFLAGS = ["-shared", "-lm"]


def source_hash():
    """First 16 hex digits of the SHA-256 of ``_kernel.c``, compiled into the library (the loader
    refuses a library whose hash is not that of the source beside it)."""
    return hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:16]


def flags_text():
    """The flags as the library records them (``MBEJ_KERNEL_FLAGS``): compiler flags, then linker flags."""
    return " ".join(CFLAGS + LDFLAGS)


def find_compiler():
    """The C compiler: ``$CC`` (its first word; None if not found), else ``cc`` or ``gcc``."""
    if "CC" in os.environ:
        cc = os.environ["CC"].split()
        return shutil.which(cc[0]) if cc else None
    return shutil.which("cc") or shutil.which("gcc")


def compile_kernel(dest, cc=None):
    """Compile ``_kernel.c`` into the shared library ``dest``; returns ``dest`` as a Path.

    ``cc``: the compiler (default :func:`find_compiler`); raises ``RuntimeError`` if there is
    none or it fails."""
    cc = cc or find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC, or install cc/gcc)")
    dest = Path(dest)
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    extra = os.environ.get("CC", "").split()[1:] if "CC" in os.environ else []
    cmd = [cc, *extra, *CFLAGS, f'-DMBEJ_KERNEL_HASH="{source_hash()}"', f'-DMBEJ_KERNEL_FLAGS="{flags_text()}"',
           "-o", str(tmp), str(SOURCE), *LDFLAGS]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0 or not tmp.exists():
        tmp.unlink(missing_ok=True)
        raise RuntimeError(f"compiling the vehicle kernel failed ({run.returncode}): {' '.join(cmd)}\n"
                           f"{run.stdout}\n{run.stderr}")
    os.replace(tmp, dest)  # atomic: a process loading the old library keeps its copy
    return dest


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else SOURCE.with_name(LIBRARY)
    print(compile_kernel(out))
