"""The trainer: end-to-end runs, determinism, checkpoint → resume, BC, loading in the benchmark."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from training.recipe import Recipe, load_recipe, recipe_from_dict  # noqa: E402
from training.train import behaviour_clone, collect_baseline, make_env, make_model, train  # noqa: E402

CONFIGS = sorted((Path(__file__).parents[2] / "training" / "configs").glob("*.yaml"))
TINY = dict(
    total_timesteps=2304, n_envs=2,
    env_overrides={"substeps": 10, "max_cycles": 20},
    eval_overrides={"substeps": 10, "max_cycles": 20},
    algo_kwargs={"n_steps": 64, "batch_size": 384, "n_epochs": 2},
    eval_freq=1152, eval_episodes=1, checkpoint_freq=1152, net_arch=(16, 16),
)


def tiny(variant="OrientedAggregation", **kw) -> Recipe:
    return Recipe(variant=variant, **{**TINY, **kw})


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_shipped_recipes_load(path):
    r = load_recipe(path)
    assert r.total_timesteps > 0 and r.train_config().name == r.variant


def test_recipe_errors_say_what_is_wrong():
    with pytest.raises(ValueError, match="Unknown recipe key"):
        recipe_from_dict({"variant": "Tracking", "learnig_rate": 1e-3})
    with pytest.raises(ValueError, match="algo"):
        Recipe(variant="Tracking", algo="dqn")
    with pytest.raises(ValueError, match="Unknown variant"):
        Recipe(variant="Nope")
    with pytest.raises(ValueError, match="substepz"):
        Recipe(variant="Tracking", env_overrides={"substepz": 2})
    with pytest.raises(ValueError, match="best_metric"):
        Recipe(variant="Tracking", best_metric="speed")


def test_ppo_end_to_end_and_the_model_loads_in_the_benchmark(tmp_path):
    pytest.importorskip("formation_env.benchmark.episode", reason="needs the benchmark package")
    from formation_env.benchmark.episode import run_episode
    from formation_env.benchmark.policies import load_policy

    r = tiny()
    final = train(r, tmp_path, progress_bar=False)
    assert final.is_file() and (tmp_path / "config.yaml").is_file()
    assert load_recipe(tmp_path / "config.yaml") == r
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("*.zip")) == [
        "model_1152_steps.zip", "model_2304_steps.zip"]
    rows = [json.loads(x) for x in (tmp_path / "evaluations.jsonl").read_text().splitlines()]
    assert [x["timesteps"] for x in rows] == [1152, 2304]
    assert rows[0]["baseline"]["final_distance_error"] < rows[0]["eval"]["final_distance_error"]
    assert (tmp_path / "best_model.zip").is_file() and any((tmp_path / "tb").iterdir())
    cfg = r.eval_config()
    policy = load_policy(str(final), cfg)
    ep = run_episode(cfg, policy, seed=0)
    assert np.isfinite(ep.metrics["final_distance_error"])


def test_residual_model_starts_as_the_baseline_in_the_benchmark(tmp_path):
    pytest.importorskip("formation_env.benchmark.episode", reason="needs the benchmark package")
    from baselines import PotentialFieldPolicy
    from formation_env.benchmark.episode import run_episode
    from formation_env.benchmark.policies import load_policy

    r = tiny("ObstacleTracking", residual=True, total_timesteps=1, eval_freq=0, checkpoint_freq=0,
             env_overrides={"substeps": 5, "max_cycles": 40}, eval_overrides={"substeps": 5, "max_cycles": 40})
    env = make_env(r)
    model = make_model(r, env)
    obs = env.reset()
    act, _ = model.predict(obs, deterministic=True)
    assert np.all(act == 0.0)
    from training.train import save_model

    path = save_model(model, tmp_path / "m.zip", r)
    side = json.loads((tmp_path / "m.json").read_text())
    assert side["residual"] is True and side["algorithm"] == "PPO"
    cfg = r.eval_config()
    learned = run_episode(cfg, load_policy(str(path), cfg), seed=5)
    base = run_episode(cfg, PotentialFieldPolicy(cfg), seed=5)
    np.testing.assert_array_equal(learned.trajectory["pose"], base.trajectory["pose"])


def _first_update(seed):
    r = tiny(seed=seed, total_timesteps=128)
    model = make_model(r, make_env(r))
    model.learn(64 * 2 * 6)  # one rollout of n_steps × rows → one update
    return [p.detach().numpy().copy() for p in model.policy.parameters()]


def test_same_seed_gives_the_same_first_update():
    a, b, c = _first_update(3), _first_update(3), _first_update(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_checkpoint_then_resume_continues(tmp_path):
    from stable_baselines3 import PPO

    r = tiny(eval_freq=0)
    train(r, tmp_path / "a", progress_bar=False)
    ckpt = tmp_path / "a" / "checkpoints" / "model_1152_steps.zip"
    assert PPO.load(str(ckpt)).num_timesteps == 1152
    final = train(r.replace(total_timesteps=3456), tmp_path / "b", resume=ckpt, progress_bar=False)
    assert PPO.load(str(final)).num_timesteps == 3456


def test_behaviour_cloning_fits_the_baseline():
    r = tiny(bc_steps=20)
    x, y = collect_baseline(r, 20, seed=1)
    assert x.shape[0] == y.shape[0] == 20 * 2 * 6 and y.shape[1] == 2
    model = make_model(r, make_env(r))
    losses = behaviour_clone(model, x, y, epochs=15, lr=3e-3, batch_size=64, seed=0)
    assert losses[-1] < 0.5 * losses[0]


def test_sac_end_to_end_with_bc_warm_start(tmp_path):
    r = tiny(algo="sac", bc_steps=10, bc_epochs=2, eval_freq=0, checkpoint_freq=0, total_timesteps=600,
             algo_kwargs={"learning_starts": 120, "batch_size": 64, "buffer_size": 5000})
    final = train(r, tmp_path, progress_bar=False)
    assert final.is_file() and json.loads((tmp_path / "bc.json").read_text())["rows"] == 120


def test_cli_runs_a_recipe(tmp_path):
    import yaml

    from training.cli import main

    p = tmp_path / "r.yaml"
    d = tiny(eval_freq=0, checkpoint_freq=0).to_dict()
    p.write_text(yaml.safe_dump(d))
    assert main([str(p), "--out", str(tmp_path / "run"), "--no-progress", "--set", "seed=2"]) == 0
    assert load_recipe(tmp_path / "run" / "config.yaml").seed == 2


@pytest.mark.slow
def test_real_training_run_reaches_the_target(tmp_path):
    """The 30-minute recipe (run with ``pytest -m slow``; see the README for the measured result)."""
    r = load_recipe(CONFIGS[[c.stem for c in CONFIGS].index("ppo_oriented_aggregation")])
    train(r, tmp_path, progress_bar=False)
    rows = [json.loads(x) for x in (tmp_path / "evaluations.jsonl").read_text().splitlines()]
    assert min(x["eval"]["final_distance_error"] for x in rows) < 0.2
