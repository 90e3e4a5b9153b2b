"""The vehicle's state: one array of doubles (`vehicle_fmu.layout`) and its named views.

Both implementations (`vehicle_fmu.python_backend`, `vehicle_fmu.compiled`) work on the same array,
so a state saved by one restores into the other and the native FMU's variables are its offsets.
Array views (``X``, ``V``, ``A``, ``A_prev``, ``fb``, ``fb_hist``, ``beam_y``, ...) are numpy views into it, updated
in place; the scalars (``n_steps``, ``first``, ``stale``, ``t_set``, ``t_part``, ``h_prev``, ``n_fb_hist``,
``fb_now``) are stored
as doubles and read and written through the properties below.
"""
from __future__ import annotations

import numpy as np

from . import layout as L
from .params import N_CB

_NSTEPS, _FIRST, _STALE, _TSET = L.OFFSET["NSTEPS"], L.OFFSET["FIRST"], L.OFFSET["STALE"], L.OFFSET["TSET"]
_TPART, _HPREV = L.OFFSET["TPART"], L.OFFSET["HPREV"]
_NFBH, _FBNOW = L.OFFSET["NFBH"], L.OFFSET["FBNOW"]
_VIEWS = {
    # attribute: (block, shape)
    "params": ("PARAMS", None), "tires": ("TIRES", (4, L.TIRE_N)), "segs": ("SEGS", (L.NSEG_MAX, 4)),
    "F_static": ("FSTATIC", None), "x_wheels": ("XWHEELS", None), "M_diag": ("MDIAG", None),
    "Minv": ("MINV", None), "C": ("CMAT", (L.N_DOF, L.N_DOF)), "K": ("KMAT", (L.N_DOF, L.N_DOF)),
    "T": ("TMAT", (4, L.N_DOF)), "X": ("X", None), "V": ("VEL", None), "A": ("ACC", None),
    "A_prev": ("APREV", None), "fb": ("FB", None), "fb_hist": ("FBH", (4, 3)), "beam_y": ("BY", (4, N_CB)), "beam_v": ("BV", (4, N_CB)),
    "F_beam": ("FBEAM", (4, N_CB)), "F_tire": ("FTIRE", None), "a_patch": ("APATCH", None),
    "axles": ("ZAXLES", None),
}


class VehicleState:
    """One vehicle's array (``array``, `vehicle_fmu.layout`) with a named view per block."""

    def __init__(self):
        a = np.zeros(L.SIZE)
        a[L.OFFSET["VERSION"]] = L.LAYOUT_VERSION
        self.array = a
        for name, (block, shape) in _VIEWS.items():
            v = a[L.OFFSET[block]:L.OFFSET[block] + L.LENGTH[block]]
            setattr(self, name, v if shape is None else v.reshape(shape))

    # scalars stored in the array
    @property
    def n_steps(self):
        return int(self.array.item(_NSTEPS))

    @n_steps.setter
    def n_steps(self, value):
        self.array[_NSTEPS] = int(value)

    @property
    def first(self):
        return self.array.item(_FIRST) != 0.0

    @first.setter
    def first(self, value):
        self.array[_FIRST] = 1.0 if value else 0.0

    @property
    def stale(self):
        return self.array.item(_STALE) != 0.0

    @stale.setter
    def stale(self, value):
        self.array[_STALE] = 1.0 if value else 0.0

    @property
    def t_set(self):
        return self.array.item(_TSET)

    @t_set.setter
    def t_set(self, value):
        self.array[_TSET] = value

    @property
    def t_part(self):
        """The compensated sum (s, c) of the steps not of length dt [s] (`cosim_common.clock`)."""
        return self.array.item(_TPART), self.array.item(_TPART + 1)

    @t_part.setter
    def t_part(self, part):
        self.array[_TPART:_TPART + 2] = part

    @property
    def h_prev(self):
        """Length of the last step if it was not dt [s], else None."""
        h = self.array.item(_HPREV)
        return None if h == 0.0 else h

    @h_prev.setter
    def h_prev(self, h):
        self.array[_HPREV] = 0.0 if h is None else h

    @property
    def n_fb_hist(self):
        """How many steps' belt displacements ``fb_hist`` holds (0 to 3)."""
        return int(self.array.item(_NFBH))

    @property
    def fb_now(self):
        """``fb`` is of the current time: the contact was evaluated since the last step."""
        return self.array.item(_FBNOW) != 0.0

    def step_taken(self):
        """A step was taken: ``fb`` (the roots at its start) joins the last steps' ``fb_hist``, and is
        no longer of the current time (as vehicle_fmu/c/vehicle.c's roots_step)."""
        h, a = self.fb_hist, self.array
        h[:, 2] = h[:, 1]
        h[:, 1] = h[:, 0]
        h[:, 0] = self.fb
        if a.item(_NFBH) < 3.0:
            a[_NFBH] += 1.0
        a[_FBNOW] = 0.0

    def time(self, dt):
        """Time since reset: ``n_steps dt`` plus the steps of other lengths [s] (as the C model reads it)."""
        a = self.array
        return a.item(_NSTEPS) * dt + (a.item(_TPART) + a.item(_TPART + 1))

    def get(self):
        """A copy of everything from ``NSTEPS`` on: state, results, last error."""
        return self.array[L.STATE_START:].copy()

    def put(self, saved):
        """Restore what `get` returned (of this layout)."""
        saved = np.asarray(saved, float)
        if saved.shape != (L.SIZE - L.STATE_START,):
            raise ValueError(f"a vehicle state holds {L.SIZE - L.STATE_START} values, this one {saved.size}")
        self.array[L.STATE_START:] = saved

    def tire_constants(self, w):
        """Tire w's constants as a dict (`vehicle_fmu.layout.TIRE_FIELDS` attribute names)."""
        row = self.tires[w]
        return {attr: row.item(k) for k, (_, attr) in enumerate(L.TIRE_FIELDS)}
