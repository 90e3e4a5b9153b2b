"""What a fit reports (`master.fit.fitter`): the optimum as a scenario file, the picture at each condition
(where the largest tire load falls, the per-beam deflections and amplification), the text table and
the figure."""
from __future__ import annotations


import numpy as np

from master.coupling.contract import N_CB, WHEELS

from master.fit.result import FitResult
from master.fit.targets import target_value
from master.inputs.scenario import ScenarioInput
from master.study.plan import point_input



def optimum_scenario(base: ScenarioInput, result: FitResult):
    """The Scenario of a fit's optimum."""
    return point_input(base, result.params).build()


def scenario_toml(sc, header=""):
    """A scenario file (TOML, SI) that builds exactly ``sc`` (every parameter written out)."""
    import dataclasses

    def fmt(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, int):
            return str(v)
        return repr(float(v))

    lines = [f"# {line}" for line in header.splitlines()] + [""] if header else []
    for table, obj in (("vehicle", sc.vehicle), ("joint", sc.joint), ("fatigue", sc.fatigue)):
        lines.append(f"[{table}]")
        lines += [f"{f.name} = {fmt(getattr(obj, f.name))}" for f in dataclasses.fields(obj)]
        lines.append("")
    if sc.road.rough:  # the road's keys as resolved (a measured profile: its file and the cut's lengths)
        lines.append("[road]")
        spec = sc.road.spec
        keep = (("length_before", "length_after", "taper", "dx") if sc.road.file
                else [f.name for f in dataclasses.fields(spec)])
        lines += [f"{name} = {fmt(getattr(spec, name))}" for name in keep]
        if sc.road.file:
            lines.append(f"file = {fmt(sc.road.file)}")
        lines.append("")
    lines.append("[run]")
    for f in dataclasses.fields(sc):
        if f.name in ("vehicle", "joint", "fatigue", "road"):
            continue
        v = getattr(sc, f.name)
        if v is None:
            continue
        if f.name == "belt":
            v = "on" if v else "off"
        lines.append(f"{f.name} = {fmt(v)}")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------- picture
def where_on_joint(z, B, BZ):
    """Where a tire at z [m] stands (docs/model.md §1): 'approach deck', 'gap n', 'CB i' or 'exit
    deck', with the distance from the joint off it."""
    W = (N_CB + 1) * B + N_CB * BZ
    if z < 0.0:
        return f"approach deck, {-z:.3f} m before the joint"
    if z >= W:
        return f"exit deck, {z - W:.3f} m behind the joint"
    n = int(z // (B + BZ))
    return f"gap {n + 1}" if z - n * (B + BZ) < B else f"CB{n + 1}"


def _point_picture(p):
    """What a point shows beyond its targets: the largest tire load and where it fell, the peak
    deflection of CB1..CB5 [m, down +], IM, and the per-beam amplification A and load factor L
    (`master.evaluation.impact`), front and rear."""
    mu, j = p["mu"], p["scenario"]["joint"]
    w = max((w for w in WHEELS if mu.get(w) is not None), key=lambda w: mu[w], default=None)
    z = (p.get("peak_tire_position") or {}).get(w) if w else None
    ba = p.get("beam_amplification") or {}
    return {"largest_tire_load": {"wheel": w, "mu": mu.get(w) if w else None, "z": z,
                                  "where": where_on_joint(z, j["B"], j["BZ"]) if z is not None else None},
            "peak_deflection": p["peak_beam_deflection"], "IM": p["IM"],
            "amplification": ba.get("factor"), "load_factor": ba.get("load_factor"),
            "pulse_duration": ba.get("pulse_duration")}


def picture(condition, points):
    """The qualitative picture of a parameter point at ``condition`` from its point summaries
    (docs/calibration.md): `_point_picture` of a single point; for a condition over a study, the
    swept values with mu_FL, mu_RL, IM_front_CB1 and IM_rear_CB1 at each (its trend) and the
    picture of the point where IM_front_CB1 is largest.  None if a point failed."""
    if not points or any(p.get("status") != "ok" for p in points):
        return None
    if not condition.largest_over:
        return _point_picture(points[0])
    trend = {"swept": condition.swept, "values": [p["params"][condition.swept] for p in points]}
    for name in ("mu_FL", "mu_RL", "IM_front_CB1", "IM_rear_CB1"):
        trend[name] = [target_value(p, name) for p in points]
    k = int(np.argmax([v if v is not None else -np.inf for v in trend["IM_front_CB1"]]))
    return {"trend": trend, "at_largest_IM_front_CB1": {condition.swept: trend["values"][k],
                                                        **_point_picture(points[k])}}


def _fmt_list(values, scale=1.0, fmt=".2f"):
    return " ".join("n/a" if v is None else format(v * scale, fmt) for v in values)


def format_picture(pic):
    """Lines of a fit's picture (`picture` per condition)."""
    out = []
    for name, c in pic.items():
        if c is None:
            out.append(f"  {name}: a point failed")
            continue
        if "trend" in c:
            tr = c["trend"]
            out.append(f"  {name}: over {tr['swept']} = {_fmt_list(tr['values'], fmt='g')}")
            for key in ("mu_FL", "mu_RL", "IM_front_CB1", "IM_rear_CB1"):
                out.append(f"    {key:<13} {_fmt_list(tr[key])}")
            c = c["at_largest_IM_front_CB1"]
            out.append(f"    at its largest IM_front_CB1 ({tr['swept']} = {c[tr['swept']]}):")
        else:
            out.append(f"  {name}:")
        lt = c["largest_tire_load"]
        if lt["wheel"] is not None:
            z = "n/a" if lt["z"] is None else f"{lt['z']:.3f} m ({lt['where']})"
            out.append(f"    largest tire load {lt['wheel']} (mu {lt['mu']:.3f}) at z = {z}")
        for ev in ("front", "rear"):
            line = f"    {ev:<5} y_max [mm] {_fmt_list(c['peak_deflection'][ev], 1e3)}   IM {_fmt_list(c['IM'][ev])}"
            if c.get("amplification"):
                line += f"   A {_fmt_list(c['amplification'][ev])}   L {_fmt_list(c['load_factor'][ev])}"
            out.append(line)
    return out


def format_fit(results, targets):
    """Readable report of the fits (best first): per fit its values, the cost per condition, the
    targets; for the best fit the picture at each condition."""
    out = []
    for k, r in enumerate(results):
        head = "best fit" if k == 0 else "other fit"
        fixed = ", ".join(f"{n} = {v}" for n, v in r.fixed.items())
        out.append(f"{head}{' (' + fixed + ')' if fixed else ''}: cost {r.cost:.4g} (sum of squared residuals), "
                   f"{r.evaluations} parameter points; {r.status}")
        if r.start:
            out.append("  started from " + ", ".join(f"{n} = {v:.6g}" for n, v in r.start["x"].items())
                       + f" (cost {r.start['cost']:.4g}, the best of {r.start.get('starts', 1)} start(s))")
        for f in r.free:
            se = r.standard_error[f.name]
            at_bound = min(abs(r.x[f.name] - f.lo), abs(r.x[f.name] - f.hi)) < 1e-6 * (f.hi - f.lo)
            bound = " (at a bound)" if at_bound else ""
            out.append(f"  {f.name:<18} = {r.x[f.name]:>12.6g}  +- {se:.3g}   [{f.lo:g}, {f.hi:g}]{bound}")
        if len(r.free) > 1:
            out.append("  correlation: " + "; ".join(
                f"{a.name}/{b.name} {r.correlation[i][j]:+.2f}" for i, a in enumerate(r.free)
                for j, b in enumerate(r.free) if j > i))
        if len(r.cost_by_condition) > 1:
            out.append("  cost per condition: " + ", ".join(f"{c} {v:.3g}" for c, v in r.cost_by_condition.items()))
        width = max([16] + [len(t["label"]) + 2 for t in r.targets])
        out.append(f"  {'target':<{width}}{'target':>9}{'tol':>8}{'model':>9}{'residual':>10}")
        for t in r.targets:
            model = "failed" if t["model"] is None else f"{t['model']:.4f}"
            note = "" if t["met"] else ("   cannot meet" if t["movable"] else "   no parameter can move it")
            if t["met"] and not t["movable"]:
                note = "   (no parameter moves it)"
            if t["movable"] is None:  # no continuous parameter: a single evaluation
                note = "" if t["met"] else "   not met"
            out.append(f"  {t['label']:<{width}}{t['target']:>9.4f}{t['tol']:>8.3f}{model:>9}{t['residual']:>10.2f}"
                       f"{note}")
        met = sum(t["met"] for t in r.targets)
        out.append(f"  {met} of {len(r.targets)} targets met")
        if k == 0 and r.picture:
            out.append("  at the optimum (y_max: peak CB deflection at the monitor point; A, L: per-beam amplification "
                       "and load factor, 1 + IM = A L):")
            out += format_picture(r.picture)
        out.append("")
    return "\n".join(out)


def plot_fit(results, path):
    """Bar chart of each target against the model at each fit's optimum (error bars: the
    tolerances).  Returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [t["label"] for t in results[0].targets]
    fig, ax = plt.subplots(figsize=(1.6 + 1.1 * len(names), 4.6))
    x = np.arange(len(names))
    width = 0.8 / (len(results) + 1)
    ax.bar(x, [t["target"] for t in results[0].targets], width, yerr=[t["tol"] for t in results[0].targets],
           capsize=3, color="0.6", label="target")
    for k, r in enumerate(results):
        fixed = ", ".join(f"{n}={v}" for n, v in r.fixed.items())
        ax.bar(x + (k + 1) * width, [t["model"] if t["model"] is not None else np.nan for t in r.targets], width,
               label=f"fit{' ' + fixed if fixed else ''} (cost {r.cost:.3g})")
    ax.set_xticks(x + width * len(results) / 2, names, rotation=45 if len(names) > 6 else 0,
                  ha="right" if len(names) > 6 else "center", fontsize="small")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylabel("impact factor [-]")
    ax.legend(fontsize="small")
    ax.grid(True, axis="y", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
