"""core.vectors: the per-frame cross product against numpy's (an independent implementation)."""

import numpy as np

from legfoot_ros.core.vectors import cross


def test_cross_is_numpys_to_the_bit_and_perpendicular():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 4, 7, 3))
    c = cross(a, b)
    assert np.array_equal(c, np.cross(a, b))  # same arithmetic, so same rounding
    np.testing.assert_allclose(np.einsum("...i,...i", c, a), 0.0, atol=1e-12)
    np.testing.assert_array_equal(cross(np.array([1.0, 0, 0]), np.array([0.0, 1, 0])), [0.0, 0.0, 1.0])
    assert np.isnan(cross(np.array([np.nan, 0, 0]), np.array([0.0, 1, 0]))[2])
