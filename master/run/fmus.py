"""The FMU files of a run, a study, a fit or an archive: the given ones checked, the others built on
demand (issue 27: building and opening FMUs belong to the jobs, not to the command line), and the
native joint of each crossing's joint design.

Every function here checks before it builds: `check_fmus` says what would be built and needs no
compiler; `fmu_paths` builds what is stale (each step said through ``log``); `JointForDesigns`
gives each crossing the joint FMU of its design; `scenario_joint` and `export_design` are the dry
run's and ``export-fmu``'s view of the same.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass


def say(line):
    """What is built, on stderr (the command line's progress; stdout carries results)."""
    print(f"mbej-cosim: {line}", file=sys.stderr, flush=True)


@dataclass(frozen=True)
class JointForDesigns:
    """The native joint FMU for each crossing's joint design (issue 25): ``source``, a native joint
    FMU (the default design's, built in --fmu-dir), for its own design, else an FMU made from it for
    the crossing's (`fmu_build.native_joint.design_fmu`: exported once into ``designs/`` beside it,
    reused by every later crossing of that design, no compiler needed).  The engine asks
    `for_design` before it opens the joint (`master.engines.cosim.CoSimulation`); everything that only reads
    the file (its digest, its model description) reads ``source`` (``os.fspath``).  Picklable: a
    study's workers receive it."""

    source: str

    def __fspath__(self):
        return self.source

    def __str__(self):  # a path where a path is printed or passed on as text
        return self.source

    def for_design(self, p):
        from fmu_build.native_joint import design_fmu
        return design_fmu(p, self.source)


def check_fmus(fmu_dir, vehicle_fmu=None, joint_fmu=None):
    """The FMUs a co-simulated command will use, checked without loading or building anything:
    the given files (--vehicle-fmu, --joint-fmu: FMUs for this platform with our interface) and,
    if any FMU must be built, a writable --fmu-dir.  Returns the names that would be built."""
    from fmu_build.native_models import JOINT, native_stale

    from master.engines.cosim import check_fmu_files
    from master.evaluation.outputs import check_output_dir

    check_fmu_files(vehicle_fmu, joint_fmu)
    stale = ["mbej-native"] if not joint_fmu and native_stale(fmu_dir, host_only=True, model=JOINT) else []
    if not vehicle_fmu and native_stale(fmu_dir, host_only=True):
        stale.append("vehicle-native")
    if stale:
        check_output_dir(fmu_dir, "--fmu-dir")
    return stale


def fmu_paths(fmu_dir="fmus", vehicle_fmu=None, joint_fmu=None, all_platforms=False, log=say):
    """The FMU files of a co-simulated command: the given ones, else built (only if stale) in
    ``fmu_dir`` (each build step said on stderr): the native vehicle (FMI 2.0, this platform's
    binary; docs/other-tools.md: the same results as the PythonFMU vehicle, to the bit, in half the
    time, needing no Python) and the native joint (FMI 2.0, `JointForDesigns`: an FMU per joint
    design, the PythonFMU joint's results to round-off, no Python or scipy at its start).  Where a
    native FMU cannot be built (no C compiler) its PythonFMU twin stands in, said on stderr.
    ``all_platforms``: the native FMUs with every platform's binary zig can build (an archive for
    other machines), else this machine's (a run here)."""
    from pathlib import Path

    from fmu_build import build_fmus
    from fmu_build.native_models import JOINT, build_native_fmus

    from master.engines.cosim import check_fmu_files

    check_fmu_files(vehicle_fmu, joint_fmu)
    paths = {}
    if not joint_fmu:
        try:
            paths["mbej"] = JointForDesigns(str(build_native_fmus(fmu_dir, log=log, model=JOINT,
                                                                  host_only=not all_platforms)[JOINT.name]))
        except RuntimeError as exc:
            log(f"the native joint FMU cannot be built here ({str(exc).splitlines()[0]}): using the PythonFMU "
                f"joint, which needs this Python with numpy and scipy at run time")
            paths["mbej"] = build_fmus(fmu_dir, only=["mbej"], log=log)["mbej"]
    if vehicle_fmu:
        paths["vehicle"] = Path(vehicle_fmu)
    else:
        try:
            paths["vehicle"] = build_native_fmus(fmu_dir, log=log, host_only=not all_platforms)["vehicle-native"]
        except RuntimeError as exc:
            log(f"the native vehicle FMU cannot be built here ({str(exc).splitlines()[0]}): using the PythonFMU "
                f"vehicle, which needs this Python at run time")
            paths["vehicle"] = build_fmus(fmu_dir, only=["vehicle"], log=log)["vehicle"]
    if joint_fmu:
        paths["mbej"] = Path(joint_fmu)
    return paths


def scenario_joint(p, built):
    """The native joint FMU of joint design ``p`` made from the default design's ``built`` (exported once
    into ``designs/`` beside it)."""
    from fmu_build.native_joint import design_fmu
    return design_fmu(p, built)


def export_design(sc, fmu_dir, out, fmi=2, log=say):
    """``export-fmu``: the native joint FMU of ``sc``'s joint design at ``out`` (FMI ``fmi``.0), made from
    the default design's FMU built (if stale) in ``fmu_dir`` with every platform zig reaches.  Returns
    (the path, its platforms).  Raises ValueError for a design no native FMU can run."""
    import zipfile

    from fmu_build.native_joint import export_joint_fmu
    from fmu_build.native_models import JOINT, build_native_fmus

    built = build_native_fmus(fmu_dir, log=log, model=JOINT)
    source = built[JOINT.name if fmi == 2 else f"{JOINT.name}-fmi3"]
    path = export_joint_fmu(sc.joint, out, source, x_monitor=sc.monitor, dt=sc.internal_step)
    with zipfile.ZipFile(path) as z:
        platforms = sorted({n.split("/")[1] for n in z.namelist() if n.startswith("binaries/") and n.count("/") > 1})
    return path, platforms


def joint_model_identifier():
    """The native joint's model identifier (what ``export-fmu`` says it wrote)."""
    from fmu_build.native_models import JOINT
    return JOINT.model_identifier


def try_fmu(role, path, sc, opts):
    """The dry run's check of one FMU: instantiated and initialised with the scenario's parameters (``opts``:
    the co-simulation's, for the step), then freed; ScenarioError with the FMU's own message if that
    fails."""
    from master.coupling.contract import (expected_variables, joint_parameters, missing_road_parameters,
                                          vehicle_parameters)
    from master.inputs.scenario import ScenarioError
    from master.coupling.simulator import SimulatorError
    from master.coupling.fmus import open_simulator

    dt = sc.internal_step_within(opts.step)
    sim = open_simulator(path, role, expected_variables(role))
    lacking = missing_road_parameters(sc, sim.vars) if role == "vehicle" else []
    if lacking:
        sim.free()
        raise ScenarioError(f"the vehicle FMU {str(path)!r} has no road parameters ({', '.join(lacking)}), so it "
                            f"cannot drive the scenario's rough road")
    try:
        sim.instantiate(vehicle_parameters(sc, dt=dt) if role == "vehicle" else joint_parameters(sc, dt=dt))
    except SimulatorError as exc:
        raise ScenarioError(f"the {role} FMU {str(path)!r} fails to initialise with the scenario's parameters: "
                            f"{exc}") from None
    finally:
        sim.free()
    return True
