"""Serialised FMU states: named numeric arrays behind a versioned header (runtime: shipped in both FMUs).

A state is bytes that a host may have stored, sent or edited, so reading one must never run
code (a pickle can: ``pickle.loads`` calls whatever the bytes name).  This format holds numeric
arrays only and is read with ``struct`` and ``numpy.frombuffer``; nothing in it is evaluated.

Layout (little-endian)::

    magic        8 bytes   b"MBEJSTAT"
    version      u16       FORMAT_VERSION
    model        u8 n + n bytes ASCII    model name of the FMU that saved it (MbejVehicle, MbejJoint)
    build        u8 n + n bytes ASCII    its build digest (cosim_common/_fmu_build.py; "source" outside an FMU)
    count        u32       number of entries
    entry        u8 n + n bytes ASCII name, 1 byte type ('f' float64, 'c' complex128,
                 'i' int64, 'b' bool, 'n' None: no values), u8 ndim, ndim x u32 shape,
                 the raw values (C order)
    checksum     32 bytes  SHA-256 of everything before it

:func:`decode` refuses (``StateError`` with the reason) bytes without the header, of another
format version, changed or truncated (checksum), saved by another model or another build (a
state is valid only for the build that saved it: the internal state layout may differ), and
entries that do not parse.  The checksum detects accidents, not forgery; what a forged state
can do is bounded by the format: set numbers.
"""
from __future__ import annotations

import hashlib
import re
import struct

import numpy as np

MAGIC = b"MBEJSTAT"
FORMAT_VERSION = 1
_TYPES = {b"f": np.dtype("<f8"), b"c": np.dtype("<c16"), b"i": np.dtype("<i8"), b"b": np.dtype("|b1")}
_KIND = {"f": b"f", "c": b"c", "i": b"i", "u": b"i", "b": b"b"}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.]{0,199}")
_MAX_NDIM = 4
_MAX_ENTRIES = 10_000
_DIGEST = 32


class StateError(ValueError):
    """Bytes that are not a state this FMU build can restore (the message says why)."""


def _text(s):
    b = s.encode("ascii")
    if len(b) > 255:
        raise ValueError(f"{s[:40]!r}...: longer than 255 characters")
    return struct.pack("<B", len(b)) + b


def as_array(value):
    """A state value (bool, int, float, complex, sequence or ndarray of them) as an array of one of
    the format's types; ``TypeError`` for anything else."""
    if isinstance(value, (bool, np.bool_)):
        return np.asarray(value, _TYPES[b"b"])
    a = np.asarray(value)
    code = _KIND.get(a.dtype.kind)
    if code is None:
        raise TypeError(f"a state holds numbers only, not {a.dtype} ({type(value).__name__})")
    return a.astype(_TYPES[code], copy=False)  # (tobytes writes C order whatever the layout)


def encode(model, build, arrays):
    """Bytes of ``arrays`` ({name: value}, values as :func:`as_array` takes them)."""
    parts = [MAGIC, struct.pack("<H", FORMAT_VERSION), _text(model), _text(build),
             struct.pack("<I", len(arrays))]
    for name, value in arrays.items():
        if not _NAME.fullmatch(name):
            raise ValueError(f"state entry name {name!r} is not a dotted identifier")
        if value is None:
            parts += [_text(name), b"n", struct.pack("<B", 0)]
            continue
        a = as_array(value)
        code = _KIND[a.dtype.kind]
        parts += [_text(name), code, struct.pack(f"<B{a.ndim}I", a.ndim, *a.shape), a.tobytes()]
    body = b"".join(parts)
    return body + hashlib.sha256(body).digest()


class _Reader:
    def __init__(self, blob):
        self.blob, self.pos = blob, 0

    def take(self, n, what):
        if n < 0 or self.pos + n > len(self.blob):
            raise StateError(f"the state ends inside {what} (truncated or malformed)")
        out = self.blob[self.pos:self.pos + n]
        self.pos += n
        return out

    def unpack(self, fmt, what):
        return struct.unpack(fmt, self.take(struct.calcsize(fmt), what))

    def text(self, what):
        (n,) = self.unpack("<B", what)
        raw = self.take(n, what)
        try:
            return raw.decode("ascii")
        except UnicodeDecodeError:
            raise StateError(f"{what} is not ASCII text") from None


def header(blob):
    """(version, model, build) of a state's header; ``StateError`` if it has none."""
    blob = bytes(blob)
    if not blob.startswith(MAGIC):
        raise StateError("the bytes are not an FMU state of mbej-cosim (no b'MBEJSTAT' header); the "
                         "pickled states of earlier builds are not read, since unpickling runs code")
    r = _Reader(blob)
    r.take(len(MAGIC), "the header")
    (version,) = r.unpack("<H", "the header")
    if version != FORMAT_VERSION:
        return version, None, None
    return version, r.text("the model name"), r.text("the build digest")


def decode(blob, model, build):
    """{name: ndarray or None} of a state saved by ``model`` of build ``build``; ``StateError`` otherwise."""
    blob = bytes(blob)
    version, got_model, got_build = header(blob)
    if version != FORMAT_VERSION:
        raise StateError(f"the state has format version {version}, this FMU reads version {FORMAT_VERSION}")
    if len(blob) < len(MAGIC) + _DIGEST or hashlib.sha256(blob[:-_DIGEST]).digest() != blob[-_DIGEST:]:
        raise StateError("the state's SHA-256 checksum does not match its contents: the bytes were "
                         "changed or truncated")
    if got_model != model:
        raise StateError(f"the state was saved by model {got_model!r}, this is {model!r}")
    if got_build != build:
        raise StateError(f"the state was saved by {model} build {got_build!r}, this is build {build!r}: a "
                         f"state can be restored only by the build that saved it")
    r = _Reader(blob[:-_DIGEST])
    r.take(len(MAGIC) + 2, "the header")
    r.text("the model name")
    r.text("the build digest")
    (count,) = r.unpack("<I", "the entry count")
    if count > _MAX_ENTRIES:
        raise StateError(f"the state claims {count} entries (at most {_MAX_ENTRIES})")
    out = {}
    for _ in range(count):
        name = r.text("an entry name")
        if not _NAME.fullmatch(name) or name in out:
            raise StateError(f"bad or repeated state entry name {name!r}")
        code = r.take(1, f"entry {name}")
        if code == b"n":
            if r.unpack("<B", f"entry {name}") != (0,):
                raise StateError(f"entry {name}: None with dimensions")
            out[name] = None
            continue
        dtype = _TYPES.get(code)
        if dtype is None:
            raise StateError(f"entry {name}: unknown type code {code!r}")
        (ndim,) = r.unpack("<B", f"entry {name}")
        if ndim > _MAX_NDIM:
            raise StateError(f"entry {name}: {ndim} dimensions (at most {_MAX_NDIM})")
        shape = r.unpack(f"<{ndim}I", f"entry {name}")
        size = int(np.prod(shape, dtype=np.int64)) if ndim else 1
        raw = r.take(size * dtype.itemsize, f"entry {name}")
        out[name] = np.frombuffer(raw, dtype).reshape(shape).copy()
    if r.pos != len(r.blob):
        raise StateError(f"{len(r.blob) - r.pos} bytes after the last entry")
    return out


def scalar(a):
    """A 0-d array as a Python bool/int/float/complex; other arrays unchanged."""
    return a.item() if isinstance(a, np.ndarray) and a.ndim == 0 else a
