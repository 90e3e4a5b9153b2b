"""MBEJ physics (plain numpy/scipy), one job per module; this module keeps the names importable
from where master/, tests and benchmarks import them (``mbej_fmu.model``).

* ``assembly.py``: the assembled Hermite-element model `MBEJModel`, `rows_to_wi`, `wi_to_rows`;
* ``welds.py``: the weld rows and `weld_stress` (docs/model.md §8);
* ``basis.py``: the modal basis `modal_basis` (one per process), shared between processes
  through files by ``basis_cache.py`` (`BASIS_CACHE_ENV`);
* ``stepper.py``: the exact modal stepper `ModalStepper`.

No FMI imports here: the FMU slave only packs inputs, calls `ModalStepper` and unpacks outputs.
Equations, discretisation and verification: ``mbej_fmu/README.md``.
"""
from __future__ import annotations

from .assembly import MBEJModel, rows_to_wi, wi_to_rows
from .basis import BASIS_CACHE_ENV, modal_basis
from .stepper import ModalStepper
from .welds import weld_stress

__all__ = ["BASIS_CACHE_ENV", "MBEJModel", "ModalStepper", "modal_basis", "rows_to_wi", "weld_stress", "wi_to_rows"]
