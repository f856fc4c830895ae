"""The trajectory's running maximum and mean against scipy.ndimage's filters, bit for bit.

:func:`gcsplan.trajectory._cover` used ``scipy.ndimage.maximum_filter1d`` and ``uniform_filter1d``
(``mode="nearest"``); it now computes them with numpy so that a plan does not import scipy.ndimage
(issue 12, ~0.03 s of start-up).  The plans must not move: the same numbers, not close ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from gcsplan.trajectory import _running_max, _running_mean


def _cases():
    rng = np.random.default_rng(2024)
    for k in range(400):
        n = int(rng.integers(1, 300))
        size = int(rng.integers(1, 3 * n + 3))  # windows wider than the data too
        x = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6)
        if k % 2:
            x = np.maximum(x, 0.0)  # a deficit: zero where the fit clears the envelope
        yield x, size


@pytest.mark.parametrize("size", [1, 2, 3, 4, 5, 9, 17, 64, 101])
def test_running_filters_on_a_ramp_with_a_spike(size):
    x = np.linspace(0.0, 3.0, 50)
    x[20] = 40.0
    assert np.array_equal(_running_max(x, size), maximum_filter1d(x, size, mode="nearest"))
    assert np.array_equal(_running_mean(x, size), uniform_filter1d(x, size, mode="nearest"))


def test_running_filters_are_scipys_bit_for_bit():
    for x, size in _cases():
        assert np.array_equal(_running_max(x, size), maximum_filter1d(x, size, mode="nearest")), (x.size, size)
        assert np.array_equal(_running_mean(x, size), uniform_filter1d(x, size, mode="nearest")), (x.size, size)


def test_running_mean_is_a_mean_and_the_max_bounds_it():
    x = np.array([0.0, 0.0, 6.0, 0.0, 0.0])
    assert np.allclose(_running_mean(x, 3), [0.0, 2.0, 2.0, 2.0, 0.0])
    assert np.array_equal(_running_max(x, 3), [0.0, 6.0, 6.0, 6.0, 0.0])
    assert np.all(_running_max(x, 5) >= _running_mean(x, 5))
