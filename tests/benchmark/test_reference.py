"""The committed reference scores still match the env and the baseline, to the last bit.

If a test here fails after an intended change of a variant, the env or the
baseline, regenerate the file (``python benchmarks/make_reference_scores.py``)
and commit it. ``make test-portable`` runs this module again with numpy's wider
SIMD dispatch off and numba compiled for a generic x86-64 CPU: the stored numbers
were made on an AVX-512 host and must come out the same there.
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


def _rerun(variants, episodes, start=0):
    return benchmark("baseline", variants=variants, episodes=episodes, start=start, workers=1,
                     progress=False)


# A sample of every variant in CI: one episode each, from the middle of the split for the
# fast ones (the first is also checked below), the first for the swarms.
_FAST_SAMPLE = {"LargeSwarm": 0, "HugeSwarm": 0, "UnlabelledLargeSwarm": 0, "UnlabelledHugeSwarm": 0}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_an_episode_of_every_variant_reproduces_the_stored_numbers(reference, variant):
    start = _FAST_SAMPLE.get(variant, 17)
    res = _rerun([variant], 1, start)
    assert [e.index for e in res.episodes] == [start]
    assert compare_with_reference(res.episodes, reference) == []


def test_baseline_reproduces_the_stored_episodes(reference):
    # The two fastest variants (2500 decisions of material points), first two episodes each.
    res = _rerun(["Aggregation", "OrientedAggregation"], 2)
    assert compare_with_reference(res.episodes, reference) == []


def test_a_changed_number_is_noticed(reference):
    res = _rerun(["Aggregation"], 1)
    res.episodes[0].metrics["final_shape_error"] = float(
        __import__("numpy").nextafter(res.episodes[0].metrics["final_shape_error"], 1.0))
    problems = compare_with_reference(res.episodes, reference)
    assert len(problems) == 1 and "final_shape_error" in problems[0]


@pytest.mark.slow
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_stored_episode_of_every_variant_reproduces(reference, variant):
    n = len(reference["variants"][variant]["episodes"])
    res = _rerun([variant], n)
    assert len(res.episodes) == n
    assert compare_with_reference(res.episodes, reference) == []
