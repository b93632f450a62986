"""The C library's trigonometry, element-wise over arrays (bcgail.envs.portable_math)."""

import math

import numpy as np

from bcgail.envs import portable_math as pm


def test_cos_and_sin_are_the_c_librarys_values_in_the_arrays_shape() -> None:
    x = np.random.default_rng(0).uniform(-50, 50, size=(3, 4, 5))
    for f, ref in ((pm.cos, math.cos), (pm.sin, math.sin)):
        y = f(x)
        assert y.shape == x.shape and y.dtype == np.float64
        assert y.ravel().tolist() == [ref(v) for v in x.ravel().tolist()]
    assert pm.cos(0.0).shape == () and float(pm.sin(math.pi / 2)) == 1.0


def test_wrapped_angle_lies_in_minus_pi_to_pi_and_differs_by_whole_turns() -> None:
    x = np.array([0.0, 3.0, -3.0, 4.0, -4.0, 7.0, 100.0, -2 * math.pi + 0.1])
    w = pm.wrapped_angle(x)
    assert np.all(np.abs(w) <= math.pi)
    turns = (x - w) / (2 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
    np.testing.assert_allclose(w, np.angle(np.exp(1j * x)), atol=1e-12)
    assert w[1] == 3.0 and abs(w[3] - (4.0 - 2 * math.pi)) < 1e-15
