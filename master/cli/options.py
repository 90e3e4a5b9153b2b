"""The options the commands share, and what turns them into the library's objects.

Declarations (`add_scenario_options`, `add_cosim_options`, `add_pool_options`) and conversions
(`scenario_input`, `cosim_options`, `make_executor`, `pool_engine`); `fmu_paths` builds the FMUs
a co-simulated command uses when they are stale (the command line is where FMUs are built: the
engines take files).
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

SCENARIO_OPTIONS = {  # CLI dest -> ScenarioInput option
    "speed": "speed_kmh", "gap": "gap_mm", "k1": "k1_kN_per_mm", "position": "position", "wheel_x": "wheel_x",
    "belt": "belt", "patch": "patch", "dz": "dz", "dt": "dt", "bridging": "bridging", "patch_length": "patch_length",
    "dh": "dh_mm", "exit_step": "exit_step_mm", "reference": "reference"}
COSIM_OPTIONS = ("algorithm", "step", "extrapolation", "rtol", "atol", "max_iter", "step_far")
STARTED = [time.perf_counter()]  # when this command started (main resets it)


def log(line):
    """A line about what is going on, on stderr (progress for people; stdout carries results)."""
    print(f"mbej-cosim: {line}", file=sys.stderr, flush=True)


def seconds(x):
    return f"{x:.2f} s" if x < 10 else f"{x:.1f} s"


# The address space a command's process needs (ulimit -v): measured VmPeak of run's main process 0.51 GiB
# monolithic, 0.59 GiB co-simulated (the basic crossing; numpy's and scipy's OpenBLAS each reserve their
# buffers, the FMUs their interpreters' modules).  Below it scipy's OpenBLAS does not fail at start-up but
# retries its allocation for ever (ulimit -v 300000: minutes without a word, issue 29).
MIN_ADDRESS_SPACE = 1 << 30


def check_memory_limit():
    """A memory limit (``ulimit -v`` / ``-d``) below `MIN_ADDRESS_SPACE` is refused at once, naming it
    (exit 1): the command could not start its numerics.  Checked before scipy is loaded."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return None
    for name, what, option in (("RLIMIT_AS", "address space", "-v"), ("RLIMIT_DATA", "data segment", "-d")):
        soft = resource.getrlimit(getattr(resource, name))[0] if hasattr(resource, name) else resource.RLIM_INFINITY
        if soft != resource.RLIM_INFINITY and soft < MIN_ADDRESS_SPACE:
            return (f"the process's memory limit is too low to start: {what} {soft / 2**20:.0f} MiB (ulimit {option} "
                    f"{soft // 1024}), a run's process needs about 0.6 GiB of address space and this command asks "
                    f"for at least {MIN_ADDRESS_SPACE / 2**30:g} GiB (below it scipy's BLAS retries its allocation for "
                    f"ever instead of failing); raise it (ulimit {option} unlimited)")
    return None


# the variables mbej_fmu.kernel.ENV and vehicle_fmu.kernel.ENV name (the master imports no physics module:
# tests/test_layers.py; tests/test_robust29.py checks the names agree)
KERNEL_VARIABLES = ("MBEJ_JOINT_KERNEL", "MBEJ_VEHICLE_KERNEL")


def check_environment():
    """The environment variables the physics reads, checked before any command runs: a bogus
    ``MBEJ_JOINT_KERNEL`` ended in a traceback, a bogus ``MBEJ_VEHICLE_KERNEL`` was reported as "the
    front tires cannot be calibrated".  ScenarioError (exit 2) naming the variable and its values."""
    from cosim_common.ckernel import IMPLS

    from master.inputs.scenario import ScenarioError

    for env in KERNEL_VARIABLES:
        value = os.environ.get(env)
        if value and value.strip().lower() not in IMPLS:
            raise ScenarioError(f"environment variable {env} = {value!r}: it must be one of {', '.join(IMPLS)} "
                                f"(or unset: auto)")


# ------------------------------------------------------------------------------------ declarations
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
    from master.coupling.algorithms import ALGORITHMS

    p.add_argument("--algorithm", choices=list(ALGORITHMS), help="coupling algorithm (default jacobi)")
    p.add_argument("--step", type=float, metavar="S", help="communication step [s] (default 2e-4)")
    p.add_argument("--extrapolation", type=int, choices=[0, 1, 2],
                   help="order of the force extrapolation into the joint (default 1)")
    p.add_argument("--rtol", type=float, help="iterative: relative tolerance (default 1e-6)")
    p.add_argument("--atol", type=float, help="iterative: absolute tolerance, normalised values (default 1e-6)")
    p.add_argument("--max-iter", type=int, dest="max_iter", help="iterative: iterations per step (default 10)")
    p.add_argument("--step-far", type=float, dest="step_far", metavar="S",
                   help="step while nothing recorded could change (no tire near the joint, the joint and, for mu, "
                        "the tires quiet) [s]: a multiple of --step (default: the most steps within 4e-3 s; 0: "
                        "none); monolithic: the most internal steps within it")
    p.add_argument("--fmu-dir", dest="fmu_dir", default="fmus", metavar="DIR",
                   help="where the FMUs are built (default fmus)")
    p.add_argument("--vehicle-fmu", dest="vehicle_fmu", metavar="FMU", help="use another vehicle FMU")
    p.add_argument("--joint-fmu", dest="joint_fmu", metavar="FMU", help="use another MBEJ FMU")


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
    p.add_argument("--overwrite", action="store_true",
                   help=f"discard what --out holds already and start over (without it, or --resume, a folder that "
                        f"holds {stored} is refused)")
    p.add_argument("--force", action="store_true", help=f"run {large} larger than the size limits of a run")


# ------------------------------------------------------------------------------------ conversions
def scenario_values(args):
    """The scenario options given on the command line (ScenarioInput keywords)."""
    opts = {opt: getattr(args, dest, None) for dest, opt in SCENARIO_OPTIONS.items()}
    fat = {k: getattr(args, k) for k in ("detail_category", "aashto_category") if getattr(args, k, None) is not None}
    if fat:
        opts["fatigue"] = fat
    return opts


def scenario_input(args):
    """The `ScenarioInput` of the scenario options (the file is read here, once)."""
    from master.inputs.scenario import ScenarioInput

    return ScenarioInput.from_file(getattr(args, "scenario", None), **scenario_values(args))


def refuse_inert(args, monolithic, fatigue=True):
    """Options given that the command would not use are refused (ScenarioError naming them), never
    ignored: the co-simulation's with ``monolithic`` (no FMU, no coupling algorithm), the iterative
    algorithm's with another algorithm, the fatigue options without the fatigue evaluation."""
    from master.inputs.scenario import ScenarioError

    def given(*dests):
        return [f"--{d.replace('_', '-')}" for d in dests if getattr(args, d, None) is not None]

    if monolithic:
        inert = given("algorithm", "step", "extrapolation", "rtol", "atol", "max_iter", "vehicle_fmu", "joint_fmu")
        if inert:
            raise ScenarioError(f"{', '.join(inert)}: the monolithic run uses no FMU and no coupling algorithm; "
                                f"drop {'it' if len(inert) == 1 else 'them'} or the monolithic option")
    elif getattr(args, "algorithm", None) not in (None, "iterative"):
        inert = given("rtol", "atol", "max_iter")
        if inert:
            raise ScenarioError(f"{', '.join(inert)}: only the iterative algorithm iterates (--algorithm "
                                f"{args.algorithm} does not); drop {'it' if len(inert) == 1 else 'them'}")
    elif getattr(args, "algorithm", None) is None and given("rtol", "atol", "max_iter"):
        raise ScenarioError(f"{', '.join(given('rtol', 'atol', 'max_iter'))}: only --algorithm iterative iterates "
                            f"(the default is jacobi)")
    if not fatigue:
        inert = given("detail_category", "aashto_category")
        if inert:
            raise ScenarioError(f"{', '.join(inert)}: the fatigue evaluation is off (--no-fatigue)")


def cosim_options(args, monolithic=False):
    """The `cosim.CosimOptions` of the command line (checked on their own: a bad value is refused
    with --monolithic too, not ignored); with ``monolithic`` without --step-far, which is then the
    monolithic run's (`monolithic_step_far`), not a multiple of a communication step."""
    from master.engines.cosim import CosimOptions

    return CosimOptions(**{k: getattr(args, k) for k in COSIM_OPTIONS if getattr(args, k, None) is not None
                           and not (monolithic and k == "step_far")})


def monolithic_step_far(value):
    """--step-far of a monolithic run: 0 (none), None (the default), or a positive finite step [s]
    (the far steps are the most internal steps within it)."""
    from cosim_common.parameters import require
    if value is not None and value != 0:
        require(isinstance(value, float) and 0 < value < 1e3, "step_far", value, "> 0 (or 0: none)", "s")
    return value


def make_executor(args, fmus):
    """Where a study's or a fit's crossings run: a Dask cluster (--scheduler; the FMUs scattered
    to it once), this process (--workers 0) or a process pool (--workers N, default all cores).
    Returns (executor, fmus as the workers receive them)."""
    from master import study

    if args.scheduler:
        executor = study.DaskExecutor(args.scheduler)
        return executor, (executor.scatter(fmus) if fmus is not None else None)
    if args.workers == 0:
        return study.SerialExecutor(), fmus
    return study.PoolExecutor(args.workers or os.cpu_count() or 1), fmus


def pool_engine(args, base_sc, monolithic, fatigue=False, what="study"):
    """What study and fit both check and set up before any crossing runs: --resume needs --out,
    --out writable, --workers, --scheduler reachable, the co-simulation options against the base
    scenario (made with --monolithic too: a bad value is refused, not ignored), the FMUs.
    Returns (engine spec, executor, fmus as the workers receive them, resume)."""
    from cosim_common.parameters import integer

    from master import study
    from master.evaluation.outputs import check_output_dir
    from master.inputs.scenario import ScenarioError

    resume = args.resume or args.retry_failed
    if resume and not args.out:
        raise ScenarioError("--resume needs --out DIR (where what was computed is stored)")
    if resume and args.overwrite:
        raise ScenarioError("--resume and --overwrite exclude each other: continue what --out holds, or discard it")
    if args.out is not None:
        check_output_dir(args.out)  # an empty --out is refused, not taken for none
        from master.study.lock import lock_out
        lock_out(args.out, what, log)  # one study or fit per folder: a second is refused naming the first's pid
        study.check_store(args.out, resume, args.overwrite, what)
    if args.workers is not None:
        integer("workers", args.workers, 0)
    if args.scheduler:
        study.check_scheduler(args.scheduler)
    opts = cosim_options(args, monolithic)
    if monolithic:
        engine, fmus = study.engine_spec(True, fatigue=fatigue, force=args.force,
                                         step_far=monolithic_step_far(args.step_far))
    else:
        from master.run.fmus import check_fmus, fmu_paths
        opts.check(base_sc)
        check_fmus(args.fmu_dir, args.vehicle_fmu, args.joint_fmu)
        engine, fmus = study.engine_spec(False, opts, fmu_paths(args.fmu_dir, args.vehicle_fmu, args.joint_fmu),
                                         scheduler=bool(args.scheduler), fatigue=fatigue, force=args.force)
    executor, fmus = make_executor(args, fmus)
    return engine, executor, fmus, resume
