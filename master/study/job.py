"""The job of ``mbej-cosim study``: run the points, then write every file once.

``study_job(...) -> StudyJob``: `run_study` (points stored as they finish in ``out``), then
study.csv, study.json and the plots, each on its own (a file that cannot be written costs only
itself); the result says what was written, what failed and whether Ctrl-C came.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from master.evaluation.summary import json_safe
from master.study.execute import StudyResult, run_study
from master.study.plots import EarlyPlots, plot_studies
from master.study.table import write_study_csv


@dataclass
class StudyJob:
    """A study's result (`StudyResult`) and its files: written paths and [(what, reason)] failed."""

    result: StudyResult
    written: list
    failed: list

    @property
    def failed_points(self):
        return sum(p["status"] != "ok" for p in self.result.points)

    @property
    def exit_status(self):
        """0 done, 1 a point or a file failed, 130 Ctrl-C (the finished points are stored)."""
        if self.result.interrupted:
            return 130
        return 1 if self.failed_points or self.failed else 0


def study_job(specs, base, engine, fmus, executor, out=None, resume=False, progress=True, retry_failed=False,
              plots=True) -> StudyJob:
    """Run the study ``specs`` (`run_study`) and, with ``out``, write study.csv, study.json and (with
    ``plots``, unless interrupted) the plots there: on a local pool each study's as soon as its
    points are done (`EarlyPlots`), elsewhere all at the end."""
    early = (EarlyPlots(out, executor.submit) if out and plots and getattr(executor, "shares_files", False)
             else None)
    try:
        res = run_study(specs, base, engine, fmus, executor, out=out, resume=resume, progress=progress,
                        retry_failed=retry_failed, on_study=early.study_done if early is not None else None)
    except BaseException:
        if early is not None:
            early.cancel()
        raise
    written, failed = [], []
    if out:
        out = Path(out)
        for what, write in (("study.csv", lambda: write_study_csv(out / "study.csv", res.points)),
                            ("study.json", lambda: (out / "study.json").write_text(
                                json.dumps(json_safe({"points": res.points}), indent=1) + "\n"))):
            try:
                write()
                written.append(out / what)
            except OSError as exc:
                failed.append((what, exc.strerror or str(exc)))
        if early is not None and res.interrupted:
            written += early.cancel()  # the figures of the studies done before Ctrl-C
        if plots and not res.interrupted:
            try:
                # drawn meanwhile on a local pool's workers; here on any other executor (Dask: another host)
                written += early.paths() if early is not None else plot_studies(out, res.points)
            except (OSError, ValueError, RuntimeError) as exc:
                failed.append(("plots", getattr(exc, "strerror", None) or str(exc)))
    return StudyJob(res, written, failed)
