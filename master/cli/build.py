"""``mbej-cosim build``: the FMUs, only when their sources changed (``--force``: always)."""
from __future__ import annotations

import time

from master.cli.options import STARTED, log, seconds


def add_parser(sub):
    build = sub.add_parser("build", help="build the FMUs into fmus/ (only when stale): vehicle.fmu and mbej.fmu "
                                         "(PythonFMU), vehicle-native.fmu and mbej-native.fmu (FMI 2.0, no Python), "
                                         "vehicle-native-fmi3.fmu and mbej-native-fmi3.fmu (FMI 3.0)")
    build.add_argument("--fmu-dir", default="fmus", metavar="DIR")
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    build.set_defaults(handler=cmd_build)


def cmd_build(args):
    from fmu_build import build_fmus, stale_fmus

    from master.evaluation.outputs import check_output_dir

    check_output_dir(args.fmu_dir, "--fmu-dir")
    todo = ["vehicle", "mbej"] if args.force else stale_fmus(args.fmu_dir)
    times = {}
    last = [time.perf_counter(), None]

    def step(line):  # each step of the build, and how long the one before took
        now = time.perf_counter()
        if last[1] is not None:
            times[last[1]] = now - last[0]
        last[0], last[1] = now, line
        log(line)

    paths = build_fmus(args.fmu_dir, force=args.force, log=step)
    from fmu_build.native_models import MODELS, build_native_fmus, native_stale
    native_failed = None
    for model in MODELS:  # the native vehicle, the native joint of the default design
        if args.force or native_stale(args.fmu_dir, model=model):
            todo += [model.name, f"{model.name}-fmi3"]
        try:  # every platform zig can reach (without it: this machine's, the others named)
            paths.update(build_native_fmus(args.fmu_dir, force=args.force, log=step, model=model))
        except RuntimeError as exc:
            from cosim_common.ckernel import find_compiler
            if find_compiler() is None:  # documented: without a C compiler, the FMUs for Python hosts only
                log(f"the {model.name} FMUs were not built: {exc}")
            else:  # a compiler that failed (ulimit -n 20 exited 0 without the native vehicle): a failure
                native_failed = native_failed or (model, exc)
    if last[1] is not None:
        times[last[1]] = time.perf_counter() - last[0]
    for name, path in paths.items():
        print(f"{name}: {path}" + ("" if name in todo else " (up to date)"))
    total = time.perf_counter() - STARTED[0]
    print(f"wall time {seconds(total)}" + (": " + ", ".join(f"{k.split(' (')[0]} {seconds(v)}" for k, v in times.items())
                                           if times else " (nothing to build)"))
    if native_failed is not None:
        model, exc = native_failed
        log(f"error: the native {'vehicle' if model.name.startswith('vehicle') else 'joint'} FMUs were not built: "
            f"{exc}")
        return 1
    return 0
