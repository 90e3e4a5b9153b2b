"""How the joint's compiled kernel (``c/kernel.c``) is built (`cosim_common.ckernel.KernelBuild`: one
set of flags for every build path, recorded in the library and checked on loading).

Used by ``setup.py`` (``pip install .`` builds it as an optional extension), by ``fmu_build``
(compiled into the joint FMU's resources), by the tests (a source tree has none) and by hand::

    python -m mbej_fmu.kernel_build          # writes mbej_fmu/_kernel.so beside the source

No numpy: ``setup.py`` runs this in a bare build environment.
"""
from __future__ import annotations

import sys
from pathlib import Path

from cosim_common import ckernel

LIBRARY = "_kernel.so"  # name of the library in a source tree and in an FMU's resources
find_compiler = ckernel.find_compiler  # (the tests ask each kernel's build for it)
BUILD = ckernel.KernelBuild(Path(__file__).resolve().parent / "c" / "kernel.c", LIBRARY, "joint kernel",
                            folder=Path(__file__).resolve().parent)  # the library beside the package
SOURCE = BUILD.source


def compile_kernel(dest, cc=None):
    """Compile ``c/kernel.c`` into the shared library ``dest`` (``cc``: the compiler); returns ``dest``."""
    return BUILD.compile(dest, cc)


if __name__ == "__main__":
    print(compile_kernel(Path(sys.argv[1]) if len(sys.argv) > 1 else BUILD.folder / LIBRARY))
