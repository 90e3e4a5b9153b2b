"""Fatigue of the centre-beam welds: rainflow cycles, Palmgren-Miner damage, AASHTO threshold.

Plain functions on numpy arrays (docs/model.md §8).  The input is a history of the nominal
stress at every CB/XB weld, shape (n_steps, n_xb, 5) [Pa], e.g. ``ModalStepper.weld_stresses()``
recorded over one crossing, or the joint FMU's ``sigma_<j>_<i>`` outputs; for moments use
``mbej_fmu.model.weld_stress(p, M, F_H)`` first.  :func:`assess` gives per weld the largest
stress range, the cycle counts, the damage of the crossing, the number of such crossings to a
damage of 1 and the AASHTO infinite-life verdict, as a JSON-able dict (lists, floats, None for
"infinite").

* Cycles: rainflow counting of ASTM E1049-85 with the ``rainflow`` package (§5.4.4: the residue
  as half cycles), or by default as one period of a repeating history (§5.4.5: the history
  rearranged to start and end at its largest peak, so that every cycle closes), which is the
  damage per crossing in a long sequence of the same crossing.
* S-N curve of EN 1993-1-9 (Fig. 7.1) for direct stress ranges: ``N = 2e6 (Δσ_C / Δσ)^3`` down
  to the constant-amplitude fatigue limit ``Δσ_D = (2/5)^(1/3) Δσ_C`` (5e6 cycles),
  ``N = 5e6 (Δσ_D / Δσ)^5`` down to the cut-off ``Δσ_L = (5/100)^(1/5) Δσ_D`` (1e8 cycles),
  below it no damage; the range entering is ``γ_Ff γ_Mf Δσ``.
* AASHTO LRFD 6.6.1.2.5: infinite life if ``γ (Δf)_max <= (ΔF)_TH`` of the detail category.

Imports no other master module but its options (`master.inputs.fatigue_options`).
"""
from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import rainflow

from master.inputs.fatigue_options import (AASHTO_THRESHOLD_KSI, EN_CATEGORIES, KSI, M1, M2, MPA, N_C, N_D, N_L,  # noqa: F401
                              FatigueOptions)  # (re-exported: the curve's constants are the options' too)



def reversals(x):
    """The values of ``rainflow.reversals(x)`` (3.x), in numpy: the first point, every interior
    point where the series' slope changes sign (a plateau counted once, at its value), and the
    last point.  Equal to the package's to the bit (the same subtractions and products), ~100x
    faster on a crossing's history (the package loops in Python over every point: 6 of the 11 s
    of a serial ``study all --monolithic`` went there)."""
    x = np.asarray(x, float).ravel()
    if x.size <= 2:  # the package: nothing for one point, both of two
        return x.copy() if x.size == 2 else x[:0].copy()
    rest = x[1:]
    kept = np.empty(rest.size, bool)
    kept[0] = True
    np.not_equal(rest[1:], rest[:-1], out=kept[1:])   # a point equal to the one before is skipped
    y = np.concatenate((x[:1], rest[kept]))
    d = np.diff(y)
    turning = d[:-1] * d[1:] < 0
    return np.concatenate((x[:1], y[1:-1][turning], x[-1:]))


def rainflow_cycles(history, repeating=False):
    """Rainflow cycles of one stress (or any) history, ASTM E1049-85.

    Parameters
    ----------
    history : array_like, shape (n,)
    repeating : bool
        False: §5.4.4 (``rainflow.extract_cycles``), the residue counted as half cycles.
        True: §5.4.5, the history taken as one period of a repeating one: rearranged to start
        and end at its largest value, its reversals (`reversals`) are counted with
        the three-point rule alone, so every cycle is full (the counts of each period in a long
        repetition).

    Returns
    -------
    ranges : ndarray, shape (k,)
        Cycle ranges (> 0), in the history's unit.
    counts : ndarray, shape (k,)
        1.0 for a full cycle, 0.5 for a half cycle.
    """
    x = np.asarray(history, float).ravel()
    if not np.all(np.isfinite(x)):
        raise ValueError("the history holds non-finite values")
    if not repeating:  # the reversals of the reversals are themselves: the package's loop runs over those only
        out = [(r, c) for r, _, c, _, _ in rainflow.extract_cycles(reversals(x)) if r > 0]
    else:
        out = []
        if len(x) > 1:
            k = int(np.argmax(x))
            stack = []
            for v in reversals(np.concatenate([x[k:], x[:k + 1]])).tolist():
                stack.append(v)
                while len(stack) >= 3 and abs(stack[-1] - stack[-2]) >= abs(stack[-2] - stack[-3]):
                    out.append((abs(stack[-2] - stack[-3]), 1.0))   # Y closes: one full cycle
                    del stack[-3:-1]
        out = [(r, c) for r, c in out if r > 0]
    if not out:
        return np.zeros(0), np.zeros(0)
    r, c = np.array(out, float).T
    return r, c


def cycles_to_failure(ranges, options=FatigueOptions()):
    """Endurance N (same shape as ranges) [cycles] of stress ranges [Pa] on the EN 1993-1-9 curve;
    ``inf`` below the cut-off Δσ_L.  The range entering is ``γ_Ff γ_Mf Δσ``."""
    c, d, lim = options.sn_limits()
    r = options.gamma_Ff * options.gamma_Mf * np.abs(np.asarray(ranges, float))
    with np.errstate(divide="ignore"):
        n = np.where(r >= d, N_C * (c / r) ** M1, N_D * (d / r) ** M2)
    return np.where(r >= lim, n, np.inf)


def miner_damage(ranges, counts, options=FatigueOptions()):
    """Palmgren-Miner damage ``Σ n_i / N_i`` [-] of cycles (ranges [Pa], counts)."""
    counts = np.asarray(counts, float)
    if counts.size == 0:
        return 0.0
    return float(np.sum(counts / cycles_to_failure(ranges, options)))


def _finite_or_none(v):
    return None if not math.isfinite(v) else float(v)


def assess(stress, options=FatigueOptions()):
    """Fatigue of every weld over one crossing.

    Parameters
    ----------
    stress : array_like, shape (n_steps, n_xb, n_cb)
        Nominal stress history at the weld of CB i over XB j [Pa] (``[:, j, i]``, 0-based).
    options : FatigueOptions

    Returns
    -------
    dict (JSON-able)
        Per weld, lists of lists indexed ``[j][i]`` (XB-major, like the arrays):
        ``max_stress_range`` [Pa] (largest rainflow range = max - min of the history),
        ``n_cycles`` (all counted cycles, half cycles as 0.5), ``n_cycles_damaging`` (those at or
        above the cut-off), ``damage`` (Palmgren-Miner, per crossing), ``crossings_to_failure``
        (1 / damage, None for no damage), ``below_threshold`` (AASHTO infinite life);
        ``governing``: the weld of the largest damage (of the largest range if none is damaged)
        with ``xb``, ``cb`` (1-based) and its values; the curve (``delta_sigma_C``, ``_D``, ``_L``,
        ``aashto_threshold`` [Pa]), the options, and ``infinite_life`` (every weld below the
        threshold).
    """
    s = np.asarray(stress, float)
    if s.ndim != 3:
        raise ValueError(f"stress history must have shape (n_steps, n_xb, n_cb), got {s.shape}")
    n_xb, n_cb = s.shape[1:]
    c, d, lim = options.sn_limits()
    threshold = options.aashto_threshold()
    rng = np.zeros((n_xb, n_cb))
    n_all = np.zeros((n_xb, n_cb))
    n_dmg = np.zeros((n_xb, n_cb))
    dmg = np.zeros((n_xb, n_cb))
    for j in range(n_xb):
        for i in range(n_cb):
            r, k = rainflow_cycles(s[:, j, i], options.repeating)
            if r.size:
                rng[j, i] = r.max()
                n_all[j, i] = k.sum()
                n_dmg[j, i] = k[options.gamma_Ff * options.gamma_Mf * r >= lim].sum()
                dmg[j, i] = miner_damage(r, k, options)
    below = options.aashto_load_factor * rng <= threshold
    with np.errstate(divide="ignore"):
        life = np.where(dmg > 0, 1.0 / np.where(dmg > 0, dmg, 1.0), np.inf)
    j, i = np.unravel_index(int(np.argmax(dmg)) if dmg.max() > 0 else int(np.argmax(rng)), dmg.shape)
    as_lists = lambda a: [[float(v) for v in row] for row in a]
    return {
        "max_stress_range": as_lists(rng),
        "n_cycles": as_lists(n_all),
        "n_cycles_damaging": as_lists(n_dmg),
        "damage": as_lists(dmg),
        "crossings_to_failure": [[_finite_or_none(v) for v in row] for row in life],
        "below_threshold": [[bool(v) for v in row] for row in below],
        "governing": {"xb": int(j) + 1, "cb": int(i) + 1,
                      "max_stress_range": float(rng[j, i]), "damage": float(dmg[j, i]),
                      "crossings_to_failure": _finite_or_none(life[j, i]),
                      "below_threshold": bool(below[j, i])},
        "infinite_life": bool(below.all()),
        "delta_sigma_C": c, "delta_sigma_D": d, "delta_sigma_L": lim,
        "aashto_threshold": threshold,
        "options": {f.name: getattr(options, f.name) for f in fields(options)},
    }
