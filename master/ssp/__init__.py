"""The two FMUs as an SSP 1.0 system: plain functions behind ``mbej-cosim export-ssp | check-ssp | run-ssp``.

An exported archive holds

    SystemStructure.ssd     components ``vehicle`` and ``mbej``, every coupling connection, a
                            DefaultExperiment (start 0, stop = the crossing's stop time, the
                            communication step as an OSP ``FixedStepAlgorithm`` annotation)
    resources/vehicle.fmu   MbejVehicle
    resources/mbej.fmu      MbejJoint
    resources/vehicle.ssv   the scenario's parameters of the vehicle (its names only)
    resources/mbej.ssv      ... and of the joint; both sets are named "scenario"

Each component is bound the set of its own names (bare FMU variable names, SI units), so no
importer meets a name its component lacks (OMSimulator stops applying a set at the first such
name; ecos and libcosim log them).  The quantities both FMUs must agree on (``B``, ``BZ``, ``HZ``,
``dt``) are in both sets with one value; ``check-ssp`` refuses an archive where they differ and
warns about a set naming variables its component lacks.  The system carries OMSimulator's
``org.openmodelica`` annotation (a co-simulation system with its fixed-step master ``oms-ma`` and
the step) beside the OSP one of the DefaultExperiment (libcosim, ecos).

Couplings (``master.coupling.contract``): vehicle ``y_beam_<W>_<i>``, ``v_beam_<W>_<i>`` <- mbej outputs of the
same name; mbej ``F_<W>_<i>``, ``x_<W>`` <- vehicle outputs of the same name.  The vehicle's contact
forces feed through from its beam inputs; the joint's outputs do not depend on its forces (only on
``x_<W>``), so a plain Jacobi master with held inputs (libcosim's fixed-step algorithm, fmpy's SSP
runner) has no algebraic loop to solve.

Modules: `common` (names, errors, the parameter sets), `export` (`export_ssp`), `read`
(`read_ssp`), `check` (`check_ssp`, `scenario_from_ssp`: the archive against the FMUs' model
descriptions and the interface our master expects), `run` (`run_libcosim`, `run_ecos`,
`run_ecos_cli`, `run_fmpy`: run one and return the recorded outputs).
"""
from master.ssp.check import check_ssp, scenario_from_ssp
from master.ssp.common import (JOINT, MODEL_NAMES, PARAMETER_SET, SHARED, SSV_PATHS, VEHICLE, SspError, SspRunError,
                     component_parameters, coupling_connections, scenario_parameters)
from master.ssp.export import export_ssp
from master.ssp.read import SspComponent, SspSystem, read_ssp
from master.ssp.ecos import run_ecos, run_ecos_cli
from master.ssp.run import SspResult, fmpy_parameter_set, joint_window, run_fmpy, run_libcosim

RUNNERS = {"libcosim": run_libcosim, "ecos": run_ecos, "ecos-cli": run_ecos_cli, "fmpy": run_fmpy}

__all__ = ["check_ssp", "scenario_from_ssp", "JOINT", "MODEL_NAMES", "PARAMETER_SET", "SHARED", "SSV_PATHS", "VEHICLE",
           "SspError", "SspRunError", "component_parameters", "coupling_connections", "scenario_parameters",
           "export_ssp", "SspComponent", "SspSystem", "read_ssp", "RUNNERS", "SspResult", "fmpy_parameter_set",
           "joint_window", "run_ecos", "run_ecos_cli", "run_fmpy", "run_libcosim"]
