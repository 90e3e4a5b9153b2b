"""Command line: ``mbej-cosim run | build | study | export-ssp | check-ssp | run-ssp``.

The only module that knows argparse: each command parses its options into the library's plain
objects (`ScenarioInput`, `CosimOptions`, an engine, study specs) and calls the library.  Every
input is checked before anything is computed or any FMU is loaded; a bad value ends the command
with a message naming the parameter and its range, and exit status 2.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

_T0 = [time.perf_counter()]  # when this command started (main resets it)

SCENARIO_OPTIONS = {  # CLI dest -> ScenarioInput option
    "speed": "speed_kmh", "gap": "gap_mm", "k1": "k1_kN_per_mm", "position": "position", "wheel_x": "wheel_x",
    "belt": "belt", "patch": "patch", "dz": "dz", "dt": "dt", "bridging": "bridging", "patch_length": "patch_length",
    "dh": "dh_mm", "exit_step": "exit_step_mm", "reference": "reference"}
COSIM_OPTIONS = ("algorithm", "step", "extrapolation", "rtol", "atol", "max_iter", "step_far")


# ------------------------------------------------------------------------------------ options
def add_scenario_options(p):
    """Scenario options shared by run, study and export-ssp (None = not given)."""
    p.add_argument("--scenario", metavar="FILE", help="TOML scenario file ([vehicle], [joint], [run] tables, SI)")
    p.add_argument("--speed", type=float, metavar="KMH", help="driving speed [km/h] (default 60)")
    p.add_argument("--gap", type=float, metavar="MM", help="gap width B [mm] (default 60)")
    p.add_argument("--k1", type=float, metavar="KN_PER_MM", help="CB bearing stiffness k1 [kN/mm] (default 60)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--position", type=int, metavar="P", help="vehicle position 1..8 (docs/model.md §6)")
    where.add_argument("--wheel-x", type=float, metavar="M", help="left-rear wheel path x [m] (default L_Z/2 = 6)")
    p.add_argument("--belt", choices=["on", "off"], help="belt rigid displacement (default on)")
    p.add_argument("--patch", choices=["variable", "static"], help="tread stiffness follows the patch (default variable)")
    p.add_argument("--dz", type=float, metavar="M",
                   help="resolution along the road [m]: the internal step is dz / v (default 8.33e-4, i.e. 5e-5 s "
                        "at 60 km/h)")
    p.add_argument("--dt", type=float, metavar="S", help="internal step of both subsystems [s], overriding --dz")
    p.add_argument("--reference", choices=["run", "static"],
                   help="y_s of IM from the 10 km/h run (default, the study's definition) or from the parked "
                        "vehicle's static equilibrium with an axle over each CB axis")
    m = p.add_argument_group("joint-surface mechanisms (docs/model.md §3; defaults: the model as first specified)")
    m.add_argument("--bridging", type=float, metavar="BETA",
                   help="fraction of support the tread keeps over a gap, 0..1 (default 0)")
    m.add_argument("--patch-length", dest="patch_length", choices=["geometric", "supported"],
                   help="tread stiffness spread over the geometric patch (default) or its supported part")
    m.add_argument("--dh", type=float, nargs=5, metavar="MM",
                   help="top heights of CB 1..5 above the approach deck [mm] (+ proud; default 0)")
    m.add_argument("--exit-step", dest="exit_step", type=float, metavar="MM",
                   help="exit deck height above the approach deck [mm] (+ up; default 0)")
    g = p.add_argument_group("fatigue of the CB/XB welds (docs/model.md §8)")
    g.add_argument("--detail-category", dest="detail_category", type=float, metavar="MPA",
                   help="EN 1993-1-9 detail category (default 71)")
    g.add_argument("--aashto-category", dest="aashto_category", metavar="CAT",
                   help="AASHTO LRFD detail category for the threshold check (default C)")


def add_cosim_options(p):
    from .algorithms import ALGORITHMS

    p.add_argument("--algorithm", choices=list(ALGORITHMS), help="coupling algorithm (default jacobi)")
    p.add_argument("--step", type=float, metavar="S", help="communication step [s] (default 2e-4)")
    p.add_argument("--extrapolation", type=int, choices=[0, 1, 2],
                   help="order of the force extrapolation into the joint (default 1)")
    p.add_argument("--rtol", type=float, help="iterative: relative tolerance (default 1e-6)")
    p.add_argument("--atol", type=float, help="iterative: absolute tolerance, normalised values (default 1e-6)")
    p.add_argument("--max-iter", type=int, dest="max_iter", help="iterative: iterations per step (default 10)")
    p.add_argument("--step-far", type=float, dest="step_far", metavar="S",
                   help="event-aware: communication step while no tire patch is near the joint [s]")
    p.add_argument("--fmu-dir", dest="fmu_dir", default="fmus", metavar="DIR",
                   help="where the FMUs are built (default fmus)")
    p.add_argument("--vehicle-fmu", dest="vehicle_fmu", metavar="FMU", help="use another vehicle FMU")
    p.add_argument("--joint-fmu", dest="joint_fmu", metavar="FMU", help="use another MBEJ FMU")


def _options(args):
    """The scenario options given on the command line (ScenarioInput keywords)."""
    opts = {opt: getattr(args, dest, None) for dest, opt in SCENARIO_OPTIONS.items()}
    fat = {k: getattr(args, k) for k in ("detail_category", "aashto_category") if getattr(args, k, None) is not None}
    if fat:
        opts["fatigue"] = fat
    return opts


def scenario_input(args):
    """The `ScenarioInput` of the scenario options (the file is read here, once)."""
    from .scenario import ScenarioInput

    return ScenarioInput.from_file(getattr(args, "scenario", None), **_options(args))


def cosim_options(args):
    from .cosim import CosimOptions

    return CosimOptions(**{k: getattr(args, k) for k in COSIM_OPTIONS if getattr(args, k, None) is not None})


def cosim_engine(args, sc, fatigue=False):
    """The co-simulation engine of the options: checked against the scenario, then the FMUs built
    (only if stale) or taken from --vehicle-fmu / --joint-fmu."""
    from .cosim import CoSimulation, fmu_paths

    opts = cosim_options(args).check(sc)
    return CoSimulation(opts, fmu_paths(args.fmu_dir, args.vehicle_fmu, args.joint_fmu, log=_log), fatigue)


def _log(line):
    """A line about what is going on, on stderr (progress for people; stdout carries results)."""
    print(f"mbej-cosim: {line}", file=sys.stderr, flush=True)


def check_fmus(fmu_dir, vehicle_fmu=None, joint_fmu=None):
    """The FMUs a co-simulated command will use, checked without loading or building anything:
    the given files (--vehicle-fmu, --joint-fmu: FMUs for this platform with our interface) and,
    if any FMU must be built, a writable --fmu-dir.  Returns the names that would be built."""
    from mbej_build import stale_fmus
    from .cosim import check_fmu_files
    from .outputs import check_output_dir

    check_fmu_files(vehicle_fmu, joint_fmu)
    need = [n for n, p in (("vehicle", vehicle_fmu), ("mbej", joint_fmu)) if not p]
    stale = stale_fmus(fmu_dir, only=need) if need else []
    if stale:
        check_output_dir(fmu_dir, "--fmu-dir")
    return stale


def _seconds(x):
    return f"{x:.2f} s" if x < 10 else f"{x:.1f} s"


def wall_time_parts(c, t_outputs, t_total):
    """The wall time of a run and its parts ({name: seconds}) and the line that says it."""
    parts = {}
    lines = []
    for key, name, h in (("crossing", "crossing", c.run), ("static_reference", "static reference", None),
                         ("reference", "reference run", c.reference)):
        if key not in c.timings:
            continue
        if key == "static_reference" or h is None:  # no time loop (or a reference reused from a cache)
            parts[key] = {"total_s": c.timings[key]}
            lines.append(f"{name} {_seconds(c.timings[key])}")
            continue
        init = h.info.get("init_time_s") or 0.0
        parts[key] = {"total_s": c.timings[key], "fmu_startup_s": init, "time_loop_s": h.wall_time, "steps": h.steps}
        detail = f"FMU start-up {_seconds(init)}, " if init else ""
        lines.append(f"{name} {_seconds(c.timings[key])} ({detail}{h.steps} steps {_seconds(h.wall_time)})")
    if t_outputs is not None:
        parts["outputs"] = {"total_s": t_outputs}
        lines.append(f"outputs {_seconds(t_outputs)}")
    other = t_total - sum(p["total_s"] for p in parts.values())
    parts["other"] = {"total_s": other}
    lines.append(f"other {_seconds(other)} (start-up of Python and the libraries, checks, FMU build)")
    return parts, f"wall time {_seconds(t_total)}: " + ", ".join(lines)


def add_pool_options(p, stored, failed, large):
    """The options of where a study's or a fit's crossings run and what is reused (`make_executor`,
    `study.Store`): --workers, --scheduler, --resume, --retry-failed, --force; the nouns say what
    the command stores, retries and limits."""
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: all cores; 0: run in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true", help=f"reuse the {stored} stored in --out")
    p.add_argument("--retry-failed", dest="retry_failed", action="store_true",
                   help=f"with --resume (implied): compute again the {failed} stored as failed")
    p.add_argument("--force", action="store_true", help=f"run {large} larger than the size limits of a run")


def make_executor(args, fmus):
    """Where a study's or a fit's crossings run: a Dask cluster (--scheduler; the FMUs scattered
    to it once), this process (--workers 0) or a process pool (--workers N, default all cores).
    Returns (executor, fmus as the workers receive them)."""
    from . import study

    if args.scheduler:
        executor = study.DaskExecutor(args.scheduler)
        return executor, (executor.scatter(fmus) if fmus is not None else None)
    if args.workers == 0:
        return study.SerialExecutor(), fmus
    return study.PoolExecutor(args.workers or os.cpu_count() or 1), fmus


# ------------------------------------------------------------------------------------ commands
def cmd_run(args):
    from . import interrupt, progress
    from .limits import ANNOUNCE_S, duration, plan_run
    from .monolithic import Monolithic
    from .outputs import check_output_dir, write_run_files
    from .report import crossing_summary, format_run_table
    from .run import run_with_reference

    # every check first: scenario, options, output folder, size, FMU files; nothing is loaded yet
    sc = scenario_input(args).build()
    opts = cosim_options(args)  # checked with --monolithic too: a bad value is refused, not ignored
    opts = None if args.monolithic else opts.check(sc)
    if args.out:
        check_output_dir(args.out)
    plan = plan_run(sc, args.monolithic, opts, args.fatigue).check(args.force)
    stale = [] if args.monolithic else check_fmus(args.fmu_dir, args.vehicle_fmu, args.joint_fmu)
    if args.dry_run:
        print(f"{'monolithic' if args.monolithic else opts.algorithm}: {_scenario_line(sc)}")
        print("\n".join(plan.describe()))
        if not args.monolithic:
            for role, path in (("vehicle", args.vehicle_fmu), ("mbej", args.joint_fmu)):
                print(f"  {role} FMU: " + (f"{path} (checked: an FMU for this platform with our interface)" if path
                                          else f"{args.fmu_dir}/{role}.fmu" + (" (would be built)" if role in stale
                                                                               else " (up to date)")))
        if args.out:
            print(f"  outputs: {args.out} (writable)")
        print("dry run: everything checked, nothing simulated")
        return 0
    if args.monolithic:
        engine = Monolithic(fatigue=args.fatigue)
    else:
        from .cosim import CoSimulation, fmu_paths
        engine = CoSimulation(opts, fmu_paths(args.fmu_dir, args.vehicle_fmu, args.joint_fmu, log=_log), args.fatigue)
    if plan.seconds > ANNOUNCE_S:
        _log(f"expected wall time about {duration(plan.seconds)} ({', '.join(f'{p.name} {duration(p.seconds)}' for p in plan.parts)}; "
             f"estimate of master/limits.py); Ctrl-C stops it between two steps and keeps what is done")
    with progress.reporting(progress.for_terminal()):
        c = run_with_reference(sc, engine)
    summary = crossing_summary(c)
    written, failed, t_out = [], [], None
    if args.out:
        t0 = time.perf_counter()
        with interrupt.deferred_sigint():  # the results are there: write them all
            written, failed = write_run_files(args.out, c, summary)
        t_out = time.perf_counter() - t0
    parts, wall_line = wall_time_parts(c, t_out, time.perf_counter() - _T0[0])
    summary["wall_time_total_s"] = time.perf_counter() - _T0[0]
    summary["timings"] = parts
    if args.out and not failed:  # the total and its parts, once they are known
        try:
            from .report import write_json
            write_json(os.path.join(args.out, "summary.json"), summary)
        except OSError:
            pass
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{engine.label}: {_scenario_line(sc)}")
        print(f"{c.run.steps} steps over {sc.stop_time:.4f} s simulated; {wall_line}")
        if c.error is None and c.interrupted is None:
            print()
            print(format_run_table(summary))
        if args.out and written:
            print(f"\nresults written to {args.out}" + (" (partial: interrupted)" if c.interrupted else ""))
    for what, why in failed:
        print(f"mbej-cosim: error: could not write {what} to {args.out}: {why}", file=sys.stderr)
    if c.interrupted is None and interrupt.requested():  # Ctrl-C after the last step (while writing, say)
        print("mbej-cosim: interrupted (Ctrl-C) after the run had finished: its results above are complete"
              + (f" and written to {args.out}" if args.out and not failed else ""), file=sys.stderr)
        return interrupt.EXIT_INTERRUPTED
    if c.interrupted is not None:
        cut = c.reference if c.reference is not None and c.reference.interrupted else c.run
        if cut.interrupted and cut.steps == 0:
            where = " before its first step (FMU start-up)"
        elif cut.interrupted and len(cut.t):
            total = (sc.at_reference_speed() if cut is c.reference else sc).stop_time
            where = f" at t = {cut.t[-1]:.4g} s of {total:.4g} s"
        else:
            where = " before it began"
        print(f"mbej-cosim: interrupted (Ctrl-C) in the {c.interrupted}{where}; "
              + (f"partial results written to {args.out}" if args.out and written else "nothing written (no --out)"),
              file=sys.stderr)
        return interrupt.EXIT_INTERRUPTED
    if c.error is not None:
        print(f"error: {c.error}", file=sys.stderr)
        return 1
    return 1 if failed else 0


def _scenario_line(sc):
    return (f"{sc.speed_kmh:g} km/h, gap {sc.joint.B * 1e3:g} mm, k1 {sc.joint.k1 / 1e6:g} kN/mm, "
            f"left-rear wheel path x = {sc.wheel_x:g} m, belt {'on' if sc.belt else 'off'}, patch {sc.patch}")


def cmd_build(args):
    from mbej_build import build_fmus, stale_fmus
    from .outputs import check_output_dir

    check_output_dir(args.fmu_dir, "--fmu-dir")
    todo = ["vehicle", "mbej"] if args.force else stale_fmus(args.fmu_dir)
    times = {}
    last = [time.perf_counter(), None]

    def log(line):  # each step of the build, and how long the one before took
        now = time.perf_counter()
        if last[1] is not None:
            times[last[1]] = now - last[0]
        last[0], last[1] = now, line
        _log(line)

    paths = build_fmus(args.fmu_dir, force=args.force, log=log)
    if last[1] is not None:
        times[last[1]] = time.perf_counter() - last[0]
    for name, path in paths.items():
        print(f"{name}: {path}" + ("" if name in todo else " (up to date)"))
    total = time.perf_counter() - _T0[0]
    print(f"wall time {_seconds(total)}" + (": " + ", ".join(f"{k.split(' (')[0]} {_seconds(v)}" for k, v in times.items())
                                            if times else " (nothing to build)"))
    return 0


def cmd_study(args):
    from mbej_common.parameters import integer

    from . import study
    from .cosim import fmu_paths
    from .outputs import check_output_dir
    from .scenario import ScenarioError

    specs = study.study_specs(args.study, args.values, args.grid or ())
    base = scenario_input(args)
    base_sc = base.build()  # bad base options: exit 2 before anything runs
    resume = args.resume or args.retry_failed
    if resume and not args.out:
        raise ScenarioError("--resume needs --out DIR (where the finished points are stored)")
    if args.out:
        check_output_dir(args.out)
    if args.workers is not None:
        integer("workers", args.workers, 0)
    if args.scheduler:
        study.check_scheduler(args.scheduler)
    cosim_options(args)  # checked with --monolithic too: a bad value is refused, not ignored
    if args.monolithic:
        engine, fmus = study.engine_spec(True, fatigue=args.fatigue, force=args.force)
    else:
        opts = cosim_options(args).check(base_sc)
        check_fmus(args.fmu_dir, args.vehicle_fmu, args.joint_fmu)
        engine, fmus = study.engine_spec(False, opts, fmu_paths(args.fmu_dir, args.vehicle_fmu, args.joint_fmu,
                                                                log=_log),
                                         scheduler=bool(args.scheduler), fatigue=args.fatigue, force=args.force)
    executor, fmus = make_executor(args, fmus)
    try:
        res = study.run_study(specs, base, engine, fmus, executor, out=args.out, resume=resume,
                              progress=not args.no_progress, retry_failed=args.retry_failed)
    finally:
        executor.close()
    files, failed = [], []
    if args.out:
        from pathlib import Path
        out = Path(args.out)
        for what, write in (("study.csv", lambda: study.write_study_csv(out / "study.csv", res.points)),
                            ("study.json", lambda: (out / "study.json").write_text(
                                json.dumps({"points": res.points}, indent=1) + "\n"))):
            try:
                write()
                files.append(out / what)
            except OSError as exc:
                failed.append((what, exc.strerror or str(exc)))
        if not args.no_plots and not res.interrupted:
            try:
                files += study.plot_studies(out, res.points)
            except (OSError, ValueError, RuntimeError) as exc:
                failed.append(("plots", getattr(exc, "strerror", None) or str(exc)))
    n_failed = sum(p["status"] != "ok" for p in res.points)
    if args.json:
        print(json.dumps({"points": res.points,
                          "runs": {"computed": res.computed, "reused": res.reused},
                          "wall_time_s": res.wall_time, "interrupted": res.interrupted}))
    else:
        print(study.format_study_table(res.points))
        print(f"\n{len(res.points)} points ({n_failed} failed); {res.computed} crossings computed, "
              f"{res.reused} reused, {res.wall_time:.1f} s")
        if files:
            print(f"results written to {args.out}")
    for what, why in failed:
        print(f"mbej-cosim: error: could not write {what} to {args.out}: {why}", file=sys.stderr)
    if res.interrupted:
        print("interrupted: finished points are stored; rerun with --resume to complete", file=sys.stderr)
        return 130
    return 1 if n_failed or failed else 0


def cmd_fit(args):
    from pathlib import Path

    from mbej_common.parameters import integer

    from . import fit, study
    from .cosim import fmu_paths
    from .outputs import check_output_dir
    from .scenario import ScenarioError, ScenarioInput, load_scenario_file

    targets, tables = fit.read_targets(args.targets)
    if args.scenario:  # a scenario file on top of the targets file's [scenario] tables
        for name, table in load_scenario_file(args.scenario).items():
            tables = {**tables, name: {**tables.get(name, {}), **table}} if isinstance(table, dict) else tables
    base = ScenarioInput(tables, _options(args))
    base_sc = base.build()
    frees = [fit.parse_free(spec, base) for spec in args.free or []]
    if not frees:
        raise ScenarioError("give at least one --free NAME[=lo:hi]")
    names = [f.name for f in frees]
    if len(set(names)) != len(names):
        raise ScenarioError(f"parameter freed twice: {names}")
    resume = args.resume or args.retry_failed
    if resume and not args.out:
        raise ScenarioError("--resume needs --out DIR (where the evaluations are stored)")
    if args.out:
        check_output_dir(args.out)
    if args.workers is not None:
        integer("workers", args.workers, 0)
    integer("max_nfev", args.max_nfev, 1)
    integer("scan", args.scan, 0)
    if args.scheduler:
        study.check_scheduler(args.scheduler)
    cosim_options(args).check(base_sc)  # the co-simulated check of the optimum uses them too
    if args.engine == "monolithic":
        engine, fmus = study.engine_spec(True, force=args.force)
    else:
        opts = cosim_options(args).check(base_sc)
        check_fmus(args.fmu_dir, args.vehicle_fmu, args.joint_fmu)
        engine, fmus = study.engine_spec(False, opts, fmu_paths(args.fmu_dir, args.vehicle_fmu, args.joint_fmu,
                                                                log=_log),
                                         scheduler=bool(args.scheduler), force=args.force)
    executor, fmus = make_executor(args, fmus)
    store = study.Store(args.out, resume)
    if args.retry_failed:
        store.forget_failed()
    try:
        results, info = fit.run_fit(targets, frees, base, engine, fmus, executor, store,
                                    progress=not args.no_progress, max_nfev=args.max_nfev,
                                    log=(lambda m: None) if args.no_progress else None,
                                    scan=args.scan if len([f for f in frees if not f.discrete]) <= 4 else 0)
    except KeyboardInterrupt:
        print("interrupted: the evaluations are stored; rerun with --resume to continue", file=sys.stderr)
        return 130
    finally:
        executor.close()
        store.close()
    best = results[0]
    optimum = fit.optimum_scenario(base, best)
    check = None
    if args.check:
        check = _fit_cosim_check(args, optimum, targets, best)
    report = {"targets_file": str(args.targets), "results": [r.to_json() for r in results], **info,
              "optimum_scenario": optimum_dict(optimum), "cosim_check": check}
    failed = []
    if args.out:
        out = Path(args.out)
        for what, text in (("fit.json", lambda: json.dumps(report, indent=1) + "\n"),
                           ("optimum.toml", lambda: fit.scenario_toml(
                               optimum, f"optimum of mbej-cosim fit --targets {args.targets} "
                               + " ".join(f"--free {f}" for f in args.free) + f"\ncost {best.cost:.4g}"))):
            try:
                (out / what).write_text(text())
            except OSError as exc:
                failed.append((what, exc.strerror or str(exc)))
        try:
            fit.plot_fit(results, out / "fit.png")
        except OSError as exc:
            failed.append(("fit.png", exc.strerror or str(exc)))
    if args.json:
        print(json.dumps(report))
    else:
        print(fit.format_fit(results, targets))
        print(f"{info['crossings_computed']} crossings computed, {info['crossings_reused']} reused, "
              f"{info['wall_time_s']:.1f} s")
        if check is not None:
            print("co-simulated check of the optimum: " + ", ".join(
                f"{k} {v['cosim']:.4f} (monolithic {v['monolithic']:.4f})" for k, v in check["targets"].items()
                if v["cosim"] is not None and v["monolithic"] is not None))
        if args.out and not failed:
            print(f"results written to {args.out} (fit.json, optimum.toml, fit.png)")
    for what, why in failed:
        print(f"mbej-cosim: error: could not write {what} to {args.out}: {why}", file=sys.stderr)
    if check is not None and check.get("interrupted"):
        print("mbej-cosim: interrupted (Ctrl-C) in the co-simulated check of the optimum; the fit is complete"
              + (f" and written to {args.out}" if args.out and not failed else ""), file=sys.stderr)
        return 130
    return 1 if failed else 0


def optimum_dict(sc):
    import dataclasses
    return dataclasses.asdict(sc)


def _fit_cosim_check(args, sc, targets, best):
    """The optimum run with the co-simulation engine (default coupling): its target values beside
    the monolithic ones."""
    from .cosim import CoSimulation, fmu_paths
    from .fit import target_value
    from .report import crossing_summary
    from .run import run_with_reference

    if args.engine != "monolithic":
        return None
    eng = CoSimulation(cosim_options(args).check(sc), fmu_paths(args.fmu_dir, args.vehicle_fmu, args.joint_fmu))
    summary = crossing_summary(run_with_reference(sc, eng))
    mono = {t["name"]: t["model"] for t in best.targets}
    if summary.get("interrupted"):
        summary["error"] = f"interrupted (Ctrl-C) in the {summary['interrupted_part']}"
    return {"engine": eng.label, "error": summary.get("error"), "interrupted": bool(summary.get("interrupted")),
            "targets": {t.name: {"cosim": target_value(summary, t.name) if "error" not in summary else None,
                                 "monolithic": mono.get(t.name)} for t in targets}}


def cmd_export_ssp(args):
    from .outputs import check_output_file, is_ssp_archive
    from .scenario import check_exchanges
    from .ssp import SSV_PATH, coupling_connections, export_ssp

    from mbej_common.parameters import positive

    sc = scenario_input(args).build()
    positive("step", args.step, "s")
    sc.internal_step_within(args.step)
    for kmh in sc.speeds:  # the archive's step, as another tool will run it
        check_exchanges(sc, args.step, "step", kmh)
    check_output_file(args.out, kind=is_ssp_archive)
    stale = check_fmus(args.fmu_dir)
    if stale:
        _log(f"building {', '.join(stale)} in {args.fmu_dir}")
    out = export_ssp(sc, args.out, step=args.step, fmu_dir=args.fmu_dir)
    print(f"wrote {out}: vehicle + mbej, {len(coupling_connections())} connections, parameter set "
          f"{SSV_PATH}, stop time {sc.stop_time:.6g} s, communication step {args.step:g} s")
    return 0


def cmd_check_ssp(args):
    from .ssp import check_ssp, scenario_from_ssp

    system = check_ssp(args.file)
    sc = scenario_from_ssp(system)
    comps = ", ".join(f"{c.name} = {c.md.modelName} ({c.source})" for c in system.components.values())
    print(f"{args.file}: OK: {comps}; {len(system.connections)} connections, all couplings connected, units agree")
    print(f"scenario: {sc.speed_kmh:g} km/h, gap {sc.joint.B * 1e3:g} mm, k1 {sc.joint.k1 / 1e6:g} kN/mm, "
          f"left-rear wheel path x = {sc.wheel_x:g} m; stop {system.stop_time} s, step {system.step} s")
    for comp in system.components.values():
        if comp.missing:
            print(f"component {comp.name!r} lacks (not recorded): {', '.join(comp.missing)}")
    if system.missing_parameters:
        print(f"parameters no component has (defaults assumed): {', '.join(system.missing_parameters)}")
    return 0


def cmd_run_ssp(args):
    from . import interrupt, progress
    from .ssp import RUNNERS, SspRunError

    try:
        with progress.reporting(progress.for_terminal()):
            res = RUNNERS[args.tool](args.file, step=args.step, stop=args.stop, force=args.force)
    except SspRunError as exc:
        print(f"mbej-cosim: error: {exc}", file=sys.stderr)
        return 1
    total = time.perf_counter() - _T0[0]
    parts = dict(res.timings or {})
    parts["other_s"] = total - sum(parts.values())
    summary = {"tool": res.tool, "steps": len(res.t) if res.steps_done is None else res.steps_done,
               "stop_time": float(res.t[-1]) if len(res.t) else None,
               "wall_time_s": res.wall_time, "wall_time_total_s": total, "timings": parts}
    if len(res.t):
        pk = res.peak_values()
        summary.update({"F_tire_max_N": dict(zip(("FL", "FR", "RL", "RR"), map(float, pk["F_tire_max"]))),
                        "deflection_max_m": {f"CB{i}": float(d) for i, d in enumerate(pk["deflection_max"], 1)}})
    if res.interrupted:
        summary["interrupted"] = True
    if args.json:
        print(json.dumps(summary))
    else:
        names = {"load_s": "FMU loading", "steps_s": "steps", "read_s": "reading the results",
                 "other_s": "other (start-up, checking the archive)"}
        to = f" to t = {summary['stop_time']:.6g} s" if summary["stop_time"] is not None else ""
        print(f"{res.tool}: {summary['steps']} steps{to}; wall time {_seconds(total)}: "
              + ", ".join(f"{names[k]} {_seconds(v)}" for k, v in parts.items()))
        if "F_tire_max_N" in summary:
            print("peak tire force [kN]:      " + "  ".join(f"{k} {v / 1e3:8.3f}" for k, v in summary["F_tire_max_N"].items()))
            print("peak CB deflection [mm]:   " + "  ".join(f"{k} {v * 1e3:7.4f}" for k, v in summary["deflection_max_m"].items()))
    if res.interrupted:
        print(f"mbej-cosim: interrupted (Ctrl-C) after {summary['steps']} steps"
              + (" (the peaks so far above)" if len(res.t) else "; fmpy's runner keeps its rows: nothing recorded"),
              file=sys.stderr)
        return interrupt.EXIT_INTERRUPTED
    return 0


# ------------------------------------------------------------------------------------ parser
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


def make_parser():
    from .ssp import RUNNERS
    from .study import STUDIES

    parser = argparse.ArgumentParser(prog="mbej-cosim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="one crossing at the basic conditions (or as the options say)")
    add_scenario_options(run)
    run.add_argument("--monolithic", action="store_true", help="monolithic reference run (no FMI)")
    run.add_argument("--out", metavar="DIR", help="write time histories (CSV), summary.json and plots here")
    run.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    run.add_argument("--fatigue", action=argparse.BooleanOptionalAction, default=True,
                     help="record the weld stresses and report the fatigue of the crossing (default on)")
    run.add_argument("--dry-run", dest="dry_run", action="store_true",
                     help="check everything (scenario, options, FMU files, output folder, size) and print the "
                          "plan (steps, internal step, expected time) without simulating")
    run.add_argument("--force", action="store_true",
                     help="run even if larger than the size limits (1 GiB of histories, 2e7 internal steps)")
    add_cosim_options(run)
    run.set_defaults(handler=cmd_run)

    build = sub.add_parser("build", help="build fmus/vehicle.fmu and fmus/mbej.fmu (only when stale)")
    build.add_argument("--fmu-dir", default="fmus", metavar="DIR")
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    build.set_defaults(handler=cmd_build)

    p = sub.add_parser(
        "study", help="parametric studies of docs/model.md §6 (process pool or Dask cluster)",
        description="Parametric studies: each point is a crossing and its 10 km/h reference run. "
                    "A single study sweeps its parameter (--values overrides the values of docs/model.md §6); "
                    "'--param NAME --values V ...' (repeatable) sweeps any scenario parameter, several of "
                    "them as a grid (cartesian product, the first outermost). Names and units: speed km/h, "
                    "gap mm, k1 kN/mm, position 1..8, wheel_x m, belt on|off, patch variable|static, dt s, "
                    "d_in, d_out, x_monitor m, ref_speed_kmh, vehicle.<field>, joint.<field> (SI).")
    p.add_argument("study", nargs="?", choices=[*STUDIES, "all"],
                   help="positions (1..8), speed (10..120 km/h), gap (20..80 mm), k1 (20..160 kN/mm), all")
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

    f = sub.add_parser(
        "fit", help="identify free parameters from target impact factors (bounded least squares)",
        description="Fit free scenario parameters to target impact factors (mu, IM) with bounded nonlinear least "
                    "squares, residuals scaled by each target's tolerance; evaluations on the process pool or a "
                    "Dask cluster, stored (--out) so a cut fit resumes. Parameter names as in a study (CLI units: "
                    "speed km/h, gap mm, dh_1..dh_5 mm, ...; vehicle.<field>, joint.<field> in SI); a discrete "
                    "parameter (patch_length, belt, patch, reference) is fitted per value.")
    f.add_argument("--targets", required=True, metavar="FILE",
                   help="TOML: [targets] NAME = {value, tol} (mu_FL..mu_RR, IM_front_CB1..IM_rear_CB5) and optional "
                        "[scenario.run|vehicle|joint] tables")
    f.add_argument("--free", action="append", metavar="NAME[=LO:HI|=V1,V2]",
                   help="a free parameter with its bounds (default: its natural range, else 0.5x..2x); repeatable")
    f.add_argument("--engine", choices=["monolithic", "cosim"], default="monolithic",
                   help="engine of the evaluations (default monolithic)")
    f.add_argument("--check", action=argparse.BooleanOptionalAction, default=True,
                   help="run the optimum co-simulated and report its targets (default on)")
    f.add_argument("--max-nfev", dest="max_nfev", type=int, default=40, help="most residual evaluations per fit")
    f.add_argument("--scan", type=int, default=3, metavar="LEVELS",
                   help="start each fit from the best point of a grid of LEVELS values per free parameter "
                        "(default 3; 0: from the base scenario; skipped beyond 4 continuous parameters)")
    add_pool_options(f, "evaluations", "evaluations", "evaluations")
    f.add_argument("--out", metavar="DIR", help="store the evaluations, fit.json and optimum.toml here")
    f.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    f.add_argument("--no-progress", action="store_true", help="no progress output")
    add_scenario_options(f)
    add_cosim_options(f)
    f.set_defaults(handler=cmd_fit)

    e = sub.add_parser("export-ssp", help="write the two FMUs and the scenario as an SSP 1.0 archive")
    add_scenario_options(e)
    e.add_argument("--out", required=True, metavar="FILE", help="the .ssp archive to write")
    e.add_argument("--step", type=float, default=2e-4, metavar="S",
                   help="communication step written for libcosim (OSP annotation) [s] (default 2e-4)")
    e.add_argument("--fmu-dir", dest="fmu_dir", default="fmus", metavar="DIR", help="where the FMUs are built")
    e.set_defaults(handler=cmd_export_ssp)

    c = sub.add_parser("check-ssp", help="validate an SSP archive of the vehicle and MBEJ FMUs")
    c.add_argument("file", metavar="FILE")
    c.set_defaults(handler=cmd_check_ssp)

    r = sub.add_parser("run-ssp", help="check an SSP archive, run it in libcosim or fmpy, print the peaks")
    r.add_argument("file", metavar="FILE")
    r.add_argument("--tool", choices=list(RUNNERS), default="libcosim", help="which tool runs it (default libcosim)")
    r.add_argument("--step", type=float, metavar="S", help="communication step [s] (default: the SSD's)")
    r.add_argument("--stop", type=float, metavar="S", help="stop time [s] (default: the SSD's)")
    r.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    r.add_argument("--force", action="store_true", help="run even if larger than the size limit (1 GiB recorded)")
    r.set_defaults(handler=cmd_run_ssp)
    return parser


def main(argv=None):
    _T0[0] = time.perf_counter()
    try:
        from mbej_common.parameters import ParameterError

        from .simulator import InterfaceError

        from threadpoolctl import threadpool_limits

        args = make_parser().parse_args(argv)
        try:
            # the products are small (tens to hundreds of rows): BLAS threads never pay and fight over
            # the cores with a process pool or with FMUs hosted in this process
            with threadpool_limits(limits=1):
                return args.handler(args)
        except (ParameterError, InterfaceError) as exc:  # bad input or an FMU of another interface
            print(f"mbej-cosim: error: {exc}", file=sys.stderr)
            return 2
        except MemoryError as exc:
            print(f"mbej-cosim: error: out of memory ({exc or 'MemoryError'}); the size limits of "
                  f"master/limits.py refuse such runs unless --force is given", file=sys.stderr)
            return 1
        except OSError as exc:  # the environment (a disk full, a folder gone), not the input
            print(f"mbej-cosim: error: {exc}", file=sys.stderr)
            return 1
    except KeyboardInterrupt:  # outside any FMU call (there SIGINT only sets a flag): nothing half-done is kept
        print("\nmbej-cosim: interrupted", file=sys.stderr)
        from .interrupt import EXIT_INTERRUPTED
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
