"""The joint's compiled kernel (``c/kernel.c``): loading, selection, the raw calls (issue 21).

``c/kernel.c`` repeats the step and the output rows of ``stepper.ModalStepper`` in C (numpy stays the
reference and the fallback); ``compiled.CompiledModalStepper`` runs a stepper on it.  Loading and
selection are `cosim_common.ckernel.Kernel`'s: the library ``_kernel*.so`` beside this file (built
by ``pip install .``, compiled into the joint FMU's resources by ``fmu_build``, or by
``python -m mbej_fmu.kernel_build``), used only if built from the source beside it with the
build's flags; ``$MBEJ_JOINT_KERNEL`` (or ``modal_stepper(..., impl=)``, or `set_default`) picks
``auto`` (compiled if it loads, else numpy), ``c`` or ``python``.
"""
from __future__ import annotations

import ctypes

from cosim_common.ckernel import Kernel

from .kernel_build import BUILD

ENV = "MBEJ_JOINT_KERNEL"  # auto | c | python
LAYOUT_VERSION = 2


def _bind(lib):
    p, d, n = ctypes.c_void_p, ctypes.c_double, ctypes.c_long
    for name, args in (("mbej_joint_advance", [p, p, p, d]), ("mbej_joint_step", [p, d]),
                       ("mbej_joint_rows", [p, n, n, n]), ("mbej_joint_cpu", [n])):
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, n


def _check(lib):
    # the output rows are fused multiply-adds: in software (a CPU without FMA) numpy is faster
    if not lib.mbej_joint_cpu(0):
        return "this CPU has no AVX2 and FMA: the kernel's fused products would run in software"
    return ""


KERNEL = Kernel(BUILD, "mbej_joint", ENV, LAYOUT_VERSION, _bind, _check)
load, library, layout, status = KERNEL.load, KERNEL.library, KERNEL.layout, KERNEL.status
set_default, requested, select = KERNEL.set_default, KERNEL.requested, KERNEL.select


def describe(impl):
    """One line for logs: which implementation runs the joint and where from."""
    return KERNEL.describe(impl, "joint stepper")
