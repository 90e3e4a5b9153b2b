"""The joint's modal basis as a binary file: the resource the native joint FMU reads at instantiation.

The native joint (``mbej_fmu/c/joint.c``) is made for one joint design, the way Modelica tools
export an FMU: the parameters that shape the modal basis are fixed when the FMU is made, and the
basis (`basis.modal_basis`, from its cache) ships inside the FMU as this file.  No pickle, no numpy
format: a header, named values, named arrays of doubles, a checksum; ``joint.c`` reads it with
plain C.

Layout (every number in the byte order of the machine that wrote it; a marker refuses the other)::

    "MBEJBSIS"  u32 FORMAT  u32 0x01020304  u32 MODEL_VERSION  u32 HEAD  u32 n_values  u32 n_arrays
    u64 payload bytes  char[128] instantiation token  char[64] design digest        (HEAD bytes)
    n_values x (char[32] name, u32 kind, u32 value reference, f64 value)
    n_arrays x (char[16] name, u32 rows, u32 cols)
    the arrays' doubles, row-major, in the order of their descriptors
    u32 CRC-32 (zlib's) of every byte before it

``kind`` 0: a parameter fixed by the design (its only accepted value), 1: a start value (a tunable
parameter or an input), 2: a dimension (an integer).  ``MODEL_VERSION`` says what the arrays mean
(`ARRAYS`); the C model refuses a file of another format or model version, a damaged one (size,
checksum), one whose dimensions or names are not what it expects, and one made for another FMU
(the token).  Complex arrays are (re, im) pairs along a row.
"""
from __future__ import annotations

import struct
import sys
import zlib

import numpy as np
import scipy.linalg as sla

from .assembly import MBEJModel
from .basis import modal_basis
from .design import FIXED, TUNABLE, design_digest  # noqa: F401  (the file's design: re-exported)
from .params import N_CB, MBEJParams

MAGIC = b"MBEJBSIS"
FORMAT = 1         # layout of the file [-]
MODEL_VERSION = 1  # what the arrays mean (ARRAYS); the C model is compiled with it [-]
HEAD = 8 + 6 * 4 + 8 + 128 + 64
FILE_NAME = "mbej_joint_basis.bin"  # in the FMU's resources/
KIND_FIXED, KIND_START, KIND_DIM = 0, 1, 2
# the arrays, in file order: (name, rows, cols) in the dimensions m (modes), mk (kept eigenvalues),
# nn (CB mesh nodes), ncb (CB DOFs of all five beams: N_CB * 2 nn), nxb (crossbeams), nw (nxb * N_CB)
ARRAYS = (
    ("x_nodes", "1", "nn"),        # CB mesh node positions [m]
    ("xb_node", "1", "nxb"),       # CB mesh node of each XB (integers)
    ("w2", "1", "m"),              # squared modal frequencies [rad^2/s^2]
    ("lam", "1", "2mk"),           # kept eigenvalues of the reduced state matrix (complex)
    ("Vq", "m", "2mk"),            # modal displacements of the eigenvectors: q = Re(Vq eta) (complex)
    ("Vv", "m", "2mk"),            # modal velocities: qdot = Re(Vv eta) (complex)
    ("Vinv_f", "mk", "2m"),        # eta load of a modal force (complex)
    ("phi_cb", "ncb", "m"),        # the modes at the CB DOFs (CB i's DOFs at rows i * 2 nn ...)
    ("Cweld", "2nw", "2mk"),       # weld rows on eta: moments, then bearing forces (complex)
    ("R", "2nw", "m"),             # weld rows on the modes (moments, bearing elongations)
    ("WK", "2nw", "ncb"),          # weld rows times K^-1, at the CB DOFs (static share)
    ("phi_a", "nw", "m"),          # the modes at the CB DOF of each sliding bearing [j, i]
    ("phi_b", "nw", "m"),          # ... at its XB DOF
    ("phi_0", "2nxb", "m"),        # ... at the box bearings [j, h]
)


def _complex_rows(a):
    """A complex 2-D array as rows of (re, im) pairs."""
    a = np.atleast_2d(np.asarray(a, complex))
    return np.ascontiguousarray(a).view(np.float64).reshape(a.shape[0], 2 * a.shape[1])


def arrays_of(p: MBEJParams):
    """The named arrays (`ARRAYS`) and dimensions of the design ``p``'s basis (diagonal form), computed
    with BLAS on one thread: the weld rows' products and Cholesky solve gave other bits (1e-12 of the
    stresses) on two threads than on one, so an FMU's resources depended on the building process's
    threads; on one they are the same in every build, and those the PythonFMU joint computes in our
    master, which runs BLAS on one thread (`master.engines.cosim`)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _arrays_of(p)


def _arrays_of(p: MBEJParams):
    model = MBEJModel(p)
    b = modal_basis(model, p.f_cut)
    if b["method"] != "diag":
        raise ValueError(f"the joint design's reduced state matrix is not diagonalisable well enough "
                         f"(cond(V) = {b['cond_V']:.3g}): the native joint needs the diagonal form")
    m, mk, nn = len(b["w2"]), len(b["lam"]), len(model.x_nodes_cb)
    ncb, nxb = N_CB * model.ndof_cb, p.n_xb
    Vq, Vv = b["Vz"][:m], b["Vz"][m:]
    R = b["weld_modal"]
    nw = R.shape[0] // 2
    Cweld = np.vstack([R[:nw] @ Vq, -p.k1 * (R[nw:] @ Vq) - p.c1 * (R[nw:] @ Vv)])  # ModalStepper._set_weld_rows
    WK = sla.cho_solve(sla.cho_factor(model.K), b["weld_full"].T).T[:, :ncb]
    phi = b["phi"]
    arrays = {
        "x_nodes": model.x_nodes_cb[None, :], "xb_node": model._cb_node_of_xb[None, :].astype(float),
        "w2": b["w2"][None, :], "lam": _complex_rows(b["lam"][None, :]), "Vq": _complex_rows(Vq),
        "Vv": _complex_rows(Vv), "Vinv_f": _complex_rows(b["Vinv_f"]), "phi_cb": phi[:ncb], "Cweld": _complex_rows(Cweld),
        "R": R, "WK": WK, "phi_a": phi[model._dof_H_cb.ravel()], "phi_b": phi[model._dof_H_xb.ravel()],
        "phi_0": phi[model._dof_0.ravel()],
    }
    dims = {"m": m, "mk": mk, "nn": nn, "ncb": ncb, "nxb": nxb, "nw": nw}
    return arrays, dims


def _shape(spec, dims):
    """The number a dimension text ("2mk", "nw", "1") stands for."""
    k = 1
    if spec[0].isdigit() and len(spec) > 1:
        k, spec = int(spec[0]), spec[1:]
    return k * (int(spec) if spec.isdigit() else dims[spec])


def write(path, p: MBEJParams, token, starts):
    """Write the basis file of the design ``p`` to ``path``: for the FMU of instantiation token
    ``token``, with ``starts`` {value reference: (name, value)} the start values of the tunable
    parameters and inputs; the fixed parameters come from ``p`` (the interface's value references)."""
    from .interface import INTERFACE
    arrays, dims = arrays_of(p)
    vr_of = {r.name: k for k, r in enumerate(INTERFACE.rows)}
    values = [(name, KIND_FIXED, vr_of[name], float(getattr(p, name))) for name in FIXED]
    values += [(name, KIND_START, vr, float(v)) for vr, (name, v) in sorted(starts.items())]
    values += [(name, KIND_DIM, 0, float(v)) for name, v in dims.items()]
    descr, data = [], []
    for name, rows, cols in ARRAYS:
        a = np.ascontiguousarray(arrays[name], dtype=np.float64)
        shape = (_shape(rows, dims), _shape(cols, dims))
        if a.shape != shape:
            raise AssertionError(f"basis array {name}: shape {a.shape}, expected {shape}")
        descr.append(struct.pack("=16sII", name.encode(), *shape))
        data.append(a.tobytes())
    payload = b"".join(struct.pack("=32sIId", n.encode(), kind, vr, v) for n, kind, vr, v in values)
    payload += b"".join(descr) + b"".join(data)
    head = struct.pack("=8sIIIIIIQ128s64s", MAGIC, FORMAT, 0x01020304, MODEL_VERSION, HEAD, len(values),
                       len(ARRAYS), len(payload), token.encode(), design_digest(p).encode())
    assert len(head) == HEAD
    body = head + payload
    with open(path, "wb") as f:
        f.write(body + struct.pack("=I", zlib.crc32(body)))
    return path


if sys.byteorder != "little":  # pragma: no cover - every platform we build for is little-endian
    raise ImportError("the basis file writer writes little-endian files only")
