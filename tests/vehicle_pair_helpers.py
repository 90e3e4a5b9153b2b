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
