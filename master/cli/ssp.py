"""``mbej-cosim export-fmu | export-ssp | check-ssp | run-ssp``: the native joint FMU of a joint
design, and the FMUs as an SSP 1.0 system."""
from __future__ import annotations

import json
import sys

from master.evaluation.summary import json_safe
import time

from master.cli.options import STARTED, add_scenario_options, log, scenario_input, seconds
from master.run.fmus import check_fmus, fmu_paths


def add_parser(sub):
    from master.ssp import RUNNERS

    x = sub.add_parser("export-fmu", help="write the native joint FMU (no Python needed) of the scenario's joint "
                                          "design, FMI 2.0 or 3.0, with every platform's binary zig builds")
    add_scenario_options(x)
    x.add_argument("--out", required=True, metavar="FILE", help="the .fmu file to write")
    x.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    x.add_argument("--fmu-dir", dest="fmu_dir", default="fmus", metavar="DIR",
                   help="where the default native joint (whose binaries it takes) is built")
    x.set_defaults(handler=cmd_export_fmu)

    e = sub.add_parser("export-ssp", help="write the two FMUs and the scenario as an SSP 1.0 archive")
    add_scenario_options(e)
    e.add_argument("--out", required=True, metavar="FILE", help="the .ssp archive to write")
    e.add_argument("--step", type=float, default=2e-4, metavar="S",
                   help="communication step written for libcosim (OSP annotation) [s] (default 2e-4)")
    e.add_argument("--fmu-dir", dest="fmu_dir", default="fmus", metavar="DIR", help="where the FMUs are built")
    e.add_argument("--vehicle-fmu", dest="vehicle_fmu", metavar="FMU",
                   help="ship this vehicle FMU (default: the native one, every platform zig builds; "
                        "fmus/vehicle.fmu is the PythonFMU one)")
    e.add_argument("--joint-fmu", dest="joint_fmu", metavar="FMU", help="ship this MBEJ FMU")
    e.set_defaults(handler=cmd_export_ssp)

    c = sub.add_parser("check-ssp", help="validate an SSP archive of the vehicle and MBEJ FMUs")
    c.add_argument("file", metavar="FILE")
    c.set_defaults(handler=cmd_check_ssp)

    r = sub.add_parser("run-ssp", help="check an SSP archive, run it in libcosim, ecos or fmpy, print the peaks")
    r.add_argument("file", metavar="FILE")
    r.add_argument("--tool", choices=list(RUNNERS), default="libcosim",
                   help="which tool runs it: libcosim, ecos (ecospy's Python API, in this process), ecos-cli "
                        "(ecos's own executable, a process without Python), fmpy (default libcosim)")
    r.add_argument("--step", type=float, metavar="S", help="communication step [s] (default: the SSD's)")
    r.add_argument("--stop", type=float, metavar="S", help="stop time [s] (default: the SSD's)")
    r.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    r.add_argument("--force", action="store_true", help="run even if larger than the size limit (1 GiB recorded)")
    r.set_defaults(handler=cmd_run_ssp)


def cmd_export_fmu(args):
    import zipfile

    from master.evaluation.outputs import check_output_dir, check_output_file
    from master.inputs.scenario import ScenarioError
    from master.run.fmus import export_design, joint_model_identifier

    sc = scenario_input(args).build()
    check_output_file(args.out, kind=zipfile.is_zipfile)  # an existing file replaced only if an archive
    check_output_dir(args.fmu_dir, "--fmu-dir")
    try:
        out, platforms = export_design(sc, args.fmu_dir, args.out, args.fmi, log=log)
    except ValueError as exc:
        raise ScenarioError(f"no native joint FMU for this joint design: {exc} (the PythonFMU joint, "
                            f"fmus/mbej.fmu, runs it)") from None
    print(f"wrote {out}: the native joint (FMI {args.fmi}.0, {joint_model_identifier()}) of the joint with gap B = "
          f"{sc.joint.B * 1e3:g} mm, k1 = {sc.joint.k1 / 1e6:g} kN/mm (every [joint] parameter but HZ, W_Z, A_weld "
          f"fixed: its modal basis is inside); binaries: {', '.join(platforms)}")
    return 0


def cmd_export_ssp(args):
    from master.evaluation.outputs import check_output_file, is_ssp_archive
    from master.inputs.scenario import check_exchanges
    from master.ssp import SSV_PATHS, coupling_connections, export_ssp

    from cosim_common.parameters import positive, require

    from master.engines.cosim import STEP_MIN

    sc = scenario_input(args).build()
    positive("step", args.step, "s")
    require(args.step >= STEP_MIN, "step", args.step, f">= {STEP_MIN:g} s (whole nanoseconds, as libcosim counts)")
    sc.internal_step_within(args.step)
    for kmh in sc.speeds:  # the archive's step, as another tool will run it
        check_exchanges(sc, args.step, "step", kmh)
    check_output_file(args.out, kind=is_ssp_archive)
    stale = check_fmus(args.fmu_dir, args.vehicle_fmu, args.joint_fmu)
    if stale:
        log(f"building {', '.join(stale)} in {args.fmu_dir}")
    paths = fmu_paths(args.fmu_dir, args.vehicle_fmu, args.joint_fmu, all_platforms=True)
    if hasattr(paths["mbej"], "for_design"):  # the native joint: the FMU of the scenario's joint design
        paths["mbej"] = paths["mbej"].for_design(sc.joint)
    out = export_ssp(sc, args.out, step=args.step, fmu_paths=paths)
    print(f"wrote {out}: vehicle + mbej, {len(coupling_connections())} connections, parameter sets "
          f"{', '.join(SSV_PATHS.values())}, stop time {sc.stop_time:.6g} s, communication step {args.step:g} s")
    return 0


def cmd_check_ssp(args):
    from master.ssp import check_ssp, scenario_from_ssp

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
    for warning in system.warnings:
        print(f"mbej-cosim: warning: {warning}", file=sys.stderr)
    return 0


def cmd_run_ssp(args):
    from master.process import interrupt, progress
    from master.ssp import RUNNERS, SspRunError, joint_window

    try:
        res = RUNNERS[args.tool](args.file, step=args.step, stop=args.stop, force=args.force,
                                 progress=progress.for_terminal())
    except SspRunError as exc:
        print(f"mbej-cosim: error: {exc}", file=sys.stderr)
        return 1
    total = time.perf_counter() - STARTED[0]
    parts = dict(res.timings or {})
    parts["other_s"] = total - sum(parts.values())
    summary = {"tool": res.tool, "steps": len(res.t) if res.steps_done is None else res.steps_done,
               "stop_time": float(res.t[-1]) if len(res.t) else None,
               "wall_time_s": res.wall_time, "wall_time_total_s": total, "timings": parts}
    if res.parameters:
        summary["parameters"] = res.parameters
    if res.resolution:   # the smallest difference the tool's output shows (ecos's CSV) [SI]
        summary["resolution"] = max(res.resolution.values())
    t_reach, t_leave = joint_window(args.file)
    t_end = float(res.t[-1]) if len(res.t) else 0.0
    summary["crossing_complete"] = t_end >= t_leave * (1 - 1e-9)
    note = None
    if len(res.t) and t_end > t_reach:
        pk = res.peak_values()
        summary.update({"F_tire_max_N": dict(zip(("FL", "FR", "RL", "RR"), map(float, pk["F_tire_max"]))),
                        "deflection_max_m": {f"CB{i}": float(d) for i, d in enumerate(pk["deflection_max"], 1)}})
        if not summary["crossing_complete"]:
            note = (f"the run ends at t = {t_end:.4g} s, before the rear tire leaves the joint (at {t_leave:.4g} s): "
                    f"the peaks are those of the part run, not the crossing's")
    elif len(res.t):
        note = (f"the run ends at t = {t_end:.4g} s, before any tire reaches the joint (at {t_reach:.4g} s): no peaks "
                f"(run to at least {t_leave:.4g} s for the crossing's)")
    if note:
        summary["note"] = note
    if res.interrupted:
        summary["interrupted"] = True
    if args.json:
        print(json.dumps(json_safe(summary)))
    else:
        names = {"load_s": "FMU loading", "steps_s": "steps", "read_s": "reading the results",
                 "other_s": "other (start-up, checking the archive)"}
        to = f" to t = {summary['stop_time']:.6g} s" if summary["stop_time"] is not None else ""
        print(f"{res.tool}: {summary['steps']} steps{to}; wall time {seconds(total)}: "
              + ", ".join(f"{names[k]} {seconds(v)}" for k, v in parts.items()))
        if res.parameters:
            print("parameters as the components report them: "
                  + ", ".join(f"{k} = {v:g}" for k, v in res.parameters.items()))
        if res.resolution:
            print(f"values as the tool wrote them, to {summary['resolution']:g} (SI: N, m; ecos's CSV has 6 decimals)")
        if "F_tire_max_N" in summary:
            print("peak tire force [kN]:      " + "  ".join(f"{k} {v / 1e3:8.3f}" for k, v in summary["F_tire_max_N"].items()))
            print("peak CB deflection [mm]:   " + "  ".join(f"{k} {v * 1e3:7.4f}" for k, v in summary["deflection_max_m"].items()))
        if note:
            print(f"note: {note}")
    if res.interrupted:
        print(f"mbej-cosim: interrupted ({interrupt.cause()}) after {summary['steps']} steps"
              + (" (the peaks so far above)" if len(res.t) else "; fmpy's runner keeps its rows: nothing recorded"),
              file=sys.stderr)
        return interrupt.EXIT_INTERRUPTED
    return 0
