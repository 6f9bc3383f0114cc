"""The Python API and the CLI on tiny settings; parallel == serial."""

import json

import numpy as np
import pytest

from formation_env.benchmark import benchmark, load_trajectory, resolve_variants
from formation_env.benchmark.api import horizon_overrides
from formation_env.cli import main
from formation_env.variants import PAPER_VARIANTS, VARIANTS

TINY = dict(variants=["Aggregation", "RandomObstacles"], episodes=2, horizon=0.02, progress=False)


def _numbers(result):
    return json.dumps([(e.policy, e.variant, e.index, e.metrics) for e in result.episodes])


def test_parallel_gives_the_serial_numbers():
    pols = ["baseline", "random"]
    serial = benchmark(pols, workers=1, **TINY)
    forked = benchmark(pols, workers=2, **TINY)
    assert _numbers(serial) == _numbers(forked)
    assert serial.markdown() == forked.markdown()
    for a, b in zip(serial.episodes, forked.episodes):
        for k in a.curves:
            np.testing.assert_array_equal(a.curves[k], b.curves[k])


def test_spawned_workers_give_the_serial_numbers():
    serial = benchmark("random", workers=1, **{**TINY, "variants": ["Aggregation"]})
    spawned = benchmark("random", workers=2, mp_context="spawn", **{**TINY, "variants": ["Aggregation"]})
    assert _numbers(serial) == _numbers(spawned)


def test_same_call_same_numbers_and_policies_differ():
    a = benchmark(["baseline", "zero"], workers=1, **TINY)
    b = benchmark(["baseline", "zero"], workers=1, **TINY)
    assert _numbers(a) == _numbers(b)
    assert a.value("zero", "Aggregation", "path_length") == 0.0
    assert a.value("baseline", "Aggregation", "path_length") > 0.0
    assert a.reference == "baseline"
    assert a.ratio_to_reference("zero", "RandomObstacles", "mean_tracking_error") > 1.0


def test_outputs_are_written_and_replayable(tmp_path):
    res = benchmark(["baseline", "zero"], workers=1, out=tmp_path, render=1,
                    **{**TINY, "variants": ["ObstacleTracking"]})
    for name in ("summary.md", "summary.csv", "episodes.json", "plots/final_shape_error.png",
                 "plots/curves_ObstacleTracking.png", "gifs/baseline_ObstacleTracking_0.gif"):
        assert (tmp_path / name).is_file(), name
    data = json.loads((tmp_path / "episodes.json").read_text())
    assert len(data["episodes"]) == 4
    assert data["episodes"][0]["metrics"]["final_orientation_error"] is None  # NaN → null
    md = (tmp_path / "summary.md").read_text()
    assert "zero / baseline" in md
    csv_lines = (tmp_path / "summary.csv").read_text().splitlines()
    assert len(csv_lines) == 1 + 2 * len(res.summary[("zero", "ObstacleTracking")])
    meta, arr = load_trajectory(tmp_path / data["episodes"][1]["trajectory"])
    assert meta["variant"] == "ObstacleTracking" and meta["index"] == 1
    T = res.settings["max_cycles"]["ObstacleTracking"]
    assert arr["pose"].shape == (T + 1, 6, 3)
    ep = res.episodes[1]
    assert float(np.abs(arr["pose"][-1, :, :2] - arr["pose"][0, :, :2]).max()) > 0
    assert meta["seed"] == str(ep.seed)


def test_resolve_variants():
    assert resolve_variants("all") == list(VARIANTS)
    assert resolve_variants("paper") == PAPER_VARIANTS
    assert resolve_variants("Tracking,formation/Swarm-v0") == ["Tracking", "Swarm"]
    assert resolve_variants(["paper", "Tracking"]) == PAPER_VARIANTS


def test_horizon_forms():
    assert horizon_overrides("Tracking", None) == {}
    assert horizon_overrides("Tracking", 100) == {"max_cycles": 100}
    assert horizon_overrides("Tracking", 0.1) == {"max_cycles": 600}
    assert horizon_overrides("Tracking", 1.0) == {"max_cycles": 6000}
    with pytest.raises(ValueError, match="fraction"):
        horizon_overrides("Tracking", 1.5)
    with pytest.raises(ValueError, match=">= 1"):
        horizon_overrides("Tracking", 0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(policies="nope"), "Unknown policy 'nope'"),
        (dict(policies="baseline", variants="Trackin"), "Unknown variant 'Trackin'"),
        (dict(policies="baseline", episodes=0), "episodes must be"),
        (dict(policies="baseline", workers=0), "workers must be"),
        (dict(policies="baseline", render=1), "render needs an output directory"),
        (dict(policies=[]), "at least one policy"),
    ],
)
def test_bad_input_is_a_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        benchmark(**{"variants": "Aggregation", "episodes": 1, "horizon": 2, "progress": False, **kwargs})


def test_cli_end_to_end(tmp_path, capsys):
    rc = main(["benchmark", "--policy", "baseline", "--policy", "zero", "--variants", "Aggregation",
               "Tracking", "--episodes", "2", "--horizon", "10", "--workers", "1", "--out",
               str(tmp_path), "--no-progress"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "| Aggregation | baseline |" in out and "zero / baseline" in out
    data = json.loads((tmp_path / "episodes.json").read_text())
    assert {(e["policy"], e["variant"]) for e in data["episodes"]} == {
        (p, v) for p in ("baseline", "zero") for v in ("Aggregation", "Tracking")
    }
    assert data["settings"]["max_cycles"] == {"Aggregation": 10, "Tracking": 10}
    with pytest.raises(ValueError, match="Unknown policy"):
        main(["benchmark", "--policy", "bogus", "--variants", "Aggregation", "--out", str(tmp_path)])
