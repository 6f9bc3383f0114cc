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


# ------------------------------------------------ the stored reproduction table, to the last bit
def _stored_rows():
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "docs" / "reproduction" / "scores.json"
    return json.loads(path.read_text())["rows"]


def _same(stored: dict, row: dict) -> list[str]:
    out = []
    for k, v in stored.items():
        got = row.get(k, "")
        if isinstance(v, float) and isinstance(got, float) and math.isnan(v) and math.isnan(got):
            continue
        if got != v:
            out.append(f"{stored['experiment']} seed {stored['seed']}: {k} = {got!r}, stored {v!r}")
    return out


def _rerun_row(stored: dict) -> dict:
    variant, overrides, _ = EXPERIMENTS[stored["experiment"]]
    r = run_episode(make_config(variant, **overrides), stored["seed"])
    r.experiment = stored["experiment"]
    row = {"experiment": r.experiment, "variant": variant, **summarize(r)}
    row.update({f"target_{k}": v for k, v in check_targets(row, r.experiment).items()})
    return row


def _sample(rows, every: bool):
    return [r for r in rows if every or r["seed"] == 0]


@pytest.mark.parametrize("stored", _sample(_stored_rows(), every=False),
                         ids=lambda r: f"{r['experiment']}-seed{r['seed']}")
def test_the_stored_reproduction_table_is_reproduced_exactly(stored):
    assert _same(stored, _rerun_row(stored)) == []


@pytest.mark.slow
@pytest.mark.parametrize("stored", _sample(_stored_rows(), every=True),
                         ids=lambda r: f"{r['experiment']}-seed{r['seed']}")
def test_every_row_of_the_stored_reproduction_table_is_reproduced_exactly(stored):
    assert _same(stored, _rerun_row(stored)) == []
