"""The report's helpers (formation_env.benchmark.report)."""

import numpy as np
import pytest

from formation_env.benchmark.report import nan_percentiles


@pytest.mark.parametrize("E,T", [(50, 1200), (7, 600), (3, 10), (1, 5)])
def test_nan_percentiles_equal_numpys_bit_for_bit(E, T):
    rng = np.random.default_rng(E * T)
    Y = rng.random((E, T))
    for k in range(E // 2):  # episodes that ended early: NaN from their end on
        Y[k, rng.integers(0, T):] = np.nan
    Y[1:, 0] = np.nan  # a column with one finite value
    qs = (0, 10, 50, 90, 100)
    np.testing.assert_array_equal(nan_percentiles(Y, qs), np.nanpercentile(Y, qs, axis=0))
