"""The centralised critic: state rows, an actor blind to the state, a critic that sees it, export."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402

from formation_env.benchmark.policies import load_sb3_policy  # noqa: E402
from formation_env.vector import FormationVecEnv  # noqa: E402
from training import mappo  # noqa: E402
from training.recipe import Recipe  # noqa: E402

VARIANT = "OrientedAggregation"
OVERRIDES = {"substeps": 10, "max_cycles": 12}


def _recipe(**kw) -> Recipe:
    base = dict(variant=VARIANT, n_envs=2, env_overrides=OVERRIDES, total_timesteps=400,
                algo_kwargs={"n_steps": 16, "batch_size": 64, "n_epochs": 2}, eval_freq=0,
                checkpoint_freq=0, net_arch=[32, 32])
    base.update(kw)
    return Recipe(**base)


@pytest.fixture(scope="module")
def trained():
    """A model after a few hundred env-steps of PPO (rows: 2 worlds x N robots)."""
    torch.set_num_threads(1)
    recipe = _recipe()
    env = mappo.make_env(recipe)
    model = mappo.make_model(recipe, env)
    model.learn(recipe.total_timesteps)
    return recipe, env, model


def test_rows_hold_observation_state_and_index():
    native = FormationVecEnv(VARIANT, 3, seed=4, **OVERRIDES)
    env = mappo.CentralStateVecEnv(native)
    N, D, S = native.config.n_agents, native.observation_space.shape[0], mappo.state_dim(native.config.n_agents)
    assert (env.obs_dim, env.state_dim, env.n_agents) == (D, S, N)
    assert env.observation_space.shape == (D + S + N,)
    obs = env.reset()
    for _ in range(3):
        obs, _, _, _ = env.step(np.full((env.num_envs, 2), 0.3, np.float32))
    assert obs.shape == (3 * N, D + S + N) and obs.dtype == np.float32
    state = native.world.global_state()
    assert state.shape == (3, S)
    for r in range(3 * N):
        b, i = divmod(r, N)
        np.testing.assert_array_equal(obs[r, D:D + S], state[b])
        np.testing.assert_array_equal(obs[r, D + S:], np.eye(N)[i])
    # The first D dims are the native env's rows, unchanged.
    twin = FormationVecEnv(VARIANT, 3, seed=4, **OVERRIDES)
    twin.reset()
    for _ in range(3):
        plain, _, _, _ = twin.step(np.full((twin.num_envs, 2), 0.3, np.float32))
    np.testing.assert_array_equal(obs[:, :D], plain)


def test_terminal_observation_carries_the_final_state():
    native = FormationVecEnv(VARIANT, 2, seed=1, **OVERRIDES)
    env = mappo.CentralStateVecEnv(native)
    D, S, N = env.obs_dim, env.state_dim, env.n_agents
    env.reset()
    dt = native.config.decision_dt
    for _ in range(OVERRIDES["max_cycles"]):
        obs, _, dones, infos = env.step(np.zeros((env.num_envs, 2), np.float32))
    assert dones.all()
    assert "reset" not in vars(native.world)  # the interception is gone after the call
    for r, info in enumerate(infos):
        term = info["terminal_observation"]
        assert term.shape == (D + S + N,)
        assert info["TimeLimit.truncated"] is True
        # time is the state's last entry: the end of the episode, the new row starts at 0
        assert math.isclose(float(term[D + S - 1]), OVERRIDES["max_cycles"] * dt, rel_tol=1e-5)
        assert obs[r, D + S - 1] == 0.0
        np.testing.assert_array_equal(term[D + S:], np.eye(N)[r % N])
        assert not np.array_equal(term[D:D + S], obs[r, D:D + S])


def test_actor_ignores_the_state_and_the_critic_reads_it(trained):
    _, env, model = trained
    obs = env.reset()
    D = env.obs_dim
    rng = np.random.default_rng(0)
    perturbed = obs.copy()
    perturbed[:, D:] += rng.normal(0.0, 3.0, perturbed[:, D:].shape).astype(np.float32)
    a, _ = model.predict(obs, deterministic=True)
    b, _ = model.predict(perturbed, deterministic=True)
    np.testing.assert_array_equal(a, b)
    pol = model.policy
    with torch.no_grad():
        d0 = pol.get_distribution(torch.as_tensor(obs)).distribution
        d1 = pol.get_distribution(torch.as_tensor(perturbed)).distribution
        torch.testing.assert_close(d0.mean, d1.mean, rtol=0, atol=0)
        v0 = pol.predict_values(torch.as_tensor(obs))
        v1 = pol.predict_values(torch.as_tensor(perturbed))
        # the one-hot alone changes the value too: same observation, another robot index
        swapped = obs.copy()
        swapped[:, -env.n_agents:] = np.roll(swapped[:, -env.n_agents:], 1, axis=1)
        v2 = pol.predict_values(torch.as_tensor(swapped))
    assert torch.all(torch.isfinite(v0)) and torch.all(torch.isfinite(v1))
    assert not torch.allclose(v0, v1)
    assert not torch.allclose(v0, v2)


def test_ppo_trains_with_finite_losses(trained):
    recipe, _, model = trained
    assert model.num_timesteps >= recipe.total_timesteps
    logged = model.logger.name_to_value
    for key in ("train/loss", "train/value_loss", "train/policy_gradient_loss", "train/entropy_loss"):
        assert math.isfinite(float(logged[key])), key
    assert all(torch.isfinite(p).all() for p in model.policy.parameters())


def test_plain_observations_act_like_the_training_actor(trained):
    _, env, model = trained
    obs = env.reset()
    D = env.obs_dim
    a_full, _ = model.predict(obs, deterministic=True)
    a_plain, _ = model.predict(obs[:, :D], deterministic=True)
    np.testing.assert_array_equal(a_full, a_plain)
    a_one, _ = model.predict(obs[0, :D], deterministic=True)  # a single row (one matmul of 1 row)
    np.testing.assert_array_equal(a_one, model.predict(obs[0], deterministic=True)[0])
    assert a_one.shape == (2,)
    with pytest.raises(ValueError, match="rows of"):
        model.predict(obs[:, : D - 1], deterministic=True)


def test_saved_actor_loads_in_the_benchmark_bit_identically(trained, tmp_path):
    recipe, env, model = trained
    config = recipe.train_config()
    path = mappo.save_actor(model, tmp_path / "final_actor.zip", config, recipe)
    assert path.is_file() and path.with_suffix(".json").is_file()
    plain = PPO.load(str(path), device="cpu")
    assert plain.observation_space.shape == (env.obs_dim,)
    policy = load_sb3_policy(str(path), config)
    obs = env.reset()
    for _ in range(4):
        obs, _, _, _ = env.step(model.predict(obs, deterministic=True)[0])
    B, N, D = env.n_worlds, env.n_agents, env.obs_dim
    want, _ = model.predict(obs, deterministic=True)
    got = policy.act_batch(obs[:, :D].reshape(B, N, D))
    np.testing.assert_array_equal(got.reshape(B * N, 2), np.clip(want, -1, 1))
    np.testing.assert_array_equal(plain.predict(obs[:, :D], deterministic=True)[0], want)


def test_checkpoint_round_trip(trained, tmp_path):
    _, env, model = trained
    model.save(tmp_path / "ckpt.zip")
    again = PPO.load(tmp_path / "ckpt.zip", env=env, device="cpu")
    assert isinstance(again.policy, mappo.CentralCriticPolicy)
    assert again.policy.actor_dim == env.obs_dim
    obs = env.reset()
    np.testing.assert_array_equal(again.predict(obs, deterministic=True)[0],
                                  model.predict(obs, deterministic=True)[0])


def test_residual_model_starts_at_the_baseline(tmp_path):
    recipe = _recipe(variant="Tracking", residual=True, residual_scale=0.5,
                     env_overrides={"substeps": 5, "max_cycles": 10})
    env = mappo.make_env(recipe)
    model = mappo.make_model(recipe, env)
    obs = env.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], 0.0)
    path = mappo.save_actor(model, tmp_path / "res.zip", recipe.train_config(), recipe)
    side = load_sb3_policy(str(path), recipe.train_config())
    assert type(side).__name__ == "ResidualPolicy" and side.scale == 0.5


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="algo: ppo"):
        mappo.make_model(_recipe(algo="sac", algo_kwargs={}), None)
    with pytest.raises(ValueError, match="bc_steps"):
        mappo.make_model(_recipe(bc_steps=10), None)
    env = mappo.make_env(_recipe())
    with pytest.raises(ValueError, match="actor_dim"):
        PPO(mappo.CentralCriticPolicy, env, policy_kwargs={"actor_dim": env.observation_space.shape[0]},
            device="cpu")
    with pytest.raises(ValueError, match="FormationVecEnv"):
        from stable_baselines3.common.env_util import make_vec_env

        mappo.CentralStateVecEnv(make_vec_env("Pendulum-v1", 1))
    plain = PPO("MlpPolicy", FormationVecEnv(VARIANT, 1, **OVERRIDES), device="cpu", n_steps=8,
                batch_size=8)
    with pytest.raises(ValueError, match="CentralCriticPolicy"):
        mappo.export_actor(plain, _recipe().train_config())


def test_a_run_writes_the_actor_the_benchmark_loads(tmp_path):
    recipe = _recipe(total_timesteps=200, eval_freq=100, eval_episodes=1, checkpoint_freq=100,
                     eval_overrides=OVERRIDES)
    from training.train import train

    final = train(recipe.replace(critic="central"), tmp_path, progress_bar=False)
    assert final == tmp_path / "final_model.zip"
    for name in ("config.yaml", "versions.json", "final_mappo.zip", "final_model.json",
                 "best_model.zip", "best_model.json", "evaluations.jsonl", "final_vecnormalize.json"):
        assert (tmp_path / name).is_file(), name
    assert list((tmp_path / "checkpoints").glob("model_*_steps.zip"))
    assert json.loads((tmp_path / "best_model.json").read_text())["training"]["timesteps"] >= 100
    config = recipe.eval_config()
    for name in ("final_model.zip", "best_model.zip"):
        policy = load_sb3_policy(str(tmp_path / name), config)
        obs = np.zeros((1, config.n_agents, policy.model.observation_space.shape[0]), np.float32)
        assert np.all(np.isfinite(policy.act_batch(obs)))
    full = PPO.load(tmp_path / "final_mappo.zip", device="cpu")
    plain = PPO.load(tmp_path / "final_model.zip", device="cpu")
    obs = np.random.default_rng(3).normal(size=(5, plain.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_array_equal(full.predict(obs, deterministic=True)[0],
                                  plain.predict(obs, deterministic=True)[0])


def test_critic_central_recipe_trains_through_formation_train_and_resumes(tmp_path):
    from training.cli import main as train_cli
    from training.recipe import save_recipe
    from training.train import train

    recipe = _recipe(total_timesteps=200, eval_freq=0, checkpoint_freq=100).replace(critic="central")
    path = tmp_path / "central.yaml"
    save_recipe(recipe, path)
    assert train_cli([str(path), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    run = tmp_path / "run"
    assert (run / "final_mappo.zip").is_file()
    side = json.loads((run / "final_model.json").read_text())
    assert side["settings"]["variant"] == VARIANT and side["training"]["timesteps"] >= 200
    # Resume from the first checkpoint: continues to a longer budget with the centralised critic.
    ckpt = sorted((run / "checkpoints").glob("model_*_steps.zip"))[0]
    longer = recipe.replace(total_timesteps=400)
    final = train(longer, run, resume=str(ckpt), progress_bar=False)
    assert PPO.load(run / "final_mappo.zip", device="cpu").num_timesteps >= 400 and final.is_file()
    with pytest.raises(ValueError, match="critic: central .* needs algo: ppo"):
        recipe.replace(algo="sac")


def test_the_central_critic_reads_deep_sets_features_and_exports_them(tmp_path):
    """``critic: central`` with ``extractor: formation``: the actor reads the extractor's features of
    the robot's observation alone, the critic those plus state and index; the exported actor (the
    same extractor on D dims) acts bit-identically in the benchmark."""
    torch.set_num_threads(1)
    recipe = _recipe(extractor="formation", extractor_hidden=8, critic="central")
    env = mappo.make_env(recipe)
    model = mappo.make_model(recipe, env)
    model.learn(recipe.total_timesteps)
    pol = model.policy
    assert isinstance(pol.features_extractor, mappo.CentralFeatures)
    D = env.obs_dim
    F = pol.features_extractor.actor_features
    assert pol.features_dim == F + env.state_dim + env.n_agents
    assert pol.mlp_extractor.actor_dim == F
    obs = env.reset()
    perturbed = obs.copy()
    perturbed[:, D:] += np.random.default_rng(1).normal(0.0, 3.0, perturbed[:, D:].shape).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0],
                                  model.predict(perturbed, deterministic=True)[0])
    with torch.no_grad():
        assert not torch.allclose(pol.predict_values(torch.as_tensor(obs)),
                                  pol.predict_values(torch.as_tensor(perturbed)))
    config = recipe.train_config()
    path = mappo.save_actor(model, tmp_path / "actor.zip", config, recipe)
    side = json.loads(path.with_suffix(".json").read_text())
    assert side["policy_kwargs"]["features_extractor_class"] == "formation"
    policy = load_sb3_policy(str(path), config)  # the safe loader: tensors only
    for _ in range(3):
        obs, _, _, _ = env.step(model.predict(obs, deterministic=True)[0])
    want, _ = model.predict(obs, deterministic=True)
    got = policy.act_batch(obs[:, :D].reshape(env.n_worlds, env.n_agents, D))
    np.testing.assert_array_equal(got.reshape(-1, 2), np.clip(want, -1, 1))
