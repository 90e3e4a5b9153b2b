"""`ModalStepper` on the compiled kernel (``c/kernel.c``, loaded by `mbej_fmu.kernel`).

``CompiledModalStepper`` is what `mbej_fmu.model.modal_stepper` makes when the kernel is selected
(`kernel.select`).  It is a `ModalStepper`: the same constructor, basis, matrices, public API and
state; the step (``z <- adv z + G f``, the force columns that are exactly 0 skipped, the flush of
tiny coordinates), the n-step and any-length transitions of ``step_n``/``step_h``, and the output
rows run in C, in a fixed summation order (``c/kernel.c``: within round-off of numpy's BLAS).

Outputs are computed on request: ``y``, ``ydot`` and ``y_monitor`` together (45 rows in one call:
every reader of one reads the others, the master at every step and the FMU at every communication
point; measured, the three cost 4.8 us in one call and 5.6 us in one call each, while a reader of
``y`` alone pays 4.5 us instead of ~2.4), and each weld block alone, the moments and the bearing
forces (``weld_stresses`` reads the latter only if ``A_weld > 0``).  What a read returns is not
overwritten by later steps, as in numpy.

The kernel reads and writes the stepper's own arrays through the addresses in a plan (an int64
array, ``c/kernel.c`` P_*): the state ``_z`` and ``_f_last`` are updated in place, never replaced
(`ModalStepper.set_state` copies into them), and the C layouts of the matrices (transposed force
gains, real output rows) are made by ``set_wheel_paths``.
"""
from __future__ import annotations

import numpy as np

from . import kernel
from .params import N_CB
from .stepper import ModalStepper
from .welds import weld_stress

_NF = ModalStepper.N_WHEELS * N_CB  # force entries [-]


_ALIGN = 64   # bytes: the start of every array the kernel reads by rows (c/kernel.c, "Storage")
_LANES = 8    # doubles: the row stride is a multiple of this


def _aligned(shape):
    """A zeroed float64 array of ``shape`` whose data starts on `_ALIGN` bytes."""
    size = int(np.prod(shape))
    buf = np.zeros(size + _ALIGN // 8)
    start = (-buf.ctypes.data % _ALIGN) // 8
    return buf[start:start + size].reshape(shape)


def _stride(n):
    """The row stride [doubles] for rows of n doubles."""
    return -(-n // _LANES) * _LANES


def _rows_of(a, ld):
    """A 2-D real or complex array as kernel rows: float64 (complex: re, im pairs), each row `ld`
    doubles apart (zero padded), aligned."""
    a = np.asarray(a)
    d = np.ascontiguousarray(a).view(np.float64) if np.iscomplexobj(a) else np.asarray(a, np.float64)
    out = _aligned((d.shape[0], ld))
    out[:, :d.shape[1]] = d
    return out


def _real_rows(C, diag, ld):
    """Kernel rows R with ``R @ z.view(float) == Re(C @ z)``: (Re C, -Im C) interleaved (diag), else C."""
    if not diag:
        return _rows_of(C, ld)
    R = _aligned((C.shape[0], ld))
    R[:, 0:2 * C.shape[1]:2] = C.real
    R[:, 1:2 * C.shape[1]:2] = -C.imag
    return R


class CompiledModalStepper(ModalStepper):
    """A `ModalStepper` whose steps and outputs run in the compiled kernel."""

    impl = "c"

    def _kernel_setup(self):
        """(Re)make the plan: the C layouts of the current matrices and the addresses of every array."""
        lib, L = kernel.library(), kernel.layout()
        if lib is None:
            raise RuntimeError(f"compiled joint kernel unavailable: {kernel.status()['reason']}")
        diag = self.method == "diag"
        if self._z.ctypes.data % _ALIGN:   # once: the state on 64 bytes, never replaced after
            z = _aligned((2 * self._z.size,) if diag else self._z.shape)
            z[:] = self._z.view(np.float64)
            self._z = z.view(complex) if diag else z
        z = self._z.view(np.float64)
        n = z.size
        self._ld = ld = _stride(n)
        self._k = {
            "z": z, "tmp": np.zeros(n), "acc": np.zeros(n), "f": np.zeros(_NF), "flast": self._f_last,
            "adv": self._adv.view(np.float64) if diag else _rows_of(self._Phi, ld), "gt": _rows_of(self._G.T, ld),
            "rout": _real_rows(self._Cout, diag, ld), "out": np.zeros(self._Cout.shape[0]),
            "rw": _real_rows(self._Cweld, diag, ld), "dw": np.ascontiguousarray(self._Dweld, dtype=float),
            "wout": np.zeros(self._Cweld.shape[0]),
        }
        plan = np.zeros(L["size"], np.int64)
        plan[0] = L["version"]
        plan[L["DENSE"]], plan[L["N"]], plan[L["LD"]], plan[L["NF"]] = int(not diag), n, ld, _NF
        plan[L["NOUT"]], plan[L["NW"]] = self._Cout.shape[0], self._Cweld.shape[0]
        for name, a in self._k.items():
            if not (a.flags.c_contiguous and a.dtype == np.float64):
                raise RuntimeError(f"joint kernel: {name} is not a contiguous float64 array")
            plan[L[name.upper()]] = a.ctypes.data
        self._plan = plan
        self._p = plan.ctypes.data
        self._fin = self._k["f"]
        self._fin45 = self._fin.reshape(self.N_WHEELS, N_CB)
        self._out_c, self._wout_c = self._k["out"], self._k["wout"]
        self._n_out = self._out_c.size
        assert self._BLOCKS == ((0, _NF, self._fin45.shape), (_NF, _NF, self._fin45.shape), (2 * _NF, N_CB, (N_CB,)))
        self._kstep, self._kadvance, self._krows = lib.mbej_joint_step, lib.mbej_joint_advance, lib.mbej_joint_rows

    # ------------------------------------------------------------------ matrices
    def set_wheel_paths(self, x_wheels):
        super().set_wheel_paths(x_wheels)
        self._kernel_setup()

    def _transition(self, h):
        """(advance, force gain) of ModalStepper in the kernel's layout, with their addresses."""
        adv, G = super()._transition(h)
        a = np.ascontiguousarray(adv).view(np.float64) if self.method == "diag" else _rows_of(adv, self._ld)
        gt = _rows_of(G.T, self._ld)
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

    # ------------------------------------------------------------------ a caller's own loop
    def kernel_handles(self):
        """What a caller's C loop needs to step this stepper through the kernel itself (the monolithic
        engine's, ``master/engines/pair_loop.py``): ``plan`` (the plan's address, for
        ``mbej_joint_step`` and ``mbej_joint_rows``), ``f`` (the force input (4 N_CB,) [N, downward]
        a step takes), ``out`` (the output rows y, ydot, y_monitor (45,) that ``mbej_joint_rows(plan,
        0, n_out, 0)`` writes), ``n_out``, and the flush of `step` (``flush_every``, ``tiny``).  The
        arrays are the stepper's own, valid until `set_wheel_paths`; after stepping call
        `kernel_stepped`.  For the weld stresses: ``wout``, the weld rows ``mbej_joint_rows(plan, 0,
        n_weld, 1)`` writes, the first ``n_weld`` of them what `weld_stresses` reads (the moments, and
        the bearing forces if ``A_weld > 0``); `weld_stresses_of` turns them into stresses."""
        nw = self._wout_c.size // 2
        return {"plan": self._p, "f": self._fin, "out": self._out_c, "n_out": self._n_out,
                "flush_every": self.FLUSH_EVERY, "tiny": self.TINY, "wout": self._wout_c,
                "n_weld": 2 * nw if self.model.p.A_weld > 0 else nw}

    def weld_stresses_of(self, rows):
        """`weld_stresses` of k points from their weld rows (k, n_weld) as a caller's loop recorded
        them (`kernel_handles`): (k, n_xb, N_CB) [Pa], each point's what `weld_stresses` gave there."""
        rows = np.asarray(rows, float)
        nw, p = self._wout_c.size // 2, self.model.p
        M = rows[:, :nw].reshape(len(rows), -1, N_CB)
        return weld_stress(p, M, rows[:, nw:2 * nw].reshape(M.shape) if p.A_weld > 0 else None)

    def kernel_stepped(self, n_steps):
        """The kernel took steps of dt outside `step` (with `step`'s flush): the step count is now
        ``n_steps`` [-] and the outputs are read anew."""
        self._n = int(n_steps)
        self._cache.clear()

    # ------------------------------------------------------------------ outputs
    def _block(self, k):
        c = self._cache
        v = c.get(k)
        if v is None:   # y, ydot and y_monitor from one call (see the module docstring)
            self._krows(self._p, 0, self._n_out, 0)
            out = self._out_c.copy()
            c[0], c[1], c[2] = out[:_NF].reshape(self._fin45.shape), out[_NF:2 * _NF].reshape(self._fin45.shape), \
                out[2 * _NF:]
            v = c[k]
        return v

    def _weld_block(self, k):
        v = self._cache.get(("weld", k))
        if v is None:
            nw = self._wout_c.size // 2
            self._krows(self._p, k * nw, nw, 1)
            v = self._cache[("weld", k)] = self._wout_c[k * nw:(k + 1) * nw].copy()
        return v

    # ------------------------------------------------------------------ copies
    _KERNEL_ATTRS = ("_k", "_plan", "_p", "_ld", "_fin", "_fin45", "_out_c", "_wout_c", "_n_out", "_kstep", "_kadvance",
                     "_krows", "_cache_n", "_cache_h")

    def __getstate__(self):
        """Pickle and deepcopy: the Python attributes (the kernel's plan and layouts are remade)."""
        return {k: v for k, v in self.__dict__.items() if k not in self._KERNEL_ATTRS}

    def __setstate__(self, d):
        self.__dict__.update(d)
        self._cache_n, self._cache_h, self._cache = {}, {}, {}
        self._z = self._z.copy()   # its own state (a deepcopy may share nothing with the original)
        self._f_last = self._f_last.copy()
        self._kernel_setup()
