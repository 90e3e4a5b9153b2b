"""Command line: ``mbej-cosim run | build | study | fit | export-ssp | check-ssp | run-ssp``.

The only package that knows argparse, a module per command: each parses its options into the
library's plain objects (`ScenarioInput`, `CosimOptions`, an engine, study specs), checks every
input before anything is computed or any FMU is loaded, calls the command's job
(`master.run.job.run_job`, `master.study.study_job`, `master.fit.job.fit_job`, ...) and prints what it
returns.  A bad value ends the command with a message naming the parameter and its range, and
exit status 2; a failure during the work exit status 1; Ctrl-C 130 (SIGTERM 143, SIGHUP 129).
"""
from __future__ import annotations

import argparse
import sys
import time

from master.cli import build, fit, run, ssp, study
from master.cli.options import STARTED, check_environment, scenario_input

__all__ = ["main", "make_parser", "scenario_input"]


def make_parser():
    parser = argparse.ArgumentParser(prog="mbej-cosim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for command in (run, build, study, fit, ssp):
        command.add_parser(sub)
    return parser


# a parameter the command line sets in other units: SI name -> (argparse dest, option, unit, factor to SI)
SHORTHANDS = {"B": ("gap", "--gap", "mm", 1e-3), "k1": ("k1", "--k1", "kN/mm", 1e6),
              "exit_step": ("exit_step", "--exit-step", "mm", 1e-3),
              **{f"dh_{i}": ("dh", "--dh", "mm", 1e-3) for i in range(1, 6)}}


def as_given(exc, args):
    """' (given as --gap 999 mm)' when the parameter a message names (in SI) came from an option in
    other units, so the user finds the value they typed; '' otherwise."""
    entry = SHORTHANDS.get(getattr(exc, "name", None))
    if entry is None or getattr(args, entry[0], None) is None:
        return ""
    dest, option, unit, _ = entry
    given = getattr(args, dest)
    text = " ".join(f"{v:g}" for v in given) if isinstance(given, (list, tuple)) else f"{given:g}"
    return f" (given as {option} {text} {unit})"


def _printable_streams():
    """stdout and stderr never fail on a character their encoding lacks (PYTHONIOENCODING=ascii and a
    unicode --out ended in a UnicodeEncodeError traceback after the run): it is shown escaped."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.reconfigure(errors="backslashreplace")
        except (AttributeError, ValueError, OSError):  # not a text file of the interpreter's (a test's StringIO)
            pass


def main(argv=None):
    STARTED[0] = time.perf_counter()
    _printable_streams()
    from master.process import interrupt
    previous = interrupt.install()  # SIGTERM and SIGHUP end a command as Ctrl-C does (exit 143, 129)
    try:
        rc = _main(argv)
        return interrupt.exit_status() if rc == interrupt.EXIT_INTERRUPTED else rc
    finally:
        interrupt.restore(previous)


def _main(argv):
    from master.cli.options import check_memory_limit
    too_low = check_memory_limit()  # before scipy loads: under a low ulimit -v its BLAS spins for minutes
    if too_low:
        print(f"mbej-cosim: error: {too_low}", file=sys.stderr)
        return 1
    try:
        from cosim_common.ckernel import BuildError
        from cosim_common.parameters import ParameterError

        from master.coupling.simulator import InterfaceError

        from master.process import tempdirs
        from master.process.side import one_blas_thread

        tempdirs.sweep()  # the temporary folders of commands that died without removing them (SIGKILL)
        args = make_parser().parse_args(argv)
        try:
            check_environment()  # a bogus MBEJ_JOINT_KERNEL / MBEJ_VEHICLE_KERNEL, before anything is loaded
            # the products are small (tens to hundreds of rows): BLAS threads never pay and fight over
            # the cores with a process pool or with FMUs hosted in this process (the libraries loaded
            # later too: scipy's, with scipy.linalg)
            with one_blas_thread():
                return args.handler(args)
        except (ParameterError, InterfaceError) as exc:  # bad input or an FMU of another interface
            print(f"mbej-cosim: error: {exc}{as_given(exc, args)}", file=sys.stderr)
            return 2
        except BuildError as exc:  # a compiler that runs and fails ($CC=/bin/false): not a traceback
            print(f"mbej-cosim: error: {exc}", file=sys.stderr)
            return 1
        except MemoryError as exc:  # not the size limits' fault: the machine's memory, or a ulimit, ran out
            print(f"mbej-cosim: error: out of memory ({exc or 'MemoryError'}): this process could not get the memory "
                  f"it asked for (the machine's, or a limit such as ulimit -v); --dry-run states a run's expected "
                  f"peak memory", file=sys.stderr)
            return 1
        except OSError as exc:  # the environment (a disk full, a folder gone), not the input
            print(f"mbej-cosim: error: {exc}", file=sys.stderr)
            return 1
    except KeyboardInterrupt:  # outside any FMU call (there SIGINT only sets a flag): nothing half-done is kept
        from master.process.interrupt import cause
        print(f"\nmbej-cosim: interrupted ({cause()})", file=sys.stderr)
        from master.process.interrupt import EXIT_INTERRUPTED
        return EXIT_INTERRUPTED
    finally:
        if "master.study.lock" in sys.modules:  # the --out lock of a study or fit, dropped when it ends
            sys.modules["master.study.lock"].release_all()
