"""Modal bases shared between processes through files (opt-in: ``$MBEJ_BASIS_CACHE`` names a folder).

Named by a digest of the parameters, numpy's and scipy's versions and the text of the modules
that compute a basis (another build of the model never reads a basis it did not compute).
"""
from __future__ import annotations

import hashlib
import json
import os

import numpy as np
import scipy

ENV = "MBEJ_BASIS_CACHE"  # a folder where processes share their modal bases (opt-in)


def path_of(key):
    """The shared file of a basis in the folder named by $MBEJ_BASIS_CACHE, or None."""
    folder = os.environ.get(ENV)
    if not folder or _CODE_DIGEST is None:
        return None
    digest = hashlib.sha256(repr((key, np.__version__, scipy.__version__, _CODE_DIGEST)).encode()).hexdigest()[:32]
    return os.path.join(folder, f"basis_{digest}.npz")


CODE = ("hermite.py", "assembly.py", "welds.py", "basis.py")  # the modules that compute a basis


def _code_digest():
    # read at import: an FMU's unpacked resources (where these modules were imported from) may be
    # gone by the time a later instance of the same build asks for a basis
    h = hashlib.sha256()
    try:
        for name in CODE:
            with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), name), "rb") as fh:
                h.update(fh.read())
    except (OSError, NameError):
        return None
    return h.hexdigest()


_CODE_DIGEST = _code_digest()


def load(path):
    """The basis stored at ``path``, or None (absent, being written by another process, damaged)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            b = {k: z[k] for k in z.files if k != "meta"}
            b.update(json.loads(str(z["meta"])))
        return b
    except (OSError, ValueError, KeyError):
        return None


def save(path, b):
    """Write the basis ``b`` to ``path`` atomically (a reader sees the whole file or none)."""
    tmp = f"{path}.{os.getpid()}.tmp"
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps({k: v for k, v in b.items() if not isinstance(v, np.ndarray)})),
                     **{k: v for k, v in b.items() if isinstance(v, np.ndarray)})
        os.replace(tmp, path)
    except OSError:
        try:
            os.remove(tmp)
        except OSError:
            pass
