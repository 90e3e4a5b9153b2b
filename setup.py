"""Build step beyond pyproject.toml: the compiled vehicle kernel (the C model, vehicle_fmu/c/).

It is a plain C library (no Python API) that vehicle_fmu/kernel.py loads with ctypes; it is
declared as an *optional* extension so that ``pip install .`` compiles it where there is a
compiler, and a failed or impossible compile (no compiler, not Linux) leaves the pure-Python
implementation, which is selected automatically.

The library is compiled by vehicle_fmu/kernel_build.py's ``compile_kernel``, not by setuptools'
compiler: setuptools adds the flags the Python itself was built with (``-O3 -g -fwrapv ...``),
and one set of flags for every build path (this one, the FMU build, the tests' session build) is
what keeps the results independent of how the kernel was installed (issue 17).
"""
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.errors import CompileError

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # this source tree's vehicle_fmu (kernel_build and what it generates from: no numpy)
from vehicle_fmu import kernel_build as kb  # noqa: E402


class BuildKernel(build_ext):
    """Each extension is the kernel: compiled by ``kernel_build.compile_kernel`` to the path
    setuptools expects (an optional extension that fails is skipped with a warning)."""

    def build_extension(self, ext):
        dest = Path(self.get_ext_fullpath(ext.name))
        dest.parent.mkdir(parents=True, exist_ok=True)
        try:
            kb.compile_kernel(dest)
        except RuntimeError as exc:  # no compiler, or it failed: what setuptools skips for an optional extension
            raise CompileError(str(exc)) from None


ext_modules = []
if sys.platform.startswith("linux"):
    sources = [str(p.relative_to(HERE)) for p in (*kb.PHYSICS_SOURCES, kb.KERNEL_SOURCE)]
    ext_modules.append(Extension("vehicle_fmu._kernel", sources=sources, optional=True))

setup(ext_modules=ext_modules, cmdclass={"build_ext": BuildKernel})
