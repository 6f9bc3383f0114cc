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
    Y[1:, 0] = np.nan  # a column with one value
    if E > 2:
        Y[2, 1] = np.inf  # an infinite value counts, as in numpy
    qs = (0, 10, 50, 90, 100)
    with np.errstate(invalid="ignore"):
        want = np.nanpercentile(Y, qs, axis=0)
    np.testing.assert_array_equal(nan_percentiles(Y, qs), want)


def test_plots_drawn_by_a_pool_are_the_plots_drawn_here(tmp_path):
    import multiprocessing as mp

    from formation_env.benchmark import benchmark
    from formation_env.benchmark.report import plot_bars, plot_curves

    res = benchmark(["baseline", "zero"], variants=["Aggregation", "ObstacleTracking"], episodes=2,
                    horizon=3.0, workers=1, progress=False)
    here = plot_bars(res, tmp_path / "here") + plot_curves(res, tmp_path / "here")
    with mp.get_context("spawn").Pool(2) as pool:
        there = plot_bars(res, tmp_path / "pool", pool) + plot_curves(res, tmp_path / "pool", pool)
    assert [p.replace("/pool/", "/here/") for p in there] == here and len(here) > 3
    for a, b in zip(here, there):
        assert open(a, "rb").read() == open(b, "rb").read(), a
