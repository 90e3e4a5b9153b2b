"""Plots of a parametric study in the style of a paper's parameter figures (matplotlib, Agg).

One figure per study: (a) mu of the front-left and rear-left wheels, (b) IM of each centre beam
for the front axle, (c) the same for the rear axle, all against the swept parameter, with the
code values 0.3 (JTG D60 / EN 1991-2) and 0.75 (AASHTO LRFD) drawn, and (d) where the points
carry it, the fatigue damage per crossing of the governing weld.  A grid study is plotted
against its first parameter, one figure per combination of the others (at most 12).
"""
from __future__ import annotations

import os
import re
from pathlib import Path

from master.coupling.contract import N_CB

from master.evaluation.impact import CODE_VALUES

_LABELS = {"speed": "speed v [km/h]", "gap": "gap width B [mm]", "k1": "bearing stiffness k1 [kN/mm]",
           "position": "vehicle position p [-]", "wheel_x": "left-rear wheel path x [m]"}
MAX_FIGURES = 12  # figures per grid study


def _codes(ax):
    for (name, value), style in zip(CODE_VALUES.items(), ("--", ":")):
        ax.axhline(value, color="k", ls=style, lw=0.9, label=f"{value:g} ({name})")


def _figure(path, x_name, pts, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [p for p in pts if p["status"] == "ok"]
    if not pts:
        return None
    x = [p["params"][x_name] for p in pts]
    fat = [(p.get("fatigue") or {}).get("governing") for p in pts]
    with_fatigue = all(g is not None for g in fat)
    fig, axes = plt.subplots(1, 4 if with_fatigue else 3, figsize=(17 if with_fatigue else 13, 4.2), sharex=True)
    ax = axes[0]
    for w, m in (("FL", "o"), ("RL", "s")):
        ax.plot(x, [p["mu"][w] for p in pts], marker=m, label=f"{w} wheel")
    ax.set_ylabel("tire load impact factor μ [-]")
    ax.set_title("(a) μ, left wheels")
    for ax, ev, tag in ((axes[1], "front", "(b)"), (axes[2], "rear", "(c)")):
        for i in range(N_CB):
            ax.plot(x, [p["IM"][ev][i] for p in pts], marker="os^vD"[i], ms=4, label=f"CB{i + 1}")
        ax.set_ylabel("CB displacement impact factor IM [-]")
        ax.set_title(f"{tag} IM, {ev} axle")
    for ax in axes[:3]:
        _codes(ax)
    if with_fatigue:
        ax = axes[3]
        ax.semilogy(x, [max(g["damage"], 1e-30) for g in fat], marker="o", label="governing weld")
        for xi, g in zip(x, fat):
            ax.annotate(f"XB{g['xb']}/CB{g['cb']}", (xi, max(g["damage"], 1e-30)), fontsize=6,
                        textcoords="offset points", xytext=(0, 4), ha="center")
        ax.set_ylabel("weld damage per crossing [-]")
        ax.set_title("(d) fatigue, governing weld")
    for ax in axes:
        ax.set_xlabel(_LABELS.get(x_name, x_name))
        ax.grid(True, lw=0.3)
        ax.legend(fontsize="x-small")
    fig.suptitle(title)
    # fixed margins, not tight_layout: the labels are known, and tight_layout draws the figure once
    # more to measure them (0.35 of a figure's 1.1 s)
    fig.subplots_adjust(left=0.045 if with_fatigue else 0.06, right=0.995, bottom=0.12, top=0.86, wspace=0.28)
    # as the run's plots (report._save); whole or not at all: a worker ended by Ctrl-C while it draws
    # leaves no half file (`EarlyPlots.cancel`)
    part = Path(f"{path}.part")
    try:
        fig.savefig(part, format="png", dpi=120, pil_kwargs={"compress_level": 1})
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
        plt.close(fig)
    return path


class EarlyPlots:
    """Each study's figures drawn as soon as its points are done (`execute.run_points`'
    ``on_study``), on the local pool's workers, between the crossings left (4 figures of ~0.7 s
    each were drawn after the last crossing of ``study all``: one worker idle, the other drawing);
    `paths` waits for them.  Ctrl-C cancels those not begun."""

    def __init__(self, out_dir, submit):
        self._out, self._submit, self._futures = Path(out_dir), submit, []

    def study_done(self, name, points):
        for job in _figure_jobs(self._out, points):
            self._futures.append(self._submit(_figure, *job))

    def paths(self):
        """The figures drawn (in the studies' order); the first failure raised."""
        return [path for path in (f.result() for f in self._futures) if path is not None]

    def cancel(self):
        """Cancel the figures not begun (one being drawn ends with its worker, leaving no file:
        `_figure` writes whole files); returns the paths of those drawn already."""
        for f in self._futures:
            f.cancel()
        return [f.result() for f in self._futures
                if f.done() and not f.cancelled() and f.exception() is None and f.result() is not None]


def _slug(text):
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", text)


def plot_studies(out_dir, points, submit=None):
    """Draw one figure per study (see module doc) into ``out_dir``; returns the paths.  ``submit``
    (``submit(fn, *args) -> Future``, a local pool's: the workers write to this file system) draws
    the figures on the pool's workers, side by side (matplotlib ~1 s a figure; the crossings' own
    start-up imports none of it); without, here one after the other."""
    jobs = list(_figure_jobs(Path(out_dir), points))
    if submit is None:
        done = [_figure(*job) for job in jobs]
    else:
        done = [f.result() for f in [submit(_figure, *job) for job in jobs]]
    return [path for path in done if path is not None]


def _figure_jobs(out_dir, points):
    """(path, x_name, points, title) of each figure."""
    studies = {}
    for p in points:
        studies.setdefault(p["study"], []).append(p)
    for name, pts in studies.items():
        x_name = next(iter(pts[0]["params"]))
        groups = {}
        for p in pts:
            rest = tuple((k, v) for k, v in p["params"].items() if k != x_name)
            groups.setdefault(rest, []).append(p)
        for rest, g in list(groups.items())[:MAX_FIGURES]:
            tag = ",".join(f"{k}={v}" for k, v in rest)
            stem = _slug(f"study_{name}" + (f"_{tag}" if tag else ""))
            yield out_dir / f"{stem}.png", x_name, g, f"study {name}" + (f" ({tag})" if tag else "")
