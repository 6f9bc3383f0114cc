"""The paper's experiments converge under the baseline, and the reproduction command runs end to end."""

import math

import pytest

from formation_env.registration import make_config
from formation_env.reproduce import (
    EXPERIMENTS,
    PAPER_EXPERIMENTS,
    check_targets,
    reproduce,
    run_episode,
    summarize,
)


@pytest.mark.parametrize("exp", PAPER_EXPERIMENTS)
@pytest.mark.parametrize("seed", [11, 23])
def test_paper_experiment_meets_its_targets(exp, seed):
    # Full horizon (25-60 s of simulated time), seeds outside the README's default set.
    variant, overrides, _ = EXPERIMENTS[exp]
    cfg = make_config(variant, **overrides)
    r = run_episode(cfg, seed)
    r.experiment = exp
    row = summarize(r)
    ok = check_targets(row, exp)
    assert all(ok.values()), (ok, row)
    if exp in ("7a", "7b"):
        # The formation deforms near the obstacle and re-forms after it.
        assert row["peak_distance_error_near_obstacle"] > 0.1
        assert row["final_distance_error"] < 0.05


def test_obstacle_across_the_path_is_hit():
    # SPEC §5: the cubic goal pull beats the repulsion once the goal is far enough past the wall.
    r = run_episode(make_config("BlockedPath"), seed=0)
    row = summarize(r)
    assert row["obstacle_collision"] and not math.isnan(row["first_obstacle_contact_s"])


def test_reproduce_runs_end_to_end(tmp_path):
    rows = reproduce(tmp_path, n_seeds=1, horizon_scale=0.02, verbose=False)
    assert {r["experiment"] for r in rows} == set(EXPERIMENTS)
    for exp in PAPER_EXPERIMENTS:
        assert (tmp_path / f"fig{exp}_trajectories.png").stat().st_size > 10_000
        assert (tmp_path / f"fig{exp}_errors.png").stat().st_size > 10_000
    table = (tmp_path / "scores.md").read_text()
    assert table.count("\n| ") >= len(EXPERIMENTS)
    assert (tmp_path / "scores.csv").exists() and (tmp_path / "fig7b.gif").exists()


def test_reproduce_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="Unknown experiment"):
        reproduce(tmp_path, experiments=["9z"], verbose=False)
    with pytest.raises(ValueError, match="horizon_scale"):
        reproduce(tmp_path, horizon_scale=0.0, verbose=False)
