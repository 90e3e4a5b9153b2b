"""The summary of a run (``run --json``, summary.json, a study point): the one builder.

`run_summary` builds it from the peaks of a run and of its reference, for ``mbej-cosim run``
(from the histories: `crossing_summary`) and for a study point (from the peaks its workers
return); `fatigue_of` adds the weld fatigue of a run's stresses.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from master.evaluation.impact import EVENTS, Peaks, impact_factors, peaks
from master.coupling.history import History


def run_summary(sc, mode, run_peaks=None, ref_peaks=None, steps=0, wall_time=0.0, info=None, error=None,
                static=None, fatigue=None):
    """The JSON summary of one run.

    Parameters
    ----------
    sc : Scenario
    mode : str
        The engine's label: "monolithic" or "co-simulation (<algorithm>)".
    run_peaks, ref_peaks : impact.Peaks or None
        Peaks of the run and of its reference (no impact factors without both, or with an error).
    steps : int
        Steps taken (internal steps monolithic, communication steps co-simulated).
    wall_time : float
        Wall time of the run's time loop [s].
    info : dict, optional
        The engine's details (co-simulation: algorithm, communication_step, extrapolation,
        iterations, init_time_s, ...).
    error : str, optional
        Why the run failed.
    static : dict, optional
        The static reference {"front", "rear"} [m, down +]: y_s of IM with ``sc.reference ==
        "static"``; with "run" it is reported beside, as ``IM_static`` and
        ``static_reference_deflection``.
    fatigue : dict, optional
        `master.evaluation.fatigue.assess` of the run's weld stresses (the key ``fatigue``).
    """
    if sc.reference == "static" and static is not None and run_peaks is not None:
        ref_peaks = Peaks(np.full(4, np.nan), {ev: np.asarray(static[ev], float) for ev in EVENTS},
                          run_peaks.F_static)
    ok = error is None and run_peaks is not None and ref_peaks is not None
    summary = dict(impact_factors(run_peaks, ref_peaks)) if ok else {}
    summary["reference"] = sc.reference
    if ok and sc.reference == "run" and static is not None:
        st = Peaks(np.full(4, np.nan), {ev: np.asarray(static[ev], float) for ev in EVENTS}, run_peaks.F_static)
        other = impact_factors(run_peaks, st)
        summary["IM_static"] = other["IM"]
        summary["static_reference_deflection"] = other["static_beam_deflection"]
    summary.update({"stop_time": sc.stop_time, "steps": steps, "wall_time_s": wall_time, "mode": mode})
    summary.update(info or {})
    if fatigue is not None:
        summary["fatigue"] = fatigue
    summary["scenario"] = dataclasses.asdict(sc)
    if sc.road.rough:  # the road's spec resolved, its generator, its extent (issue 28)
        summary["road"] = sc.road.describe(sc.W)
    if error is not None:
        summary["error"] = error
    return summary


def crossing_fatigue(h: History, sc):
    """The crossing's `fatigue_of`, none for a crossing Ctrl-C cut (its ranges are not the crossing's)."""
    return None if h.interrupted else fatigue_of(h, sc)


def fatigue_of(h: History, sc):
    """`master.evaluation.fatigue.assess` of a history's weld stresses (None if not recorded or empty)."""
    from master.evaluation.fatigue import assess

    if h.sigma is None or len(h.sigma) < 2 or not np.isfinite(h.sigma).all():
        return None
    return assess(h.sigma, sc.fatigue)


_UNSET = object()


def crossing_summary(c, fatigue=_UNSET):
    """`run_summary` of a `job.Crossing` (its histories); ``fatigue``: the crossing's `fatigue_of`
    if the caller has it already (1.3 s for a 500 m run-out), else it is evaluated here."""
    W = c.scenario.W
    cut = c.interruption
    if fatigue is _UNSET:
        fatigue = crossing_fatigue(c.history, c.scenario)
    ok = c.error is None and cut is None  # a part cut by Ctrl-C gives no impact factors
    h, ref = c.history, c.reference_history
    sc = c.scenario
    summary = run_summary(sc, c.engine.label, peaks(h, W, c.flexibility, sc.tire_window) if ok else None,
                          peaks(ref, W, c.flexibility) if ok and ref is not None else None, h.steps, h.wall_time, h.info,
                          c.error, c.static, fatigue)
    if c.static is None and c.static_error is not None:
        summary["static_reference_error"] = c.static_error
    if cut is not None:  # what Ctrl-C stopped, and the last instant computed of it
        summary.update(interrupted=True, interrupted_part=cut.part, interrupted_at_s=cut.at_s)
    return summary


def json_safe(obj):
    """``obj`` with every non-finite float (NaN, inf; numpy's too) as None and numpy scalars as Python
    numbers: what ``--json`` and summary.json hold is always valid JSON (no NaN, no -Infinity)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if np.isfinite(x) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj
