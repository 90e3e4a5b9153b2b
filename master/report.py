"""Writing a crossing's results: time histories (CSV), the JSON summary and the plots."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from vehicle_fmu.params import N_CB, WHEELS

from .impact import History


def run_summary(sc, factors, steps, wall_time, mode, extra=None, error=None):
    """The JSON summary of one run (``mbej-cosim run --json``; a study point adds to it).

    Parameters
    ----------
    sc : Scenario
    factors : dict or None
        `master.impact.evaluate` of the run (None when it failed).
    steps : int
        Steps taken (internal steps monolithic, communication steps co-simulated).
    wall_time : float
        Wall time of the run's time loop [s].
    mode : str
        "monolithic" or "co-simulation (<algorithm>)".
    extra : dict, optional
        Co-simulation keys (algorithm, communication_step, extrapolation, iterations, ...).
    error : str, optional
        Why the run failed.
    """
    summary = dict(factors or {})
    summary.update({"stop_time": sc.stop_time, "steps": steps, "wall_time_s": wall_time, "mode": mode})
    summary.update(extra or {})
    summary["scenario"] = dataclasses.asdict(sc)
    if error is not None:
        summary["error"] = error
    return summary


def write_csv(path, h: History):
    """Time histories, one row per recorded instant, SI units in the header."""
    cols = {"t_s": h.t, "z_front_m": h.z_front, "z_rear_m": h.z_rear}
    for k, w in enumerate(WHEELS):
        cols[f"F_{w}_N"] = h.F_tire[:, k]
    for k, w in enumerate(WHEELS):
        for i in range(N_CB):
            cols[f"F_{w}_{i + 1}_N"] = h.F_beam[:, k, i]
    for k, w in enumerate(WHEELS):
        cols[f"y_w_{w}_m"] = h.y_w[:, k]
    for k, w in enumerate(WHEELS):
        cols[f"acc_w_{w}_m_s2"] = h.acc_w[:, k]
    for k, w in enumerate(WHEELS):
        cols[f"a_{w}_m"] = h.a_patch[:, k]
    for i in range(N_CB):
        cols[f"y_mon_{i + 1}_m"] = h.y_mon[:, i]
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


def write_json(path, summary):
    Path(path).write_text(json.dumps(summary, indent=2) + "\n")


def plot_crossing(out_dir, h: History, W, title=""):
    """Plots against vehicle position: tire loads with the joint marked, wheel displacements and
    accelerations, centre-beam displacements, contact force on each centre beam.  Returns paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    paths = []
    z_of = [h.z_front, h.z_front, h.z_rear, h.z_rear]

    def joint(ax):
        ax.axvspan(0.0, W, color="0.85", zorder=0, label="joint")

    fig, ax = plt.subplots(figsize=(8, 4.5))
    joint(ax)
    for k, w in enumerate(WHEELS):
        ax.plot(z_of[k], h.F_tire[:, k] / 1e3, label=w, lw=1)
    ax.set_xlabel("wheel position z [m] (joint from 0 to W)")
    ax.set_ylabel("tire force [kN]")
    ax.set_title(f"Tire loads {title}")
    ax.legend(ncol=5, fontsize="small")
    ax.set_xlim(-1.5, W + 2.0)
    paths.append(out_dir / "tire_loads.png")
    fig.tight_layout(); fig.savefig(paths[-1], dpi=120); plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, w in enumerate(WHEELS):
        axes[0].plot(z_of[k], h.y_w[:, k] * 1e3, label=w, lw=1)
        axes[1].plot(z_of[k], h.acc_w[:, k], label=w, lw=1)
    for ax in axes:
        joint(ax)
    axes[0].set_ylabel("wheel displacement [mm]")
    axes[1].set_ylabel("wheel acceleration [m/s²]")
    axes[1].set_xlabel("wheel position z [m]")
    axes[0].legend(ncol=4, fontsize="small")
    axes[0].set_xlim(-1.5, W + 2.0)
    paths.append(out_dir / "wheels.png")
    fig.tight_layout(); fig.savefig(paths[-1], dpi=120); plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i in range(N_CB):
        ax.plot(h.t, -h.y_mon[:, i] * 1e3, label=f"CB{i + 1}", lw=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("centre-beam deflection at monitor point [mm, down +]")
    ax.legend(ncol=5, fontsize="small")
    paths.append(out_dir / "beam_displacements.png")
    fig.tight_layout(); fig.savefig(paths[-1], dpi=120); plt.close(fig)

    fig, axes = plt.subplots(N_CB, 1, figsize=(8, 9), sharex=True)
    for i in range(N_CB):
        for k, w in enumerate(WHEELS):
            axes[i].plot(h.t, h.F_beam[:, k, i] / 1e3, label=w, lw=1)
        axes[i].set_ylabel(f"CB{i + 1} [kN]")
    axes[0].legend(ncol=4, fontsize="small")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("Contact force on each centre beam")
    paths.append(out_dir / "beam_contact_forces.png")
    fig.tight_layout(); fig.savefig(paths[-1], dpi=120); plt.close(fig)
    return paths


def write_outputs(out_dir, h: History, ref: History, summary, W, title=""):
    """Everything for one run into out_dir: crossing.csv, reference.csv, summary.json, plots."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_csv(out_dir / "crossing.csv", h)
    if ref is not None:
        write_csv(out_dir / "reference.csv", ref)
    write_json(out_dir / "summary.json", summary)
    if len(h.t) > 1:
        plot_crossing(out_dir, h, W, title)
