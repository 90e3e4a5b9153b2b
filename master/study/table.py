"""The table of a study: CSV columns, rows and the readable summary."""
from __future__ import annotations

import csv

from master.coupling.contract import N_CB, WHEELS

from master.study.plan import unit


def table_columns(points):
    """CSV columns: study, every swept parameter (with unit), mu, IM, peaks, wall time, status."""
    names = []
    for p in points:
        for n in p["params"]:
            if n not in names:
                names.append(n)
    cols = ["study"] + [f"{n} [{unit(n)}]" for n in names]
    cols += [f"mu_{w}" for w in WHEELS]
    cols += [f"IM_{ev}_CB{i}" for ev in ("front", "rear") for i in range(1, N_CB + 1)]
    cols += [f"F_peak_{w} [kN]" for w in WHEELS]
    cols += [f"y_peak_{ev}_CB{i} [mm]" for ev in ("front", "rear") for i in range(1, N_CB + 1)]
    cols += ["fatigue_damage", "fatigue_range [MPa]", "fatigue_weld"]
    cols += ["wall_time_s", "reference_wall_time_s", "status"]
    return names, cols


def table_rows(points):
    names, cols = table_columns(points)
    rows = []
    for p in points:
        row = [p["study"]] + [p["params"].get(n, "") for n in names]
        ok = p["status"] == "ok"
        row += [p["mu"][w] if ok else "" for w in WHEELS]
        row += [p["IM"][ev][i] if ok else "" for ev in ("front", "rear") for i in range(N_CB)]
        row += [p["peak_tire_force"][w] / 1e3 if ok else "" for w in WHEELS]
        row += [p["peak_beam_deflection"][ev][i] * 1e3 if ok else "" for ev in ("front", "rear")
                for i in range(N_CB)]
        g = (p.get("fatigue") or {}).get("governing") if ok else None
        row += [g["damage"], g["max_stress_range"] / 1e6, f"XB{g['xb']}/CB{g['cb']}"] if g else ["", "", ""]
        row += [p.get("wall_time_s", ""), p.get("reference_wall_time_s", ""), p["status"]]
        rows.append(row)
    return cols, rows


def write_study_csv(path, points):
    cols, rows = table_rows(points)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for row in rows:
            w.writerow([repr(x) if isinstance(x, float) else x for x in row])


def format_study_table(points):
    lines = [f"{'study':<10}{'parameters':<26}{'mu_FL':>7}{'mu_RL':>7}{'IM_F max':>9}{'IM_R max':>9}"
             f"{'wall [s]':>9}  status"]
    for p in points:
        par = ", ".join(f"{k}={v}" for k, v in p["params"].items())
        if p["status"] == "ok":
            nums = (f"{p['mu']['FL']:>7.3f}{p['mu']['RL']:>7.3f}{max(p['IM']['front']):>9.3f}"
                    f"{max(p['IM']['rear']):>9.3f}{p['wall_time_s']:>9.2f}  ok")
        else:
            nums = f"{'':>41}  {p['status']}"
        lines.append(f"{p['study']:<10}{par:<26}{nums}")
    return "\n".join(lines)
