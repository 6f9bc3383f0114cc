import math

import numpy as np

from formation_env.benchmark import summarize
from formation_env.benchmark.aggregate import ratio


def test_summary_of_known_values():
    s = summarize([1.0, 2.0, 3.0, 4.0])
    assert s["mean"] == 2.5 and s["n"] == 4
    assert math.isclose(s["std"], np.std([1, 2, 3, 4], ddof=1))
    assert 1.0 <= s["ci_low"] < 2.5 < s["ci_high"] <= 4.0
    assert summarize([1.0, 2.0, 3.0, 4.0]) == s  # seeded bootstrap: same numbers


def test_summary_skips_nan_and_handles_degenerate_cases():
    s = summarize([1.0, math.nan, 3.0])
    assert s["n"] == 2 and s["mean"] == 2.0
    one = summarize([5.0])
    assert one["ci_low"] == one["ci_high"] == 5.0 and one["std"] == 0.0
    none = summarize([math.nan])
    assert none["n"] == 0 and math.isnan(none["mean"])
    const = summarize([0.0, 0.0, 0.0])
    assert const["ci_low"] == const["ci_high"] == 0.0


def test_ratio():
    assert ratio(2.0, 4.0) == 0.5
    assert math.isnan(ratio(1.0, 0.0)) and math.isnan(ratio(math.nan, 1.0))
