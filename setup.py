"""Build step beyond pyproject.toml: the compiled kernels of the vehicle (vehicle_fmu/_kernel.c)
and of the joint (mbej_fmu/_kernel.c).

Each is a plain C library (no Python API) that its package's kernel.py loads with ctypes; each is
declared as an *optional* extension so that ``pip install .`` compiles it where there is a
compiler, and a failed or impossible compile (no compiler, not Linux) leaves the pure-Python
implementation, which is selected automatically.

Each library is compiled by its package's kernel_build.py ``compile_kernel``, not by setuptools'
compiler: setuptools adds the flags the Python itself was built with (``-O3 -g -fwrapv ...``),
and one set of flags for every build path (this one, the FMU build, the tests' session build) is
what keeps the results independent of how the kernel was installed (issue 17).
"""
import importlib.util
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.errors import CompileError

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the joint's kernel_build imports mbej_common.ckernel (no numpy)


def _build_module(package):
    spec = importlib.util.spec_from_file_location(f"_{package}_kernel_build", HERE / package / "kernel_build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


BUILDERS = {f"{package}._kernel": _build_module(package) for package in ("vehicle_fmu", "mbej_fmu")}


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
    ext_modules += [Extension(name, sources=[name.replace(".", "/") + ".c"], optional=True) for name in BUILDERS]

setup(ext_modules=ext_modules, cmdclass={"build_ext": BuildKernel})
