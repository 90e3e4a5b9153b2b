"""Reporting a crossing for people: the table of a run summary, the CSV histories, the plots
(the summary itself is `master.evaluation.summary`'s)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from master.coupling.contract import N_CB, WHEELS

from master.evaluation.impact import CODE_VALUES, EVENTS
from master.coupling.history import History


def _f(x, fmt, scale=1.0):
    """``x * scale`` in the float format ``fmt`` (e.g. ">10.3f"), or "n/a" right-aligned in its width."""
    if x is not None:
        return format(x * scale, fmt)
    width = fmt.lstrip("<>^").split(".")[0]
    return format("n/a", f">{width}s")


def _vs(x, code):
    return "n/a" if x is None else ("above" if x > code else "below")


def format_run_table(summary):
    """Readable report: mu per tire and IM per centre beam against the code values (n/a: not
    recorded by the FMU)."""
    lines = []
    codes = "   ".join(f"{name} {val:.2f}" for name, val in CODE_VALUES.items())
    lines.append(f"Impact factors (code values: {codes})")
    lines.append("")
    lines.append(f"{'tire':<6}{'static [kN]':>12}{'peak [kN]':>11}{'mu':>8}   vs 0.30   vs 0.75")
    for w in WHEELS:
        mu = summary["mu"][w]
        lines.append(f"{w:<6}{_f(summary['static_tire_force'][w], '>12.2f', 1e-3)}"
                     f"{_f(summary['peak_tire_force'][w], '>11.2f', 1e-3)}{_f(mu, '>8.3f')}   "
                     f"{_vs(mu, 0.3):>7}   {_vs(mu, 0.75):>7}")
    lines.append("")
    ref = summary.get("reference", "run")
    source = (f"the {summary['scenario']['ref_speed_kmh']:g} km/h run" if ref == "run"
              else "the parked vehicle's static equilibrium, an axle over each CB axis")
    lines.append(f"y_s from {source}" + ("; IM_st: IM against the static reference" if "IM_static" in summary else ""))
    extra = "IM_st" if "IM_static" in summary else ""
    lines.append(f"{'beam':<6}{'axle':<7}{'y_s [mm]':>10}{'y_max [mm]':>12}{'IM':>8}   vs 0.30   vs 0.75{extra:>8}")
    for ev in EVENTS:
        for i in range(N_CB):
            im = summary["IM"][ev][i]
            st = f"{_f(summary['IM_static'][ev][i], '>8.3f')}" if extra else ""
            lines.append(f"CB{i + 1:<4}{ev:<7}{_f(summary['static_beam_deflection'][ev][i], '>10.3f', 1e3)}"
                         f"{_f(summary['peak_beam_deflection'][ev][i], '>12.3f', 1e3)}{_f(im, '>8.3f')}   "
                         f"{_vs(im, 0.3):>7}   {_vs(im, 0.75):>7}{st}")
    ims = [x for ev in EVENTS for x in summary["IM"][ev] if x is not None]
    if any(x < 0 for x in ims):   # a negative IM is not an error: say why where it is printed (issue 29)
        lines.append("IM < 0: the beam deflected less than under y_s: over each gap the tire's tread loses its support "
                     "and the tire sinks (about 7 mm), so the wheel bears less on the beam"
                     + (", and the slow reference run is itself dynamic" if ref == "run" else ""))
    amp = format_amplification(summary)
    if amp:
        lines += ["", amp]
    if "fatigue" in summary:
        lines += ["", format_fatigue(summary["fatigue"])]
    return "\n".join(lines)


def format_amplification(summary):
    """The per-beam amplification part of the table (master.evaluation.impact, docs/calibration.md; "" if the run
    has none): per CB and axle the peak contact force P, its pulse duration T, the static deflection y_st
    under the contact forces, the amplification A = y_max / y_st and the load factor L = y_st / y_s
    (1 + IM = A L)."""
    ba = summary.get("beam_amplification")
    if not ba or all(x is None for ev in EVENTS for x in ba["factor"][ev]):
        return ""
    lines = ["Per-beam amplification (A = y_max / y_st: the beam's response to the load it received; "
             "L = y_st / y_s: that load's static effect; 1 + IM = A L)",
             f"{'beam':<6}{'axle':<7}{'P [kN]':>9}{'T [ms]':>8}{'y_st [mm]':>11}{'A':>8}{'L':>8}"]
    for ev in EVENTS:
        for i in range(N_CB):
            lines.append(f"CB{i + 1:<4}{ev:<7}{_f(ba['peak_force'][ev][i], '>9.2f', 1e-3)}"
                         f"{_f(ba['pulse_duration'][ev][i], '>8.1f', 1e3)}"
                         f"{_f(ba['static_deflection'][ev][i], '>11.3f', 1e3)}{_f(ba['factor'][ev][i], '>8.3f')}"
                         f"{_f(ba['load_factor'][ev][i], '>8.3f')}")
    return "\n".join(lines)


def format_fatigue(fat):
    """The fatigue part of the table: per CB its governing weld, and the crossing's verdicts."""
    o = fat["options"]
    lines = [f"Fatigue of the CB/XB welds per crossing (EN 1993-1-9 category {o['detail_category']:g}, "
             f"cut-off {fat['delta_sigma_L'] / 1e6:.1f} MPa; AASHTO category {o['aashto_category']}, "
             f"threshold {fat['aashto_threshold'] / 1e6:.1f} MPa)",
             f"{'beam':<6}{'worst XB':>9}{'range [MPa]':>13}{'cycles':>8}{'damage':>11}{'to failure':>12}   AASHTO",
             f"{'':<6}{'':>9}{'':>13}{'':>8}{'':>11}{'[crossings]':>12}"]
    rng = np.array(fat["max_stress_range"])
    dmg = np.array(fat["damage"])
    for i in range(rng.shape[1]):
        j = int(np.argmax(dmg[:, i])) if dmg[:, i].max() > 0 else int(np.argmax(rng[:, i]))
        life = fat["crossings_to_failure"][j][i]
        lines.append(f"CB{i + 1:<4}{j + 1:>9}{rng[j, i] / 1e6:>13.1f}{fat['n_cycles'][j][i]:>8.1f}{dmg[j, i]:>11.2e}"
                     f"{'inf' if life is None else f'{life:.3g}':>12}   "
                     f"{'below (infinite life)' if fat['below_threshold'][j][i] else 'above'}")
    g = fat["governing"]
    lines.append(f"governing weld: XB {g['xb']} / CB {g['cb']}, range {g['max_stress_range'] / 1e6:.1f} MPa, "
                 f"damage {g['damage']:.2e} per crossing"
                 + ("" if g["crossings_to_failure"] is None else f", {g['crossings_to_failure']:.3g} crossings to failure")
                 + ("; every weld below the AASHTO threshold" if fat["infinite_life"] else ""))
    return "\n".join(lines)


def write_history_csv(path, h: History):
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
    """``summary`` as JSON at ``path``, whole or not at all (written beside it, then renamed)."""
    import os

    from master.evaluation.summary import json_safe

    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


# the left and right wheels of an axle carry (nearly) the same load: their curves lie on each other,
# so the right one is dashed and drawn over the left (issue 29: FL was hidden under FR)
WHEEL_STYLE = {"FL": "-", "FR": (0, (4, 3)), "RL": "-", "RR": (0, (4, 3))}


def _save(fig, path, left, bottom, top, right=0.98, hspace=None):
    """Write ``fig`` with these margins (figure fractions): fixed, not tight_layout's, which draws a
    figure once more to measure it (0.8 s of a run's 1.9 s of plots, over lines of ~10 000 points).
    The PNG's zlib level 1, not Pillow's 6: a run's six plots 1.0 -> 0.7 s, their files 15-20 %
    larger (the same pixels)."""
    import matplotlib.pyplot as plt
    fig.subplots_adjust(left=left, right=right, bottom=bottom, top=top, hspace=hspace)
    fig.savefig(path, dpi=120, pil_kwargs={"compress_level": 1})
    plt.close(fig)


CROSSING_FIGURES = ("tire_loads", "wheels", "beam_displacements", "beam_contact_forces")
FATIGUE_FIGURES = ("fatigue_damage", "fatigue_governing_stress")


def plot_crossing(out_dir, h: History, W, title="", figures=CROSSING_FIGURES):
    """Plots against vehicle position: tire loads with the joint marked, wheel displacements and
    accelerations, centre-beam displacements, contact force on each centre beam; ``figures``: those
    of `CROSSING_FIGURES` to draw (each is ``<name>.png``).  Returns paths."""
    import matplotlib
    matplotlib.use("Agg")

    out_dir = Path(out_dir)
    paths = []
    z_of = [h.z_front, h.z_front, h.z_rear, h.z_rear]

    def joint(ax):
        ax.axvspan(0.0, W, color="0.85", zorder=0, label="joint")

    if "tire_loads" in figures:
        _tire_loads(out_dir, h, W, title, paths, joint, z_of)
    if "wheels" in figures:
        _wheels(out_dir, h, W, paths, joint, z_of)
    if "beam_displacements" in figures:
        _beam_displacements(out_dir, h, paths)
    if "beam_contact_forces" in figures:
        _beam_contact_forces(out_dir, h, paths)
    return paths


def _tire_loads(out_dir, h, W, title, paths, joint, z_of):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    joint(ax)
    for k, w in enumerate(WHEELS):
        ax.plot(z_of[k], h.F_tire[:, k] / 1e3, label=w, lw=1, ls=WHEEL_STYLE[w])
    ax.set_xlabel("wheel position z [m] (joint from 0 to W)")
    ax.set_ylabel("tire force [kN]")
    ax.set_title(f"Tire loads {title}")
    ax.legend(ncol=5, fontsize="small")
    ax.set_xlim(-1.5, W + 2.0)
    paths.append(out_dir / "tire_loads.png")
    _save(fig, paths[-1], left=0.08, bottom=0.11, top=0.93)


def _wheels(out_dir, h, W, paths, joint, z_of):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, w in enumerate(WHEELS):
        axes[0].plot(z_of[k], h.y_w[:, k] * 1e3, label=w, lw=1, ls=WHEEL_STYLE[w])
        axes[1].plot(z_of[k], h.acc_w[:, k], label=w, lw=1, ls=WHEEL_STYLE[w])
    for ax in axes:
        joint(ax)
    axes[0].set_ylabel("wheel displacement [mm]")
    axes[1].set_ylabel("wheel acceleration [m/s²]")
    axes[1].set_xlabel("wheel position z [m]")
    axes[0].legend(ncol=4, fontsize="small")
    axes[0].set_xlim(-1.5, W + 2.0)
    paths.append(out_dir / "wheels.png")
    _save(fig, paths[-1], left=0.09, bottom=0.08, top=0.98, hspace=0.06)


def _beam_displacements(out_dir, h, paths):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i in range(N_CB):
        ax.plot(h.t, -h.y_mon[:, i] * 1e3, label=f"CB{i + 1}", lw=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("centre-beam deflection at monitor point [mm, down +]")
    ax.legend(ncol=5, fontsize="small")
    paths.append(out_dir / "beam_displacements.png")
    _save(fig, paths[-1], left=0.095, bottom=0.11, top=0.98)


def _beam_contact_forces(out_dir, h, paths):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(N_CB, 1, figsize=(8, 9), sharex=True)
    for i in range(N_CB):
        for k, w in enumerate(WHEELS):
            axes[i].plot(h.t, h.F_beam[:, k, i] / 1e3, label=w, lw=1, ls=WHEEL_STYLE[w])
        axes[i].set_ylabel(f"CB{i + 1} [kN]")
    axes[0].legend(ncol=4, fontsize="small")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("Contact force on each centre beam")
    paths.append(out_dir / "beam_contact_forces.png")
    _save(fig, paths[-1], left=0.09, bottom=0.06, top=0.95, hspace=0.08)


def plot_fatigue(out_dir, h: History, fat, title="", figures=FATIGUE_FIGURES):
    """Heat map (CB x crossbeam) of the damage per crossing, and the stress history of the
    governing weld; ``figures``: those of `FATIGUE_FIGURES` to draw.  Returns the paths."""
    import matplotlib
    matplotlib.use("Agg")

    out_dir = Path(out_dir)
    paths = []
    g = fat["governing"]
    if "fatigue_damage" in figures:
        paths.append(_fatigue_damage(out_dir, fat, g, title))
    if "fatigue_governing_stress" in figures:
        paths.append(_governing_stress(out_dir, h, g))
    return paths


def _fatigue_damage(out_dir, fat, g, title):
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Patch

    dmg = np.array(fat["damage"])                     # (n_xb, 5)
    fig, ax = plt.subplots(figsize=(8, 3.8))
    positive = dmg[dmg > 0]
    if positive.size:
        # a weld with no damage (a log scale has no 0): grey, and said in the legend
        cmap = plt.get_cmap("magma_r").with_extremes(bad="0.85")
        im = ax.imshow(np.ma.masked_less_equal(dmg.T, 0.0), aspect="auto", origin="lower", cmap=cmap,
                       norm=LogNorm(vmin=max(positive.min(), positive.max() * 1e-6), vmax=positive.max()))
        fig.colorbar(im, ax=ax, label="damage per crossing [-]")
        if (dmg <= 0).any():
            ax.legend(handles=[Patch(color="0.85", label="0: every range below the cut-off")], loc="lower right",
                      fontsize="small", framealpha=0.9)
    else:
        ax.imshow(np.zeros_like(dmg.T), aspect="auto", origin="lower", cmap="Greys", vmin=0, vmax=1)
        ax.text(0.5, 0.5, "no damage: every range below the cut-off", transform=ax.transAxes, ha="center")
    ax.set_xticks(range(dmg.shape[0]), [str(j + 1) for j in range(dmg.shape[0])])
    ax.set_yticks(range(dmg.shape[1]), [f"CB{i + 1}" for i in range(dmg.shape[1])])
    ax.set_xlabel("crossbeam (support bar)")
    ax.plot(g["xb"] - 1, g["cb"] - 1, "o", mfc="none", mec="tab:blue", ms=14)
    ax.set_title(f"Weld damage per crossing {title}")
    path = out_dir / "fatigue_damage.png"
    _save(fig, path, left=0.08, right=1.0, bottom=0.13, top=0.92)
    return path


def _governing_stress(out_dir, h, g):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(h.t, h.sigma[:, g["xb"] - 1, g["cb"] - 1] / 1e6, lw=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("nominal weld stress [MPa, tension +]")
    ax.set_title(f"Governing weld XB {g['xb']} / CB {g['cb']}: range {g['max_stress_range'] / 1e6:.1f} MPa")
    ax.grid(True, lw=0.3)
    path = out_dir / "fatigue_governing_stress.png"
    _save(fig, path, left=0.09, bottom=0.12, top=0.92)
    return path
