"""The compiled exp of the Platt values against numpy's (the plain reference)."""

import numpy as np

from classifiers.fast_exp import HIGH, LOW, exp_in_place


def _fast(x):
    out = np.array(x, dtype=np.float64)
    exp_in_place(out, np.empty(out.size, np.int64))
    return out


def test_within_one_ulp_of_numpy_over_the_whole_clamped_range():
    rng = np.random.default_rng(0)
    x = np.concatenate([np.linspace(LOW, HIGH, 400_001), rng.normal(scale=3.0, size=200_000),
                        rng.uniform(-1e-6, 1e-6, 10_000), [0.0, -0.0, 1.0, -1.0, LOW, HIGH]])
    got, want = _fast(x), np.exp(x)
    assert np.isfinite(got).all() and (got > 0).all()
    ulps = np.abs(got - want) / np.spacing(want)
    assert ulps.max() <= 1.0
    assert np.mean(got != want) < 0.2  # most values are numpy's to the bit
    assert _fast([0.0])[0] == 1.0


def test_beyond_the_clamp_the_sigmoid_is_unchanged_and_nan_stays_nan():
    x = np.array([-1e300, -np.inf, -800.0, -745.5, -709.0, 710.0, 800.0, 1e300, np.inf, np.nan])
    got = _fast(x)
    np.testing.assert_array_equal(got[:5], _fast([LOW])[0])
    np.testing.assert_array_equal(got[5:9], _fast([HIGH])[0])
    assert np.isnan(got[9])

    def clipped_sigmoid(e):  # LIBSVM's pairwise probability from e = exp(A f + B)
        with np.errstate(over="ignore"):
            return np.clip(1.0 / (1.0 + e), 1e-7, 1 - 1e-7)

    with np.errstate(over="ignore"):
        want = np.exp(x)
    np.testing.assert_array_equal(clipped_sigmoid(got[:9]), clipped_sigmoid(want[:9]))


def test_scratch_may_be_longer_than_the_values():
    x = np.linspace(-5, 5, 17)
    out = x.copy()
    exp_in_place(out, np.zeros(100, np.int64))
    np.testing.assert_allclose(out, np.exp(x), rtol=3e-16, atol=0)
