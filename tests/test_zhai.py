"""Zhai's method against the exact damped oscillator, and its stability limit."""
import numpy as np

import pytest

from cosim_common.zhai import integrate_linear, integrate_linear_steps, spectral_radius

W = 10.0     # natural frequency [rad/s]
ZETA = 0.05  # damping ratio [-]


def exact(t):
    wd = W * np.sqrt(1 - ZETA ** 2)
    return np.exp(-ZETA * W * t) * (np.cos(wd * t) + ZETA * W / wd * np.sin(wd * t))


def test_second_order_on_damped_oscillator():
    errors = []
    for dt in (4e-3, 2e-3, 1e-3, 5e-4):
        t, X, _ = integrate_linear([[1.0]], [[2 * ZETA * W]], [[W * W]], lambda t: np.zeros(1), [1.0], [0.0],
                                   dt, int(round(2.0 / dt)))
        errors.append(np.abs(X[:, 0] - exact(t)).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # second order: each halving divides the error by ~4 (observed order 2 +- 0.1)
    assert np.all(np.abs(orders - 2.0) < 0.1), orders


# step patterns in units of dt: a shorter last step, steps of a constant other length, the step
# after a tiny one (ratio 1e6), and a mix of ratios below and above 1
PATTERNS = [(1.0, 1.0, 0.37), (0.37,), (1.0, 1e-6), (0.5, 1.0, 0.2, 0.9)]


def _max_error(pattern, dt, scale_ratio=True):
    steps = []
    while sum(steps) <= 2.0:
        steps += [p * dt for p in pattern]
    if scale_ratio:
        t, X, _ = integrate_linear_steps([[1.0]], [[2 * ZETA * W]], [[W * W]], lambda t: np.zeros(1), [1.0],
                                         [0.0], steps)
    else:  # psi, phi left at 1/2 whatever the step ratio
        import cosim_common.zhai as zhai
        orig = zhai.zhai_update_ratio
        zhai.zhai_update_ratio = lambda x, v, a, ap, h, r, first: orig(x, v, a, ap, h, 1.0, first)
        try:
            t, X, _ = integrate_linear_steps([[1.0]], [[2 * ZETA * W]], [[W * W]], lambda t: np.zeros(1), [1.0],
                                             [0.0], steps)
        finally:
            zhai.zhai_update_ratio = orig
    return np.abs(X[:, 0] - exact(t)).max()


@pytest.mark.parametrize("pattern", PATTERNS)
def test_variable_steps_with_the_step_ratio_are_second_order(pattern):
    """Zhai with psi r, phi r (r = h / previous h) over steps of at most dt: halving dt divides the
    error by 4 (observed order 2 +- 0.1), whatever the pattern of step lengths."""
    errors = [_max_error(pattern, dt) for dt in (4e-3, 2e-3, 1e-3, 5e-4)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 2.0) < 0.1), orders


def test_variable_steps_without_the_step_ratio_are_first_order():
    """The contrast: psi = phi = 1/2 on steps of unequal length is first order (order 1 +- 0.1)."""
    errors = [_max_error(PATTERNS[0], dt, scale_ratio=False) for dt in (4e-3, 2e-3, 1e-3, 5e-4)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 1.0) < 0.1), orders


def test_ratio_one_is_the_constant_step_method_bit_for_bit():
    args = ([[1.0]], [[2 * ZETA * W]], [[W * W]], lambda t: np.zeros(1), [1.0], [0.0])
    _, X1, V1 = integrate_linear(*args, 1e-3, 200)
    _, X2, V2 = integrate_linear_steps(*args, [1e-3] * 200)
    assert np.array_equal(X1, X2) and np.array_equal(V1, V2)


def test_unstable_just_past_the_stability_limit():
    M, K = [[1.0]], [[W * W]]
    # undamped limit omega dt = 2 (docs/model.md §5)
    assert spectral_radius(M, [[0.0]], K, 1.99 / W) <= 1 + 1e-9
    assert spectral_radius(M, [[0.0]], K, 2.01 / W) > 1.01
    # 5 % damping: limit ~1.81
    C = [[2 * ZETA * W]]
    assert spectral_radius(M, C, K, 1.79 / W) <= 1.0
    assert spectral_radius(M, C, K, 1.83 / W) > 1.0
    # and the integration itself blows up past the limit, while it stays bounded below it
    for wdt, grows in ((1.95, False), (2.05, True)):
        _, X, _ = integrate_linear(M, [[0.0]], K, lambda t: np.zeros(1), [1.0], [0.0], wdt / W, 400)
        assert (np.abs(X).max() > 100) == grows
