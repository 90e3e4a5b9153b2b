"""``mbej-cosim fit``: parse, set up the pool, `fit.job.fit_job`, print."""
from __future__ import annotations

import argparse
import json
import sys

from master.process import interrupt
from master.evaluation.summary import json_safe

from master.cli.options import (add_cosim_options, add_pool_options, add_scenario_options, cosim_options,
                                pool_engine, scenario_values)
from master.run.fmus import fmu_paths


def add_parser(sub):
    f = sub.add_parser(
        "fit", help="identify free parameters from target impact factors (bounded least squares)",
        description="Fit free scenario parameters to target impact factors (mu, IM) with bounded nonlinear least "
                    "squares, residuals scaled by each target's tolerance; evaluations on the process pool or a "
                    "Dask cluster, stored (--out) so a cut fit resumes. Parameter names as in a study (CLI units: "
                    "speed km/h, gap mm, dh_1..dh_5 mm, ...; vehicle.<field>, joint.<field> in SI); a discrete "
                    "parameter (patch_length, belt, patch, reference) is fitted per value.")
    f.add_argument("--targets", required=True, metavar="FILE",
                   help="TOML: [targets] NAME = {value, tol} (mu_FL..mu_RR, IM_front_CB1..IM_rear_CB5) at the base "
                        "scenario, [targets.COND] NAME = {...} at the conditions [conditions.COND] (study parameters, "
                        "largest_over = STUDY, values), optional [scenario.run|vehicle|joint] tables "
                        "(docs/calibration.md)")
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
    f.add_argument("--sample", type=int, default=None, metavar="N",
                   help="add N quasi-random points (scrambled Sobol, seed 0) to the scan, for any number of "
                        "parameters (default 0 up to 4 continuous parameters, 64 beyond)")
    f.add_argument("--starts", type=int, default=1, metavar="K",
                   help="run the local fit from each of the K best distinct scanned points, keep the best (default 1)")
    add_pool_options(f, "evaluations", "evaluations", "evaluations")
    f.add_argument("--out", metavar="DIR", help="store the evaluations, fit.json and optimum.toml here")
    f.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    f.add_argument("--no-progress", action="store_true", help="no progress output")
    add_scenario_options(f)
    add_cosim_options(f)
    f.set_defaults(handler=cmd_fit)


def cmd_fit(args):
    from cosim_common.parameters import integer

    from master import fit
    from master import study
    from master.fit.job import fit_job
    from master.inputs.scenario import ScenarioError, ScenarioInput, load_scenario_file

    targets, tables, conditions = fit.read_targets(args.targets)
    if args.scenario:  # a scenario file on top of the targets file's [scenario] tables
        for name, table in load_scenario_file(args.scenario).items():
            tables = {**tables, name: {**tables.get(name, {}), **table}} if isinstance(table, dict) else tables
    base = ScenarioInput(tables, scenario_values(args))
    base_sc = base.build()
    frees = [fit.parse_free(spec, base) for spec in args.free or []]
    if not frees:
        raise ScenarioError("give at least one --free NAME[=lo:hi]")
    names = [f.name for f in frees]
    if len(set(names)) != len(names):
        raise ScenarioError(f"parameter freed twice: {names}")
    integer("max_nfev", args.max_nfev, 1)
    integer("scan", args.scan, 0)
    n_cont = len([f for f in frees if not f.discrete])
    sample = (64 if n_cont > 4 else 0) if args.sample is None else integer("sample", args.sample, 0)
    integer("starts", args.starts, 1)
    fit.check_conditions(conditions, base)  # every condition's scenario builds, before the pool starts
    cosim_options(args).check(base_sc)  # the co-simulated check of the optimum uses them too
    engine, executor, fmus, resume = pool_engine(args, base_sc, args.engine == "monolithic", what="fit")
    try:  # the reference speed and the size limits of every condition's crossings
        fit.check_conditions(conditions, base, engine)
    except BaseException:
        executor.close()
        raise
    check_engine = None
    if args.check and args.engine == "monolithic":
        from master.engines.cosim import CoSimulation
        check_engine = CoSimulation(cosim_options(args).check(base_sc),
                                    fmu_paths(args.fmu_dir, args.vehicle_fmu, args.joint_fmu))
    store = study.Store(args.out, resume)
    if args.retry_failed:
        store.forget_failed()
    command = {"targets_file": str(args.targets),
               "line": f"mbej-cosim fit --targets {args.targets} " + " ".join(f"--free {f}" for f in args.free)}
    try:
        job = fit_job(targets, frees, base, engine, fmus, executor, store, command=command, out=args.out,
                      check_engine=check_engine, conditions=conditions, progress=not args.no_progress,
                      max_nfev=args.max_nfev, log=(lambda m: None) if args.no_progress else None,
                      scan=args.scan if n_cont <= 4 else 0, sample=sample, starts=args.starts)
    finally:
        executor.close()
        store.close()
    if job.interrupted == "fit":
        print("interrupted: the evaluations are stored; rerun with --resume to continue", file=sys.stderr)
        return job.exit_status
    if args.json:
        print(json.dumps(json_safe(job.report)))
    else:
        info, check = job.info, job.check
        print(fit.format_fit(job.results, targets))
        print(f"{info['crossings_computed']} crossings computed, {info['crossings_reused']} reused, "
              f"{info['wall_time_s']:.1f} s")
        if check is not None:
            print("co-simulated check of the optimum: " + ", ".join(
                f"{k} {v['cosim']:.4f} (monolithic {v['monolithic']:.4f})" for k, v in check["targets"].items()
                if v["cosim"] is not None and v["monolithic"] is not None))
        if args.out and not job.failed:
            print(f"results written to {args.out} (fit.json, optimum.toml, fit.png)")
    for what, why in job.failed:
        print(f"mbej-cosim: error: could not write {what} to {args.out}: {why}", file=sys.stderr)
    if job.interrupted == "check":
        print(f"mbej-cosim: interrupted ({interrupt.cause()}) in the co-simulated check of the optimum; "
              f"the fit is complete"
              + (f" and written to {args.out}" if args.out and not job.failed else ""), file=sys.stderr)
    return job.exit_status
