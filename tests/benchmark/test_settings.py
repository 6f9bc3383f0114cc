"""Settings-faithful evaluation: models scored at their recorded settings, the baseline beside them,
unequal settings marked in every output, ``--set`` and ``--start``."""

import csv
import json

import pytest

from formation_env.benchmark import benchmark
from formation_env.benchmark.settings import parse_set, sets_to_overrides, settings_tag
from formation_env.cli import main as cli_main
from formation_env.variants import VERSION

pytest.importorskip("stable_baselines3")

VARIANT = "Tracking"
SETTINGS = {"substeps": 5, "max_cycles": 12}


def _model(tmp_path, name="m", overrides=SETTINGS, variant=VARIANT, selected_on=(0, 2)):
    from formation_env import make_config
    from formation_env.core import FormationWorld
    from tests.benchmark.test_policies import _save_model

    path = _save_model(tmp_path, FormationWorld(make_config(VARIANT)).obs_dim, name=name)
    path.with_suffix(".json").write_text(json.dumps({
        "algorithm": "PPO", "settings": {"variant": variant, "overrides": overrides,
                                         "train_overrides": {**overrides, "rewards": {"collision": 50.0}},
                                         "selected_on": list(selected_on)}}))
    return str(path)


def _run(policies, **kw):
    kw = {"variants": VARIANT, "episodes": 2, "workers": 1, "progress": False, **kw}
    return benchmark(policies, **kw)


def test_a_model_is_scored_at_its_recorded_settings_and_the_baseline_beside_it(tmp_path):
    model = _model(tmp_path)
    res = _run(["baseline", model], start=2)
    assert res.policies == ["baseline", "m"]
    for p in res.policies:
        row = res.row(p, VARIANT)
        assert row["overrides"] == SETTINGS
        assert row["decision_dt"] == pytest.approx(0.05) and row["max_cycles"] == 12
        assert row["horizon_s"] == pytest.approx(0.6) and row["episodes"] == [2, 3]
        assert row["reference"] == "baseline"
    assert res.row("m", VARIANT)["settings_match"] is True
    assert res.row("m", VARIANT)["held_out"] is True
    assert res.warnings == []
    # The baseline row is exactly the baseline run at those settings on its own.
    alone = _run("baseline", settings=SETTINGS, start=2)
    assert [json.dumps(e.metrics) for e in alone.episodes] == \
        [json.dumps(e.metrics) for e in res.episodes if e.policy == "baseline"]
    assert [e.index for e in res.episodes if e.policy == "m"] == [2, 3]


def test_episodes_that_selected_the_model_are_marked(tmp_path):
    res = _run(["baseline", _model(tmp_path)])
    assert res.row("m", VARIANT)["held_out"] is False
    assert any("not held out" in w for p, _, w in res.warnings if p == "m")


def test_set_overrides_every_row_and_marks_the_model(tmp_path):
    res = _run(["baseline", _model(tmp_path)], settings=[parse_set("substeps=10")], start=2)
    row = res.row("m", VARIANT)
    assert row["overrides"] == {"substeps": 10, "max_cycles": 12}
    assert row["settings_match"] is False
    assert res.row("baseline", VARIANT)["overrides"] == {"substeps": 10, "max_cycles": 12}
    assert [w for p, _, w in res.warnings] == ["not at its recorded settings: substeps: 10 here, trained at 5"]
    # A horizon that changes max_cycles is a difference too.
    res = _run(["baseline", _model(tmp_path)], horizon=6, start=2)
    assert "max_cycles: 6 here, trained at 12" in res.warnings[0][2]


def test_models_at_different_settings_each_get_the_baseline_at_theirs(tmp_path):
    a = _model(tmp_path, "a")
    b = _model(tmp_path, "b", overrides={"substeps": 2, "max_cycles": 10})
    res = _run(["baseline", a, b], start=2)
    tag_a, tag_b = settings_tag(SETTINGS), settings_tag({"substeps": 2, "max_cycles": 10})
    assert res.policies == [f"baseline@{tag_a}", f"baseline@{tag_b}", "a", "b"]
    assert res.reference_of("a", VARIANT) == f"baseline@{tag_a}"
    assert res.reference_of("b", VARIANT) == f"baseline@{tag_b}"
    assert res.row(f"baseline@{tag_b}", VARIANT)["decision_dt"] == pytest.approx(0.02)
    m = "final_distance_error"
    assert res.ratio_to_reference("b", VARIANT, m) == pytest.approx(
        res.value("b", VARIANT, m) / res.value(f"baseline@{tag_b}", VARIANT, m))
    assert res.warnings == []


def test_a_comparison_without_a_reference_at_equal_settings_is_marked(tmp_path):
    # No baseline: model a is the reference; b, at other settings, has none.
    a = _model(tmp_path, "a")
    b = _model(tmp_path, "b", overrides={"substeps": 2, "max_cycles": 10})
    res = _run([a, b], start=2)
    assert res.reference_of("b", VARIANT) is None
    assert res.ratio_to_reference("b", VARIANT, "success") != res.ratio_to_reference("b", VARIANT, "success")  # NaN
    assert any("no reference row" in w for p, _, w in res.warnings if p == "b")


def test_another_variant_than_the_trained_one_is_marked(tmp_path):
    res = _run(["baseline", _model(tmp_path, variant="ObstacleTracking")], start=2)
    assert res.row("m", VARIANT)["settings_match"] is False
    assert "trained on ObstacleTracking" in res.warnings[0][2]


def test_every_output_states_the_row_settings_and_the_marks(tmp_path):
    out = tmp_path / "out"
    _run(["baseline", _model(tmp_path)], settings={"substeps": 10}, out=out)
    md = (out / "summary.md").read_text()
    assert "## Settings per row" in md and "| m ⚠ |" in md and "## ⚠ Unequal settings" in md
    assert "substeps: 10 here, trained at 5" in md
    rows = list(csv.DictReader((out / "summary.csv").open()))
    mine = [r for r in rows if r["policy"] == "m"]
    assert {r["decision_dt"] for r in mine} == {"0.1"} and {r["settings_match"] for r in mine} == {"no"}
    assert {r["episodes"] for r in mine} == {"0-1"} and {r["split"] for r in mine} == {f"Tracking-v{VERSION}"}
    data = json.loads((out / "episodes.json").read_text())
    assert data["settings"]["rows"]["m"][VARIANT]["settings_match"] is False
    assert all(e["settings"] == {"substeps": 10, "max_cycles": 12} for e in data["episodes"])


@pytest.mark.parametrize("text, pair", [("substeps=5", ("substeps", 5)), ("theta_ref=null", ("theta_ref", None)),
                                        ("anchored=true", ("anchored", True)),
                                        ("formation=triangle", ("formation", "triangle")),
                                        (" rewards.collision = 50 ", ("rewards.collision", 50))])
def test_parse_set(text, pair):
    assert parse_set(text) == pair


def test_set_errors_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="key=value"):
        parse_set("substeps")
    with pytest.raises(ValueError, match="set either rewards"):
        sets_to_overrides([("rewards", 1), ("rewards.collision", 2)])
    assert sets_to_overrides([("rewards.collision", 2), ("substeps", 3)]) == {"rewards": {"collision": 2},
                                                                             "substeps": 3}
    with pytest.raises(ValueError, match="settings .*substeps.* do not make a config"):
        _run("baseline", settings={"substeps": -1})


def test_cli_set_and_start(tmp_path, capsys):
    out = tmp_path / "cli"
    code = cli_main(["benchmark", "--policy", "baseline", "--variants", VARIANT, "--episodes", "1", "--start", "3",
                     "--set", "max_cycles=4", "--workers", "1", "--no-progress", "--out", str(out)])
    assert code == 0
    data = json.loads((out / "episodes.json").read_text())
    assert [e["index"] for e in data["episodes"]] == [3]
    assert data["settings"]["rows"]["baseline"][VARIANT]["max_cycles"] == 4
    assert cli_main(["benchmark", "--set", "substeps", "--variants", VARIANT, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "key=value" in err[0]
