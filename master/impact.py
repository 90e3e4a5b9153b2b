"""Impact factors of tire load (mu) and centre-beam displacement (IM), docs/model.md §6.

A run's `History` reduces to its `Peaks`; the impact factors come from the peaks of the run and
of its reference (both engines, and a study's workers, go through the same two functions):

    mu_k = F_Tk,max / F_Tsk - 1               per tire
    IM_i = y_max,i / y_s,i - 1                per centre beam, front and rear axle events
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicle_fmu.params import N_CB, WHEELS

from .recorder import History

CODE_VALUES = {"JTG D60 / EN 1991-2": 0.3, "AASHTO LRFD": 0.75}  # impact factors of the codes [-]
EVENTS = ("front", "rear")


@dataclass(frozen=True)
class Peaks:
    """What a crossing contributes to the impact factors.

    F_tire (4,) [N]: peak force of each tire; y (dict front/rear -> (5,)) [m, down +]: peak
    downward CB deflection at the monitor point in each axle event; F_static (4,) [N].
    """

    F_tire: np.ndarray
    y: dict
    F_static: np.ndarray

    def to_json(self):
        return {"F_peak": [float(x) for x in self.F_tire],
                "y_peak": {ev: [float(x) for x in self.y[ev]] for ev in EVENTS},
                "F_static": [float(x) for x in self.F_static]}

    @classmethod
    def from_json(cls, d):
        return cls(np.asarray(d["F_peak"], float), {ev: np.asarray(d["y_peak"][ev], float) for ev in EVENTS},
                   np.asarray(d["F_static"], float))


def peaks(h: History, W) -> Peaks:
    """Peak tire forces and peak downward CB deflections of each axle event.

    The front-axle event ends and the rear event begins when z_F + z_R = W (axles symmetric
    about the joint centre)."""
    front = (h.z_front + h.z_rear) < W
    down = -h.y_mon  # positive downward

    def event_max(mask):
        if not np.any(mask):
            return np.full(N_CB, np.nan)
        return down[mask].max(axis=0)

    return Peaks(h.F_tire.max(axis=0), {"front": event_max(front), "rear": event_max(~front)}, h.F_static)


def _num(x):
    """A float for JSON, None where the value is unknown or cannot be computed (NaN: a quantity the
    engine lacks; infinite: a ratio over a zero reference)."""
    x = float(x)
    return x if math.isfinite(x) else None


def impact_factors(run: Peaks, ref: Peaks):
    """Impact factors of a run against its reference.

    Returns a dict with the keys of ``mbej-cosim run --json``: mu, IM, static_tire_force,
    peak_tire_force, static_beam_deflection, peak_beam_deflection (positive downward [m]).  A
    value the run could not record (a foreign FMU without that output) is None."""
    with np.errstate(invalid="ignore", divide="ignore"):  # a zero or missing reference: None, said, not warned
        mu = run.F_tire / run.F_static - 1.0
        IM = {ev: (run.y[ev] / ref.y[ev] - 1.0) for ev in EVENTS}
    return {
        "mu": {w: _num(mu[k]) for k, w in enumerate(WHEELS)},
        "IM": {ev: [_num(x) for x in IM[ev]] for ev in EVENTS},
        "static_tire_force": {w: _num(run.F_static[k]) for k, w in enumerate(WHEELS)},
        "peak_tire_force": {w: _num(run.F_tire[k]) for k, w in enumerate(WHEELS)},
        "static_beam_deflection": {ev: [_num(x) for x in ref.y[ev]] for ev in EVENTS},
        "peak_beam_deflection": {ev: [_num(x) for x in run.y[ev]] for ev in EVENTS},
    }


def history_impact_factors(h: History, ref: History, W):
    """`impact_factors` of two histories (a run and its reference)."""
    return impact_factors(peaks(h, W), peaks(ref, W))
