"""Aggregation over episodes: mean, standard deviation and a 95 % confidence interval.

The interval is a percentile bootstrap of the mean: ``N_BOOTSTRAP`` resamples
of the episodes with replacement, drawn from a generator seeded with
``BOOTSTRAP_SEED``, so the same episodes always give the same interval. NaN
values (a metric that does not apply, e.g. the orientation error without
θ_ref, or an episode that never settled) are left out; ``n`` counts the
values used.
"""

from __future__ import annotations

import math

import numpy as np

N_BOOTSTRAP = 2000
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95


def summarize(values) -> dict:
    """{mean, std, ci_low, ci_high, n} of ``values`` (NaN skipped; all NaN → NaN stats, n = 0).

    ``std`` is the sample standard deviation (ddof = 1; 0 for one value).
    """
    x = np.asarray(values, dtype=float).ravel()
    x = x[~np.isnan(x)]
    n = len(x)
    if n == 0:
        return {"mean": math.nan, "std": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": 0}
    mean = float(x.mean())
    std = float(x.std(ddof=1)) if n > 1 else 0.0
    if n == 1 or std == 0.0 or not np.all(np.isfinite(x)):
        lo = hi = mean
    else:
        rng = np.random.default_rng(BOOTSTRAP_SEED)
        idx = rng.integers(0, n, size=(N_BOOTSTRAP, n))
        means = x[idx].mean(axis=1)
        a = (1.0 - CONFIDENCE) / 2
        lo, hi = (float(q) for q in np.quantile(means, [a, 1.0 - a]))
    return {"mean": mean, "std": std, "ci_low": lo, "ci_high": hi, "n": n}


def aggregate(episodes, metrics) -> dict:
    """{(policy, variant): {metric: summary}} over a list of :class:`EpisodeResult`-like records.

    Each record needs ``policy``, ``variant`` and a ``metrics`` dict.
    """
    groups: dict[tuple[str, str], list] = {}
    for ep in episodes:
        groups.setdefault((ep.policy, ep.variant), []).append(ep)
    out = {}
    for key, eps in groups.items():
        out[key] = {m: summarize([e.metrics[m] for e in eps]) for m in metrics}
    return out


def ratio(value: float, reference: float) -> float:
    """value / reference, NaN when the reference is 0 or either is NaN."""
    if not (math.isfinite(value) and math.isfinite(reference)) or reference == 0:
        return math.nan
    return value / reference
