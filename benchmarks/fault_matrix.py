"""The fault matrix of issue 29: hostile inputs against the command line, each classified by how it ended.

    python benchmarks/fault_matrix.py [--fast] [--sample N] [--jobs 2] [--fmu-dir DIR] [--list]

Cases (``--fast``: a sample of each family; ``--sample N``: N of those, spread over them, what
tests/test_robust29.py runs in the suite):

* every numeric option of ``run`` x {0, -1, nan, inf, -inf, 1e308, 1e-300, abc, "", "é", 400 digits};
* every scenario key of ``[vehicle]``, ``[joint]``, ``[run]`` and ``[fatigue]`` x the same values in a
  TOML file (numbers as TOML numbers, nan/inf as TOML's, the rest as strings);
* special files as ``--scenario``, ``--vehicle-fmu``, ``--joint-fmu``: /dev/zero, /dev/null, a FIFO, a
  folder, a dangling symlink, an empty file, random bytes.

Each case is ``mbej-cosim run --dry-run`` in a fresh process (the FMUs loaded and initialised where
the input gets that far), with a time limit.  Classes: ``refused`` (exit 2 and a message), ``valid``
(exit 0), ``failed`` (exit 1: found while running), ``traceback`` (a Python traceback on stderr),
``crash`` (killed by a signal), ``hang`` (the time limit), ``other`` (any other exit status).  Prints
the counts per class and every case outside refused/valid/failed; exit status 1 if there is one.
"""
from __future__ import annotations

import argparse
import collections
import concurrent.futures
import dataclasses
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VALUES = ["0", "-1", "nan", "inf", "-inf", "1e308", "1e-300", "abc", "", "é", "9" * 400]
LIMIT_S = 120.0  # a dry run takes ~1-2 s; a hang is far beyond it
CLEAN = ("refused", "valid", "failed")


def numeric_options():
    """The ``run`` options that take numbers (from the parser: what a user can type)."""
    sys.path.insert(0, str(ROOT))
    from master.cli import make_parser
    run = next(a for a in make_parser()._subparsers._group_actions[0].choices.items() if a[0] == "run")[1]
    out = []
    for act in run._actions:
        if act.option_strings and act.type in (float, int) and act.dest not in ("help",):
            out.append((act.option_strings[-1], act.nargs if isinstance(act.nargs, int) else 1))
    return out


def scenario_keys():
    """(table, key) of every scenario key."""
    sys.path.insert(0, str(ROOT))
    from master.inputs.fatigue_options import FatigueOptions
    from master.inputs.scenario import RUN_KEYS
    from mbej_fmu.params import MBEJParams
    from vehicle_fmu.params import SurfaceParams, VehicleParams
    keys = [("vehicle", f.name) for cls in (VehicleParams, SurfaceParams) for f in dataclasses.fields(cls)]
    keys += [("joint", f.name) for f in dataclasses.fields(MBEJParams)]
    keys += [("run", k) for k in RUN_KEYS]
    keys += [("fatigue", f.name) for f in dataclasses.fields(FatigueOptions)]
    return keys


def _toml_value(v):
    if v in ("nan", "inf", "-inf", "0", "-1", "1e308", "1e-300") or v.isdigit():
        return v
    return '"' + v + '"'


def cases(work, fast):
    """[(family, label, argv)]"""
    out = []
    values = VALUES[::3] if fast else VALUES
    for opt, n in numeric_options():
        for v in values:
            out.append(("option", f"{opt} {v[:12]!r}", [opt, *[v] * n]))
    keys = scenario_keys()
    for k, (table, key) in enumerate(keys[::7] if fast else keys):
        for j, v in enumerate(values):
            path = work / f"s{k}_{j}.toml"
            path.write_text(f"[{table}]\n{key} = {_toml_value(v)}\n", encoding="utf-8")
            out.append(("scenario key", f"[{table}] {key} = {v[:12]!r}", ["--scenario", str(path)]))
    fifo = work / "fifo"
    if not fifo.exists():
        os.mkfifo(fifo)
    (work / "empty").write_bytes(b"")
    (work / "random").write_bytes(os.urandom(4096))
    (work / "dir").mkdir(exist_ok=True)
    dangling = work / "dangling"
    if not dangling.is_symlink():
        dangling.symlink_to(work / "nowhere")
    specials = ["/dev/zero", "/dev/null", str(fifo), str(work / "dir"), str(dangling), str(work / "empty"),
                str(work / "random")]
    for opt in ("--scenario", "--vehicle-fmu", "--joint-fmu"):
        for f in specials[::2] if fast else specials:
            out.append(("special file", f"{opt} {Path(f).name}", [opt, f]))
    return out


def classify(argv, fmu_dir):
    cmd = [sys.executable, "-m", "master.cli", "run", "--dry-run", "--fmu-dir", str(fmu_dir), *argv]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=LIMIT_S, stdin=subprocess.DEVNULL,
                           cwd=str(ROOT), errors="replace")
    except subprocess.TimeoutExpired:
        return "hang", ""
    err = p.stderr
    if p.returncode < 0:
        return "crash", f"signal {-p.returncode}"
    if "Traceback" in err:
        return "traceback", err.strip().splitlines()[-1][:200]
    kind = {0: "valid", 2: "refused", 1: "failed"}.get(p.returncode, "other")
    if kind == "refused" and "error" not in err:
        kind = "other"  # a refusal says what it refused
    return kind, err.strip().splitlines()[-1][:200] if err.strip() else ""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="a sample of every family")
    ap.add_argument("--sample", type=int, default=0, help="only N cases, spread over the families (with --fast)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--fmu-dir", default=None, help="where the FMUs are built (default: a temporary folder)")
    ap.add_argument("--list", action="store_true", help="print every case with its class")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="mbej_faults_") as tmp:
        work = Path(tmp)
        fmu_dir = Path(args.fmu_dir) if args.fmu_dir else work / "fmus"
        classify([], fmu_dir)   # builds the FMUs once, before the cases run side by side
        todo = cases(work, args.fast)
        if args.sample:   # spread over every family alike
            fams = sorted({c[0] for c in todo})
            per = max(1, args.sample // len(fams))
            todo = [c for f in fams for c in (lambda cs: cs[::max(1, len(cs) // per)][:per])(
                [c for c in todo if c[0] == f])]
        with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
            results = list(pool.map(lambda c: (c, classify(c[2], fmu_dir)), todo))
    counts = collections.Counter(kind for _, (kind, _) in results)
    families = collections.Counter((c[0], kind) for c, (kind, _) in results)
    print(f"{len(results)} cases: " + ", ".join(f"{k} {counts[k]}" for k in sorted(counts)))
    for (fam, kind), n in sorted(families.items()):
        print(f"  {fam:<13} {kind:<10} {n}")
    bad = [(c, r) for c, r in results if r[0] not in CLEAN]
    for (fam, label, _), (kind, why) in (results if args.list else bad):
        print(f"{kind:<10} {fam:<13} {label}: {why}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
