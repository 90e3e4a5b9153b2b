"""Module isolation of a pythonfmu FMU: every name it ships carries its build's digest.

An FMU runs in the host's interpreter, whose ``sys.modules`` is shared by every FMU and by the
host (a master that imports ``vehicle_fmu`` itself, a partner FMU built with another
pythonfmu): the first module loaded under a name wins for the whole process.  So every
top-level name an FMU ships is suffixed with a short digest of its build's source hash
(:func:`shipped_names`): ``vehicle_fmu_3f2a9c1e``, ``mbej_common_3f2a9c1e``, the slave module
``mbej_cosim_vehicle_slave_3f2a9c1e``, the single-file modules shipped beside them
(``threadpoolctl_3f2a9c1e``) and pythonfmu's Python side, ``pythonfmu_3f2a9c1e``
(pythonfmu's binary finds the slave through ``resources/slavemodule.txt`` and the class through
its ``Fmi2Slave`` base, never through the name ``pythonfmu``).  The absolute imports of the
shipped sources are rewritten to the new names (relative imports stay), and the result is
checked to refer to no old name, neither by an import nor by a dotted name in a string
(:func:`rewrite_imports`, :func:`check_isolated`).  Two builds of one FMU can then run side by
side, and the FMU never runs code it does not ship.  ``cosim_common/_fmu_build.py`` (written
into the FMU only) records the names, and ``TableSlave`` refuses to instantiate on any other
pythonfmu (``check_own_pythonfmu``).
"""
from __future__ import annotations

import ast
import re
import zipfile
from pathlib import Path

from .loader_build import REAL_LIBRARY

DIGEST_LEN = 8                            # hex digits of the source hash in shipped names


# string constants that may keep an old name: pythonfmu's build tools, which never run inside an
# FMU (its command-line name, the folder and the CSV-slave template it writes into FMUs it builds)
_ALLOWED_OLD_NAMES = {("pythonfmu", "__main__.py"), ("pythonfmu", "builder.py"),
                      ("pythonfmu", "csvbuilder.py")}


def shipped_names(spec, digest):
    """Source top-level name -> name shipped in the FMU, for every module and package it ships."""
    d = digest[:DIGEST_LEN]
    return {name: f"{name}_{d}" for name in (spec.module, spec.package, *spec.shared, *spec.modules, "pythonfmu")}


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


def _build_module(names, digest, pythonfmu_version):
    """Source of ``cosim_common/_fmu_build.py`` in the FMU (read by ``check_own_pythonfmu``)."""
    return (
        '"""Written by fmu_build into this FMU: the names its code ships under (do not edit)."""\n'
        f"DIGEST = {digest[:DIGEST_LEN]!r}\n"
        f"NAMES = {names!r}\n"
        f"PYTHONFMU_MODULE = {names['pythonfmu']!r}\n"
        f"PYTHONFMU_VERSION = {pythonfmu_version!r}\n")


def isolate_fmu(src, dest, spec, digest, model_identifier, pythonfmu_version, loader=None):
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
    extra = f"resources/{names['cosim_common']}/_fmu_build.py"
    sources[extra] = _build_module(names, digest, pythonfmu_version)  # a record of the old names: not checked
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
