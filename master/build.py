"""Build the two FMUs (``fmus/vehicle.fmu``, ``fmus/mbej.fmu``) with pythonfmu.

Each FMU ships its physics package, ``mbej_common`` and its slave module in ``resources/``.
pythonfmu 0.7 cannot write units or output dependencies, so the archive's
``modelDescription.xml`` is post-processed from the interface table
(``master.fmi_build.postprocess_fmu``) and the result is checked with
``fmpy.validation.validate_fmu``.

Module isolation.  An FMU runs in the host's interpreter, whose ``sys.modules`` is shared by
every FMU and by the host (a master that imports ``vehicle_fmu`` itself, a partner FMU built
with another pythonfmu): the first module loaded under a name wins for the whole process.
So every top-level name an FMU ships is suffixed with a short digest of its build's source
hash (:func:`shipped_names`): ``vehicle_fmu_3f2a9c1e``, ``mbej_common_3f2a9c1e``, the slave
module ``mbej_cosim_vehicle_slave_3f2a9c1e`` and pythonfmu's Python side, ``pythonfmu_3f2a9c1e``
(pythonfmu's binary finds the slave through ``resources/slavemodule.txt`` and the class
through its ``Fmi2Slave`` base, never through the name ``pythonfmu``).  The absolute imports
of the shipped sources are rewritten to the new names (relative imports stay), and the
result is checked to refer to no old name, neither by an import nor by a dotted name in a
string (:func:`rewrite_imports`, :func:`check_isolated`).  Two builds of one FMU can then run
side by side, and the FMU never runs code it does not ship.
``mbej_common/_fmu_build.py`` (written into the FMU only) records the names, and
``TableSlave`` refuses to instantiate on any other pythonfmu (``check_own_pythonfmu``).

C hosts.  pythonfmu's Linux library does not link libpython, so a host without Python fails
at ``dlopen``.  Where a C compiler is found (``$CC``, ``cc``, ``gcc``), the loader
``master/fmi_loader/loader.c`` is compiled into ``binaries/linux64/<modelIdentifier>.so`` and
pythonfmu's library is shipped beside it as ``libpythonfmu-export.so``; the loader loads
libpython when the process has none (``$MBEJ_LIBPYTHON``, else the build's shared libpython)
and forwards every fmi2 function.  Without a compiler the FMU keeps pythonfmu's library
(Python hosts only) and the build warns.

Compiled kernel.  With the same compiler, the vehicle FMU ships its physics' C kernel
(``vehicle_fmu/_kernel.c`` compiled by ``vehicle_fmu.kernel_build`` into
``resources/vehicle_fmu_<digest>/_kernel.so``, linux64); the FMU uses it where it loads and the
pure-Python physics elsewhere (win64, no compiler at build time), and logs which.

An FMU is rebuilt only when its inputs changed: the SHA-256 of every shipped source file, of
this file and the loader, of the pythonfmu version and of the loader's configuration is
stored next to it (``<name>.fmu.sha256``).  Sources are located through the imported
packages' ``__file__``, so building works from an installed (non-editable) package too.
"""
from __future__ import annotations

import ast
import hashlib
import importlib
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve()


@dataclass(frozen=True)
class FmuSpec:
    """What goes into one FMU."""

    name: str          # file stem in the output folder
    package: str       # physics package holding slave.py and interface.py
    module: str        # module name of the slave inside the FMU (+ the build's digest)
    shared: tuple = ("mbej_common",)  # further packages shipped
    kernel: str = ""   # module with compile_kernel(dest, cc): a C kernel compiled into the package


SPECS = (
    FmuSpec("vehicle", "vehicle_fmu", "mbej_cosim_vehicle_slave", kernel="vehicle_fmu.kernel_build"),
    FmuSpec("mbej", "mbej_fmu", "mbej_cosim_joint_slave"),
)

LOADER_SOURCE = HERE.parent / "fmi_loader" / "loader.c"
REAL_LIBRARY = "libpythonfmu-export.so"  # pythonfmu's library beside the loader (loader.c)
LIBPYTHON_ENV = "MBEJ_LIBPYTHON"          # run-time override of the libpython path (loader.c)
DIGEST_LEN = 8                            # hex digits of the source hash in shipped names
# string constants that may keep an old name: pythonfmu's build tools, which never run inside an
# FMU (its command-line name, the folder and the CSV-slave template it writes into FMUs it builds)
_ALLOWED_OLD_NAMES = {("pythonfmu", "__main__.py"), ("pythonfmu", "builder.py"),
                      ("pythonfmu", "csvbuilder.py")}


class NoCompilerWarning(UserWarning):
    """The FMUs were built without the C-host loader (no C compiler)."""


def _package_dir(name):
    return Path(importlib.import_module(name).__file__).resolve().parent


def _shipped_files(spec):
    """(archive-relative path, source path) of every file shipped in resources/."""
    files = [(f"{spec.module}.py", _package_dir(spec.package) / "slave.py")]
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


def _compiler():
    """Path of the C compiler for the loader: ``$CC`` if set (None if not found), else cc/gcc."""
    if "CC" in os.environ:
        cc = os.environ["CC"].split()
        return shutil.which(cc[0]) if cc else None
    return shutil.which("cc") or shutil.which("gcc")


def libpython():
    """(path, soname) of this Python's shared libpython; ("", "") if it has none."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return "", ""
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    for name in (soname, sysconfig.get_config_var("LDLIBRARY") or ""):
        if name.endswith(".so") or ".so." in name:
            if (libdir / name).exists():
                return str(libdir / name), soname
    return "", soname


def loader_config():
    """What the C-host loader is built with (part of the source hash); None without a compiler
    or off Linux x86-64 (the only platform the loader is for)."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return None
    cc = _compiler()
    if cc is None:
        return None
    path, soname = libpython()
    return {"cc": cc, "libpython": path, "soname": soname, "python": build_python()}


def build_python():
    """The build's Python executable as the loader names it to an embedded interpreter (which
    finds its ``sys.prefix``, a venv's site-packages included, from it): one spelling per
    installation, ``<prefix>/bin/python3.X`` where it exists, so that ``venv/bin/python`` and
    ``venv/bin/python3`` (a console script's) make the same FMUs instead of rebuilding each
    other's (issue 17)."""
    for name in (f"python{sys.version_info[0]}.{sys.version_info[1]}", f"python{sys.version_info[0]}"):
        candidate = Path(sys.prefix) / "bin" / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    return sys.executable


def source_hash(spec):
    """SHA-256 over the shipped files, this build script, the loader source and its configuration
    and the pythonfmu version."""
    h = hashlib.sha256()
    for rel, path in _shipped_files(spec) + [("master/build.py", HERE),
                                             ("master/fmi_loader/loader.c", LOADER_SOURCE)]:
        h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(("pythonfmu " + _versions()[0]).encode())
    h.update(("loader " + json.dumps(loader_config(), sort_keys=True)).encode())
    return h.hexdigest()


def shipped_names(spec, digest):
    """Source top-level name -> name shipped in the FMU, for every module and package it ships."""
    d = digest[:DIGEST_LEN]
    return {name: f"{name}_{d}" for name in (spec.module, spec.package, *spec.shared, "pythonfmu")}


# ------------------------------------------------------------------------------------------
# Renaming the shipped sources
# ------------------------------------------------------------------------------------------
def rewrite_imports(text, names):
    """``text`` (Python source) with its absolute imports of ``names`` (old -> new top-level
    name) renamed; relative imports and everything else stay, line numbers too.

    ``from a.b import c`` -> ``from a_X.b import c``; ``import a.b as c`` -> ``import a_X.b as c``;
    ``import a`` -> ``import a_X as a``; ``import a.b`` -> ``import a_X.b; a = a_X`` (binds the
    same name to the same package as before).
    """
    tree = ast.parse(text)
    lines = text.splitlines(keepends=True)
    offsets = [0]
    for line in lines:
        offsets.append(offsets[-1] + len(line.encode()))
    raw = text.encode()
    edits = []  # (start byte, end byte, replacement)

    def span(node):
        return offsets[node.lineno - 1] + node.col_offset, offsets[node.end_lineno - 1] + node.end_col_offset

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            top = node.module.split(".")[0]
            if top in names:
                a, b = span(node)
                stmt = raw[a:b].decode()
                new, n = re.subn(rf"^(from\s+){re.escape(top)}\b", rf"\g<1>{names[top]}", stmt)
                if n != 1:
                    raise ValueError(f"cannot rewrite {stmt!r}")
                edits.append((a, b, new))
        elif isinstance(node, ast.Import) and any(al.name.split(".")[0] in names for al in node.names):
            parts = []
            for al in node.names:
                top, dot, rest = al.name.partition(".")
                if top not in names:
                    parts.append(f"import {al.name}" + (f" as {al.asname}" if al.asname else ""))
                elif al.asname:
                    parts.append(f"import {names[top]}{dot}{rest} as {al.asname}")
                elif dot:
                    parts.append(f"import {names[top]}.{rest}; {top} = {names[top]}")
                else:
                    parts.append(f"import {names[top]} as {top}")
            a, b = span(node)
            extra = raw[a:b].count(b"\n")  # a statement continued with backslashes: keep its lines
            edits.append((a, b, "; ".join(parts) + "\n" * extra))
    for a, b, new in sorted(edits, reverse=True):
        raw = raw[:a] + new.encode() + raw[b:]
    return raw.decode()


def _docstrings(tree):
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                yield body[0].value


def check_isolated(files, names):
    """Raise ``ValueError`` if a shipped source still refers to an old top-level name.

    ``files``: {archive path: Python source} after :func:`rewrite_imports`; ``names``: old ->
    new.  Refused: an absolute import of an old name, and a string constant (docstrings aside)
    holding an old name as a dotted module path (``"vehicle_fmu.model"``, as for
    ``importlib.import_module``) or as the whole string.
    """
    old = "|".join(re.escape(n) for n in names)
    dotted = re.compile(rf"(?<![\w.])({old})(?:\.\w+)+")
    problems = []
    for path, text in files.items():
        tree = ast.parse(text)
        docs = {id(c) for c in _docstrings(tree)}
        parts = Path(path).parts
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                    and node.module.split(".")[0] in names:
                problems.append(f"{path}:{node.lineno}: imports {node.module}")
            elif isinstance(node, ast.Import):
                problems += [f"{path}:{node.lineno}: imports {al.name}" for al in node.names
                             if al.name.split(".")[0] in names]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
                m = dotted.search(node.value)
                hit = m.group(1) if m else (node.value if node.value in names else None)
                if hit and not any(hit == a and parts[-1] == f and any(p.startswith(a) for p in parts)
                                   for a, f in _ALLOWED_OLD_NAMES):
                    problems.append(f"{path}:{node.lineno}: string {node.value[:60]!r} names {hit}")
    if problems:
        raise ValueError("shipped sources still refer to unisolated names:\n" + "\n".join(problems))


def _build_module(names, digest):
    """Source of ``mbej_common/_fmu_build.py`` in the FMU (read by ``check_own_pythonfmu``)."""
    return (
        '"""Written by master/build.py into this FMU: the names its code ships under (do not edit)."""\n'
        f"DIGEST = {digest[:DIGEST_LEN]!r}\n"
        f"NAMES = {names!r}\n"
        f"PYTHONFMU_MODULE = {names['pythonfmu']!r}\n"
        f"PYTHONFMU_VERSION = {_versions()[0]!r}\n")


def isolate_fmu(src, dest, spec, digest, model_identifier, loader=None):
    """Copy the FMU archive ``src`` (as pythonfmu built it) to ``dest`` with every shipped
    top-level name renamed (:func:`shipped_names`) and, if ``loader`` (path of the compiled
    loader) is given, pythonfmu's linux64 library replaced by the loader and shipped beside it
    as ``REAL_LIBRARY``.  Returns the names."""
    names = shipped_names(spec, digest)
    linux_lib = f"binaries/linux64/{model_identifier}.so"
    entries, sources = [], {}
    with zipfile.ZipFile(src) as zin:
        for item in zin.infolist():
            path, data = item.filename, zin.read(item.filename)
            if path.startswith("resources/"):
                rel = path[len("resources/"):]
                first, sep, rest = rel.partition("/")
                if sep and first in names:
                    path = f"resources/{names[first]}/{rest}"
                elif not sep and rel.endswith(".py") and rel[:-3] in names:
                    path = f"resources/{names[rel[:-3]]}.py"
                elif rel == "slavemodule.txt":
                    data = names[spec.module].encode()
                if path.endswith(".py"):
                    text = rewrite_imports(data.decode("utf-8"), names)
                    sources[path] = text
                    data = text.encode("utf-8")
            if path == linux_lib and loader is not None:
                entries.append((item, f"binaries/linux64/{REAL_LIBRARY}", data))
                data = Path(loader).read_bytes()
            entries.append((item, path, data))
    check_isolated(sources, names)
    extra = f"resources/{names['mbej_common']}/_fmu_build.py"
    sources[extra] = _build_module(names, digest)  # a record of the old names: not checked
    shipped = {e[1] for e in entries}
    if f"resources/{names[spec.module]}.py" not in shipped or (loader is not None and linux_lib not in shipped):
        raise RuntimeError(f"{src}: unexpected pythonfmu archive layout: {sorted(shipped)}")
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item, path, data in entries:
            info = zipfile.ZipInfo(path, date_time=item.date_time)
            info.external_attr, info.compress_type = item.external_attr, zipfile.ZIP_DEFLATED
            zout.writestr(info, data)
        info = zipfile.ZipInfo(extra, date_time=entries[0][0].date_time)
        info.external_attr, info.compress_type = 0o644 << 16, zipfile.ZIP_DEFLATED
        zout.writestr(info, sources[extra])
    return names


# ------------------------------------------------------------------------------------------
# The C-host loader
# ------------------------------------------------------------------------------------------
def _c_string(text):
    out = []
    for b in text.encode("utf-8"):
        c = chr(b)
        out.append(c if 32 <= b < 127 and c not in '"\\?' else f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def compile_loader(out_dir, config):
    """Compile ``loader.c`` into ``out_dir/loader.so`` as ``config`` (:func:`loader_config`)
    says; returns its path, or None (with a ``NoCompilerWarning``) if ``config`` is None (no
    compiler, or not Linux x86-64).  A compiler that fails raises ``RuntimeError``."""
    if config is None:
        warnings.warn("no C compiler found (set CC, or install cc/gcc): the FMUs are built without "
                      "the loader for C hosts; they run in Python hosts (fmpy, libcosimpy) only, "
                      "a host without Python fails to load them ('undefined symbol: _Py_NoneStruct')",
                      NoCompilerWarning, stacklevel=3)
        return None
    out_dir = Path(out_dir)
    header = out_dir / "loader_config.h"
    header.write_text(
        f"#define MBEJ_DEFAULT_LIBPYTHON {_c_string(config['libpython'])}\n"
        f"#define MBEJ_DEFAULT_LIBPYTHON_SONAME {_c_string(config['soname'])}\n"
        f"#define MBEJ_DEFAULT_PYTHON {_c_string(config['python'])}\n")
    so = out_dir / "loader.so"
    cmd = [config["cc"], *os.environ.get("CC", "").split()[1:], "-shared", "-fPIC", "-O2", "-Wall",
           "-fvisibility=hidden", "-include", str(header), "-o", str(so), str(LOADER_SOURCE),
           "-ldl", "-lpthread"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0 or not so.exists():
        raise RuntimeError(f"compiling the FMU loader failed ({run.returncode}): {' '.join(cmd)}\n"
                           f"{run.stdout}\n{run.stderr}")
    if not config["libpython"]:
        warnings.warn(f"this Python has no shared libpython: in a host without Python the FMUs need "
                      f"{LIBPYTHON_ENV}=/path/to/libpython3.X.so", RuntimeWarning, stacklevel=3)
    return so


def _build_one(spec, dest, digest, loader=None):
    from fmpy.validation import validate_fmu

    from .fmi_build import postprocess_fmu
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
            kb.compile_kernel(stage / spec.package / kb.LIBRARY, config["cc"])
        cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(stage / f"{spec.module}.py"),
               "-d", str(out), "--handle-state", "--serialize-state",
               *(str(stage / p) for p in (spec.package, *spec.shared))]
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
        run = subprocess.run(cmd, cwd=stage, env=env, capture_output=True, text=True)
        built = out / f"{iface.model_name}.fmu"
        if run.returncode != 0 or not built.exists():
            raise RuntimeError(f"pythonfmu build of {spec.name} failed ({run.returncode}):\n"
                               f"{run.stdout}\n{run.stderr}")
        isolated = Path(tmp) / "isolated.fmu"
        isolate_fmu(built, isolated, spec, digest, iface.model_name, loader)
        tmp_fmu = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
        postprocess_fmu(isolated, tmp_fmu, iface,
                        f"PythonFMU {pfmu_version} via mbej-cosim {own_version} (master/build.py)")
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
        try:
            fresh = dest.is_file() and stamp.is_file() and json.loads(stamp.read_text()).get("sha256") == source_hash(spec)
        except (OSError, ValueError):
            fresh = False
        if not fresh:
            stale.append(spec.name)
    return stale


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
    with tempfile.TemporaryDirectory(prefix="mbej_loader_") as tmp:
        loader, compiled = None, False
        for spec in SPECS:
            if only is not None and spec.name not in only:
                continue
            dest = out_dir / f"{spec.name}.fmu"
            stamp = dest.with_name(dest.name + ".sha256")
            digest = source_hash(spec)
            fresh = (dest.exists() and stamp.exists()
                     and json.loads(stamp.read_text()).get("sha256") == digest)
            if force or not fresh:
                if not compiled:
                    if log is not None:
                        log("compiling the C-host loader")
                    loader, compiled = compile_loader(tmp, loader_config()), True
                if log is not None:
                    log(f"building {dest} (pythonfmu, {'with' if spec.kernel and loader else 'no'} compiled kernel)"
                        if spec.kernel else f"building {dest} (pythonfmu)")
                _build_one(spec, dest, digest, loader)
                stamp.write_text(json.dumps({"sha256": digest, "pythonfmu": _versions()[0],
                                             "names": shipped_names(spec, digest),
                                             "c_host_loader": loader is not None,
                                             "compiled_kernel": bool(spec.kernel) and loader is not None})
                                 + "\n")
            result[spec.name] = dest
    return result


def update_readmes():
    """Write the generated "## FMI interface" section into each package's README.md.

    The section is replaced if present, else appended; the rest of the README is kept.  A
    package without a README.md is skipped.  Returns the paths written.  (``tests/test_fmus.py`` checks that they are up to date.)
    """
    from .fmi_build import readme_section, replace_section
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


if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out-dir", default="fmus")
    ap.add_argument("-f", "--force", action="store_true", help="rebuild even if up to date")
    ap.add_argument("--readme", action="store_true",
                    help="only regenerate the README interface sections")
    args = ap.parse_args()
    if args.readme:
        for path in update_readmes():
            print("wrote", path)
    else:
        for k, v in build_fmus(args.out_dir, args.force).items():
            print(k, v)
