"""The two FMUs as an SSP 1.0 system: plain functions behind ``mbej-cosim export-ssp | check-ssp | run-ssp``.

An exported archive holds

    SystemStructure.ssd     components ``vehicle`` and ``mbej``, every coupling connection, a
                            DefaultExperiment (start 0, stop = the crossing's stop time, the
                            communication step as an OSP ``FixedStepAlgorithm`` annotation)
    resources/vehicle.fmu   MbejVehicle
    resources/mbej.fmu      MbejJoint
    resources/scenario.ssv  the scenario's parameters, one set bound to *both* components

The parameter set uses the FMUs' bare variable names (SI units).  The two FMUs share the names
of the quantities they must agree on (``B``, ``BZ``, ``HZ``, ``dt``), so each appears once in the
set and cannot differ between them; every other name exists in one FMU only, and SSP says a
component ignores the names it does not have (libcosim logs each one at warning level).

Couplings (``master.contract``): vehicle ``y_beam_<W>_<i>``, ``v_beam_<W>_<i>`` <- mbej outputs of the
same name; mbej ``F_<W>_<i>``, ``x_<W>`` <- vehicle outputs of the same name.  The vehicle's contact
forces feed through from its beam inputs; the joint's outputs do not depend on its forces (only on
``x_<W>``), so a plain Jacobi master with held inputs (libcosim's fixed-step algorithm, fmpy's SSP
runner) has no algebraic loop to solve.

Modules: `common` (names, errors, the shared parameter set), `export` (`export_ssp`), `read`
(`read_ssp`), `check` (`check_ssp`, `scenario_from_ssp`: the archive against the FMUs' model
descriptions and the interface our master expects), `run` (`run_libcosim`, `run_fmpy`: run one and
return the recorded outputs).
"""
from .check import check_ssp, scenario_from_ssp
from .common import JOINT, MODEL_NAMES, SHARED, SSV_PATH, VEHICLE, SspError, SspRunError, coupling_connections, \
    scenario_parameters
from .export import export_ssp
from .read import SspComponent, SspSystem, read_ssp
from .run import RUNNERS, SspResult, fmpy_parameter_set, joint_window, run_fmpy, run_libcosim

__all__ = ["check_ssp", "scenario_from_ssp", "JOINT", "MODEL_NAMES", "SHARED", "SSV_PATH", "VEHICLE", "SspError",
           "SspRunError", "coupling_connections", "scenario_parameters", "export_ssp", "SspComponent", "SspSystem",
           "read_ssp", "RUNNERS", "SspResult", "fmpy_parameter_set", "joint_window", "run_fmpy", "run_libcosim"]
