"""Modal bases kept on disk: each is computed once per machine, not once per process.

A basis (`basis.modal_basis`, ~0.1 s of eigen-solution at the defaults, 0.9 s before it was solved
per symmetry class; a joint without the symmetries costs more) is written to a file the first time
it is computed and read back, bit for bit, by every later process that needs the same one: an FMU
instantiated again in a new host, a study's workers, the next run of the command line.

Folder (:func:`folder`): ``$MBEJ_BASIS_CACHE`` if set (``off`` turns the cache off), else
``$XDG_CACHE_HOME/mbej-cosim``, else ``~/.cache/mbej-cosim``.

Key (:func:`key_text`).  Everything the stored numbers depend on: every joint parameter (their
``repr``, exact), ``f_cut`` and ``method``, a digest of the modules that compute a basis (`CODE`;
in an FMU their text with the build's module names taken out, so that an FMU and the source tree
share a basis), the numpy and scipy versions, and the BLAS libraries' kind, version and CPU kernel
(OpenBLAS picks its kernel by the CPU, each with its own summation order: a basis from one CPU
type differs from another's in the last bits, and a cache folder may be shared between machines;
scipy's by its build's BLAS, `_blas`).
The basis is always computed on one BLAS thread (`basis.modal_basis`: with two threads the bits
differ), so the caller's thread setting is not part of it.  The file is named by a digest of the
key and holds the key itself, which is compared on reading.

File ``basis_<digest>.npz``: the computed arrays and ``meta`` (JSON: the key, the method, cond(V),
the SHA-256 of the arrays' names, types, shapes and bytes).  Read with ``allow_pickle=False``.
Beside them ``flex_<digest>.npz``: a design's static flexibility between CB positions
(`basis.static_flexibility`, the same key with the positions; `MAX_FLEX` kept apart from the bases).

* Reading (:func:`load`): a file that is absent, truncated, damaged, of another key or of another
  format gives None: the basis is computed again and the file replaced.  A hit touches the file.
* Writing (:func:`save`): a temporary file in the same folder, flushed to disk, then renamed onto
  the name (atomic): a reader sees a whole file or none.  Two processes computing the same basis
  at once compute the same bits; the last rename wins and leaves one valid file.
* Size: after a write the folder keeps the `MAX_FILES` most recently used bases (a hit counts as
  a use) and drops the rest, and temporary files older than `STALE_TMP_S` (a writer killed in the
  middle).  A default basis is about 9.6 MB, so the folder stays below ~160 MB at the defaults.
* Failures: a folder that cannot be made, read or written (a read-only home inside an FMU's host,
  a full disk, no home at all) is never an error: the basis is computed as without a cache.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import time
import uuid

import numpy as np
import scipy

ENV = "MBEJ_BASIS_CACHE"  # a folder for the bases, or "off"; unset or empty: the user cache folder
OFF = ("off", "0", "no", "false", "none")  # values of $MBEJ_BASIS_CACHE that turn the cache off
FORMAT = 2        # layout of the files (meta and arrays); part of the key [-]
MAX_FILES = 16    # bases kept in the folder, the most recently used [-]
MAX_FLEX = 64     # static flexibilities kept (``flex_*.npz``, `basis.static_flexibility`: ~1 kB each) [-]
STALE_TMP_S = 3600.0  # age after which a temporary file is a dead writer's [s]
# the modules that compute a basis: the mesh and the parameters' derived geometry (params.py: x_xb,
# z_axes, z_box), the elements, the assembly, the welds, the eigen-solution (tests/test_basis_cache.py
# checks that every module of the package they import is here)
CODE = ("params.py", "hermite.py", "assembly.py", "welds.py", "basis.py")

_HERE = os.path.dirname(os.path.abspath(__file__))


def folder():
    """The cache folder (a path, not necessarily existing), or None when the cache is off."""
    value = os.environ.get(ENV, "").strip()
    if value.lower() in OFF:
        return None
    if value:
        return os.path.abspath(os.path.expanduser(value))
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    try:
        root = xdg if os.path.isabs(xdg) else os.path.join(os.path.expanduser("~"), ".cache")
    except (RuntimeError, KeyError):   # no home directory
        return None
    return os.path.join(root, "mbej-cosim")


def _code_digest():
    """SHA-256 over the text of the `CODE` modules beside this file, with an FMU build's module
    names (``mbej_common_<digest>``, `fmu_build.isolation`) put back to the source's.  Read at
    import: an FMU's unpacked
    resources may be gone when a later instance of the same build asks for a basis."""
    try:
        from cosim_common import _fmu_build   # written into an FMU's copy only
        renamed = sorted(_fmu_build.NAMES.items(), key=lambda kv: -len(kv[1]))
    except (ImportError, AttributeError):
        renamed = []
    h = hashlib.sha256()
    try:
        for name in CODE:
            with open(os.path.join(_HERE, name), "rb") as fh:
                text = fh.read()
            for old, new in renamed:
                text = text.replace(new.encode(), old.encode())
            h.update(name.encode() + b"\0" + text + b"\0")
    except OSError:
        return None
    return h.hexdigest()


_CODE_DIGEST = _code_digest()
_BLAS = None  # the BLAS fingerprint, found on first use


def _blas():
    """The BLAS fingerprint: kind, version and CPU kernel of each BLAS library loaded but scipy's
    own, and scipy's build-time BLAS (name, version).  Not scipy's runtime library: it is loaded
    with scipy.linalg, which a run reading its basis from here no longer imports (0.16 s), so
    listing it made the key depend on the order of the imports (a process that had not imported it
    looked for another file).  Its kernel is chosen by the same CPU detection as numpy's (both
    OpenBLAS), and its version is fixed by scipy's."""
    global _BLAS
    if _BLAS is None:
        try:
            from threadpoolctl import threadpool_info
            scipy_dir = os.path.dirname(os.path.abspath(scipy.__file__))
            own = (scipy_dir + os.sep, scipy_dir + ".libs" + os.sep)
            _BLAS = sorted((d.get("internal_api"), d.get("version"), d.get("architecture"))
                           for d in threadpool_info() if d.get("user_api") == "blas"
                           and not os.path.abspath(d.get("filepath", "")).startswith(own))
        except Exception:  # noqa: BLE001 (threadpoolctl absent or failing: the machine instead)
            _BLAS = [("unknown BLAS", platform.machine(), platform.processor(),
                      os.environ.get("OPENBLAS_CORETYPE", ""))]
        try:
            built = scipy.__config__.CONFIG["Build Dependencies"]["blas"]
            _BLAS.append(("scipy's", str(built.get("name")), str(built.get("version"))))
        except (AttributeError, KeyError, TypeError):
            _BLAS.append(("scipy's", "unknown", ""))
    return _BLAS


def key_text(key):
    """The text that identifies a basis: ``key`` = (MBEJParams, f_cut, method) and what else the
    numbers depend on (module docstring)."""
    p, f_cut, method = key
    return json.dumps({"format": FORMAT, "params": repr(p), "f_cut": repr(float(f_cut)), "method": method,
                       "code": _CODE_DIGEST, "numpy": np.__version__, "scipy": scipy.__version__,
                       "blas": [list(map(str, b)) for b in _blas()]}, sort_keys=True)


def path_of(key, kind="basis"):
    """The file of a basis (``kind`` "flex": of a static flexibility, `basis.static_flexibility`), or
    None when the cache is off (or the code cannot be read)."""
    where = folder()
    if where is None or _CODE_DIGEST is None:
        return None
    return os.path.join(where, f"{kind}_{hashlib.sha256(key_text(key).encode()).hexdigest()[:32]}.npz")


def _checksum(arrays):
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def load(path, key):
    """The computed part of a basis stored at ``path`` for ``key`` (arrays and the meta values),
    or None: absent, being written, truncated, damaged, another key or format."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k != "meta"}
            meta = json.loads(str(z["meta"]))
        if meta.pop("key") != key_text(key) or meta.pop("sha256") != _checksum(arrays):
            return None
    except Exception:  # noqa: BLE001 (OSError, BadZipFile, ValueError, KeyError, EOFError...: not a basis)
        return None
    try:
        os.utime(path)   # used: the last to be dropped
    except OSError:
        pass
    return {**arrays, **meta}


def save(path, key, b):
    """Write the computed part ``b`` of a basis (arrays and JSON values) to ``path``, atomically,
    then bound the folder (module docstring).  Never raises: a cache that cannot be written is no
    cache."""
    arrays = {k: v for k, v in b.items() if isinstance(v, np.ndarray)}
    meta = {k: v for k, v in b.items() if not isinstance(v, np.ndarray)}
    meta.update(key=key_text(key), sha256=_checksum(arrays))
    where, name = os.path.split(path)
    tmp = os.path.join(where, f".{name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        os.makedirs(where, exist_ok=True)
        with open(tmp, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except Exception:  # noqa: BLE001 (not writable, disk full, not a folder...)
        try:
            os.remove(tmp)
        except OSError:
            pass
        return
    prune(where)


_BASIS_FILE = re.compile(r"(basis|flex)_[0-9a-f]{32}\.npz")
_TMP_FILE = re.compile(r"\.(basis|flex)_[0-9a-f]{32}\.npz\.\d+\.[0-9a-f]{8}\.tmp")


def prune(where, keep=None):
    """Keep the ``keep`` (default `MAX_FILES`) most recently used bases in ``where``, and the
    `MAX_FLEX` most recently used static flexibilities; drop the others and temporary files older
    than `STALE_TMP_S`.  Other processes may do the same at once: a file already gone is no error."""
    keeps = {"basis": MAX_FILES if keep is None else keep, "flex": MAX_FLEX}
    now = time.time()
    found = {kind: [] for kind in keeps}
    try:
        names = os.listdir(where)
    except OSError:
        return
    for name in names:
        path = os.path.join(where, name)
        try:
            m = _BASIS_FILE.fullmatch(name)
            if m:
                found[m.group(1)].append((os.stat(path).st_mtime, name))
            elif _TMP_FILE.fullmatch(name) and now - os.stat(path).st_mtime > STALE_TMP_S:
                os.remove(path)
        except OSError:
            pass
    for kind, files in found.items():
        for _, name in sorted(files, reverse=True)[keeps[kind]:]:
            try:
                os.remove(os.path.join(where, name))
            except OSError:
                pass
