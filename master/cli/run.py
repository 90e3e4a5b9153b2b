"""``mbej-cosim run``: parse, check everything, `job.run_job`, print."""
from __future__ import annotations

import argparse
import json
import sys

from master.process import interrupt
from master.cli.options import (STARTED, add_cosim_options, add_scenario_options, cosim_options, log,
                                monolithic_step_far, refuse_inert, scenario_input, seconds)
from master.run.fmus import check_fmus, fmu_paths, scenario_joint, try_fmu


def add_parser(sub):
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


def scenario_line(sc):
    return (f"{sc.speed_kmh:g} km/h, gap {sc.joint.B * 1e3:g} mm, k1 {sc.joint.k1 / 1e6:g} kN/mm, "
            f"left-rear wheel path x = {sc.wheel_x:g} m, belt {'on' if sc.belt else 'off'}, patch {sc.patch}")


def timings_line(parts):
    """The job's timings (`job.timings`) as one line for people."""
    names = {"crossing": "crossing", "static_reference": "static reference", "reference": "reference run",
             "outputs": "outputs", "other": "other"}
    lines = []
    for key, p in parts.items():
        if key == "other":
            lines.append(f"other {seconds(p['total_s'])} (start-up of Python and the libraries, checks, FMU build)")
        elif "steps" in p:
            detail = (f"FMU start-up {seconds(p['fmu_startup_s'])}, " if p.get("fmu_startup_s") else "")
            detail += f"{p['steps']} steps {seconds(p['time_loop_s'])}"
            if "own_process_s" in p:  # run in a second process beside the crossing: total_s is the wait for it
                detail = f"waited for; {seconds(p['own_process_s'])} in a second process beside the crossing: {detail}"
            lines.append(f"{names[key]} {seconds(p['total_s'])} ({detail})")
        else:
            lines.append(f"{names[key]} {seconds(p['total_s'])}")
    return f"wall time {seconds(sum(p['total_s'] for p in parts.values()))}: " + ", ".join(lines)


def cmd_run(args):
    from master.process.side import spare_core
    from master.evaluation.outputs import PlotWorker, check_output_dir

    # every check first: options, scenario, output folder, size, FMU files; nothing is loaded yet
    refuse_inert(args, args.monolithic, args.fatigue)
    sc = scenario_input(args).build().check_reference()
    opts = cosim_options(args, args.monolithic)  # made with --monolithic too: a bad value is refused, not ignored
    opts = None if args.monolithic else opts.check(sc)
    if args.out is not None:
        check_output_dir(args.out)  # an empty --out is refused, not taken for none
    parallel = spare_core()  # decided once, for the plan and the run
    # the plot worker started now (forked: matplotlib's import, ~0.45 s) while the plan, the FMUs'
    # freshness and the crossing run, not after; closed by run_job, or below if the command ends before it
    plots = PlotWorker(parallel) if args.out is not None and not args.dry_run else None
    try:
        return _run(args, sc, opts, parallel, plots)
    finally:
        if plots is not None:
            plots.close()


def _run(args, sc, opts, parallel, plots):
    from master.process import progress
    from master.run.job import reference_beside, run_job, run_processes
    from master.run.plan import ANNOUNCE_S, duration, plan_run
    from master.evaluation.report import format_run_table

    how = (args.monolithic, opts, monolithic_step_far(args.step_far) if args.monolithic else None)
    plan = plan_run(sc, args.monolithic, opts, args.fatigue, processes=run_processes(sc, args.out, parallel, *how),
                    beside=reference_beside(sc, parallel, *how), step_far=how[2]).check(args.force)
    stale = [] if args.monolithic else check_fmus(args.fmu_dir, args.vehicle_fmu, args.joint_fmu)
    if sc.reference == "run" and sc.ref_speed_kmh == sc.speed_kmh:
        log(f"warning: the crossing runs at its reference speed ({sc.speed_kmh:g} km/h): its IM is 0 by definition "
            f"(y_s is its own peak); --reference static compares it with the parked vehicle")
    if args.dry_run:
        return _dry_run(args, sc, opts, plan, stale)
    if args.monolithic:
        from master.engines.monolithic import Monolithic
        engine = Monolithic(weld_stresses=args.fatigue, step_far=monolithic_step_far(args.step_far))
    else:
        from master.engines.cosim import CoSimulation
        engine = CoSimulation(opts, fmu_paths(args.fmu_dir, args.vehicle_fmu, args.joint_fmu), args.fatigue)
    if plan.seconds > ANNOUNCE_S:
        log(f"expected wall time about {duration(plan.seconds)} ({', '.join(f'{p.name} {duration(p.seconds)}' for p in plan.parts)}; "
            f"estimate of master/run/plan.py); Ctrl-C stops it between two steps and keeps what is done")
    res = run_job(sc, engine, args.out, progress.for_terminal(), STARTED[0], parallel=parallel, plots=plots)
    c, summary = res.crossing, res.summary
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"{engine.label}: {scenario_line(sc)}")
        print(f"{c.history.steps} steps over {sc.stop_time:.4f} s simulated; {timings_line(summary['timings'])}")
        if c.error is None and res.interruption is None:
            print()
            print(format_run_table(summary))
        if args.out and res.written:
            print(f"\nresults written to {args.out}" + (" (partial: interrupted)" if res.interruption else ""))
    for role, names in (summary.get("missing") or {}).items():  # a foreign FMU: said, not only in the JSON
        shown = ", ".join(names[:8]) + (f", ... ({len(names)} in all)" if len(names) > 8 else "")
        log(f"warning: the {'joint' if role == 'mbej' else role} FMU lacks {shown}: what needs them is n/a "
            f"(null in --json), parameters of ours it lacks keep its own values")
    for what, why in res.failed:
        print(f"mbej-cosim: error: could not write {what} to {args.out}: {why}", file=sys.stderr)
    if res.interrupted_after:
        print(f"mbej-cosim: interrupted ({interrupt.cause()}) after the run had finished: its results above "
              f"are complete"
              + (f" and written to {args.out}" if args.out and not res.failed else ""), file=sys.stderr)
    elif res.interruption is not None:
        cut = res.interruption
        total = (sc.at_reference_speed() if cut.part == "reference run" else sc).stop_time
        print(f"mbej-cosim: interrupted ({interrupt.cause()}) in {cut.describe(total)}; "
              + (f"partial results written to {args.out}" if args.out and res.written else "nothing written (no --out)"),
              file=sys.stderr)
    elif c.error is not None:
        print(f"error: {c.error}", file=sys.stderr)
    return res.exit_status


def _dry_run(args, sc, opts, plan, stale):
    """The plan, the FMUs (loaded and initialised with the scenario's parameters where they exist:
    their binary, slave and parameter checks; not where they would be built) and the output folder;
    exit 0 when all is well, 2 (ScenarioError) when an FMU fails to initialise."""
    fmus = {}
    if not args.monolithic:
        for role, path in (("vehicle", args.vehicle_fmu), ("mbej", args.joint_fmu)):
            built = f"{args.fmu_dir}/{'vehicle-native' if role == 'vehicle' else 'mbej-native'}.fmu"
            if path is None and f"{role}-native" in stale:
                fmus[role] = {"path": built, "status": "would be built", "loaded": False}
                continue
            if path is None and role == "mbej":  # the native joint of the scenario's design
                built = str(scenario_joint(sc.joint, built))
            fmus[role] = {"path": path or built, "status": "given" if path else "up to date",
                          "loaded": try_fmu(role, path or built, sc, opts)}
    if args.json:
        print(json.dumps({"dry_run": True, "engine": "monolithic" if args.monolithic else opts.algorithm,
                          "scenario": scenario_line(sc), "plan": plan.to_json(), "fmus": fmus,
                          "out": args.out}))
        return 0
    print(f"{'monolithic' if args.monolithic else opts.algorithm}: {scenario_line(sc)}")
    print("\n".join(plan.describe()))
    for role, f in fmus.items():
        what = {"would be built": "would be built: not loaded",
                "up to date": "up to date; loaded and initialised with the scenario's parameters",
                "given": "an FMU for this platform with our interface; loaded and initialised with the scenario's "
                         "parameters"}[f["status"]]
        print(f"  {role} FMU: {f['path']} ({what})")
    if args.out is not None:
        print(f"  outputs: {args.out} (writable)")
    print("dry run: everything checked, nothing simulated")
    return 0
