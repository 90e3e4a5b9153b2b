"""MBEJ physics (plain numpy/scipy), one job per module; this module keeps the names importable
from where master/, tests and benchmarks import them (``mbej_fmu.model``).

* ``assembly.py``: the assembled Hermite-element model `MBEJModel`, `rows_to_wi`, `wi_to_rows`;
* ``welds.py``: the weld rows and `weld_stress` (docs/model.md §8);
* ``basis.py``: the modal basis `modal_basis` (one per process), shared between processes
  through files by ``basis_cache.py`` (`BASIS_CACHE_ENV`);
* ``stepper.py``: the exact modal stepper `ModalStepper` (numpy), ``compiled.py`` the same on the
  compiled kernel; `modal_stepper` picks one (`kernel.select`: the ``impl`` argument, the module
  switch, ``$MBEJ_JOINT_KERNEL``), as `vehicle_fmu.model.Vehicle` picks its backend.

No FMI imports here: the FMU slave only packs inputs, calls `modal_stepper` and unpacks outputs.
Equations, discretisation and verification: ``mbej_fmu/README.md``.
"""
from __future__ import annotations

from . import kernel as _kernel
from .assembly import MBEJModel, rows_to_wi, wi_to_rows
from .basis import BASIS_CACHE_ENV, modal_basis
from .compiled import CompiledModalStepper
from .stepper import ModalStepper
from .welds import weld_stress

__all__ = ["BASIS_CACHE_ENV", "MBEJModel", "ModalStepper", "modal_basis", "modal_stepper", "rows_to_wi", "weld_stress",
           "wi_to_rows"]

STEPPERS = {"c": CompiledModalStepper, "python": ModalStepper}  # kernel.select's answer -> the class


def modal_stepper(model, dt, x_wheels, x_monitor, f_cut=None, method="auto", static_correction=False, *, impl=None):
    """A `ModalStepper` (its arguments), on the compiled kernel where `kernel.select(impl)` says "c"
    (``impl``, else the module switch, else ``$MBEJ_JOINT_KERNEL``, else "auto": compiled if it
    loads), else the numpy reference."""
    return STEPPERS[_kernel.select(impl)](model, dt, x_wheels, x_monitor, f_cut, method, static_correction)
