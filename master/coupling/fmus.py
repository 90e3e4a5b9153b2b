"""An FMU file opened or checked by its model description's ``fmiVersion``: FMI 3.0 by
`master.coupling.fmi3_simulator`, 2.0 by `master.coupling.simulator`."""
from __future__ import annotations

from master.coupling.fmi3_simulator import FMU3Simulator, check_interface3, read_fmu3
from master.coupling.simulator import FMUSimulator, InterfaceError, check_interface, model_description


def open_simulator(path, name, expected):
    """The simulator of an FMU file by its model description's ``fmiVersion``: `FMU3Simulator` for
    3.0, `master.coupling.simulator.FMUSimulator` otherwise (which refuses what is not 2.0).  The arguments
    are those of both classes (a drop-in for ``FMUSimulator(path, name, expected)``)."""
    try:
        version = model_description(path).fmiVersion
    except Exception:  # noqa: BLE001 - FMUSimulator says what is wrong with the file
        version = None
    if version == "3.0":
        return FMU3Simulator(path, name, expected)
    return FMUSimulator(path, name, expected)


def check_fmu(path, label, expected):
    """An FMU file's model description checked against the variables the master exchanges, FMI 2.0
    or 3.0 (`master.coupling.simulator.read_fmu` / `check_interface`, or their 3.0 forms); nothing is loaded.
    Returns the model description."""
    from master.inputs.files import MAX_ARCHIVE_BYTES, InputFileError, check_input_file
    from master.coupling.simulator import read_fmu

    try:  # before fmpy opens it
        check_input_file(path, f"{label} FMU", MAX_ARCHIVE_BYTES, "an FMU file")
    except InputFileError as exc:
        raise InterfaceError(str(exc)) from None
    try:
        version = model_description(path).fmiVersion
    except Exception:  # noqa: BLE001 - read_fmu says what is wrong with the file
        version = None
    if version == "3.0":
        md = read_fmu3(path, label)
        check_interface3(md, expected, f"{label} FMU {str(path)!r}")
    else:
        md = read_fmu(path, label)
        check_interface(md, expected, f"{label} FMU {str(path)!r}")
    return md
