"""Build step beyond pyproject.toml: the compiled kernels of the vehicle (its C model,
vehicle_fmu/c/) and of the joint (mbej_fmu/c/kernel.c), and the C time loops
(master/engines/c/pair_loop.c: the monolithic engine's, which calls the two kernels, and the co-simulation's,
which calls two FMUs' FMI functions).

Each is a plain C library (no Python API) that its package's kernel.py loads with ctypes; each is
declared as an *optional* extension so that ``pip install .`` compiles it where there is a
compiler, and a failed or impossible compile (no compiler, not Linux) leaves the pure-Python
implementation, which is selected automatically.

Each library is compiled by its package's kernel_build.py ``compile_kernel``, not by setuptools'
compiler: setuptools adds the flags the Python itself was built with (``-O3 -g -fwrapv ...``),
and one set of flags for every build path (this one, the FMU build, the tests' session build) is
what keeps the results independent of how the kernel was installed (issue 17).
"""
import importlib
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.errors import CompileError

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the kernel_build modules import this tree's cosim_common.ckernel, vehicle_fmu.layout (no numpy)


# this source tree's packages (their __init__ import nothing: no numpy in a bare build environment)
BUILDERS = {f"{package}._kernel": importlib.import_module(f"{package}.kernel_build") for package in ("vehicle_fmu", "mbej_fmu")}
BUILDERS["master.engines._pair_loop"] = importlib.import_module("master.engines.pair_build")


class BuildKernel(build_ext):
    """Each extension is a kernel: compiled by its ``kernel_build.compile_kernel`` to the path
    setuptools expects (an optional extension that fails is skipped with a warning)."""

    def build_extension(self, ext):
        dest = Path(self.get_ext_fullpath(ext.name))
        dest.parent.mkdir(parents=True, exist_ok=True)
        try:
            BUILDERS[ext.name].compile_kernel(dest)
        except RuntimeError as exc:  # no compiler, or it failed: what setuptools skips for an optional extension
            raise CompileError(str(exc)) from None


ext_modules = []
if sys.platform.startswith("linux"):
    # (the sources are setuptools' record only: each kernel_build compiles its own, with its flags)
    vb = BUILDERS["vehicle_fmu._kernel"]
    ext_modules += [
        Extension("vehicle_fmu._kernel", sources=[str(p.relative_to(HERE)) for p in (*vb.PHYSICS_SOURCES, vb.KERNEL_SOURCE)],
                  optional=True),
        Extension("mbej_fmu._kernel", sources=["mbej_fmu/c/kernel.c"], optional=True),
        Extension("master.engines._pair_loop", sources=["master/engines/c/pair_loop.c"], optional=True),
    ]

setup(ext_modules=ext_modules, cmdclass={"build_ext": BuildKernel})
