"""Building the FMUs: what turns the physics packages into FMU archives (nothing here runs
inside an FMU or in the master's time loop).

* `pythonfmu_fmus`: the two pythonfmu FMUs (``fmus/vehicle.fmu``, ``fmus/mbej.fmu``), rebuilt
  only when their inputs change (`build_fmus`, `stale_fmus`);
* `isolation`: every name a pythonfmu FMU ships carries its build's digest;
* `loader`: the C-host loader (``fmi_loader/loader.c``) those FMUs' linux64 binary is;
* `model_description`: ``modelDescription.xml`` and the README interface sections from the
  interface tables;
* `native`: the native vehicle FMUs without Python (``fmus/vehicle-native.fmu``, FMI 2.0, and
  ``fmus/vehicle-native-fmi3.fmu``, FMI 3.0; `build_native_fmus`): the C model behind the generic
  FMI layer of ``native/``, for every desktop platform.

``python -m fmu_build [--out-dir DIR] [--force] [--readme] [--native]`` builds (with ``--native``
the native FMUs too), or only regenerates the README sections; ``mbej-cosim build`` is the same for
users.
"""
from .pythonfmu_fmus import SPECS, FmuSpec, build_fmus, source_hash, stale_fmus, update_readmes
from .loader_build import NoCompilerWarning
from .native_models import build_native_fmus

__all__ = ["SPECS", "FmuSpec", "build_fmus", "source_hash", "stale_fmus", "update_readmes", "NoCompilerWarning",
           "build_native_fmus"]
