"""How the C time loops (``c/pair_loop.c``: the monolithic engine's, and the co-simulation's over two FMUs'
FMI calls, `master.engines.fmi_loop`) are built (`cosim_common.ckernel.KernelBuild`:
the flags of the two physics kernels, ``-ffp-contract=off`` among them, recorded in the library and
checked on loading).

Used by ``setup.py`` (``pip install .`` builds it as an optional extension), by the tests (a source
tree has none) and by hand::

    python -m master.engines.pair_build          # writes master/engines/_pair_loop.so beside the source

The library holds no physics: it calls the vehicle's and the joint's kernels through function pointers
(`master.engines.pair_loop`), or two FMUs' FMI functions (`master.engines.fmi_loop`).  No numpy: ``setup.py`` runs this in a bare build environment.
"""
from __future__ import annotations

import sys
from pathlib import Path

from cosim_common import ckernel

HERE = Path(__file__).resolve().parent
LIBRARY = "_pair_loop.so"  # name of the library in a source tree
find_compiler = ckernel.find_compiler  # (the tests' session build asks each build for it)
BUILD = ckernel.KernelBuild(HERE / "c" / "pair_loop.c", LIBRARY, "monolithic time loop", folder=HERE)
SOURCE = BUILD.source


def compile_kernel(dest, cc=None):
    """Compile ``c/pair_loop.c`` into the shared library ``dest`` (``cc``: the compiler); returns ``dest``."""
    return BUILD.compile(dest, cc)


if __name__ == "__main__":
    print(compile_kernel(Path(sys.argv[1]) if len(sys.argv) > 1 else BUILD.folder / LIBRARY))
