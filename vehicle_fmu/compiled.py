"""The compiled implementation of the vehicle: the C model (``vehicle_fmu/c/``) through ctypes.

`CompiledBackend` does for a `vehicle_fmu.model.Vehicle` what `vehicle_fmu.python_backend.PythonBackend`
does in Python, on the same array: the setup (``vehicle_setup``: the parameter checks, static loads,
matrices, tire calibration, segments), the contact (``vehicle_contact``) and the steps
(``vehicle_advance``, ``vehicle_advance_span``: Zhai with the step ratio and the compensated clock).
It is the code the native FMU runs.  The library is loaded by `vehicle_fmu.kernel`.
"""
from __future__ import annotations

import ctypes
import weakref

import numpy as np

from cosim_common.parameters import ParameterError

from . import kernel, layout
from .params import N_CB, PARAMETERS
from .tire import FlexibleRollerTire

_MSG = 1024  # message buffer [bytes]
EPARAM, ECALIB, EARG = 3, 4, 5  # vehicle.h


class CompiledBackend:
    """Contact and steps of a vehicle in the C model, on its `VehicleState` ``state``."""

    impl = "c"

    def __init__(self, state, vp, sp, rp):
        lib = kernel.library()
        if lib is None:
            raise RuntimeError(f"compiled vehicle kernel unavailable: {kernel.status()['reason']}")
        self.state, self.rp = state, rp
        self._lib = lib
        self._p = ctypes.c_void_p(state.array.ctypes.data)  # the array is never reallocated
        self._msg = ctypes.create_string_buffer(_MSG)
        bad = ctypes.c_long(-1)
        rc = lib.vk_setup(self._p, ctypes.byref(bad), self._msg, _MSG)
        if rc == EPARAM:
            # the C message is ParameterError's: rebuilt with the parameter's own value
            cls, f = PARAMETERS[bad.value]
            value = getattr({"VehicleParams": vp, "SurfaceParams": sp, "RunParams": rp}[cls.__name__], f.name)
            raise ParameterError(f.name, value, self._text().split(": it must be ", 1)[1])
        if rc == ECALIB:
            raise ValueError(self._text())
        if rc:
            raise RuntimeError(f"vehicle_setup returned {rc}: {self._text()}")
        # the tires with the constants the C calibration found (for readers such as the static reference)
        self.tires = [FlexibleRollerTire.from_constants(**state.tire_constants(w)) for w in range(4)]
        self.wheelbase = vp.l1 + vp.l2
        self._evaluate = lib.vk_evaluate
        self._i_stale = layout.OFFSET["STALE"]
        # scratch for one tire: beam y, v (5 each), result (F, f_b, a), beam row (5)
        self._scratch = np.zeros(3 * N_CB + 3)
        s0 = self._scratch.ctypes.data
        self._sp = [ctypes.c_void_p(s0 + 8 * k) for k in (0, N_CB, 2 * N_CB, 2 * N_CB + 3)]
        self._road_finalizer = None

    def _text(self):
        return self._msg.value.decode("utf-8", "replace")

    def _raise(self, rc):
        if rc in (1, 2):
            self._lib.vk_error_text(self._p, rc, self._msg, _MSG)
            raise FloatingPointError(self._text())
        raise RuntimeError(f"vehicle kernel returned {rc}: {self._text()}")

    def set_road(self, road):
        """The road profile (x0, dx, n, (left, right)) or None: the kernel's own copy, kept for this array
        (kernel.c's table) and freed with it."""
        lib = self._lib
        if road is None:
            lib.vk_set_road(self._p, 0.0, 0.0, 0, None, None, None, 0)
            return
        x0, dx, n, (left, right) = road
        lv, rv = np.ascontiguousarray(left, float), np.ascontiguousarray(right, float)
        rc = lib.vk_set_road(self._p, x0, dx, n, ctypes.c_void_p(lv.ctypes.data), ctypes.c_void_p(rv.ctypes.data),
                             self._msg, _MSG)
        if rc == EARG:
            raise ValueError(self._text())
        if rc:
            raise RuntimeError(f"vk_set_road returned {rc}: {self._text()}")
        if self._road_finalizer is None:
            # the table's entry must go before the array's memory does (another array could get its address)
            self._road_finalizer = weakref.finalize(self.state.array, lib.vk_road_free, self._p)

    def reset(self):
        rc = self._lib.vk_reset(self._p, None, 0)
        if rc:
            self._raise(rc)

    def evaluate(self):
        if self.state.array.item(self._i_stale) != 0.0:
            rc = self._evaluate(self._p, None, 0)
            if rc:
                self._raise(rc)

    def contact(self, t):
        rc = self._lib.vk_contact(self._p, t)
        if rc:
            self._raise(rc)

    def advance(self, n):
        rc = self._lib.vk_advance(self._p, int(n), None, 0)
        if rc:
            self._raise(rc)

    def advance_span(self, n, last):
        rc = self._lib.vk_advance_span(self._p, int(n), float(last), self._msg, _MSG)
        if rc == 5:
            raise ValueError(self._text())
        if rc:
            self._raise(rc)

    def tire(self, w, zk, y_w, ydot_w, by, bv, tau, f_b_guess, F_beam_row):
        s = self._scratch
        s[:N_CB] = by
        s[N_CB:2 * N_CB] = bv
        sp = self._sp
        rc = self._lib.vk_tire(self._p, w, zk, y_w, ydot_w, sp[0], sp[1], tau, f_b_guess, sp[2], sp[3])
        if rc == 2:
            raise FloatingPointError(f"belt displacement did not converge (bracket {s[2 * N_CB]!r}.."
                                     f"{s[2 * N_CB + 1]!r})")
        if rc:
            raise RuntimeError(f"vehicle kernel returned {rc}")
        F_beam_row[:] = s[2 * N_CB + 3:]
        return float(s[2 * N_CB]), float(s[2 * N_CB + 1]), float(s[2 * N_CB + 2])

    def surface(self, zk, by, bv, tau=0.0):
        """The C model's surface under a tire, in the form of `PythonBackend.surface`."""
        return self.surface_of(-1, zk, by, bv, tau)[:4]

    def surface_of(self, w, zk, by, bv, tau=0.0, y_w=None):
        """The C model's surface under tire w (-1: flat decks), in the form of `PythonBackend.surface_of`."""
        nmax, gmax = layout.NSEG_MAX, layout.NSEG_MAX - 1
        counts = np.zeros(3, np.int64)
        segs, tags = np.zeros((nmax, 4)), np.zeros(nmax, np.int64)
        gaps, gtags = np.zeros((gmax, 8)), np.zeros((gmax, 2), np.int64)
        ramps = np.zeros((layout.NRAMP_MAX, 4))
        byv, bvv = np.ascontiguousarray(by, float), np.ascontiguousarray(bv, float)
        ptr = lambda a: ctypes.c_void_p(a.ctypes.data)  # noqa: E731
        self._lib.vk_surface(self._p, int(w), float(zk), ptr(byv), ptr(bvv), float(tau),
                             float("nan") if y_w is None else float(y_w), ptr(counts), ptr(segs), ptr(tags), ptr(gaps),
                             ptr(gtags), ptr(ramps))
        ns, ng, nr = int(counts[0]), int(counts[1]), int(counts[2])
        seg_list = [(*map(float, segs[k]), int(tags[k])) for k in range(ns)]
        tag_list = [int(t) for t in tags[:ns]]
        ramp_list = [tuple(map(float, ramps[k])) for k in range(nr)]
        if self.state.array.item(layout.OFFSET["USE_GAPS"]) == 0.0:
            return seg_list, tag_list, None, None, ramp_list
        return (seg_list, tag_list, [tuple(map(float, gaps[k])) for k in range(ng)],
                [tuple(int(v) for v in gtags[k]) for k in range(ng)], ramp_list)
