"""The compiled vehicle kernel: loading, selection, and the raw calls (issues 12, 19).

The C model (``vehicle_fmu/c/``: the setup, the tire contact, the Zhai steps) is the same physics
as the Python modules, which stay the reference and the fallback; ``compiled.CompiledBackend`` runs
a `Vehicle` on it, and the native FMU is built from the same sources.  The library is plain C
without the Python API, loaded with ``ctypes``, so one build serves any CPython of the host (an
FMU may run in another Python than the one that built it).  It is found beside this file as
``_kernel*.so``: built by ``pip install .`` (``setup.py``, an optional extension: a failed compile
leaves the Python path), compiled into the vehicle FMU's resources by ``fmu_build``, or by hand
with ``python -m vehicle_fmu.kernel_build``.

A library is used only if its recorded source hash equals that of the C sources beside it
(``kernel_build.source_hash``: a stale build of older sources is refused, with the reason), it was
compiled with the flags of ``kernel_build`` (another optimisation or contraction setting could change
the last bits of the results: every build path uses ``kernel_build.compile_kernel``) and its array
layout is `vehicle_fmu.layout`'s.

Selection (`select`), the first that is set: the ``impl`` argument of ``Vehicle``, the module
switch `set_default`, the environment variable ``MBEJ_VEHICLE_KERNEL``; each ``"auto"``
(default: compiled if it loads, else Python), ``"c"`` (compiled, an error if it cannot be
loaded) or ``"python"``.  `status` says what was found and why.
"""
from __future__ import annotations

import ctypes

from cosim_common.ckernel import IMPLS, Kernel  # noqa: F401  (IMPLS: the choices, for the command line)

from . import layout as _layout
from .kernel_build import BUILD

ENV = "MBEJ_VEHICLE_KERNEL"  # auto | c | python


def _bind(lib):
    d, p, n, s = ctypes.c_double, ctypes.c_void_p, ctypes.c_long, ctypes.c_char_p
    sigs = {
        "vk_layout": ([], s),
        "vk_source_hash": ([], s),
        "vk_build_flags": ([], s),
        "vk_tread_force": ([p, d, d, n, p, n, p, n, p, p, p, p, p, p], n),
        "vk_tire_contact": ([p, d, d, n, p, n, p, n, p, d, p, p, p], n),
        "vk_tire_calibrate": ([p, d, d, d, d, d, n, n, d, n, p, p, n], n),
        "vk_brentq": ([p, d, d, d, d, n, p], d),
        "vk_repr": ([d, p, n], None),
        "vk_setup": ([p, p, p, n], n),
        "vk_reset": ([p, p, n], n),
        "vk_contact": ([p, d], n),
        "vk_evaluate": ([p, p, n], n),
        "vk_advance": ([p, n, p, n], n),
        "vk_advance_span": ([p, n, d, p, n], n),
        "vk_error_text": ([p, n, p, n], None),
        "vk_tire": ([p, n, d, d, d, p, p, d, d, p, p], n),
        "vk_surface": ([p, n, d, p, p, d, d, p, p, p, p, p, p], None),
        "vk_set_road": ([p, d, d, n, p, p, p, n], n),
        "vk_road_free": ([p], None),
        "vk_has_road": ([p], n),
    }
    for name, (args, res) in sigs.items():
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, res


KERNEL = Kernel(BUILD, "vk", ENV, _layout.layout_text, _bind)
load, library, status = KERNEL.load, KERNEL.library, KERNEL.status
set_default, requested, select = KERNEL.set_default, KERNEL.requested, KERNEL.select


def layout():
    """The library's array layout (name -> offset), or None."""
    return KERNEL.layout()


def describe(impl):
    """One line for logs: which implementation runs the vehicle and where from."""
    return KERNEL.describe(impl, "vehicle physics")


# ------------------------------------------------------------------------------------------
# One tire on raw segment and gap lists (the arguments of FlexibleRollerTire; tests)
# ------------------------------------------------------------------------------------------
def _tire_array(tire):
    import numpy as np
    return np.array([float(getattr(tire, attr)) for _, attr in _layout.TIRE_FIELDS])


def _lists(segs, gaps, ramps=None):
    import numpy as np
    s = np.array([x[:4] for x in segs], float).reshape(-1, 4)
    g = np.array(list(gaps or ()), float).reshape(-1, 8)
    r = np.array(list(ramps or ()), float).reshape(-1, 4)
    return s, g, r


def _ptr(a):
    return ctypes.c_void_p(a.ctypes.data)


def tread_force(tire, c_minus_fb, ydot_w, segs, gaps=None, ramps=None):
    """The kernel's `FlexibleRollerTire._tread_force` with every output: returns
    ``(F, dF_dd, f, a, out, dout, gout, dgout)`` (out, dout per segment; gout, dgout (n_gaps, 2))."""
    import numpy as np
    lib = library()
    s, g, r = _lists(segs, gaps, ramps)
    t = _tire_array(tire)
    res = np.zeros(6)
    out, dout = np.zeros(len(s)), np.zeros(len(s))
    gout, dgout = np.zeros((len(g), 2)), np.zeros((len(g), 2))
    rc = lib.vk_tread_force(_ptr(t), c_minus_fb, ydot_w, len(s), _ptr(s), len(g), _ptr(g), len(r), _ptr(r),
                            _ptr(res), _ptr(out), _ptr(dout), _ptr(gout), _ptr(dgout))
    if rc:
        raise ValueError(f"vk_tread_force returned {rc} ({len(s)} segments, {len(g)} gaps)")
    return res[0], res[1], res[2], res[3], out, dout, gout, dgout


def contact(tire, y_w, ydot_w, segs, f_b_guess, gaps=None, ramps=None):
    """The kernel's `FlexibleRollerTire.contact`: returns ``(F, f_b, a, out, gout)``."""
    import numpy as np
    lib = library()
    s, g, r = _lists(segs, gaps, ramps)
    t = _tire_array(tire)
    res = np.zeros(3)
    out, gout = np.zeros(len(s)), np.zeros((len(g), 2))
    rc = lib.vk_tire_contact(_ptr(t), y_w, ydot_w, len(s), _ptr(s), len(g), _ptr(g), len(r), _ptr(r), f_b_guess,
                             _ptr(res), _ptr(out), _ptr(gout))
    if rc == 2:
        raise FloatingPointError(f"belt displacement did not converge (bracket {res[0]!r}..{res[1]!r})")
    if rc:
        raise ValueError(f"vk_tire_contact returned {rc}")
    return res[0], res[1], res[2], out, gout


def calibrate(F_static, K_T, C_T, r0, a_s, belt=True, patch_variable=True, bridging=0.0, patch_supported=False):
    """The C calibration of one tire (``tire_calibrate``): a dict of `vehicle_fmu.layout.TIRE_FIELDS`
    attribute names, or ValueError with the C message (``(rc, bad parameter index, text)`` in ``args[1:]``)."""
    import numpy as np
    t = np.zeros(_layout.TIRE_N)
    bad = ctypes.c_long(-1)
    msg = ctypes.create_string_buffer(1024)
    rc = library().vk_tire_calibrate(_ptr(t), F_static, K_T, C_T, r0, a_s, int(belt), int(patch_variable),
                                       bridging, int(patch_supported), ctypes.byref(bad), msg, 1024)
    if rc:
        raise ValueError(msg.value.decode(), rc, bad.value)
    return {attr: t.item(k) for k, (_, attr) in enumerate(_layout.TIRE_FIELDS)}


def setup_message(params):
    """Run the C setup on a parameter vector (`vehicle_fmu.params.parameter_vector` order): None if it
    accepts them, else its message (the parameter checks and the calibration)."""
    import numpy as np
    a = np.zeros(_layout.SIZE)
    a[_layout.OFFSET["VERSION"]] = _layout.LAYOUT_VERSION
    a[_layout.OFFSET["PARAMS"]:_layout.OFFSET["PARAMS"] + _layout.N_PARAMS] = params
    bad = ctypes.c_long(-1)
    msg = ctypes.create_string_buffer(1024)
    rc = library().vk_setup(_ptr(a), ctypes.byref(bad), msg, 1024)
    return None if rc == 0 else msg.value.decode()


_BRENTQ_FN = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_double, ctypes.c_void_p)


def brentq(f, a, b, xtol, rtol, maxiter):
    """The C port of scipy's brentq on a Python function f(x): (root, status) (status 0 converged,
    -1 sign error, -2 no convergence, -3 NaN)."""
    status = ctypes.c_long(0)
    fn = _BRENTQ_FN(lambda x, _: f(x))
    x = library().vk_brentq(ctypes.cast(fn, ctypes.c_void_p), a, b, xtol, rtol, maxiter, ctypes.byref(status))
    return x, status.value


def c_repr(x):
    """A double as the C model writes it in messages (meant to be Python's repr)."""
    buf = ctypes.create_string_buffer(64)
    library().vk_repr(x, buf, 64)
    return buf.value.decode()
