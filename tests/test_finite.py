"""robots.finite.all_finite answers as NumPy's isfinite().all() does, on the loop's shapes."""

import numpy as np
import pytest

from robots.finite import all_finite


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("shape", [(2,), (6,), (3, 3)])
def test_one_nan_or_infinity_anywhere_makes_an_array_not_finite(bad, shape):
    for i in range(int(np.prod(shape))):
        x = np.arange(np.prod(shape), dtype=float).reshape(shape)
        x.flat[i] = bad
        assert all_finite(x) is False and not np.isfinite(x).all()


def test_finite_arrays_of_any_sign_and_size_are_finite():
    rng = np.random.default_rng(0)
    for shape in [(2,), (6,), (3, 3), (0,)]:
        x = rng.normal(scale=1e300, size=shape)
        assert all_finite(x) is True and np.isfinite(x).all()
    assert all_finite(np.array([-0.0, 0.0, 5e-324, 1.7e308]))


def test_a_transposed_view_is_read_whole():
    x = np.zeros((3, 3))
    x[2, 0] = np.nan
    assert not all_finite(x.T)
