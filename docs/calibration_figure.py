"""The figure and the study trends of docs/calibration.md.

The figure: each fit's model values of the 16 figures of scenarios/study_all.toml beside the study's,
the tolerances as error bars, from the fit.json files the fits wrote (their commands are in
docs/calibration.md):

    python docs/calibration_figure.py figure docs/calibration.png LABEL=DIR/fit.json [LABEL=DIR/fit.json ...]

The trends: the parametric studies of docs/model.md §6 at a fit's optimum, and the study's reported
behaviour checked on them (the checks are listed in docs/calibration.md, "Checks of the study's
behaviour"):

    mbej-cosim study all --monolithic --no-fatigue --scenario DIR/optimum.toml --workers 2 --no-plots --out DIR/studies
    python docs/calibration_figure.py trends DIR/studies/study.json
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # master.fit.where_on_joint, from a source tree

LIMIT_IM = 0.58   # the study's conclusions: the largest IM over all its studies [-]
TOL_MU, TOL_IM = 0.03, 0.05  # the tolerances of scenarios/study_all.toml: "about equal" within one [-]


def figure(out_png, *fits):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    runs = []
    for spec in fits:
        label, _, path = spec.partition("=")
        best = json.loads(Path(path).read_text())["results"][0]
        runs.append((label, best))
    rows = runs[0][1]["targets"]
    x = np.arange(len(rows))
    width = 0.8 / (len(runs) + 1)
    fig, ax = plt.subplots(figsize=(15, 5.2))
    ax.bar(x, [t["target"] for t in rows], width, yerr=[t["tol"] for t in rows], capsize=2, color="0.55",
           label="study (error bar: tolerance)")
    for k, (label, best) in enumerate(runs):
        ax.bar(x + (k + 1) * width, [np.nan if t["model"] is None else t["model"] for t in best["targets"]],
               width, label=f"{label} (cost {best['cost']:.3g})")
    ax.set_xticks(x + width * len(runs) / 2, [t["label"] for t in rows], rotation=40, ha="right",
                  fontsize="small")
    for k in range(1, len(rows) // 4):
        ax.axvline(4 * k - 0.5 + width * len(runs) / 2, color="k", lw=0.5)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylabel("impact factor [-]")
    ax.set_title("The study's 16 figures at their conditions and the model at each fit's optimum (monolithic)")
    ax.legend(fontsize="x-small", ncol=2)
    ax.grid(True, axis="y", lw=0.3)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    print(f"wrote {out_png}")


def _series(points, study):
    pts = [p for p in points if p["study"] == study and p["status"] == "ok"]
    name = next(iter(pts[0]["params"]))
    return name, pts


def trends(study_json):
    from master.fit import where_on_joint

    points = json.loads(Path(study_json).read_text())["points"]
    # the basic point: the gap study's at 60 mm (the other studies' base values may be fitted: speed, k1)
    basic = next(p for p in points if p["study"] == "gap" and p["params"]["gap"] == 60)
    by = {}
    for study in ("positions", "speed", "gap", "k1"):
        name, pts = _series(points, study)
        by[study] = pts
        print(f"{study} ({name} = {' '.join(str(p['params'][name]) for p in pts)})")
        for label, get in (("mu_FL", lambda p: p["mu"]["FL"]), ("mu_RL", lambda p: p["mu"]["RL"]),
                           ("IM_front_CB1", lambda p: p["IM"]["front"][0]),
                           ("IM_rear_CB1", lambda p: p["IM"]["rear"][0])):
            print(f"  {label:<13}" + " ".join(f"{get(p):6.2f}" for p in pts))
    speed, gap = by["speed"], by["gap"]

    def at(pts, name, value):
        return next(p for p in pts if p["params"][name] == value)

    def argmax(pts, get, name):
        return max(pts, key=get)["params"][name]

    w = max(("FL", "FR", "RL", "RR"), key=lambda w: basic["mu"][w])
    z = basic["peak_tire_position"][w]
    j = basic["scenario"]["joint"]
    where = where_on_joint(z, j["B"], j["BZ"])
    im_all = max((p["IM"][ev][0], p["study"], p["params"], ev) for p in points if p["status"] == "ok"
                 for ev in ("front", "rear"))
    fmu, fim = basic["mu"]["FL"], basic["IM"]["front"][0]
    fim_rear = basic["IM"]["rear"][0]
    im_120, im_80 = at(speed, "speed", 120)["IM"]["front"][0], at(gap, "gap", 80)["IM"]["front"][0]
    mu_pos = max(p["mu"]["FL"] for p in by["positions"])
    im_pos = max(p["IM"]["front"][0] for p in by["positions"])
    mu = {(name, v, w): at(pts, name, v)["mu"][w] for name, pts, vals in (("speed", speed, (120,)), ("gap", gap, (80,)))
          for v in vals for w in ("FL", "RL")}
    top = {(name, w): max(p["mu"][w] for p in pts) for name, pts in (("speed", speed), ("gap", gap)) for w in ("FL", "RL")}

    def rises(name, value):  # mu FL and RL rise from basic by more than a tolerance and are the study's largest (0.01)
        return all(mu[name, value, w] - basic["mu"][w] > TOL_MU and mu[name, value, w] >= top[name, w] - 0.01
                   for w in ("FL", "RL"))

    checks = [
        ("IM CB1 front above mu front by more than a tolerance (basic; study 0.42, 0.23)", fim - fmu > TOL_IM,
         f"{fim:.2f} vs {fmu:.2f}"),
        ("IM CB1 front above rear by more than a tolerance (basic; study 0.42, 0.26)", fim - fim_rear > TOL_IM,
         f"{fim:.2f} vs {fim_rear:.2f}"),
        ("mu FL, RL rise from basic to 120 km/h by more than a tolerance, the largest of the speed study there "
         "(study +0.10)", rises("speed", 120),
         f"FL {basic['mu']['FL']:.2f} -> {mu['speed', 120, 'FL']:.2f} (largest {top['speed', 'FL']:.2f}), "
         f"RL {basic['mu']['RL']:.2f} -> {mu['speed', 120, 'RL']:.2f} (largest {top['speed', 'RL']:.2f})"),
        ("mu FL, RL rise from 60 to 80 mm by more than a tolerance, the largest of the gap study there (study +0.11)",
         rises("gap", 80),
         f"FL {basic['mu']['FL']:.2f} -> {mu['gap', 80, 'FL']:.2f} (largest {top['gap', 'FL']:.2f}), "
         f"RL {basic['mu']['RL']:.2f} -> {mu['gap', 80, 'RL']:.2f} (largest {top['gap', 'RL']:.2f})"),
        ("IM CB1 front rises from basic to 120 km/h by more than a tolerance (study +0.13)", im_120 - fim > TOL_IM,
         f"{fim:.2f} -> {im_120:.2f}"),
        ("IM CB1 front rises from 60 to 80 mm by more than a tolerance (study +0.24)", im_80 - fim > TOL_IM,
         f"{fim:.2f} -> {im_80:.2f}"),
        ("the largest mu front and IM CB1 front over the 8 positions within a tolerance of basic (study +0.00, +0.01)",
         mu_pos - fmu <= TOL_MU and abs(im_pos - fim) <= TOL_IM, f"mu {mu_pos:.2f}, IM {im_pos:.2f}"),
        ("the largest tire load (basic) on the deck behind the joint", where.startswith("exit deck"),
         f"{w} at z = {z:.3f} m: {where}"),
        (f"the largest IM CB1 over all studies at most {LIMIT_IM} (conclusions)", im_all[0] <= LIMIT_IM,
         f"{im_all[0]:.2f} ({im_all[3]}, {im_all[1]} {im_all[2]})"),
    ]
    print("checks of the study's behaviour:")
    for text, ok, detail in checks:
        print(f"  [{'x' if ok else ' '}] {text}: {detail}")
    print(f"  {sum(ok for _, ok, _ in checks)} of {len(checks)} hold")


if __name__ == "__main__":
    modes = {"figure": figure, "trends": trends}
    if len(sys.argv) < 3 or sys.argv[1] not in modes:
        sys.exit(__doc__)
    modes[sys.argv[1]](*sys.argv[2:])
