"""A run's output files, and their paths checked before any work.

Checks: a folder (``--out DIR`` of run, study, fit) or a file (``export-ssp --out FILE``) must be
writable where it is, which is tried by creating (and removing) a file there, since permission
bits say nothing to root and nothing about a read-only file system; nothing is created by the
check itself.  Files: the histories as CSV (`write_run_files`), the crossing's plots drawn in a
second process (`PlotWorker`), JSON (`write_json_file`); each file that cannot be written is
named with its reason, the others are written anyway."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from master.inputs.scenario import ScenarioError


def _existing_ancestor(path: Path, option="--out", given=None):
    """The nearest folder of ``path`` (itself included) that exists; a dangling symbolic link on the
    way is refused (ScenarioError naming ``option``): the folders could not be made through it, and
    that was found only after the whole run, as "File exists"."""
    p = path.absolute()
    while not p.exists() and p != p.parent:
        if p.is_symlink():
            raise ScenarioError(f"{option} {given if given is not None else repr(str(path))}: {str(p)!r} is a "
                                f"dangling symbolic link (to {os.readlink(p)!r}, which does not exist); "
                                f"remove it or give another folder")
        p = p.parent
    return p


def _probe(folder: Path, option, given):
    try:
        fd, name = tempfile.mkstemp(prefix=".mbej-cosim-probe-", dir=folder)
    except OSError as exc:
        raise ScenarioError(f"{option} {given}: cannot write in {str(folder)!r}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(name)


def check_output_dir(path, option="--out"):
    """``path`` is a folder that exists and is writable, or can be created in a writable folder;
    ScenarioError naming ``option`` otherwise.  Returns the Path."""
    if not str(path):
        raise ScenarioError(f"{option}: an empty path was given (name a folder; '.' is this one)")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ScenarioError(f"{option} {str(path)!r}: exists and is not a directory")
    base = _existing_ancestor(p, option, repr(str(path)))
    if not base.is_dir():
        raise ScenarioError(f"{option} {str(path)!r}: {str(base)!r} is not a directory")
    _probe(base, option, repr(str(path)))
    return p


def check_output_file(path, option="--out", kind=None):
    """``path`` can be written as a file: not a folder, in a folder that exists (or can be
    created) and is writable.  With ``kind`` (a callable path -> bool, e.g. "is an SSP archive"),
    an existing file is overwritten only if it is of that kind: a typing error must not replace an
    unrelated file (as root, any file is writable).  Returns the Path."""
    if not str(path):
        raise ScenarioError(f"{option}: an empty path was given (name the file to write)")
    p = Path(path)
    if p.is_dir():
        raise ScenarioError(f"{option} {str(path)!r}: is a directory; give the file to write")
    if p.exists() and not p.is_file():
        raise ScenarioError(f"{option} {str(path)!r}: exists and is not a regular file (a device, a FIFO or a "
                            f"socket); give the file to write")
    if p.exists() and not os.access(p, os.W_OK):
        raise ScenarioError(f"{option} {str(path)!r}: exists and is not writable")
    if p.exists() and kind is not None and not kind(p):
        raise ScenarioError(f"{option} {str(path)!r}: exists and is not an archive of this kind; not overwritten "
                            f"(remove it first if it should be)")
    base = _existing_ancestor(p.parent, option, repr(str(path)))
    if not base.is_dir():
        raise ScenarioError(f"{option} {str(path)!r}: {str(base)!r} is not a directory")
    _probe(base, option, repr(str(path)))
    return p


def _attempt(out, written, failed, what, fn, *args):
    """``fn(*args)``, its files noted in ``written``; a failure (a full disk, a folder in the way, a
    plot failing) noted in ``failed`` as (what, reason) and costing only itself."""
    try:
        result = fn(*args)
    except (OSError, ValueError, RuntimeError) as exc:
        failed.append((what, getattr(exc, "strerror", None) or str(exc)))
        return None
    written.extend(result if isinstance(result, list) else [Path(out) / what])
    return result


# the plot worker's figures in two halves of about the same cost (drawn in two processes, `plot_files_in_two`),
# after each figure's own time (the basic crossing, warm, medians of 3 [s]): tire_loads 0.16, wheels 0.17,
# beam_displacements 0.12, fatigue_governing_stress 0.09 (0.53 in all) against beam_contact_forces 0.29 (five
# panels) and fatigue_damage 0.22 (0.51); the halves before, the first three and the last three, took 0.62 and 0.42
HALVES = (("tire_loads", "wheels", "beam_displacements", "fatigue_governing_stress"),
          ("beam_contact_forces", "fatigue_damage"))


def plot_files(out_dir, history, scenario, fatigue, figures=None):
    """The crossing's plots into ``out_dir`` (`report.plot_crossing`, and `report.plot_fatigue` with a
    fatigue result; ``figures``: only these of their names): returns (paths written, [(what,
    reason)] not written)."""
    from master.evaluation import report

    written, failed = [], []
    if len(history.t) > 1:
        title = f"{scenario.speed_kmh:g} km/h, B = {scenario.joint.B * 1e3:g} mm"
        crossing = [f for f in report.CROSSING_FIGURES if figures is None or f in figures]
        if crossing:
            _attempt(out_dir, written, failed, "plots", report.plot_crossing, Path(out_dir), history, scenario.W,
                     title, crossing)
        tired = [f for f in report.FATIGUE_FIGURES if figures is None or f in figures]
        if fatigue is not None and tired:
            _attempt(out_dir, written, failed, "fatigue plots", report.plot_fatigue, Path(out_dir), history, fatigue,
                     title, tired)
    return written, failed


def plot_files_in_two(out_dir, history, scenario, fatigue):
    """`plot_files`, its `HALVES` drawn at once in this process and a forked child of it
    (`side.ForkedCall`; in this process after the first half where none can be forked): the plot
    worker's figures on both cores once the command's own work is done (the basic crossing's six,
    0.95 s in one process).  The same files and answer as `plot_files`."""
    from master.evaluation import report
    from master.process import side as side_process

    second = side_process.ForkedCall(plot_files, out_dir, history, scenario, fatigue, HALVES[1])
    written, failed = plot_files(out_dir, history, scenario, fatigue, HALVES[0])
    more, more_failed = second.result()
    order = {name: k for k, name in enumerate((*report.CROSSING_FIGURES, *report.FATIGUE_FIGURES))}
    written = sorted([*written, *more], key=lambda p: order.get(Path(p).stem, len(order)))
    return written, [*failed, *(f for f in more_failed if f not in failed)]


def _plot_worker_init():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401  (imported while the crossing runs, not when its plots are due)


class PlotWorker:
    """The crossing's plots drawn in a second process while this one runs the references (six
    figures, ~0.95 s in one process): started with the command (`side.start`, forked where it can
    be, `side.fork_safe`: with this process's modules, matplotlib alone to import while the
    crossing runs), given the crossing when it is done (`submit`: drawn in two halves, the second
    in a child forked from the worker, `plot_files_in_two`, so that both cores draw once the
    references are done), waited for at the end (`result`).  Where a process cannot be started (or
    no CPU is free for it) the plots are drawn here, at `result`."""

    def __init__(self, parallel=None):
        """``parallel``: draw in a second process (default: where a CPU is free for it,
        `side.spare_core`; without one a second process would only slow the crossing down)."""
        from master.process import side as side_process

        self._future = self._args = None
        if parallel is None:
            parallel = side_process.spare_core()
        self._pool = side_process.start(_plot_worker_init, fork=True)[0] if parallel else None

    def submit(self, out_dir, history, scenario, fatigue):
        """Draw the plots of ``history`` (the crossing) into ``out_dir``."""
        self._args = (str(out_dir), history, scenario, fatigue)
        try:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
        except OSError:
            pass  # write_run_files says why
        if self._pool is not None:
            try:
                self._future = self._pool.submit(plot_files_in_two, *self._args)
            except RuntimeError:  # the pool broke (its process died): draw here
                self._future = None

    def result(self):
        """(paths written, [(what, reason)] not written) of the plots (([], []) if none were asked)."""
        try:
            if self._future is not None:
                import pickle
                from concurrent.futures.process import BrokenProcessPool
                try:
                    return self._future.result()
                except (BrokenProcessPool, pickle.PicklingError):
                    pass  # the worker died, or the history could not go there: drawn here instead
                except Exception as exc:  # noqa: BLE001 - a failure of the plotting itself: the plots are not written
                    return [], [("plots", f"{type(exc).__name__}: {exc}")]
            return plot_files(*self._args) if self._args is not None else ([], [])
        finally:
            self.close()

    def close(self):
        from master.process import side as side_process

        side_process.stop(self._pool)
        self._pool = None


def write_run_files(out_dir, c):
    """A crossing's histories into ``out_dir``, one file at a time, so that a file that cannot be
    written costs only itself: crossing.csv, reference.csv, on a rough road road_profile.csv (the
    plots are `PlotWorker`'s, summary.json the job's last file, `write_json_file`).  Returns (paths
    written, [(what, reason)] not written)."""
    from master.evaluation import report

    out = Path(out_dir)
    written, failed = [], []
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return [], [(str(out), exc.strerror or str(exc))]
    _attempt(out, written, failed, "crossing.csv", report.write_history_csv, out / "crossing.csv", c.history)
    if c.reference_history is not None:
        _attempt(out, written, failed, "reference.csv", report.write_history_csv, out / "reference.csv",
                 c.reference_history)
    if c.scenario.road.rough:  # the profile the vehicle drove on (issue 28)
        from master.inputs.road import write_road_csv
        _attempt(out, written, failed, "road_profile.csv", write_road_csv, out / "road_profile.csv",
                 c.scenario.road, c.scenario.W)
    return written, failed


def write_json_file(out_dir, name, obj, written=(), failed=()):
    """``obj`` as JSON into ``out_dir/name``; returns (written, failed) with it added to one."""
    from master.evaluation.report import write_json

    path = Path(out_dir) / name
    try:
        write_json(path, obj)
    except OSError as exc:
        return list(written), [*failed, (name, exc.strerror or str(exc))]
    return [*written, path], list(failed)


def is_ssp_archive(path):
    """Whether ``path`` is a zip archive with a SystemStructure.ssd (an SSP that may be replaced)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            return "SystemStructure.ssd" in zf.namelist()
    except (OSError, zipfile.BadZipFile):
        return False
