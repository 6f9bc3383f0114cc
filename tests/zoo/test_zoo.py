"""The model zoo: adding runs, zoo: specs in the benchmark, the leaderboard from shipped files only."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("rliable")

from formation_env import zoo  # noqa: E402
from formation_env.benchmark import benchmark, load_policy  # noqa: E402
from formation_env.cli import main as cli_main  # noqa: E402
from formation_env.zoo.leaderboard import (  # noqa: E402
    METRICS,
    held_out_start,
    markdown,
    merge_tables,
    write_readme,
)
from training.recipe import Recipe  # noqa: E402
from training.sweep import seed_dir, sweep  # noqa: E402

VARIANT = "Tracking"
TINY = dict(total_timesteps=1536, n_envs=2, env_overrides={"max_cycles": 16}, eval_overrides={"max_cycles": 16},
            algo_kwargs={"n_steps": 64, "batch_size": 256, "n_epochs": 1}, eval_freq=768, eval_episodes=2,
            checkpoint_freq=0, net_arch=(16, 16), residual=True)


@pytest.fixture(scope="module")
def tiny_zoo(tmp_path_factory):
    """A zoo of one entry, two seeds, made by a real 2-seed sweep."""
    runs, root = tmp_path_factory.mktemp("runs"), tmp_path_factory.mktemp("zoo")
    sweep(Recipe(variant=VARIANT, **TINY), [0, 1], runs)
    for s in (0, 1):
        zoo.add(seed_dir(runs, s), "tiny", dest=root)
    return root


def test_add_copies_what_a_user_needs(tiny_zoo, monkeypatch):
    monkeypatch.setenv("FORMATION_ENV_ZOO", str(tiny_zoo))
    [entry] = zoo.entries()
    assert (entry.variant, entry.name, entry.seeds) == (VARIANT, "tiny", ("seed0", "seed1"))
    folder = entry.folder("seed0")
    assert {p.name for p in folder.iterdir()} == {"model.zip", "model.json", "recipe.yaml", "versions.json",
                                                  "training.json"}
    side = json.loads((folder / "model.json").read_text())
    assert side["settings"] == {"variant": VARIANT, "overrides": {"max_cycles": 16},
                                "train_overrides": {"max_cycles": 16}, "selected_on": [0, 2]}
    info = json.loads((folder / "training.json").read_text())
    assert info["timesteps"] > 0 and info["wall_time_s"] > 0 and info["evaluations"]
    import zipfile

    assert "policy.optimizer.pth" not in zipfile.ZipFile(folder / "model.zip").namelist()
    assert held_out_start(entry) == 2


def test_zoo_specs_load_and_expand_in_the_benchmark(tiny_zoo, monkeypatch):
    monkeypatch.setenv("FORMATION_ENV_ZOO", str(tiny_zoo))
    from formation_env import make_config

    cfg = make_config(VARIANT, max_cycles=16)
    assert hasattr(load_policy("zoo:Tracking/tiny/seed1", cfg), "act_batch")
    res = benchmark(["baseline", "zoo:Tracking/tiny"], variants=VARIANT, episodes=2, start=2, workers=1,
                    progress=False)
    assert res.policies == ["baseline", "tiny.seed0", "tiny.seed1"]
    assert res.row("tiny.seed0", VARIANT)["settings_match"] is True and res.warnings == []
    for bad, match in [("zoo:Tracking/none", "No zoo entry"), ("zoo:Tracking/tiny/seed7", "no seed 'seed7'"),
                       ("zoo:../../etc", "zoo spec is")]:
        with pytest.raises(ValueError, match=match):
            load_policy(bad, cfg)
    with pytest.raises(ValueError, match="entry of 2 seeds; name one"):
        load_policy("zoo:Tracking/tiny", cfg)


def test_leaderboard_from_the_zoo_alone(tiny_zoo, monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("FORMATION_ENV_ZOO", str(tiny_zoo))
    from formation_env.zoo.leaderboard import score_entry

    [entry] = zoo.entries()
    row = score_entry(entry, episodes=3, workers=1, reps=50)
    assert row["episodes"] == [2, 4] and row["seeds"] == ["seed0", "seed1"]
    res = benchmark(["baseline", "zoo:Tracking/tiny"], variants=VARIANT, episodes=3, start=2, workers=1,
                    progress=False)
    fde = row["metrics"]["final_distance_error"]
    per_seed = [res.value(f"tiny.seed{s}", VARIANT, "final_distance_error") for s in (0, 1)]
    np.testing.assert_allclose(fde["per_seed"], per_seed)
    assert fde["baseline_ci"][0] <= fde["baseline"] <= fde["baseline_ci"][1]
    assert row["metrics"]["success"]["entry"] == pytest.approx(
        np.mean([res.value(f"tiny.seed{s}", VARIANT, "success") for s in (0, 1)]))
    assert set(row["metrics"]) == set(METRICS)
    table = markdown([row])
    assert "| Tracking | tiny | final_distance_error (IQM) |" in table
    # the hand-made controllers as rows of their own, on the entry's episodes at its settings
    from scipy.stats import trim_mean  # rliable's IQM

    side = benchmark(["zoo:Tracking/tiny/seed0", "baselines.potential_field:detour_policy"], variants=VARIANT,
                     episodes=3, start=2, workers=1, progress=False)
    detour = [e.metrics["final_distance_error"] for e in side.episodes if e.policy.startswith("baselines")]
    assert len(detour) == 3 and fde["handmade"]["detour_policy"][0] == pytest.approx(trim_mean(detour, 0.25))
    for name in ("detour_policy", "separated_policy", "swarm_policy"):
        h = fde["handmade"][name][0]
        line = next(x for x in table.splitlines()
                    if x.startswith(f"| Tracking | {name} (hand-made; tiny's episodes) | final_distance_error (IQM) |"))
        assert f"| {h:.3g} [" in line and f"| {h / fde['baseline']:.3g} |" in line
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- zoo-leaderboard:start -->\nold\n<!-- zoo-leaderboard:end -->\noutro\n")
    write_readme(readme, table)
    text = readme.read_text()
    assert "old" not in text and table in text and text.startswith("intro") and text.endswith("outro\n")
    assert cli_main(["zoo", "list"]) == 0
    assert "zoo:Tracking/tiny  (2 seeds: seed0, seed1)" in capsys.readouterr().out
    assert cli_main(["zoo", "add", str(tmp_path), "--entry", "x"]) == 2
    assert "not a finished formation-train run" in capsys.readouterr().err


@pytest.fixture(scope="module")
def tiny_sep_zoo(tmp_path_factory, tiny_zoo):
    """A zoo of one residual entry over the separated controller (2 seeds), and a runs folder."""
    runs, root = tmp_path_factory.mktemp("sep_runs"), tmp_path_factory.mktemp("sep_zoo")
    sweep(Recipe(variant=VARIANT, baseline={"k_sep": 30000.0, "delta_sep": 0.4}, **TINY), [0, 1], runs)
    for s in (0, 1):
        zoo.add(seed_dir(runs, s), "tiny_sep", dest=root)
    return root, runs


def test_a_residual_entry_over_another_base_is_also_scored_against_that_base_alone(
        tiny_sep_zoo, tiny_zoo, monkeypatch, tmp_path):
    from baselines import PotentialFieldPolicy
    from formation_env.zoo.leaderboard import EntryBase, entry_base, score_entry

    root, runs = tiny_sep_zoo
    monkeypatch.setenv("FORMATION_ENV_ZOO", str(root))
    [entry] = zoo.entries()
    assert entry_base(entry) == {"k_sep": 30000.0, "delta_sep": 0.4}
    row = score_entry(entry, episodes=3, workers=1, reps=50)
    assert row["base_alone"] == {"k_sep": 30000.0, "delta_sep": 0.4}

    class Separated:  # the same base, built by hand, scored on the same episodes
        settings = None

        def __init__(self):
            self.name = "by_hand"

        def __call__(self, config):
            return PotentialFieldPolicy(config, k_sep=30000.0, delta_sep=0.4)

    res = benchmark(["zoo:Tracking/tiny_sep/seed0", Separated()], variants=VARIANT, episodes=3,
                    start=2, workers=1, progress=False)
    by_hand = [e.metrics["final_distance_error"] for e in res.episodes
               if e.policy.startswith("by_hand")]
    fde = row["metrics"]["final_distance_error"]
    assert fde["base_alone_ci"][0] <= fde["base_alone"] <= fde["base_alone_ci"][1]
    from scipy.stats import trim_mean  # rliable's IQM

    assert len(by_hand) == 3 and fde["base_alone"] == pytest.approx(trim_mean(by_hand, 0.25))
    assert fde["ratio_to_base"] == pytest.approx(fde["entry"] / fde["base_alone"])
    table = markdown([row])
    assert f"({fde['ratio_to_base']:.3g}) |" in table and EntryBase.name not in table
    # an entry over the paper's controller has no base-alone column value
    monkeypatch.setenv("FORMATION_ENV_ZOO", str(tiny_zoo))
    [plain] = zoo.entries()
    assert entry_base(plain) is None
    # seeds with different bases are refused by name
    mixed = tmp_path / "mixed"
    zoo.add(seed_dir(runs, 0), "mixed", dest=mixed)
    zoo.add(seed_dir(runs, 1), "mixed", dest=mixed)
    (mixed / VARIANT / "mixed" / "seed1" / "model.json").write_text(json.dumps(
        dict(json.loads((mixed / VARIANT / "mixed" / "seed1" / "model.json").read_text()),
             baseline={"k_sep": 1.0})))
    monkeypatch.setenv("FORMATION_ENV_ZOO", str(mixed))
    [bad] = zoo.entries()
    with pytest.raises(ValueError, match="different residual bases"):
        entry_base(bad)
    # the same base written with an int is the same base
    side0 = mixed / VARIANT / "mixed" / "seed0" / "model.json"
    side0.write_text(json.dumps(dict(json.loads(side0.read_text()), baseline={"k_sep": 1})))
    assert entry_base(bad) == {"k_sep": 1.0}


def test_side_by_side_gif_has_a_panel_per_policy(tiny_zoo, monkeypatch, tmp_path):
    import imageio.v2 as imageio

    from formation_env.zoo.gif import side_by_side

    monkeypatch.setenv("FORMATION_ENV_ZOO", str(tiny_zoo))
    one = imageio.mimread(side_by_side(VARIANT, ["baseline"], 2, tmp_path / "one.gif", n_frames=4,
                                       settings={"max_cycles": 16}))
    two = imageio.mimread(side_by_side(VARIANT, ["baseline", "zoo:Tracking/tiny/seed0"], 2, tmp_path / "two.gif",
                                       n_frames=4))
    assert len(two) == len(one) >= 2 and two[0].shape[1] == 2 * one[0].shape[1]


def _fake_table(rows: dict[str, list[str]], warn=()) -> str:
    """A table in :func:`markdown`'s layout: per variant a metric row and a settings row."""
    head = markdown([]).splitlines()
    t1 = [f"| {v} | {e} | success (mean) | 0 |" for v, es in rows.items() for e in es]
    t2 = [f"| {v} | {e} | seed0 | 10-59 |" for v, es in rows.items() for e in es]
    return "\n".join(head[:2] + t1 + [""] + head[3:5] + t2 + ([""] + list(warn) if warn else [])) + "\n"


def test_a_leaderboard_of_some_variants_replaces_only_their_rows_in_the_readme(tmp_path):
    old = _fake_table({"Tracking": ["a"], "BlockedPath": ["a"], "NarrowGap": ["a"]},
                      warn=["- ⚠ NarrowGap / a: unequal settings", "- ⚠ BlockedPath / a: old"])
    new = _fake_table({"BlockedPath": ["a", "b"]})
    got = merge_tables(old, new, ["BlockedPath"])
    assert got == _fake_table({"Tracking": ["a"], "BlockedPath": ["a", "b"], "NarrowGap": ["a"]},
                              warn=["- ⚠ NarrowGap / a: unequal settings"])
    assert merge_tables(old, _fake_table({"Swarm": ["c"]}), ["Swarm"]) == _fake_table(
        {"Tracking": ["a"], "BlockedPath": ["a"], "NarrowGap": ["a"], "Swarm": ["c"]},
        warn=["- ⚠ NarrowGap / a: unequal settings", "- ⚠ BlockedPath / a: old"])  # a new variant: appended
    assert merge_tables(old, old, ["Tracking", "BlockedPath", "NarrowGap"]) == old
    with pytest.raises(ValueError, match="not among the variants"):
        merge_tables(old, new, ["Tracking"])
    with pytest.raises(ValueError, match="regenerate it without --variants"):
        merge_tables("old", new, ["BlockedPath"])
    with pytest.raises(ValueError, match="regenerate it without --variants"):  # other columns
        merge_tables(old.replace("| base alone (ratio) |", "|"), new, ["BlockedPath"])
    assert merge_tables(old, new, "BlockedPath") == got  # one name as a string
    # two variants with another between them: each at its own place, as a full run orders them
    two = _fake_table({"Tracking": ["z"], "NarrowGap": ["z"]})
    assert merge_tables(old, two, ["Tracking", "NarrowGap"]) == _fake_table(
        {"Tracking": ["z"], "BlockedPath": ["a"], "NarrowGap": ["z"]},
        warn=["- ⚠ BlockedPath / a: old"])
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n<!-- zoo-leaderboard:start -->\n{old}<!-- zoo-leaderboard:end -->\noutro\n")
    write_readme(readme, new, variants=["BlockedPath"])
    assert readme.read_text() == (f"intro\n<!-- zoo-leaderboard:start -->\n{got}"
                                  "<!-- zoo-leaderboard:end -->\noutro\n")


def test_zoo_leaderboard_cli_with_variants_keeps_the_other_rows_of_the_readme(tiny_zoo, monkeypatch,
                                                                              tmp_path, capsys):
    monkeypatch.setenv("FORMATION_ENV_ZOO", str(tiny_zoo))
    readme = tmp_path / "README.md"
    other = _fake_table({"NarrowGap": ["kept"]})
    readme.write_text(f"<!-- zoo-leaderboard:start -->\n{other}<!-- zoo-leaderboard:end -->\n")
    args = ["zoo", "leaderboard", "--variants", VARIANT, "--episodes", "2", "--workers", "1",
            "--out", str(tmp_path / "lb"), "--readme", str(readme), "--no-progress"]
    assert cli_main(args) == 0
    text = readme.read_text()
    assert "| NarrowGap | kept |" in text and f"| {VARIANT} | tiny | success (mean) |" in text
    assert f"(the rows of {VARIANT}; the others kept)" in capsys.readouterr().out
    readme.write_text("no markers\n")  # refused before any scoring: one line, exit 2
    assert cli_main(args) == 2
    assert "has no <!-- zoo-leaderboard:start -->" in capsys.readouterr().err
