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


def test_new_recipe_options_are_validated():
    with pytest.raises(ValueError, match="residual_scale only applies"):
        Recipe(variant="Tracking", residual_scale=0.5)
    with pytest.raises(ValueError, match="residual_scale must be > 0"):
        Recipe(variant="Tracking", residual=True, residual_scale=0.0)
    with pytest.raises(ValueError, match="effort_cost"):
        Recipe(variant="Tracking", effort_cost=-1.0)
    with pytest.raises(ValueError, match="best_constraints key"):
        Recipe(variant="Tracking", best_constraints={"speed": 1.0})
    with pytest.raises(ValueError, match="ratio > 0"):
        Recipe(variant="Tracking", best_constraints={"final_distance_error": 0})


def _plain_and_shaped(variant: str, n_envs: int, seed: int, **shaping):
    """The same residual training env twice, reset: as it is and through ``ResidualShaping(**shaping)``."""
    from baselines import PotentialFieldPolicy
    from formation_env.vector import FormationVecEnv
    from training.shaping import ResidualShaping

    kw = {"base_policy": PotentialFieldPolicy, "substeps": 5, "max_cycles": 40}
    plain = FormationVecEnv(variant, n_envs, seed=seed, **kw)
    shaped = ResidualShaping(FormationVecEnv(variant, n_envs, seed=seed, **kw), **shaping)
    plain.reset(), shaped.reset()
    return plain, shaped


def _step_both(plain, shaped, plain_action, shaped_action):
    """One step of each; their rewards."""
    plain.step_async(plain_action)
    r_plain = plain.step_wait()[1]
    shaped.step_async(shaped_action)
    return r_plain, shaped.step_wait()[1]


def test_residual_scale_and_effort_cost_shape_the_training_env():
    plain, shaped = _plain_and_shaped("ObstacleTracking", 2, 3, residual_scale=0.25, effort_cost=0.5)
    a = np.random.default_rng(0).uniform(-1, 1, (12, 2)).astype(np.float32)
    for _ in range(3):
        r_plain, r_shaped = _step_both(plain, shaped, 0.25 * a, a)
        # the same world: scaled action, reward lowered by exactly 0.5 * (v² + ω²) * 0.05 s per robot
        np.testing.assert_array_equal(plain.world.pose, shaped.venv.world.pose)
        cmd = plain.world.command.reshape(-1, 2)
        expected = r_plain - 0.5 * (cmd ** 2).sum(-1) * 0.05
        np.testing.assert_allclose(r_shaped, expected, rtol=1e-5, atol=1e-6)
        assert np.all(r_shaped < r_plain)


def test_residual_cost_charges_the_learned_action_before_its_scale():
    plain, shaped = _plain_and_shaped("Tracking", 1, 4, residual_scale=0.5, residual_cost=0.3)
    a = np.random.default_rng(2).uniform(-1.5, 1.5, (6, 2)).astype(np.float32)
    for _ in range(3):
        r_plain, r_shaped = _step_both(plain, shaped, 0.5 * np.clip(a, -1, 1), a)
        np.testing.assert_array_equal(plain.world.pose, shaped.venv.world.pose)
        cost = 0.3 * (np.clip(a.astype(np.float64), -1, 1) ** 2).sum(-1)
        np.testing.assert_allclose(r_shaped, r_plain - cost, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="residual_cost only applies to residual"):
        Recipe(variant="Tracking", residual_cost=0.1)
    with pytest.raises(ValueError, match="residual_cost must be a finite number >= 0"):
        Recipe(variant="Tracking", residual=True, residual_cost=-1.0)
    assert Recipe(variant="Tracking", residual=True, residual_cost=0.2).residual_cost == 0.2


def test_exit_penalty_charges_every_robot_of_a_world_that_leaves_the_arena():
    from formation_env.vector import FormationVecEnv
    from training.shaping import ResidualShaping

    kw = {"substeps": 5, "max_cycles": 400, "arena_half_size": 6.0}
    plain = FormationVecEnv("Tracking", 2, seed=1, **kw)
    shaped = ResidualShaping(FormationVecEnv("Tracking", 2, seed=1, **kw), exit_penalty=100.0)
    plain.reset(), shaped.reset()
    full = np.tile(np.float32([1.0, 0.0]), (12, 1))  # everyone straight ahead at full speed
    for _ in range(400):
        plain.step_async(full)
        _, r_plain, d_plain, infos = plain.step_wait()
        shaped.step_async(full)
        _, r_shaped, d_shaped, _ = shaped.step_wait()
        np.testing.assert_array_equal(d_plain, d_shaped)
        if d_plain.any():
            break
        np.testing.assert_array_equal(r_shaped, r_plain)  # no exit: the rewards untouched
    assert d_plain.any(), "no world left the 6 m arena in 400 decisions"
    left = np.array([bool(i.get("episode_metrics", {}).get("left_arena")) for i in infos])
    assert left.any() and np.array_equal(left, d_plain)  # the episodes ended by leaving
    np.testing.assert_allclose(r_shaped, r_plain - 100.0 * left, rtol=1e-6)
    # a time limit is no exit: a world whose episode is truncated is not charged
    short = {"substeps": 5, "max_cycles": 3}
    plain = FormationVecEnv("Tracking", 1, seed=2, **short)
    shaped = ResidualShaping(FormationVecEnv("Tracking", 1, seed=2, **short), exit_penalty=100.0)
    plain.reset(), shaped.reset()
    zero = np.zeros((6, 2), np.float32)
    for _ in range(3):
        r_plain, r_shaped = _step_both(plain, shaped, zero, zero)
        np.testing.assert_array_equal(r_shaped, r_plain)
    with pytest.raises(ValueError, match="exit_penalty must be a finite number >= 0"):
        Recipe(variant="Tracking", exit_penalty=-1.0)
    with pytest.raises(ValueError, match="exit_penalty must be a finite number >= 0"):
        ResidualShaping(FormationVecEnv("Tracking", 1, seed=2, **short), exit_penalty=float("nan"))


def test_team_reward_mixes_each_robot_with_its_worlds_mean():
    plain, shaped = _plain_and_shaped("Tracking", 3, 5, team_reward=0.25)
    a = np.random.default_rng(1).uniform(-1, 1, (18, 2)).astype(np.float32)
    for _ in range(3):
        r_plain, r_shaped = _step_both(plain, shaped, a, a)
        own = r_plain.reshape(3, 6).astype(np.float64)
        assert np.ptp(own, axis=1).min() > 0  # the robots' own rewards differ (the leader's tracking)
        want = 0.75 * own + 0.25 * own.mean(axis=1, keepdims=True)  # per world, not across worlds
        np.testing.assert_allclose(r_shaped.reshape(3, 6), want, rtol=1e-6)
        np.testing.assert_allclose(r_shaped.reshape(3, 6).sum(1), own.sum(1), rtol=1e-5)  # the team's total kept
    plain, full = _plain_and_shaped("Tracking", 2, 5, team_reward=1.0)
    r_plain, r_full = _step_both(plain, full, a[:12], a[:12])
    np.testing.assert_allclose(r_full.reshape(2, 6), np.repeat(r_plain.reshape(2, 6).mean(1, keepdims=True), 6, 1),
                               rtol=1e-6)
    assert Recipe(variant="Tracking", team_reward=0.5).to_dict()["team_reward"] == 0.5
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match=r"team_reward must be a finite number in \[0, 1\]"):
            Recipe(variant="Tracking", team_reward=bad)
    with pytest.raises(ValueError, match=r"team_reward must be a share in \[0, 1\]"):
        _plain_and_shaped("Tracking", 1, 5, team_reward=2.0)


def test_effort_cost_pair_weighs_v_and_omega_separately():
    plain, shaped = _plain_and_shaped("ObstacleTracking", 1, 4, effort_cost=[0.0, 0.2])
    zero = np.zeros((6, 2), np.float32)
    for _ in range(3):
        r_plain, r_shaped = _step_both(plain, shaped, zero, zero)
        w = plain.world.command.reshape(-1, 2)[:, 1]
        np.testing.assert_allclose(r_shaped, r_plain - 0.2 * w ** 2 * 0.05, rtol=1e-5, atol=1e-6)
    r = Recipe(variant="Tracking", effort_cost=[0.0, 0.01])
    assert r.effort_cost == (0.0, 0.01) and r.to_dict()["effort_cost"] == [0.0, 0.01]
    with pytest.raises(ValueError, match="pair"):
        Recipe(variant="Tracking", effort_cost=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="effort_cost"):
        Recipe(variant="Tracking", effort_cost=[0.1, -1])


def test_command_change_cost_charges_the_change_of_the_applied_command():
    plain, shaped = _plain_and_shaped("ObstacleTracking", 2, 4, command_change_cost=[0.1, 0.3])
    rng = np.random.default_rng(1)
    before = np.zeros((12, 2))  # a reset leaves the robots at rest
    np.testing.assert_array_equal(shaped.venv.world.command.reshape(-1, 2), before)
    for _ in range(4):
        a = rng.uniform(-1, 1, (12, 2)).astype(np.float32)
        r_plain, r_shaped = _step_both(plain, shaped, a, a)
        cmd = plain.world.command.reshape(-1, 2)
        expected = r_plain - ((cmd - before) ** 2 @ [0.1, 0.3]) * 0.05
        np.testing.assert_allclose(r_shaped, expected, rtol=1e-5, atol=1e-6)
        before = cmd.copy()
    r = Recipe(variant="Tracking", command_change_cost=[0.0, 0.5])
    assert r.command_change_cost == (0.0, 0.5) and r.to_dict()["command_change_cost"] == [0.0, 0.5]
    with pytest.raises(ValueError, match="command_change_cost"):
        Recipe(variant="Tracking", command_change_cost=-0.1)
    with pytest.raises(ValueError, match="command_change_cost must be a finite number"):
        _plain_and_shaped("Tracking", 1, 5, command_change_cost=[1.0, float("nan")])


def test_residual_scale_reaches_the_sidecar_and_the_benchmark(tmp_path):
    pytest.importorskip("formation_env.benchmark.episode", reason="needs the benchmark package")
    import torch

    from formation_env.benchmark.episode import run_episode
    from formation_env.benchmark.policies import load_policy
    from training.evaluate import model_policy
    from training.train import save_model

    r = tiny("ObstacleTracking", residual=True, residual_scale=0.3, total_timesteps=1, eval_freq=0,
             checkpoint_freq=0, env_overrides={"substeps": 5, "max_cycles": 30},
             eval_overrides={"substeps": 5, "max_cycles": 30})
    model = make_model(r, make_env(r))
    with torch.no_grad():
        model.policy.action_net.bias.fill_(1.0)  # learned action saturates at +1
    path = save_model(model, tmp_path / "m.zip", r)
    assert json.loads((tmp_path / "m.json").read_text())["residual_scale"] == 0.3
    cfg = r.eval_config()
    a = run_episode(cfg, load_policy(str(path), cfg), seed=2)
    b = run_episode(cfg, model_policy(model, cfg, True, 0.3), seed=2)
    c = run_episode(cfg, model_policy(model, cfg, True, 1.0), seed=2)
    np.testing.assert_array_equal(a.trajectory["pose"], b.trajectory["pose"])
    assert not np.array_equal(a.trajectory["pose"], c.trajectory["pose"])


def test_evaluate_start_skips_the_first_split_episodes():
    from baselines import PotentialFieldPolicy
    from formation_env import make_config
    from training.evaluate import evaluate

    cfg = make_config("Tracking", substeps=10, max_cycles=15)
    pol = PotentialFieldPolicy(cfg)
    both = [evaluate(pol, cfg, 1, start=k)["final_distance_error"] for k in (0, 1)]
    assert evaluate(pol, cfg, 2)["final_distance_error"] == pytest.approx(np.mean(both))
    with pytest.raises(ValueError, match="start"):
        evaluate(pol, cfg, 1, start=-1)


def test_best_model_respects_the_constraints():
    from training.callbacks import admissible

    base = {"final_distance_error": 0.02, "control_effort": 4000.0}
    assert admissible({"final_distance_error": 0.02, "control_effort": 1.0}, base, {"final_distance_error": 1.0})
    assert not admissible({"final_distance_error": 0.021}, base, {"final_distance_error": 1.0})
    assert admissible({"final_distance_error": 0.021}, base, {"final_distance_error": 1.1})
    assert not admissible({"final_distance_error": float("nan")}, base, {"final_distance_error": 1.0})
    assert admissible({}, base, {})
    # success is a floor: at least ratio x the baseline's
    assert admissible({"success": 0.8}, {"success": 0.8}, {"success": 1.0})
    assert not admissible({"success": 0.7}, {"success": 0.8}, {"success": 1.0})
    assert admissible({"success": 0.7}, {"success": 0.8}, {"success": 0.85})
    assert not admissible({"success": float("nan")}, {"success": 0.8}, {"success": 1.0})


def test_compare_prints_learned_against_baseline(tmp_path):
    from training.evaluate import compare

    r = tiny("ObstacleTracking", residual=True, residual_scale=0.5, eval_freq=0, checkpoint_freq=0,
             total_timesteps=1, env_overrides={"substeps": 5, "max_cycles": 20},
             eval_overrides={"substeps": 5, "max_cycles": 20})
    final = train(r, tmp_path, progress_bar=False)
    table = compare([str(final)], 1).splitlines()
    assert table[2].startswith("| policy | final_distance_error")
    assert table[4].startswith("| baseline |") and table[5].startswith("| final_model |")
    later = compare([str(final)], 1, start=3).splitlines()
    assert "episodes 3-3" in later[0] and later[4] != table[4]  # another episode, other numbers


def test_set_parses_exponent_numbers_without_a_dot():
    from training.recipe import parse_override

    assert parse_override("learning_rate=3e-4") == ("learning_rate", 3e-4)
    assert parse_override("variant=Tracking") == ("variant", "Tracking")
    assert parse_override("best_constraints={final_distance_error: 1.0}")[1] == {"final_distance_error": 1.0}


@pytest.mark.parametrize("extra", [{}, {"observe_velocities": True}, {"observe_nearby": 2, "observe_velocities": True}],
                         ids=["positions", "velocities", "nearby"])
def test_extractor_model_trains_saves_and_loads_safely_for_any_n(tmp_path, extra):
    """A ``formation`` extractor model: the safe load acts exactly like the model, and at another N
    (with the ``velocities`` field, the per-robot network reads them too)."""
    import torch

    from formation_env import make_config
    from formation_env.benchmark.policies import load_policy
    from formation_env.core import FormationWorld
    from training.train import save_model

    r = tiny("ObstacleTracking", extractor="formation", extractor_hidden=8, total_timesteps=1, eval_freq=0,
             checkpoint_freq=0, env_overrides={"max_cycles": 20, **extra},
             eval_overrides={"max_cycles": 20, **extra})
    model = make_model(r, make_env(r))
    assert model.policy.features_extractor.phi[0].in_features == (9 if extra else 6)
    if "observe_nearby" in extra:
        assert model.policy.features_extractor.chi[0].in_features == 7
    with torch.no_grad():
        for p in model.policy.parameters():
            p.add_(0.1 * torch.randn_like(p))
    path = save_model(model, tmp_path / "m.zip", r)
    side = json.loads((tmp_path / "m.json").read_text())
    assert side["policy_kwargs"]["features_extractor_class"] == "formation"
    cfg = r.eval_config()
    world = FormationWorld(cfg, 2, seed=1)
    world.reset()
    obs = world.observe()
    want, _ = model.predict(obs.reshape(-1, obs.shape[-1]), deterministic=True)
    got = load_policy(str(path), cfg).act_batch(obs)
    np.testing.assert_array_equal(got.reshape(want.shape), want)
    big = make_config("Swarm", max_cycles=5, **extra)  # N = 24: the same weights act
    w24 = FormationWorld(big, 1, seed=0)
    w24.reset()
    act = load_policy(str(path), big).act_batch(w24.observe())
    assert act.shape == (1, 24, 2) and np.all(np.isfinite(act))
    with pytest.raises(ValueError, match="extractor must be null or one of"):
        tiny("Tracking", extractor="gnn")


SWARM = {"shape_term": "displacement", "speed_mode": "local"}


def swarm_recipe(**kw) -> Recipe:
    """LargeSwarm's scene at N = 12, residual over swarm_policy's options (short episodes)."""
    small = {"n_agents": 12, "substeps": 5, "max_cycles": 12}
    return tiny("LargeSwarm", residual=True, baseline=SWARM, env_overrides=small, eval_overrides=small, **kw)


def test_recipe_baseline_is_the_base_in_training_evaluation_and_the_sidecar(tmp_path):
    """The recipe's ``baseline`` kwargs: the VecEnv's base, model_policy's, the sidecar's, the benchmark's."""
    from baselines import PotentialFieldPolicy
    from baselines.potential_field import swarm_policy
    from formation_env.benchmark.policies import load_policy
    from formation_env.core import FormationWorld
    from training.evaluate import model_policy
    from training.train import save_model

    r = swarm_recipe(total_timesteps=1, eval_freq=0, checkpoint_freq=0)
    cfg = r.train_config()
    assert cfg.n_agents == 12 and load_recipe(_saved(r, tmp_path)).baseline == SWARM
    env = make_env(r)
    model = make_model(r, env)  # residual: the learned action starts at 0
    # Training: with a zero learned action the VecEnv applies swarm_policy's action.
    venv = env.unwrapped
    venv.reset()
    world = venv.world
    pose0, obs0 = world.pose.copy(), world.observe()
    want = swarm_policy(cfg).act_batch(obs0)
    venv.step(np.zeros((venv.num_envs, 2), np.float32))
    ref = FormationWorld(cfg, r.n_envs, seed=0)
    ref.reset()
    ref.set_state(pose=pose0)
    ref.step(want)
    np.testing.assert_array_equal(world.pose, ref.pose)
    # Evaluation and the benchmark's loader rebuild the same base from the sidecar.
    path = save_model(model, tmp_path / "m.zip", r)
    assert json.loads((tmp_path / "m.json").read_text())["baseline"] == SWARM
    for pol in (load_policy(str(path), cfg), model_policy(model, cfg, True, r.residual_scale, r.baseline)):
        pol.reset()
        np.testing.assert_array_equal(pol.act_batch(obs0), want)
    paper = PotentialFieldPolicy(cfg).act_batch(obs0)
    assert not np.array_equal(paper, want)  # the kwargs matter: the paper's base acts otherwise


def _saved(recipe, tmp_path):
    from training.recipe import save_recipe

    save_recipe(recipe, tmp_path / "config.yaml")
    return tmp_path / "config.yaml"


def test_the_evaluation_baseline_is_the_recipe_baseline(tmp_path):
    from training.evaluate import baseline_scores

    r = swarm_recipe(total_timesteps=768, eval_freq=768, checkpoint_freq=0,
                     algo_kwargs={"n_steps": 48, "batch_size": 384, "n_epochs": 1})
    train(r, tmp_path, progress_bar=False)
    row = json.loads((tmp_path / "evaluations.jsonl").read_text().splitlines()[0])
    cfg = r.eval_config()

    def finite(d):  # NaN (no orientation target here) never equals itself
        return {k: v for k, v in d.items() if not np.isnan(v)}

    assert finite(row["baseline"]) == finite(baseline_scores(cfg, 1, 0, SWARM))
    assert finite(row["baseline"]) != finite(baseline_scores(cfg, 1))


@pytest.mark.parametrize(("baseline", "match"), [
    ({"shape_term": "displacment"}, r"recipe baseline .*shape_term must be"),
    ({"k_dleta": 1.0}, r"recipe baseline .*Unknown gain"),
    ({"v_max": -1.0}, r"recipe baseline .*v_max must be"),
    ([1, 2], "recipe baseline must be a mapping"),
])
def test_bad_baseline_kwargs_fail_when_the_recipe_is_made(baseline, match):
    with pytest.raises(ValueError, match=match) as err:
        Recipe(variant="LargeSwarm", residual=True, baseline=baseline, env_overrides={"n_agents": 12})
    assert "\n" not in str(err.value)


def test_a_recipe_trains_through_the_safety_filter_and_its_model_acts_through_it(tmp_path):
    from baselines import SafetyFilter
    from formation_env.benchmark.policies import load_policy

    r = tiny("Tracking", safety={"gamma": 4.0})
    assert r.safety == {"gamma": 4.0, "margin": 0.05, "lookahead": 0.1, "activation": 0.6, "slide": 1.0}
    env = make_env(r)
    assert isinstance(env.unwrapped.core.action_filter, SafetyFilter)  # every applied action filtered
    env.close()
    final = train(r, tmp_path, progress_bar=False)
    side = json.loads(final.with_suffix(".json").read_text())
    assert side["safety"]["gamma"] == 4.0
    policy = load_policy(str(final), r.eval_config())
    assert isinstance(policy, SafetyFilter) and policy.params.gamma == 4.0
    with pytest.raises(ValueError, match="unknown parameter"):
        tiny("Tracking", safety={"gama": 4.0})
    with pytest.raises(ValueError, match="CBF margin must be"):
        tiny("Tracking", safety={"margin": -1.0})


def test_a_recipe_trains_through_the_smoothing_and_its_model_acts_through_it(tmp_path):
    from baselines import CommandSmoothing, SafetyFilter
    from formation_env.benchmark.policies import load_policy
    from training.recipe import FilterChain

    r = tiny("Tracking", smoothing=0.6)
    env = make_env(r)
    core = env.unwrapped.core
    assert isinstance(core.action_filter, CommandSmoothing)
    # every applied command: 0.6 x the one before (normalised) + 0.4 x the action
    limits = np.array([core.config.v_limit, core.config.omega_limit])
    env.reset()
    rng = np.random.default_rng(3)
    before = core.world.command.copy()
    for _ in range(3):
        a = rng.uniform(-1, 1, (env.num_envs, 2)).astype(np.float32)
        env.step(a)
        expected = (0.6 * np.clip(before / limits, -1, 1) + 0.4 * a.reshape(before.shape)) * limits
        np.testing.assert_allclose(core.world.command, expected, rtol=1e-5, atol=1e-5)
        before = core.world.command.copy()
    env.close()
    both = tiny("Tracking", smoothing=0.6, safety={})
    chain = both.action_filter(both.train_config())
    assert isinstance(chain, FilterChain) and [type(f) for f in chain.filters] == [CommandSmoothing, SafetyFilter]
    final = train(r, tmp_path, progress_bar=False)
    assert json.loads(final.with_suffix(".json").read_text())["smoothing"] == 0.6
    policy = load_policy(str(final), r.eval_config())
    assert isinstance(policy, CommandSmoothing) and policy.alpha == 0.6
    with pytest.raises(ValueError, match=r"recipe smoothing must be a finite number in \[0, 1\)"):
        tiny("Tracking", smoothing=1.0)
    with pytest.raises(ValueError, match=r"smoothing alpha must be a number in \[0, 1\)"):
        CommandSmoothing(policy.policy, r.eval_config(), alpha=-0.1)
    side = json.loads(final.with_suffix(".json").read_text())
    final.with_suffix(".json").write_text(json.dumps({**side, "smoothing": 2}))
    with pytest.raises(ValueError, match=r"smoothing must be a number in \[0, 1\)"):
        load_policy(str(final), r.eval_config())


def test_init_from_starts_a_run_from_a_saved_models_weights(tmp_path):
    import torch

    base = tiny("Tracking", residual=True, residual_scale=0.5)
    final = train(base, tmp_path / "a", progress_bar=False)
    saved = torch.load(__import__("io").BytesIO(__import__("zipfile").ZipFile(final).read("policy.pth")),
                       weights_only=True)
    fine = tiny("ObstacleTracking", residual=True, residual_scale=0.5, init_from=str(final))
    model = make_model(fine, make_env(fine))
    got = model.policy.state_dict()
    assert set(got) == set(saved) and all(torch.equal(got[k], saved[k]) for k in saved)
    fresh = make_model(tiny("ObstacleTracking", residual=True), make_env(fine)).policy.state_dict()
    assert not torch.equal(fresh["action_net.weight"], saved["action_net.weight"])  # not the zero start
    with pytest.raises(ValueError, match="its network differs from the recipe's"):
        other = tiny("ObstacleTracking", residual=True, net_arch=(8,), init_from=str(final))
        make_model(other, make_env(other))
    with pytest.raises(ValueError, match="no such model file"):
        missing = tiny("Tracking", init_from=str(tmp_path / "nope.zip"))
        make_model(missing, make_env(missing))
    with pytest.raises(ValueError, match="init_from needs bc_steps: 0"):
        tiny("Tracking", init_from=str(final), bc_steps=10)
    # {seed}: each seed from its own model (here seed 3 from a copy named for seed 3; seed 4 has none)
    (tmp_path / "seed3.zip").write_bytes(final.read_bytes())
    per_seed = tiny("ObstacleTracking", residual=True, residual_scale=0.5, init_from=str(tmp_path / "seed{seed}.zip"))
    got = make_model(per_seed.replace(seed=3), make_env(per_seed)).policy.state_dict()
    assert all(torch.equal(got[k], saved[k]) for k in saved)
    with pytest.raises(ValueError, match="seed4.zip.*no such model file"):
        make_model(per_seed.replace(seed=4), make_env(per_seed))


def test_near_starts_curriculum_starts_in_the_formation_then_as_the_variant(tmp_path):
    from formation_env.core import metrics
    from training.callbacks import NearStartsOff

    with pytest.raises(ValueError, match="exactly the keys"):
        tiny(near_starts={"noise": 0.1, "share": 0.5})
    with pytest.raises(ValueError, match="until must be a fraction"):
        tiny(near_starts={"noise": 0.1, "share": 0.5, "until": 2.0})
    with pytest.raises(ValueError, match="noise must be >= 0"):
        tiny(near_starts={"noise": -1, "share": 0.5, "until": 0.5})
    r = tiny(near_starts={"noise": 0.0, "share": 1.0, "until": 0.5}, eval_freq=0, checkpoint_freq=0)
    env = make_env(r)
    model = make_model(r, env)
    env.set_attr("near_starts", (0.0, 1.0))
    env.reset()
    world = env.unwrapped.world
    cfg = r.train_config()
    assert (metrics.distance_error(world.pose[..., :2], cfg.formation.distances) < 1e-9).all()
    off = NearStartsOff(0.5 * r.total_timesteps)
    model.learn(r.total_timesteps, callback=off)
    assert env.get_attr("near_starts")[0] is None  # past until: the variant's starts
    final = train(r, tmp_path / "run", progress_bar=False)  # train() wires both ends
    assert final.exists() and load_recipe(tmp_path / "run" / "config.yaml").near_starts == r.near_starts
