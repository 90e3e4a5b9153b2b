"""The job of ``mbej-cosim fit``: the fits, the co-simulated check of the optimum, the files.

``fit_job(...) -> FitJob``: `fit.run_fit` (evaluations stored as they finish), then, with a check
engine, the optimum run co-simulated beside its monolithic values, then fit.json, optimum.toml
and fit.png, each on its own; the result says what was written, what failed and where Ctrl-C
came (the fit: evaluations stored, resumable; the check: the fit complete).
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from master import fit
from master.fit.fitter import no_conflict
from master.process import interrupt
from master.study.plan import point_input
from master.evaluation.summary import json_safe


@dataclass
class FitJob:
    """What `fit_job` did."""

    results: list = field(default_factory=list)     # fit.FitResult, best first
    info: dict = field(default_factory=dict)        # crossings computed/reused, wall time ...
    report: dict | None = None                      # fit.json
    check: dict | None = None                       # the co-simulated check of the optimum
    written: list = field(default_factory=list)
    failed: list = field(default_factory=list)      # [(what, reason)]
    interrupted: str | None = None                  # "fit" or "check"

    @property
    def exit_status(self):
        if self.interrupted:
            return 130
        return 1 if self.failed else 0


def cosim_check(base, best, targets, conditions, engine):
    """The optimum of ``best`` run with the co-simulation ``engine`` at each of its conditions that
    is a single crossing (a condition over a study is not checked: its crossings are of the same
    kind): its target values beside the monolithic ones.  Stops at the first error or Ctrl-C."""
    from master.run.job import run_crossing
    from master.evaluation.summary import crossing_summary

    conditions = conditions or {fit.BASE: fit.Condition(fit.BASE)}
    mono = {t["label"]: t["model"] for t in best.targets}
    report = {"engine": engine.label, "error": None, "interrupted": False, "targets": {}}
    for c in conditions.values():
        if c.largest_over or not any(t.condition == c.name for t in targets):
            continue
        sc = point_input(base, no_conflict(best.params, c.points()[0])).build()
        summary = crossing_summary(run_crossing(sc, engine))
        if summary.get("interrupted"):
            summary["error"] = f"interrupted ({interrupt.cause()}) in the {summary['interrupted_part']}"
        for t in targets:
            if t.condition == c.name:
                report["targets"][t.label] = {
                    "cosim": fit.target_value(summary, t.name) if "error" not in summary else None,
                    "monolithic": mono.get(t.label)}
        if "error" in summary:
            report.update(error=f"condition {c.name}: {summary['error']}", interrupted=bool(summary.get("interrupted")))
            break
    return report


def fit_job(targets, frees, base, engine, fmus, executor, store, *, command, out=None, check_engine=None,
            conditions=None, **fit_options) -> FitJob:
    """Fit ``frees`` to ``targets`` at their ``conditions`` (`fit.run_fit` with ``fit_options``:
    progress, max_nfev, log, scan, sample, starts), check the optimum with ``check_engine`` (a
    co-simulation engine, or None) and, with ``out``, write fit.json, optimum.toml (the base
    condition's scenario; its header names ``command``) and fit.png there."""
    try:
        results, info = fit.run_fit(targets, frees, base, engine, fmus, executor, store, conditions=conditions,
                                    **fit_options)
    except KeyboardInterrupt:
        return FitJob(interrupted="fit")
    best = results[0]
    optimum = fit.optimum_scenario(base, best)
    check = cosim_check(base, best, targets, conditions, check_engine) if check_engine is not None else None
    report = {"targets_file": command.get("targets_file"), "command": command.get("line"),
              "conditions": {c.name: {"params": dict(c.params), "largest_over": c.largest_over,
                                      "values": list(c.values), "describe": c.describe()}
                             for c in (conditions or {}).values()},
              "results": [r.to_json() for r in results], **info,
              "optimum_scenario": dataclasses.asdict(optimum), "cosim_check": check}
    job = FitJob(results, info, report, check, interrupted="check" if check and check.get("interrupted") else None)
    if out:
        out = Path(out)
        header = f"optimum of {command.get('line', 'mbej-cosim fit')}\ncost {best.cost:.4g}"
        for what, text in (("fit.json", lambda: json.dumps(json_safe(report), indent=1) + "\n"),
                           ("optimum.toml", lambda: fit.scenario_toml(optimum, header))):
            try:
                (out / what).write_text(text())
                job.written.append(out / what)
            except OSError as exc:
                job.failed.append((what, exc.strerror or str(exc)))
        try:
            fit.plot_fit(results, out / "fit.png")
            job.written.append(out / "fit.png")
        except OSError as exc:
            job.failed.append(("fit.png", exc.strerror or str(exc)))
    return job
