"""`ModalStepper` on the compiled kernel (``_kernel.c``, loaded by `mbej_fmu.kernel`).

``CompiledModalStepper`` is what ``ModalStepper(...)`` returns when the kernel is selected
(`kernel.select`).  It is a `ModalStepper`: the same constructor, basis, matrices, public API and
state; the step (``z <- adv z + G f``, the force columns that are exactly 0 skipped, the flush of
tiny coordinates), the n-step and any-length transitions of ``step_n``/``step_h``, and the output
rows run in C, in a fixed summation order (``_kernel.c``: within round-off of numpy's BLAS).

Outputs are computed on request, in two groups: ``y``, ``ydot`` and ``y_monitor`` together (45
rows, one call: every reader of one reads the others, the master at every step and the FMU at
every communication point, and a call costs more than the 25 rows it could spare), and each weld
block alone, the moments and the bearing forces (``weld_stresses`` reads the latter only if
``A_weld > 0``).  What a read returns is not overwritten by later steps, as in numpy.

The kernel reads and writes the stepper's own arrays through the addresses in a plan (an int64
array, ``_kernel.c`` P_*): the state ``_z`` and ``_f_last`` are updated in place, never replaced
(`ModalStepper.set_state` copies into them), and the C layouts of the matrices (transposed force
gains, real output rows) are made by ``set_wheel_paths``.
"""
from __future__ import annotations

import numpy as np

from . import kernel
from .params import N_CB
from .stepper import ModalStepper

_NF = ModalStepper.N_WHEELS * N_CB  # force entries [-]


def _real_rows(C, diag):
    """Rows R with ``R @ z.view(float) == Re(C @ z)``: (Re C, -Im C) interleaved (diag), else C."""
    if not diag:
        return np.ascontiguousarray(C, dtype=float)
    R = np.empty((C.shape[0], 2 * C.shape[1]))
    R[:, 0::2] = C.real
    R[:, 1::2] = -C.imag
    return R


def _as_doubles(a):
    """A C-contiguous float64 view of a real or complex array (complex: re, im pairs)."""
    a = np.ascontiguousarray(a)
    return a.view(np.float64) if np.iscomplexobj(a) else a.astype(np.float64, copy=False)


class CompiledModalStepper(ModalStepper):
    """A `ModalStepper` whose steps and outputs run in the compiled kernel."""

    impl = "c"

    def _kernel_setup(self):
        """(Re)make the plan: the C layouts of the current matrices and the addresses of every array."""
        lib, L = kernel.library(), kernel.layout()
        if lib is None:
            raise RuntimeError(f"compiled joint kernel unavailable: {kernel.status()['reason']}")
        diag = self.method == "diag"
        z = self._z.view(np.float64)
        n = z.size
        self._k = {
            "z": z, "tmp": np.zeros(n), "acc": np.zeros(n), "f": np.zeros(_NF), "flast": self._f_last,
            "adv": _as_doubles(self._adv if diag else self._Phi), "gt": _as_doubles(self._G.T),
            "rout": _real_rows(self._Cout, diag), "out": np.zeros(self._Cout.shape[0]),
            "rw": _real_rows(self._Cweld, diag), "dw": np.ascontiguousarray(self._Dweld, dtype=float),
            "wout": np.zeros(self._Cweld.shape[0]),
        }
        plan = np.zeros(L["size"], np.int64)
        plan[0] = L["version"]
        plan[L["DENSE"]], plan[L["N"]], plan[L["NF"]] = int(not diag), n, _NF
        plan[L["NOUT"]], plan[L["NW"]] = self._Cout.shape[0], self._Cweld.shape[0]
        for name, a in self._k.items():
            assert a.flags.c_contiguous and a.dtype == np.float64, name
            plan[L[name.upper()]] = a.ctypes.data
        self._plan = plan
        self._p = plan.ctypes.data
        self._fin = self._k["f"]
        self._fin45 = self._fin.reshape(self.N_WHEELS, N_CB)
        self._out_c, self._wout_c = self._k["out"], self._k["wout"]
        self._kstep, self._kadvance, self._krows = lib.mbej_joint_step, lib.mbej_joint_advance, lib.mbej_joint_rows

    # ------------------------------------------------------------------ matrices
    def set_wheel_paths(self, x_wheels):
        super().set_wheel_paths(x_wheels)
        self._kernel_setup()

    def _transition(self, h):
        """(advance, force gain) of ModalStepper in the kernel's layout, with their addresses."""
        adv, G = super()._transition(h)
        a, gt = _as_doubles(adv), _as_doubles(G.T)
        return a, gt, a.ctypes.data, gt.ctypes.data

    # ------------------------------------------------------------------ time stepping
    def _load_force(self, F):
        """Copy the DOWNWARD wheel forces F (4, N_CB) (or any 20 values) into the kernel's input."""
        if type(F) is np.ndarray and F.shape == self._fin45.shape:
            np.copyto(self._fin45, F)
            return
        f = np.asarray(F, float).reshape(-1)
        if f.size != _NF:   # numpy's product refuses it too; a copy would broadcast a single value
            raise ValueError(f"wheel forces: {_NF} values expected, got shape {np.shape(F)}")
        self._fin[:] = f

    def step(self, F):
        self._load_force(F)
        self._n += 1
        if self._kstep(self._p, 0.0 if self._n % self.FLUSH_EVERY else self.TINY):
            raise RuntimeError("joint kernel: plan of another layout")
        self._cache.clear()

    def _advance(self, F, adv, G, p_adv, p_gt):
        self._load_force(F)
        if self._kadvance(self._p, p_adv, p_gt, self.TINY):
            raise RuntimeError("joint kernel: plan of another layout")
        self._cache.clear()

    def _invalidate(self):
        if not hasattr(self, "_cache"):
            self._cache = {}
        self._cache.clear()

    # ------------------------------------------------------------------ outputs
    def _block(self, k):
        v = self._cache.get(k)
        if v is None:   # y, ydot and y_monitor from one call (see the module docstring)
            self._krows(self._p, 0, self._out_c.size, 0)
            out = self._out_c.copy()
            for b, (first, count, shape) in enumerate(self._BLOCKS):
                self._cache[b] = out[first:first + count].reshape(shape)
            v = self._cache[k]
        return v

    def _weld_block(self, k):
        v = self._cache.get(("weld", k))
        if v is None:
            nw = self._wout_c.size // 2
            self._krows(self._p, k * nw, nw, 1)
            v = self._cache[("weld", k)] = self._wout_c[k * nw:(k + 1) * nw].copy()
        return v

    # ------------------------------------------------------------------ copies
    _KERNEL_ATTRS = ("_k", "_plan", "_p", "_fin", "_fin45", "_out_c", "_wout_c", "_kstep", "_kadvance", "_krows",
                     "_cache_n", "_cache_h")

    def __getstate__(self):
        """Pickle and deepcopy: the Python attributes (the kernel's plan and layouts are remade)."""
        return {k: v for k, v in self.__dict__.items() if k not in self._KERNEL_ATTRS}

    def __setstate__(self, d):
        self.__dict__.update(d)
        self._cache_n, self._cache_h, self._cache = {}, {}, {}
        self._z = self._z.copy()   # its own state (a deepcopy may share nothing with the original)
        self._f_last = self._f_last.copy()
        self._kernel_setup()
