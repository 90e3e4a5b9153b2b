"""Storage of a study under ``--out DIR``: ``runs.jsonl`` one line per finished crossing (keyed,
references included), ``points.jsonl`` one line per finished point, both flushed and synced as
each finishes, so a study cut at any moment resumes from them (a line cut in the middle is
skipped and recomputed)."""
from __future__ import annotations

import json
import os
from pathlib import Path

from master.inputs.files import MAX_STORE_BYTES, check_input_file, read_input_file


def _number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _numbers(x, n):
    """A list of n numbers (null allowed: a value a foreign FMU could not give)."""
    return isinstance(x, list) and len(x) == n and all(v is None or _number(v) for v in x)


def _events(x, n):
    return isinstance(x, dict) and all(_numbers(x.get(ev), n) for ev in ("front", "rear"))


def valid_run(rec):
    """A stored crossing as `execute.compute_crossing` writes it (the fields its point reads)."""
    ok = (isinstance(rec.get("mode"), str) and _number(rec.get("steps")) and _number(rec.get("wall_time_s"))
          and _number(rec.get("stop_time")) and isinstance(rec.get("extra"), dict)
          and (rec.get("error") is None or isinstance(rec["error"], str)) and _numbers(rec.get("F_static"), 4))
    if ok and rec.get("error") is None:
        ok = _numbers(rec.get("F_peak"), 4) and _events(rec.get("y_peak"), 5)
        if "y_static" in rec:
            ok = ok and _events(rec["y_static"], 5)
        if "fatigue" in rec:
            ok = ok and isinstance(rec["fatigue"], dict)
    return ok


def valid_point(rec):
    """A stored point as `execute.run_points` writes it (the fields the table reads)."""
    ok = (isinstance(rec.get("study"), str) and isinstance(rec.get("params"), dict)
          and isinstance(rec.get("status"), str))
    if ok and rec["status"] == "ok":
        ok = (isinstance(rec.get("mu"), dict) and _events(rec.get("IM"), 5)
              and isinstance(rec.get("peak_tire_force"), dict) and _events(rec.get("peak_beam_deflection"), 5)
              and _number(rec.get("wall_time_s")))
    return ok


STORE_KIND = "a JSON-lines file (what mbej-cosim stores)"


def store_file(path):
    """Whether a store file exists; one that is no regular file (a FIFO: its reader and writer would
    block for ever; a device, a folder, a dangling link) or larger than `MAX_STORE_BYTES` is refused
    (InputFileError naming it) before it is opened."""
    if not os.path.lexists(path):
        return False
    check_input_file(path, "--out store", MAX_STORE_BYTES, STORE_KIND)
    return True


def _read_jsonl(path, valid):
    """Records of a JSON-lines file; a line that is not a JSON object with a "key" and the fields
    ``valid`` asks for (cut by an interruption, damaged, edited, not UTF-8) is skipped, so its
    crossing or point is computed again.  Returns (records, lines skipped)."""
    out, skipped = [], 0
    if not store_file(path):
        return out, skipped
    for line in read_input_file(path, "--out store", MAX_STORE_BYTES, STORE_KIND).splitlines():
        if not line.strip():
            continue
        try:
            rec = json.loads(line.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
            skipped += 1
            continue
        if isinstance(rec, dict) and isinstance(rec.get("key"), str) and valid(rec):
            out.append(rec)
        else:
            skipped += 1
    return out, skipped


def stored_counts(out):
    """(points, crossings) stored under ``out`` (lines that read back), (0, 0) if none."""
    out = Path(out)
    return (len(_read_jsonl(out / "points.jsonl", valid_point)[0]), len(_read_jsonl(out / "runs.jsonl", valid_run)[0]))


def check_store(out, resume, overwrite, what="study"):
    """A finished or partial store in ``out`` is continued (``resume``) or discarded (``overwrite``),
    never silently: ScenarioError naming the folder and what it holds otherwise."""
    from master.inputs.scenario import ScenarioError

    if out is None:
        return
    for name in ("runs.jsonl", "points.jsonl"):  # refused before anything runs, whatever the mode
        store_file(Path(out) / name)
    if resume or overwrite:
        return
    points, runs = stored_counts(out)
    if points or runs:
        raise ScenarioError(f"--out {str(out)!r} holds a {what} already ({points} points and {runs} crossings "
                            f"stored): give --resume to continue it, or --overwrite to discard it and start over")


def _last_byte(path):
    with path.open("rb") as fh:
        fh.seek(-1, os.SEEK_END)
        return fh.read(1)


class Store:
    """runs.jsonl and points.jsonl under OUT (or nothing without --out)."""

    def __init__(self, out, resume):
        self.out = Path(out) if out is not None else None
        self.skipped = 0  # stored lines that did not read back (damaged, edited): computed again
        self.runs, self.points = {}, {}
        self._fh = {}
        if self.out is None:
            return
        self.out.mkdir(parents=True, exist_ok=True)
        for name, valid in (("runs", valid_run), ("points", valid_point)):
            path = self.out / f"{name}.jsonl"
            exists = store_file(path)  # a FIFO would block the open below
            if resume:
                records, skipped = _read_jsonl(path, valid)
                self.skipped += skipped
                for rec in records:
                    getattr(self, name)[rec["key"]] = rec
                if exists and path.stat().st_size and not _last_byte(path) == b"\n":
                    with path.open("ab") as fh:  # end a line cut by an interruption
                        fh.write(b"\n")
            self._fh[name] = path.open("a" if resume else "w")

    def _write(self, name, rec):
        getattr(self, name)[rec["key"]] = rec
        fh = self._fh.get(name)
        if fh is not None:
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def forget_failed(self):
        """Treat the crossings and points stored as failed as not stored (``--retry-failed``): they
        are computed again, and their new lines supersede the old ones on the next resume."""
        self.runs = {k: r for k, r in self.runs.items() if r.get("error") is None}
        self.points = {k: p for k, p in self.points.items() if p.get("status") == "ok"}

    def add_run(self, rec):
        self._write("runs", rec)

    def add_point(self, rec):
        self._write("points", rec)

    def close(self):
        for fh in self._fh.values():
            fh.close()
