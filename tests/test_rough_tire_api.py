"""The road profile's API (issue 28; the physics: tests/test_rough_tire.py): `Vehicle.set_road` and
the C model's vk_set_road refuse what they cannot use naming the argument, the road is a parameter
and not state (state round trips and pickles keep it), and the C model frees its copy."""
from __future__ import annotations

import ctypes
import gc
import math
import pickle
import re

import numpy as np
import pytest

from cosim_common.parameters import ParameterError
from vehicle_fmu import kernel
from vehicle_fmu.model import Vehicle
from vehicle_fmu.params import RunParams
from tests.test_rough_tire import SP, VP, _rough, needs_kernel


# --------------------------------------------------------------------------- the API
@pytest.mark.parametrize("impl", ["python", pytest.param("c", marks=needs_kernel)])
def test_set_road_refuses_what_it_cannot_use(impl):
    veh = Vehicle(VP, SP, RunParams(), impl=impl)
    ok = np.zeros(10)
    cases = [((math.nan, 0.05, ok, ok), "x0"), ((0.0, 0.0, ok, ok), "dx"), ((0.0, -0.1, ok, ok), "dx"),
             ((0.0, math.inf, ok, ok), "dx"), ((0.0, 0.005, ok, ok), "dx"), ((0.0, 0.05, ok[:1], ok[:1]), "len(left)"),
             ((0.0, 0.05, ok, ok[:9]), "len(right)"), ((0.0, 0.05, np.r_[ok[:3], np.nan, ok[4:]], ok), "left[3]"),
             ((0.0, 0.05, ok, np.r_[ok[:9], np.inf]), "right[9]")]
    for args, name in cases:
        with pytest.raises(ParameterError, match="^" + re.escape(f"argument {name} = ")):
            veh.set_road(*args)
    assert veh.road is None


@needs_kernel
def test_the_c_model_refuses_and_names_the_argument():
    """The C model's own checks (vk_set_road, for callers without the Python ones)."""
    veh = Vehicle(VP, SP, RunParams(), impl="c")
    be = veh._backend
    ok = [0.0] * 10
    for road, text in [((math.nan, 0.05, 10, (ok, ok)), "argument x0 = nan is out of range: it must be a finite number"),
                       ((0.0, 0.0, 10, (ok, ok)), "argument dx = 0.0 is out of range: it must be > 0 m"),
                       ((0.0, 0.005, 10, (ok, ok)), "argument dx = 0.005 is out of range: it must be >= 2 r0 / 124"),
                       ((0.0, 0.05, 1, (ok, ok)), "argument n = 1 is out of range: it must be >= 2"),
                       ((0.0, 0.05, 10, (ok, ok[:4] + [math.inf] + ok[5:])), "argument right[4] = inf is out of range")]:
        with pytest.raises(ValueError, match="^" + re.escape(text)):
            be.set_road(road)
    assert kernel.library().vk_has_road(be._p) == 0


@pytest.mark.parametrize("impl", ["python", pytest.param("c", marks=needs_kernel)])
def test_the_road_is_a_parameter_not_state(impl):
    """get_state / set_state leave the road alone (a state saved on the rough road and restored into
    a vehicle on it continues bit for bit); a pickled copy carries it."""
    road = _rough(np.random.default_rng(4))
    rp = RunParams(z_start=-1.0)
    a = Vehicle(VP, SP, rp, impl=impl)
    a.set_road(*road)
    a.reset()
    a.set_beam(np.zeros((4, 5)), np.zeros((4, 5)))
    a.advance(400)
    saved = a.get_state()
    copy = pickle.loads(pickle.dumps(a))
    a.advance(300).evaluate()
    ref = a.F_tire
    a.set_state(saved)
    a.advance(300).evaluate()
    assert np.array_equal(a.F_tire, ref)
    copy.advance(300).evaluate()
    assert np.array_equal(copy.F_tire, ref)
    flat = Vehicle(VP, SP, rp, impl=impl)
    flat.set_state(saved)
    flat.advance(300).evaluate()
    assert not np.array_equal(flat.F_tire, ref)


@needs_kernel
def test_the_c_model_frees_its_road():
    lib = kernel.library()
    veh = Vehicle(VP, SP, RunParams(), impl="c")
    p = veh._backend._p
    veh.set_road(*_rough(np.random.default_rng(3)))
    assert lib.vk_has_road(p) == 1
    veh.set_road(None)
    assert lib.vk_has_road(p) == 0
    veh.set_road(*_rough(np.random.default_rng(3)))
    address = ctypes.c_void_p(p.value)
    del veh
    gc.collect()
    assert lib.vk_has_road(address) == 0  # the array's finalizer took its entry (and the road) away

