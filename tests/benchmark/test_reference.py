"""The committed reference scores still match the env and the baseline.

If a test here fails after an intended change of a variant, the env or the
baseline, regenerate the file (``python benchmarks/make_reference_scores.py``)
and commit it.
"""

import pytest

from formation_env.benchmark import benchmark
from formation_env.benchmark.reference import (
    compare_with_reference,
    default_path,
    load_reference,
    reference_table,
)
from formation_env.variants import VARIANTS


@pytest.fixture(scope="module")
def reference():
    return load_reference(default_path())


def test_reference_file_covers_every_variant(reference):
    assert list(reference["variants"]) == list(VARIANTS)
    for v, d in reference["variants"].items():
        n = d.get("episodes_per_variant", reference["episodes_per_variant"])  # HugeSwarm: 10
        assert n >= 10, v
        assert len(d["episodes"]) == n, v
        assert d["summary"]["success"]["n"] == n
    assert "| Tracking |" in reference_table(reference)


def _rerun(variants, episodes):
    return benchmark("baseline", variants=variants, episodes=episodes, workers=1, progress=False)


def test_baseline_reproduces_the_stored_episodes(reference):
    # The two fastest variants (2500 decisions of material points), first two episodes each.
    res = _rerun(["Aggregation", "OrientedAggregation"], 2)
    assert compare_with_reference(res.episodes, reference) == []


def test_a_changed_number_is_noticed(reference):
    res = _rerun(["Aggregation"], 1)
    res.episodes[0].metrics["final_shape_error"] *= 1.0001
    problems = compare_with_reference(res.episodes, reference)
    assert len(problems) == 1 and "final_shape_error" in problems[0]


@pytest.mark.slow
def test_baseline_reproduces_the_first_episode_of_every_variant(reference):
    res = _rerun(list(VARIANTS), 1)
    assert compare_with_reference(res.episodes, reference) == []
