"""``mbej-cosim study``: parse, set up the pool, `study.study_job`, print."""
from __future__ import annotations

import argparse
import json
import sys

from master.cli.options import (add_cosim_options, add_pool_options, add_scenario_options, cosim_options, pool_engine,
                      refuse_inert, scenario_input)


class _ParamAction(argparse.Action):
    """``--param NAME``: opens a grid axis (its values follow in --values)."""

    def __call__(self, parser, ns, values, option_string=None):
        grid = list(getattr(ns, "grid", None) or [])
        grid.append([values, None])
        ns.grid = grid


class _ValuesAction(argparse.Action):
    """``--values V ...``: the values of the --param before it, or of the study."""

    def __call__(self, parser, ns, values, option_string=None):
        grid = list(getattr(ns, "grid", None) or [])
        if grid:
            if grid[-1][1] is not None:
                parser.error(f"--values given twice for --param {grid[-1][0]}")
            grid[-1] = [grid[-1][0], values]
            ns.grid = grid
        else:
            if ns.values is not None:
                parser.error("--values given twice")
            ns.values = values


def add_parser(sub):
    from master.study.plan import STUDIES

    p = sub.add_parser(
        "study", help="parametric studies of docs/model.md §6 (process pool or Dask cluster)",
        description="Parametric studies: each point is a crossing and its 10 km/h reference run. "
                    "A single study sweeps its parameter (--values overrides the values of docs/model.md §6); "
                    "'--param NAME --values V ...' (repeatable) sweeps any scenario parameter, several of "
                    "them as a grid (cartesian product, the first outermost). Names and units: speed km/h, "
                    "gap mm, k1 kN/mm, position 1..8, wheel_x m, belt on|off, patch variable|static, dt s, "
                    "d_in, d_out, x_monitor m, ref_speed_kmh, vehicle.<field>, joint.<field> (SI).")
    p.add_argument("study", nargs="?", choices=[*STUDIES, "all", "roughness"],
                   help="positions (1..8), speed (10..120 km/h), gap (20..80 mm), k1 (20..160 kN/mm), all; "
                        "roughness: --samples road profiles of --class (road.seed 0 .. N-1; with --monolithic), "
                        "their μ and IM statistics (roughness.json, roughness.png)")
    p.add_argument("--class", dest="road_class", choices=("A", "B", "C", "D", "E"), default=None,
                   help="study roughness: the ISO 8608 class of the profiles (default: the scenario's [road] "
                        "profile, else B)")
    p.add_argument("--samples", type=int, default=20, metavar="N",
                   help="study roughness: number of profiles (default 20)")
    p.add_argument("--values", nargs="+", action=_ValuesAction, metavar="V",
                   help="values of the study's parameter, or of the --param before it")
    p.add_argument("--param", action=_ParamAction, metavar="NAME", help="sweep this parameter (repeatable: a grid)")
    add_pool_options(p, "points and runs", "crossings", "points")
    p.add_argument("--out", metavar="DIR", help="store points.jsonl, runs.jsonl, study.csv, study.json and plots")
    p.add_argument("--monolithic", action="store_true", help="monolithic engine (no FMI), much faster")
    p.add_argument("--json", action="store_true", help='print one JSON object {"points": [...]} on stdout')
    p.add_argument("--no-plots", action="store_true", help="do not draw the plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--fatigue", action=argparse.BooleanOptionalAction, default=True,
                   help="evaluate the weld fatigue of each crossing (default on)")
    add_scenario_options(p)
    add_cosim_options(p)
    p.set_defaults(handler=cmd_study, grid=None)


def cmd_study(args):
    from master import study
    from master.evaluation.summary import json_safe

    refuse_inert(args, args.monolithic, args.fatigue)
    base = scenario_input(args)
    if args.study == "roughness":
        from master.study.plan import roughness_input, roughness_specs
        specs = roughness_specs(args.samples, args.values, args.grid or ())
        base = roughness_input(base, args.road_class)
    else:
        specs = study.study_specs(args.study, args.values, args.grid or ())
    base_sc = base.build()  # bad base options: exit 2 before anything runs
    import os

    from master.run.plan import check_study_size

    workers = 1 if args.workers == 0 else (args.workers or os.cpu_count() or 1)
    opts = None if args.monolithic else cosim_options(args)
    check_study_size(sum(spec.size for spec in specs), base_sc, args.monolithic, opts, args.fatigue, workers, args.force)
    engine, executor, fmus, resume = pool_engine(args, base_sc, args.monolithic, fatigue=args.fatigue)
    try:
        job = study.study_job(specs, base, engine, fmus, executor, out=args.out, resume=resume,
                              progress=not args.no_progress, retry_failed=args.retry_failed, plots=not args.no_plots)
    finally:
        executor.close()
    res = job.result
    rough = _roughness_files(args, res, job) if args.study == "roughness" else None
    if args.json:
        print(json.dumps(json_safe({"points": res.points, "runs": {"computed": res.computed, "reused": res.reused,
                                                                   "unreadable_lines": res.unreadable},
                          "wall_time_s": res.wall_time, "interrupted": res.interrupted,
                          **({"roughness": rough} if rough is not None else {})})))
    else:
        print(study.format_study_table(res.points))
        if rough:
            from master.study.roughness import format_characteristics
            print("\n" + format_characteristics(rough))
        print(f"\n{len(res.points)} points ({job.failed_points} failed); {res.computed} crossings computed, "
              f"{res.reused} reused, {res.wall_time:.1f} s")
        if res.unreadable:
            print(f"{res.unreadable} stored line(s) of {args.out} did not read back (damaged or edited): "
                  f"what they held was computed again")
        if job.written:
            print(f"results written to {args.out}")
    for what, why in job.failed:
        print(f"mbej-cosim: error: could not write {what} to {args.out}: {why}", file=sys.stderr)
    if res.interrupted:
        print("interrupted: finished points are stored; rerun with --resume to complete", file=sys.stderr)
    return job.exit_status


def _roughness_files(args, res, job):
    """The roughness study's statistics (`master.study.roughness.characteristics`), written with --out
    as roughness.json and roughness.png (a file that cannot be written is named in job.failed)."""
    from pathlib import Path

    from master.evaluation.summary import json_safe
    from master.study.roughness import characteristics, plot_distributions

    ch = characteristics(res.points)
    if args.out and ch:
        out = Path(args.out)
        try:
            (out / "roughness.json").write_text(json.dumps(json_safe(ch), indent=1) + "\n")
            job.written.append(out / "roughness.json")
        except OSError as exc:
            job.failed.append(("roughness.json", exc.strerror or str(exc)))
        if not args.no_plots and not res.interrupted:
            try:
                job.written += plot_distributions(out, res.points, ch)
            except (OSError, ValueError, RuntimeError) as exc:
                job.failed.append(("roughness plots", getattr(exc, "strerror", None) or str(exc)))
    return ch
