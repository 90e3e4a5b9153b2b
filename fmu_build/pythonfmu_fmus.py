"""Build the two pythonfmu FMUs (``fmus/vehicle.fmu``, ``fmus/mbej.fmu``).

Each FMU ships its physics package, ``cosim_common``, its slave module and ``threadpoolctl`` (the
BLAS thread limit, pure Python: copied from the build's environment with its licence) in
``resources/``, every top-level name suffixed with the build's digest (`fmu_build.isolation`), so
that it needs only numpy and scipy (``FmuSpec.needs``) from the host's Python.  pythonfmu 0.7
cannot write units or output dependencies, so the archive's ``modelDescription.xml`` is
post-processed from the interface table (`fmu_build.model_description.postprocess_fmu`) and the
result is checked with ``fmpy.validation.validate_fmu``.  Where a C compiler is found, the
linux64 binary is the C-host loader (`fmu_build.loader_build`), and the archive records for it the
GUID pythonfmu wrote and the modules the FMU imports from the host (``resources/fmu_loader.txt``).

Compiled kernel.  With the same compiler, each FMU ships its physics' C kernel (the vehicle's C
model ``vehicle_fmu/c/`` compiled by ``vehicle_fmu.kernel_build`` into
``resources/vehicle_fmu_<digest>/_kernel.so``, the joint's ``mbej_fmu/c/kernel.c`` by
``mbej_fmu.kernel_build`` likewise, linux64); the FMU uses it where it loads and the
pure-Python physics elsewhere (win64, no compiler at build time), and logs which.

An FMU is rebuilt only when its inputs changed: the SHA-256 of every shipped source file, of
the build's own modules and the loader, of the pythonfmu version and of the loader's
configuration is stored next to it (``<name>.fmu.sha256``).  Sources are located through the
imported packages' ``__file__``, so building works from an installed (non-editable) package too.
"""
from __future__ import annotations

import hashlib
import importlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .build_lock import build_lock
from .isolation import isolate_fmu, shipped_names
from .loader_build import LOADER_PARTS, LOADER_SOURCE, compile_loader, loader_config, write_record

HERE = Path(__file__).resolve()
BUILD_MODULES = ("pythonfmu_fmus.py", "isolation.py", "loader_build.py", "model_description.py")  # what makes these FMUs


@dataclass(frozen=True)
class FmuSpec:
    """What goes into one FMU."""

    name: str          # file stem in the output folder
    package: str       # physics package holding slave.py and interface.py
    module: str        # module name of the slave inside the FMU (+ the build's digest)
    shared: tuple = ("cosim_common",)  # further packages shipped
    kernel: str = ""   # module with compile_kernel(dest, cc): a C kernel compiled into the package
    modules: tuple = ("threadpoolctl",)  # single-file modules shipped from the build's environment
    needs: tuple = ("numpy", "scipy")  # what the FMU imports from the host's Python (the loader checks)


SPECS = (
    FmuSpec("vehicle", "vehicle_fmu", "mbej_cosim_vehicle_slave", kernel="vehicle_fmu.kernel_build"),
    FmuSpec("mbej", "mbej_fmu", "mbej_cosim_joint_slave", kernel="mbej_fmu.kernel_build"),
)


def _package_dir(name):
    return Path(importlib.import_module(name).__file__).resolve().parent


def _module_file(name):
    """Source file of the single-file module ``name`` in the build's environment (not imported)."""
    import importlib.util
    found = importlib.util.find_spec(name)
    origin = Path(found.origin) if found is not None and found.origin else None
    if origin is None or origin.suffix != ".py" or found.submodule_search_locations is not None:
        raise RuntimeError(f"cannot ship {name!r} in the FMUs: it must be a single-file Python module "
                           f"in the build's environment (found {origin}); pip install {name}")
    return origin


def _licence_file(name):
    """The licence file of the distribution that installs module ``name`` (None if it ships none)."""
    from importlib.metadata import PackageNotFoundError, distribution
    try:
        files = distribution(name).files or []
    except PackageNotFoundError:
        return None
    for f in files:
        if Path(str(f)).name.upper().startswith(("LICENSE", "LICENCE", "COPYING")):
            return Path(f.locate())
    return None


def _shipped_files(spec):
    """(archive-relative path, source path) of every file shipped in resources/."""
    files = [(f"{spec.module}.py", _package_dir(spec.package) / "slave.py")]
    for name in spec.modules:   # a module and its licence (named *.txt: no module name to isolate)
        files.append((f"{name}.py", _module_file(name)))
        licence = _licence_file(name)
        if licence is not None:
            files.append((f"{name}-LICENSE.txt", licence))
    for pkg in (spec.package, *spec.shared):
        root = _package_dir(pkg)
        for f in sorted(root.rglob("*")):
            rel = f.relative_to(root)
            # compiled libraries of a local build (pip's _kernel*.so) are not shipped: the FMU gets its own
            if (f.is_file() and "__pycache__" not in rel.parts and f.suffix not in (".pyc", ".pyo", ".so")
                    and not (pkg == spec.package and rel.as_posix() == "slave.py")):
                files.append((f"{pkg}/{rel.as_posix()}", f))
    return files


def _versions():
    # pythonfmu's version without importing it where possible: a master that imports pythonfmu
    # puts it into sys.modules, where a partner FMU built with another pythonfmu would find it
    # instead of its own copy
    from importlib.metadata import PackageNotFoundError, version
    try:
        own = version("mbej-cosim")
    except PackageNotFoundError:
        own = "0.1.0"
    try:
        pfmu = version("pythonfmu")
    except PackageNotFoundError:
        import pythonfmu
        pfmu = pythonfmu.__version__
    return pfmu, own


def source_hash(spec):
    """SHA-256 over the shipped files, this build script, the loader source and its configuration
    and the pythonfmu version."""
    h = hashlib.sha256()
    own = [(f"fmu_build/{name}", HERE.parent / name) for name in BUILD_MODULES]
    loader = [(f"fmu_build/fmi_loader/{p.name}", p) for p in (LOADER_SOURCE, *LOADER_PARTS)]
    for rel, path in _shipped_files(spec) + own + loader:
        h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(("pythonfmu " + _versions()[0]).encode())
    h.update(("loader " + json.dumps(loader_config(), sort_keys=True)).encode())
    return h.hexdigest()


def _build_one(spec, dest, digest, loader=None):
    from fmpy.validation import validate_fmu

    from .model_description import postprocess_fmu
    iface = importlib.import_module(f"{spec.package}.interface").INTERFACE
    pfmu_version, own_version = _versions()
    with tempfile.TemporaryDirectory(prefix=f"mbej_build_{spec.name}_") as tmp:
        stage, out = Path(tmp) / "stage", Path(tmp) / "out"
        for rel, path in _shipped_files(spec):
            target = stage / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target)
        config = loader_config()
        if spec.kernel and config is not None:  # linux64 with a compiler (the Python fallback elsewhere)
            kb = importlib.import_module(spec.kernel)
            kb.compile_kernel(stage / spec.package / kb.LIBRARY, config["cc"][0])  # (the rest of $CC added there)
        extras = [rel for rel, _ in _shipped_files(spec) if "/" not in rel and rel != f"{spec.module}.py"]
        cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(stage / f"{spec.module}.py"),
               "-d", str(out), "--handle-state", "--serialize-state",
               *(str(stage / p) for p in (spec.package, *spec.shared, *extras))]
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        run = subprocess.run(cmd, cwd=stage, env=env, capture_output=True, text=True)
        built = out / f"{iface.model_name}.fmu"
        if run.returncode != 0 or not built.exists():
            raise RuntimeError(f"pythonfmu build of {spec.name} failed ({run.returncode}):\n"
                               f"{run.stdout}\n{run.stderr}")
        isolated = Path(tmp) / "isolated.fmu"
        isolate_fmu(built, isolated, spec, digest, iface.model_name, pfmu_version, loader)
        tmp_fmu = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
        postprocess_fmu(isolated, tmp_fmu, iface,
                        f"PythonFMU {pfmu_version} via mbej-cosim {own_version} (fmu_build)")
        if loader is not None:
            write_record(tmp_fmu, spec.needs)
        problems = validate_fmu(str(tmp_fmu))
        if problems:
            tmp_fmu.unlink()
            raise RuntimeError(f"{spec.name}.fmu does not validate:\n" + "\n".join(problems))
        os.replace(tmp_fmu, dest)


def stale_fmus(out_dir="fmus", only=None):
    """The FMUs (names) that `build_fmus` would build in ``out_dir``: missing, or built from other
    sources.  Reads the stamps only."""
    out_dir = Path(out_dir)
    stale = []
    for spec in SPECS:
        if only is not None and spec.name not in only:
            continue
        dest = out_dir / f"{spec.name}.fmu"
        stamp = dest.with_name(dest.name + ".sha256")
        if not _fresh(dest, stamp, source_hash(spec)):
            stale.append(spec.name)
    return stale


def _fresh(dest, stamp, digest):
    """Whether ``dest`` was built from ``digest`` (its stamp says so; a damaged stamp: not fresh)."""
    try:
        return dest.is_file() and stamp.is_file() and json.loads(stamp.read_text()).get("sha256") == digest
    except (OSError, ValueError, AttributeError):
        return False


def build_fmus(out_dir="fmus", force=False, only=None, log=None):
    """Build (or reuse) the vehicle and MBEJ FMUs.

    Parameters
    ----------
    out_dir : str or Path
        Output folder (created if missing).
    force : bool
        Rebuild even if the stored source hash matches.
    only : iterable of str, optional
        Build just these FMUs (names ``"vehicle"``, ``"mbej"``); default both.
    log : callable, optional
        Called with a line of text before each step that takes time (compiling, building an FMU).

    Returns
    -------
    dict
        ``{"vehicle": Path, "mbej": Path}`` (the names built).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = {}
    with build_lock(out_dir), tempfile.TemporaryDirectory(prefix="mbej_loader_") as tmp:
        loader, compiled = None, False
        for spec in SPECS:
            if only is not None and spec.name not in only:
                continue
            dest = out_dir / f"{spec.name}.fmu"
            stamp = dest.with_name(dest.name + ".sha256")
            digest = source_hash(spec)
            if force or not _fresh(dest, stamp, digest):
                if not compiled:
                    if log is not None:
                        log("compiling the C-host loader")
                    loader, compiled = compile_loader(tmp, loader_config()), True
                if log is not None:
                    log(f"building {dest} (pythonfmu, {'with' if spec.kernel and loader else 'no'} compiled kernel)"
                        if spec.kernel else f"building {dest} (pythonfmu)")
                _build_one(spec, dest, digest, loader)
                tmp_stamp = stamp.with_name(f".{stamp.name}.{os.getpid()}.tmp")  # whole or not at all
                tmp_stamp.write_text(json.dumps({"sha256": digest, "pythonfmu": _versions()[0],
                                                 "names": shipped_names(spec, digest),
                                                 "c_host_loader": loader is not None,
                                                 "compiled_kernel": bool(spec.kernel) and loader is not None})
                                     + "\n")
                os.replace(tmp_stamp, stamp)
            result[spec.name] = dest
    return result


def update_readmes():
    """Write the generated "## FMI interface" section into each package's README.md.

    The section is replaced if present, else appended; the rest of the README is kept.  A
    package without a README.md is skipped.  Returns the paths written.  (``tests/test_fmus.py`` checks that they are up to date.)
    """
    from .model_description import readme_section, replace_section
    written = []
    for spec in SPECS:
        iface = importlib.import_module(f"{spec.package}.interface").INTERFACE
        readme = _package_dir(spec.package) / "README.md"
        if not readme.exists():
            continue
        old = readme.read_text()
        new = replace_section(old, readme_section(iface))
        if new != old:
            readme.write_text(new)
            written.append(readme)
    return written
