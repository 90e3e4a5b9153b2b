"""Time histories of a crossing: `History` (what a run returns) and the `Recorder` that fills it.

Both engines record the same quantities, one row per recorded instant, by the names of the
FMUs' interface tables (``vehicle_fmu.interface``, ``mbej_fmu.interface``): the vehicle's
``z_front``, ``z_rear``, ``F_tire``, ``F_beam``, ``y_w``, ``acc_w``, ``a_patch`` and the joint's
``y_mon``.  A quantity an engine cannot provide (a foreign FMU without it) is recorded as NaN
and listed in ``History.missing``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from master.coupling.contract import N_CB

# recorded quantity -> shape of one row
CHANNELS = {"z_front": (), "z_rear": (), "F_tire": (4,), "F_beam": (4, N_CB), "y_w": (4,), "acc_w": (4,),
            "a_patch": (4,), "y_mon": (N_CB,)}


@dataclass
class History:
    """One crossing: time histories and how the run went.

    t (n,) [s]; z_front, z_rear (n,) [m]; F_tire (n, 4) [N]; F_beam (n, 4, 5) [N];
    y_w, acc_w, a_patch (n, 4) [m, m/s^2, m]; y_mon (n, 5) [m, up +]; F_static (4,) [N].

    ``steps``: steps taken (internal steps monolithic, communication steps co-simulated);
    ``wall_time``: the time loop [s]; ``error``: why the run stopped early (the rows up to there
    are kept), else None; ``interrupted``: the run was stopped by Ctrl-C (SIGINT) between two
    steps (`master.process.interrupt`; the rows up to there are kept, ``error`` stays None); ``info``: engine details for the summary (co-simulation: algorithm,
    communication step, iterations, ...); ``missing``: recorded quantities the engine lacks;
    ``messages``: what each FMU logged; ``sigma``: the nominal stress at every CB/XB weld, when the
    engine recorded it (``fatigue=True``).
    """

    t: np.ndarray
    z_front: np.ndarray
    z_rear: np.ndarray
    F_tire: np.ndarray
    F_beam: np.ndarray
    y_w: np.ndarray
    acc_w: np.ndarray
    a_patch: np.ndarray
    y_mon: np.ndarray
    F_static: np.ndarray
    steps: int = 0
    wall_time: float = 0.0
    error: str | None = None
    info: dict = field(default_factory=dict)
    missing: list = field(default_factory=list)
    messages: dict = field(default_factory=dict)
    sigma: np.ndarray | None = None  # (n, n_xb, 5) weld stresses [Pa] (docs/model.md §8), if recorded
    interrupted: bool = False

    @property
    def ok(self):
        return self.error is None and not self.interrupted

    @classmethod
    def failed(cls, error, F_static=None):
        """A run that recorded nothing and failed with ``error``."""
        arrays = {k: np.empty((0, *shape)) for k, shape in CHANNELS.items()}
        return cls(np.empty(0), F_static=np.full(4, np.nan) if F_static is None else F_static, error=error, **arrays)


class Recorder:
    """Rows of the `CHANNELS`, at most ``n_rows``; ``record(t, *sources)`` takes each channel from
    the first source (a mapping: `contract.SignalBuffer` or dict of arrays) that has it.

    A `contract.SignalBuffer` source is kept whole, its flat buffer copied once per row (the
    channels are cut out of those rows when the history is made): one copy per source and
    communication point instead of one per channel.  Memory: the rows of each source (allocated
    at the first record for `INITIAL_ROWS`, doubled when full: a run with far steps records a
    fraction of its ``n_rows``) and, while the history is made, the channels cut from them, one at
    a time; the rows are then released (peak about twice the history, `master.run.plan`)."""

    INITIAL_ROWS = 4096

    def __init__(self, n_rows, F_static, sigma_shape=None):
        self.n = 0
        self.n_rows = n_rows
        self.capacity = min(n_rows, self.INITIAL_ROWS)
        self.t = np.empty(self.capacity)
        self.data = {}       # channel -> rows, for the channels of mapping sources
        self.sigma = None if sigma_shape is None else np.empty((self.capacity, *sigma_shape))
        self.F_static = np.asarray(F_static, float)
        self._plan = None    # per channel of a mapping source: (rows, source index, key)
        self._flat = None    # per SignalBuffer source: (rows (capacity, size), source index, layout, keys)

    def _make_plan(self, sources):
        self._plan, self._flat, taken = [], [], set()
        for j, src in enumerate(sources):
            keys = [k for k in CHANNELS if k in src and k not in taken]
            if not keys:
                continue
            taken.update(keys)
            if hasattr(src, "layout") and hasattr(src, "values"):  # contract.SignalBuffer: whole rows
                self._flat.append((np.empty((self.capacity, src.values.size)), j, src.layout, keys))
            else:
                for k in keys:
                    self.data[k] = np.empty((self.capacity, *CHANNELS[k]))
                self._plan += [(self.data[k], j, k) for k in keys]

    def _grow(self):
        """Twice the rows (at most ``n_rows``), the recorded ones copied."""
        n, cap = self.n, min(self.n_rows, 2 * self.capacity)

        def grown(rows):
            new = np.empty((cap, *rows.shape[1:]))
            new[:n] = rows[:n]
            return new
        self.t = grown(self.t)
        if self.sigma is not None:
            self.sigma = grown(self.sigma)
        self.data = {k: grown(rows) for k, rows in self.data.items()}
        self._plan = [(self.data[k], j, k) for _, j, k in self._plan]
        self._flat = [(grown(rows), j, layout, keys) for rows, j, layout, keys in self._flat]
        self.capacity = cap

    def record(self, t, *sources, sigma=None):
        """A row at time t: each channel from the first source that has it; ``sigma`` the weld
        stresses (n_xb, 5) [Pa] if the recorder keeps them."""
        n = self.n
        if self._plan is None:  # which source (by position) holds each channel, fixed for a run
            self._make_plan(sources)
        if n == self.capacity:
            self._grow()
        if self.sigma is not None:
            self.sigma[n] = sigma
        self.t[n] = t
        for rows, j, _, _ in self._flat:
            rows[n] = sources[j].values
        for rows, j, key in self._plan:
            rows[n] = sources[j][key]
        self.n = n + 1

    def record_rows(self, t, *blocks, sigma=None):
        """Rows at times t (k,) at once, as `record` would record them one by one: ``blocks`` are
        (source, rows (k, its buffer's size)) pairs, the sources `contract.SignalBuffer` objects in
        the order `record` is given them (a loop that runs many points per call: the co-simulation's C
        loop, `master.engines.fmi_loop`); ``sigma`` (k, n_xb, 5) if the recorder keeps the stresses."""
        k, n = len(t), self.n
        if self._plan is None:
            self._make_plan([src for src, _ in blocks])
        if self._plan:
            raise ValueError("record_rows takes signal buffers only")
        while n + k > self.capacity:
            self._grow()
        if self.sigma is not None:
            self.sigma[n:n + k] = sigma
        self.t[n:n + k] = t
        for rows, j, _, _ in self._flat:
            rows[n:n + k] = blocks[j][1]
        self.n = n + k

    def history(self, **meta):
        """The rows recorded so far as a `History` (``meta``: steps, wall_time, error, info); the
        recorder's own rows are released (call it once, at the end of the run)."""
        n = self.n
        arrays = {}
        for k, rows in self.data.items():
            arrays[k] = rows[:n].copy() if n < self.capacity else rows
        found = set(arrays)
        for rows, _, layout, keys in self._flat or ():
            start = 0
            for sig in layout.signals:
                if sig.key in keys:
                    arrays[sig.key] = np.ascontiguousarray(rows[:n, start:start + sig.size]).reshape(n, *sig.shape)
                    found.add(sig.key)
                start += sig.size
        self._flat, self.data = [], {}
        missing = [k for k in CHANNELS if k not in found] if self._plan is not None else []
        for k in CHANNELS:
            if k not in arrays:
                arrays[k] = np.full((n, *CHANNELS[k]), np.nan)
        sigma = None if self.sigma is None else (self.sigma[:n].copy() if n < self.capacity else self.sigma)
        t = self.t[:n].copy() if n < self.capacity else self.t
        return History(t, F_static=self.F_static, missing=missing, sigma=sigma, **arrays, **meta)
