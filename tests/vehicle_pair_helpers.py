"""A crossing of the Python and the C vehicle side by side (tests/test_kernel.py, tests/test_rough_tire.py):
prescribed beam motion, communication steps of 2 internal steps as the FMU takes them, and every 50
steps the state moved from one implementation into the other and back (get_state / set_state)."""
from __future__ import annotations

import numpy as np


def cross_side_by_side(py, c, steps, keys):
    """Step ``py`` and ``c`` ``steps`` communication steps; returns {key: (python rows, C rows)} of the
    attributes ``keys`` after each step, as arrays."""
    dt = py.rp.dt
    hist = {k: ([], []) for k in keys}
    for k in range(steps):
        t = 2 * k * dt
        y = 1e-3 * np.sin(60 * t + np.arange(20).reshape(4, 5))
        v = 60e-3 * np.cos(60 * t + np.arange(20).reshape(4, 5))
        for j, veh in enumerate((py, c)):
            veh.set_beam(y, v)
            veh.advance(2)
            veh.evaluate()
            for key in hist:
                hist[key][j].append(np.array(getattr(veh, key)))
        if k % 50 == 49:  # a state of either implementation restores into the other
            s = c.get_state()
            c.set_state(py.get_state())
            py.set_state(s)
            py.set_state(c.get_state())
    return {key: (np.array(a), np.array(b)) for key, (a, b) in hist.items()}


def worst_differences(hist, scale=None):
    """{key: largest |C - Python| over ``scale[key]`` (0 or missing: the Python rows' largest |value|)}."""
    scale = scale or {}
    out = {}
    for key, (a, b) in hist.items():
        s = scale.get(key) or float(np.max(np.abs(a)))
        a, b = np.asarray(a, float), np.asarray(b, float)
        assert a.shape == b.shape
        out[key] = float(np.max(np.abs(a - b), initial=0.0)) / s
    return out


# --------------------------------------------------------------------------- one tire, C against Python
def worst(a, b, scale):
    """Largest |a - b| / scale over arrays (scale > 0)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    return float(np.max(np.abs(a - b), initial=0.0)) / scale


def tread_force_worst(found, tire, c, ydot, segs, gaps, scale_F, scale_d, ramps=None):
    """The C tread force (`vehicle_fmu.kernel.tread_force`) against Python's at one compression, every
    output: the largest differences / scale so far in ``found`` (key -> value), updated."""
    from vehicle_fmu import kernel
    out, dout = [0.0] * len(segs), [0.0] * len(segs)
    g = gaps or []
    gout, dgout = [[0.0, 0.0] for _ in g], [[0.0, 0.0] for _ in g]
    ref = tire._tread_force(c, ydot, segs, out, dout, gaps, gout, dgout, ramps)
    got = kernel.tread_force(tire, c, ydot, segs, gaps, ramps)
    for key, a, b, s in (("F", got[0], ref[0], scale_F), ("dF", got[1], ref[1], scale_d),
                         ("f", got[2], ref[2], tire.r0), ("a", got[3], ref[3], tire.r0),
                         ("seg", got[4], out, scale_F), ("dseg", got[5], dout, scale_d),
                         ("gap", got[6].reshape(-1), np.ravel(gout), scale_F),
                         ("dgap", got[7].reshape(-1), np.ravel(dgout), scale_d)):
        found[key] = max(found.get(key, 0.0), worst(a, b, s))


def contact_worst(found, tire, y_w, ydot, segs, guess, gaps, scale_F, ramps=None):
    """The C contact with its belt root (`vehicle_fmu.kernel.contact`) against Python's: the largest
    differences / scale of F, f_b, a and the segment and gap loads so far in ``found``, updated."""
    from vehicle_fmu import kernel
    out = [0.0] * len(segs)
    gout = None if gaps is None else [[0.0, 0.0] for _ in gaps]
    F, fb, a = tire.contact(y_w, ydot, segs, guess, out, gaps, gout, ramps)
    Fk, fbk, ak, outk, goutk = kernel.contact(tire, y_w, ydot, segs, guess, gaps, ramps)
    for key, value in (("F", worst(Fk, F, scale_F)), ("f_b", worst(fbk, fb, max(tire.f_b_static, 1e-3))),
                       ("a", worst(ak, a, tire.r0)), ("seg", worst(outk, out, scale_F)),
                       ("gap", worst(goutk.reshape(-1), np.ravel(gout), scale_F) if gout else 0.0)):
        found[key] = max(found.get(key, 0.0), value)


# --------------------------------------------------------------------------- a vehicle on a rough road
def rough_road(tracks="two", seed=3):
    """A random road over both decks and the joint (x0 off the joint's grid), as `Vehicle.set_road`
    takes it: (x0, dx, left, right).  ``tracks``: "two" (the right track half the left plus its own
    noise), "one" (the right track the left one's values) or "level" (zeros)."""
    from vehicle_fmu.params import SurfaceParams
    rng = np.random.default_rng(seed)
    dx, n = 0.05, int((SurfaceParams().W + 11.0) / 0.05)
    if tracks == "level":
        return -8.013, dx, np.zeros(n), np.zeros(n)
    left = np.cumsum(rng.normal(0.0, 2e-3, n)) * 0.3
    right = left.copy() if tracks == "one" else 0.5 * left + rng.normal(0.0, 2e-3, n)
    return -8.013, dx, left - left.mean(), right - right.mean()


def vehicle_on(impl, road, z_start=-0.8):
    """The default vehicle (``impl`` "python" or "c") reset at ``z_start`` [m] on ``road`` (None: the flat decks)."""
    from vehicle_fmu.model import Vehicle
    from vehicle_fmu.params import RunParams, SurfaceParams, VehicleParams
    veh = Vehicle(VehicleParams(), SurfaceParams(), RunParams(z_start=z_start), impl=impl)
    if road is not None:
        veh.set_road(*road)
    veh.reset()
    return veh
