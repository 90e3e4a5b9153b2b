"""Impact factors of tire load (mu) and centre-beam displacement (IM), docs/model.md §6.

A run's `History` reduces to its `Peaks`; the impact factors come from the peaks of the run and
of its reference (both engines, and a study's workers, go through the same two functions):

    mu_k = F_Tk,max / F_Tsk - 1               per tire
    IM_i = y_max,i / y_s,i - 1                per centre beam, front and rear axle events

Per-beam amplification (`beam_loads`; docs/calibration.md, "Per-beam amplification"): for each CB i
and axle event, with P_i(t) = sum_w F_beam[t, w, i] the axle's contact force on CB i [N] and
y_qs,i(t) = sum_(w, i') G_mon[i, (w, i')] F_beam[t, w, i'] the static deflection of CB i at the
monitor point under the contact forces acting at t, each where it acts (G_mon: the joint's static
flexibility, `master.engines.static_reference.monitor_flexibility`, the modal model the runs use, handed
in with the crossing):

    peak force         P_i,max = max_t P_i(t)
    pulse duration     T_i     = length of the interval around that peak in which P_i > 0
    static deflection  y_st,i  = max_t y_qs,i(t)
    amplification      A_i     = y_max,i / y_st,i
    load factor        L_i     = y_st,i / y_s,i           so that  1 + IM_i = A_i L_i

A_i is the beam's dynamic response to the load it actually received (1 for a load applied slowly,
the shock spectrum for a single pulse), L_i the static effect of that load against the reference's:
whether IM comes from the load or from the beam's response.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from master.coupling.contract import N_CB, WHEELS

from master.coupling.history import History

CODE_VALUES = {"JTG D60 / EN 1991-2": 0.3, "AASHTO LRFD": 0.75}  # impact factors of the codes [-]
EVENTS = ("front", "rear")


@dataclass(frozen=True)
class Peaks:
    """What a crossing contributes to the impact factors.

    F_tire (4,) [N]: peak force of each tire; y (dict front/rear -> (5,)) [m, down +]: peak
    downward CB deflection at the monitor point in each axle event; F_static (4,) [N];
    z_tire (4,) [m]: where each tire's peak force acted (the position z of its axle then; None if
    not computed); beam: the per-beam loads of `beam_loads` (None if not computed).
    """

    F_tire: np.ndarray
    y: dict
    F_static: np.ndarray
    z_tire: np.ndarray | None = None
    beam: dict | None = None

    def to_json(self):
        d = {"F_peak": [float(x) for x in self.F_tire],
             "y_peak": {ev: [float(x) for x in self.y[ev]] for ev in EVENTS},
             "F_static": [float(x) for x in self.F_static]}
        if self.z_tire is not None:
            d["z_peak"] = [float(x) for x in self.z_tire]
        if self.beam is not None:
            d["beam"] = {k: {ev: [float(x) for x in self.beam[k][ev]] for ev in EVENTS} for k in BEAM_KEYS}
        return d

    @classmethod
    def from_json(cls, d):
        z = d.get("z_peak")
        z = np.asarray(z, float) if isinstance(z, list) and len(z) == 4 else None
        beam = d.get("beam")
        try:  # a record of an older version (none), or damaged: no per-beam loads, the factors stand
            beam = {k: {ev: np.asarray(beam[k][ev], float).reshape(N_CB) for ev in EVENTS} for k in BEAM_KEYS}
        except (TypeError, KeyError, ValueError):
            beam = None
        return cls(np.asarray(d["F_peak"], float), {ev: np.asarray(d["y_peak"][ev], float) for ev in EVENTS},
                   np.asarray(d["F_static"], float), z, beam)


BEAM_KEYS = ("peak_force", "pulse_duration", "static_deflection")


def event_masks(z_front, z_rear, W):
    """The rows of each axle event: front until z_F + z_R = W (axles symmetric about the joint
    centre), rear after."""
    front = (np.asarray(z_front) + np.asarray(z_rear)) < W
    return {"front": front, "rear": ~front}


def beam_loads(t, F_beam, masks, G_mon):
    """Per CB and axle event: peak contact force, its pulse duration and the static deflection
    (module docstring).

    Parameters
    ----------
    t : (n,) [s]
        Instants of the rows (a uniform grid: the pulse duration counts rows).
    F_beam : (n, 4, 5) [N, down +]
        Contact force of wheel w on CB i.
    masks : dict event -> (n,) bool
        The rows of each event (`event_masks`).
    G_mon : (5, 20) [m/N]
        Static deflection (down +) of CB i at the monitor point per unit downward force of wheel w
        on CB i' (column w * 5 + i'), `master.engines.static_reference.Flexibility.G_mon`.

    Returns
    -------
    dict: ``peak_force`` [N], ``pulse_duration`` [s], ``static_deflection`` [m, down +], each
    {event: (5,)}; NaN where an event has no rows or the forces are not finite.
    """
    t = np.asarray(t, float)
    F_beam = np.asarray(F_beam, float)
    G_mon = np.asarray(G_mon, float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    out = {k: {} for k in BEAM_KEYS}
    for ev in EVENTS:
        rows = np.flatnonzero(masks[ev])
        peak, dur, yst = (np.full(N_CB, np.nan) for _ in range(3))
        if len(rows) and np.isfinite(F_beam[rows]).all():
            F = F_beam[rows]
            P = F.sum(axis=1)                                    # (m, 5): the axle's force on each CB
            y_qs = F.reshape(len(rows), -1) @ G_mon.T            # (m, 5): static deflection under F(t)
            for i in range(N_CB):
                k = int(np.argmax(P[:, i]))
                peak[i] = P[k, i]
                yst[i] = y_qs[:, i].max()
                on = P[:, i] > 0.0
                if on[k]:  # the rows of the pulse around the peak: a .. b - 1
                    before, after = np.flatnonzero(~on[:k]), np.flatnonzero(~on[k:])
                    a = before[-1] + 1 if len(before) else 0
                    b = k + after[0] if len(after) else len(on)
                    dur[i] = (b - a) * dt
                else:
                    dur[i] = 0.0
        out["peak_force"][ev], out["pulse_duration"][ev], out["static_deflection"][ev] = peak, dur, yst
    return out


def peaks(h: History, W, G_mon=None, tire_window=None) -> Peaks:
    """Peak tire forces and peak downward CB deflections of each axle event, where each tire's
    peak acted and, given ``G_mon`` (the static flexibility of the crossing's joint at its wheel paths
    and monitor point, `master.engines.static_reference.monitor_flexibility`, handed on with the
    crossing), the per-beam loads (`beam_loads`; None without it, or for an FMU that lacks outputs of
    ours: our joint's flexibility does not describe it).

    The front-axle event ends and the rear event begins when z_F + z_R = W (axles symmetric
    about the joint centre).  ``tire_window`` (lo, hi) [m]: each tire's peak only while its axle is
    within it (a rough road's: the stretch of the basic crossing, `Scenario.tire_window`; the road's
    own peaks farther away are not the joint's); None: the whole run."""
    masks = event_masks(h.z_front, h.z_rear, W)
    down = -h.y_mon  # positive downward

    def event_max(mask):
        if not np.any(mask):
            return np.full(N_CB, np.nan)
        return down[mask].max(axis=0)

    z_tire = None
    F = h.F_tire
    if tire_window is not None and len(h.t):
        lo, hi = tire_window
        z_axle = np.stack([h.z_front, h.z_front, h.z_rear, h.z_rear], axis=1)
        F = np.where((z_axle >= lo) & (z_axle <= hi), F, -np.inf)
    if len(h.t):
        k = np.argmax(F, axis=0)
        z_tire = np.array([(h.z_front if w < 2 else h.z_rear)[k[w]] if np.isfinite(h.F_tire[:, w]).all()
                           else np.nan for w in range(4)], float)
    beam = None
    ours = not h.missing and not h.info.get("missing")  # a foreign FMU: our joint's flexibility does not describe it
    if G_mon is not None and len(h.t) and ours and np.isfinite(h.F_beam).all():
        beam = beam_loads(h.t, h.F_beam, masks, G_mon)
    F_peak = h.F_tire.max(axis=0) if tire_window is None or not len(h.t) else F.max(axis=0)
    return Peaks(F_peak, {ev: event_max(masks[ev]) for ev in EVENTS}, h.F_static, z_tire, beam)


def _num(x):
    """A float for JSON, None where the value is unknown or cannot be computed (NaN: a quantity the
    engine lacks; infinite: a ratio over a zero reference)."""
    x = float(x)
    return x if math.isfinite(x) else None


def impact_factors(run: Peaks, ref: Peaks):
    """Impact factors of a run against its reference.

    Returns a dict with the keys of ``mbej-cosim run --json``: mu, IM, static_tire_force,
    peak_tire_force, static_beam_deflection, peak_beam_deflection (positive downward [m]),
    peak_tire_position (z of each tire's axle at its peak force [m]) and beam_amplification
    (`beam_amplification`).  A value the run could not record (a foreign FMU without that
    output) is None."""
    with np.errstate(invalid="ignore", divide="ignore"):  # a zero or missing reference: None, said, not warned
        mu = run.F_tire / run.F_static - 1.0
        IM = {ev: (run.y[ev] / ref.y[ev] - 1.0) for ev in EVENTS}
    z = run.z_tire if run.z_tire is not None else np.full(4, np.nan)
    return {
        "mu": {w: _num(mu[k]) for k, w in enumerate(WHEELS)},
        "IM": {ev: [_num(x) for x in IM[ev]] for ev in EVENTS},
        "static_tire_force": {w: _num(run.F_static[k]) for k, w in enumerate(WHEELS)},
        "peak_tire_force": {w: _num(run.F_tire[k]) for k, w in enumerate(WHEELS)},
        "peak_tire_position": {w: _num(z[k]) for k, w in enumerate(WHEELS)},
        "static_beam_deflection": {ev: [_num(x) for x in ref.y[ev]] for ev in EVENTS},
        "peak_beam_deflection": {ev: [_num(x) for x in run.y[ev]] for ev in EVENTS},
        "beam_amplification": beam_amplification(run, ref),
    }


def beam_amplification(run: Peaks, ref: Peaks):
    """The per-beam amplification of a run (module docstring) as ``run --json`` holds it: each of
    ``peak_force`` [N], ``pulse_duration`` [s], ``static_deflection`` [m, down +], ``factor`` (A,
    the peak deflection over the static deflection) and ``load_factor`` (L, the static deflection
    over the reference's y_s) as {event: [5]}, and ``reference_factor``, A of the reference run
    (None with the static reference).  Every value None where it cannot be computed (no per-beam
    loads recorded, a zero static deflection)."""
    keys = BEAM_KEYS + ("factor", "load_factor", "reference_factor")
    if run.beam is None:
        return {k: {ev: [None] * N_CB for ev in EVENTS} for k in keys}
    with np.errstate(invalid="ignore", divide="ignore"):
        st = run.beam["static_deflection"]
        values = {**run.beam,
                  "factor": {ev: run.y[ev] / st[ev] for ev in EVENTS},
                  "load_factor": {ev: st[ev] / ref.y[ev] for ev in EVENTS},
                  "reference_factor": {ev: (ref.y[ev] / ref.beam["static_deflection"][ev] if ref.beam is not None
                                            else np.full(N_CB, np.nan)) for ev in EVENTS}}
    return {k: {ev: [_num(x) for x in values[k][ev]] for ev in EVENTS} for k in keys}


def history_impact_factors(h: History, ref: History, W, G_mon=None):
    """`impact_factors` of two histories (a run and its reference; with the joint's flexibility
    ``G_mon`` (`peaks`), the per-beam amplification too)."""
    return impact_factors(peaks(h, W, G_mon), peaks(ref, W, G_mon))
