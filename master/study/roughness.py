"""Characteristic impact factors over many road profiles (issue 28): ``mbej-cosim study roughness``.

A roughness study is a study over ``road.seed`` (one crossing per profile of the class, each with the
flat reference run they all share).  `characteristics` gives, for each quantity of the points' run
summaries -- μ per tire, IM per centre beam and axle, and the per-beam amplification A and load
factor L (``1 + IM = A L``, `master.evaluation.impact`) -- over the profiles:

* mean and standard deviation (n - 1);
* the empirical 95 % fractile (`numpy.quantile`, its default linear interpolation) with a
  distribution-free 90 % confidence interval from the order statistics (the k-th smallest of n
  values is below the p-fractile with the binomial probability B(k - 1; n, p)): the interval is
  [x_(r), x_(s)] with r, s the order statistics around n p whose coverage is at least 90 %; with
  few profiles an end does not exist (None: at least 45 profiles for both ends at p = 0.95);
* the normal-model characteristic value mean + k_n s at 95 % with 75 % confidence (EN 1990 Annex D,
  Table D1, "V_X unknown"), the value a code calibration would take;
* against the code values (0.3 JTG D60 / EN 1991-2, 0.75 AASHTO LRFD) for μ and IM: the share of
  profiles above each.

`plot_distributions` draws the histograms of μ (four tires) and IM (five beams, each axle) with the
code values and the 95 % fractiles.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from master.evaluation.impact import CODE_VALUES

P = 0.95            # the fractile [-]
CONFIDENCE = 0.90   # of the distribution-free interval [-]
TIRES = ("FL", "FR", "RL", "RR")
AXLES = ("front", "rear")
# EN 1990 Table D1, k_n for the 5 % fractile, V_X unknown (n = 3 .. inf)
_KN = {3: 3.37, 4: 2.63, 5: 2.33, 6: 2.18, 8: 2.00, 10: 1.92, 20: 1.76, 30: 1.73, math.inf: 1.64}


def k_n(n):
    """EN 1990 Table D1's k_n (5 % fractile, V_X unknown) for n samples, linear between its columns
    (None below 3)."""
    if n < 3:
        return None
    keys = sorted(_KN)
    for lo, hi in zip(keys, keys[1:]):
        if lo <= n <= hi:
            if hi == math.inf:
                return _KN[lo] if n == lo else _KN[lo] + (_KN[hi] - _KN[lo]) * (1 - 30.0 / n)
            return _KN[lo] + (_KN[hi] - _KN[lo]) * (n - lo) / (hi - lo)
    return _KN[math.inf]


def fractile_interval(values, p=P, confidence=CONFIDENCE):
    """The distribution-free interval (lo, hi) of the p-fractile at ``confidence`` (two-sided, equal
    tails) from the sorted values: the largest r with B(r - 1; n, p) <= (1 - c)/2 and the smallest s
    with B(s - 1; n, p) >= (1 + c)/2; an end that needs more samples is None."""
    from scipy.stats import binom

    x = np.sort(np.asarray(values, float))
    n = x.size
    tail = (1.0 - confidence) / 2.0
    cdf = binom.cdf(np.arange(n + 1), n, p)   # cdf[k] = P(at most k of n below the fractile)
    lo_k = [k for k in range(1, n + 1) if cdf[k - 1] <= tail]
    hi_k = [k for k in range(1, n + 1) if cdf[k - 1] >= 1.0 - tail]
    lo = float(x[max(lo_k) - 1]) if lo_k else None
    hi = float(x[min(hi_k) - 1]) if hi_k else None
    return lo, hi


def stats(values):
    """Mean, std, the 95 % fractile with its interval, the EN 1990 characteristic value, of ``values``."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return {"n": 0}
    std = float(np.std(x, ddof=1)) if n > 1 else 0.0
    lo, hi = fractile_interval(x)
    kn = k_n(n)
    return {"n": n, "mean": float(np.mean(x)), "std": std, "min": float(x.min()), "max": float(x.max()),
            "fractile_95": float(np.quantile(x, P)), "fractile_95_ci90": [lo, hi],
            "characteristic_en1990": None if kn is None else float(np.mean(x) + kn * std)}


def _quantities(point):
    """{name: value} of one ok point: mu_<tire>, IM_<axle>_CB<i>, A_<axle>_CB<i>, L_<axle>_CB<i>."""
    q = {f"mu_{w}": point["mu"][w] for w in TIRES}
    ba = point.get("beam_amplification") or {}
    for ax in AXLES:
        for i, v in enumerate(point["IM"][ax]):
            q[f"IM_{ax}_CB{i + 1}"] = v
            if ba.get("factor"):
                q[f"A_{ax}_CB{i + 1}"] = ba["factor"][ax][i]
                q[f"L_{ax}_CB{i + 1}"] = ba["load_factor"][ax][i]
    return q


def characteristics(points):
    """{group: {"params": the non-seed parameters, "profiles": n, quantity: stats (+ above_code for
    μ and IM)}} over the points of each combination of the other parameters (one group without)."""
    groups = {}
    for p in points:
        if p.get("status") != "ok":
            continue
        rest = tuple((k, v) for k, v in p["params"].items() if k != "road.seed")
        groups.setdefault(rest, []).append(_quantities(p))
    out = {}
    for rest, rows in groups.items():
        name = ",".join(f"{k}={v}" for k, v in rest) or "all"
        entry = {"params": dict(rest), "profiles": len(rows)}
        for key in rows[0]:
            vals = [r[key] for r in rows if key in r]
            s = stats(vals)
            if key.startswith(("mu_", "IM_")):
                s["above_code"] = {code: float(np.mean(np.asarray(vals) > value)) for code, value in CODE_VALUES.items()}
            entry[key] = s
        out[name] = entry
    return out


def format_characteristics(ch):
    """A table per group: quantity, mean, std, the 95 % fractile [its 90 % interval], EN 1990's."""
    def f(v):
        return "   -  " if v is None else f"{v:6.3f}"

    lines = []
    for name, entry in ch.items():
        lines.append(f"roughness: {entry['profiles']} profiles" + ("" if name == "all" else f" ({name})"))
        lines.append(f"{'':<16}{'mean':>7}{'std':>7}{'q95':>7}  {'90% CI of q95':<16}{'m+k_n s':>8}")
        for key, s in entry.items():
            if not isinstance(s, dict) or "mean" not in s:
                continue
            lo, hi = s["fractile_95_ci90"]
            lines.append(f"{key:<16}{f(s['mean'])} {f(s['std'])} {f(s['fractile_95'])}  [{f(lo)}, {f(hi)}]  "
                         f"{f(s['characteristic_en1990'])}")
        codes = ", ".join(f"{v:g} {k}" for k, v in CODE_VALUES.items())
        lines.append(f"(code values: {codes}; A, L per beam: 1 + IM = A L)")
    return "\n".join(lines)


def plot_distributions(out_dir, points, ch):
    """Histograms of μ per tire and IM per beam (each axle) over the profiles, with the code values
    and the 95 % fractiles; one figure per group.  Returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for name, entry in ch.items():
        rows = [_quantities(p) for p in points if p.get("status") == "ok"
                and all(p["params"].get(k) == v for k, v in entry["params"].items())]
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
        panels = (("μ per tire", [f"mu_{w}" for w in TIRES], TIRES),
                  ("IM, front axle", [f"IM_front_CB{i}" for i in range(1, 6)], [f"CB{i}" for i in range(1, 6)]),
                  ("IM, rear axle", [f"IM_rear_CB{i}" for i in range(1, 6)], [f"CB{i}" for i in range(1, 6)]))
        for ax, (title, keys, labels) in zip(axes, panels):
            data = [[r[k] for r in rows] for k in keys]
            ax.hist(data, bins=max(5, min(30, len(rows) // 3)), label=labels, histtype="step")
            for (code, value), style in zip(CODE_VALUES.items(), ("--", ":")):
                ax.axvline(value, color="k", ls=style, lw=0.9, label=f"{value:g} ({code})")
            for k, lab in zip(keys, labels):
                ax.axvline(entry[k]["fractile_95"], lw=0.6, alpha=0.6)
            ax.set_title(title)
            ax.set_xlabel("impact factor [-] (thin lines: 95 % fractiles)")
            ax.set_ylabel("profiles")
            ax.legend(fontsize="x-small")
        fig.suptitle(f"road roughness: {entry['profiles']} profiles" + ("" if name == "all" else f" ({name})"))
        fig.subplots_adjust(left=0.05, right=0.99, bottom=0.13, top=0.86, wspace=0.25)
        path = Path(out_dir) / ("roughness.png" if name == "all" else f"roughness_{len(paths)}.png")
        fig.savefig(path, dpi=110, pil_kwargs={"compress_level": 1})  # as the run's plots (report._save)
        plt.close(fig)
        paths.append(path)
    return paths
