"""The training vector envs: SB3 VecEnv contract, residual mode, Gymnasium VectorEnv, SuperSuit path."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines import PotentialFieldPolicy  # noqa: E402
from formation_env import FormationWorld, make_config  # noqa: E402
from formation_env.vector import (  # noqa: E402
    FormationGymVectorEnv,
    FormationVecEnv,
    make_supersuit_vec_env,
)

SHORT = dict(substeps=10, max_cycles=6)


def test_rows_are_env_major_and_match_the_world():
    env = FormationVecEnv("OrientedAggregation", 3, seed=4, **SHORT)
    obs = env.reset()
    N = env.config.n_agents
    assert env.num_envs == 3 * N and obs.shape == (3 * N, env.world.obs_dim)
    world = FormationWorld(env.config, 3, seed=4)
    world.reset()
    np.testing.assert_array_equal(obs, world.observe().reshape(3 * N, -1))
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, (3 * N, 2)).astype(np.float32)
    obs, rew, done, infos = env.step(a)
    res = world.step(a.reshape(3, N, 2))
    np.testing.assert_array_equal(rew, res.rewards.reshape(-1).astype(np.float32))
    np.testing.assert_array_equal(obs, world.observe().reshape(3 * N, -1))
    assert not done.any() and infos == [{}] * (3 * N)


def test_autoreset_reports_terminal_observation_and_truncation():
    env = FormationVecEnv("OrientedAggregation", 2, seed=1, **SHORT)
    env.reset()
    zero = np.zeros((env.num_envs, 2))
    for _ in range(SHORT["max_cycles"] - 1):
        _, _, done, _ = env.step(zero)
        assert not done.any()
    obs, _, done, infos = env.step(zero)
    assert done.all()
    for r, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        term = info["terminal_observation"]
        assert term.shape == (env.world.obs_dim,)
        # The terminal observation is at the horizon, the returned one is a fresh episode.
        t_slice = env.world.layout.slices["time"]
        assert term[t_slice][0] == pytest.approx(env.config.horizon)
        assert obs[r, t_slice][0] == 0.0
        assert "distance_error" in info["episode_metrics"]


def test_leaving_the_arena_is_terminal_not_truncated():
    env = FormationVecEnv("OrientedAggregation", 1, seed=0, substeps=10, max_cycles=400,
                          arena_half_size=4.0, spawn_half_extent=2.0)
    env.reset()
    push = np.tile([1.0, 0.0], (env.num_envs, 1))
    for _ in range(400):
        _, _, done, infos = env.step(push)
        if done.any():
            break
    assert done.all() and infos[0]["TimeLimit.truncated"] is False


def test_seed_is_applied_at_the_next_reset():
    a = FormationVecEnv("OrientedAggregation", 2, **SHORT)
    b = FormationVecEnv("OrientedAggregation", 2, **SHORT)
    assert a.seed(7) == [7] * a.num_envs
    b.seed(7)
    o1 = a.reset()
    np.testing.assert_array_equal(o1, b.reset())
    # Without a new seed the next reset draws new episodes.
    assert not np.array_equal(o1, a.reset())
    a.seed(7)
    np.testing.assert_array_equal(o1, a.reset())


def test_bad_input_raises_value_error():
    env = FormationVecEnv("OrientedAggregation", 2, **SHORT)
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full((env.num_envs, 2), np.nan))
    with pytest.raises(ValueError, match="n_envs"):
        FormationVecEnv("OrientedAggregation", 0)
    with pytest.raises(ValueError, match="Unknown variant"):
        FormationVecEnv("NoSuchVariant", 2)


def test_residual_with_zero_action_is_the_baseline():
    cfg = make_config("ObstacleTracking", substeps=5, max_cycles=30)
    env = FormationVecEnv(cfg, 2, seed=3, residual=True)
    obs = env.reset()
    world = FormationWorld(cfg, 2, seed=3)
    world.reset()
    base = PotentialFieldPolicy(cfg)
    for _ in range(29):
        obs, _, _, _ = env.step(np.zeros((env.num_envs, 2)))
        world.step(base.act_batch(world.observe()))
    np.testing.assert_array_equal(env.world.pose, world.pose)
    # After the autoreset the baseline's carts restart with the new episodes.
    _, _, done, _ = env.step(np.zeros((env.num_envs, 2)))
    assert done.all()
    import copy

    world = copy.deepcopy(env.world)
    base = PotentialFieldPolicy(cfg)
    for _ in range(10):
        env.step(np.zeros((env.num_envs, 2)))
        world.step(base.act_batch(world.observe()))
    np.testing.assert_array_equal(env.world.pose, world.pose)


def test_vecnormalize_and_vecmonitor_wrap_it():
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    env = VecNormalize(VecMonitor(FormationVecEnv("OrientedAggregation", 2, seed=0, **SHORT)))
    assert env.render_mode is None
    env.reset()
    episodes = []
    for _ in range(SHORT["max_cycles"]):
        _, _, _, infos = env.step(np.zeros((env.num_envs, 2)))
        episodes += [i["episode"] for i in infos if "episode" in i]
    assert len(episodes) == env.num_envs and all(e["l"] == SHORT["max_cycles"] for e in episodes)


def test_rgb_array_render_draws_world_0():
    env = FormationVecEnv("OrientedAggregation", 2, seed=0, render_mode="rgb_array", **SHORT)
    env.reset()
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    env.close()


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_gymnasium_vector_env_autoreset(mode):
    from gymnasium.vector import AutoresetMode

    env = FormationGymVectorEnv("OrientedAggregation", 2, autoreset_mode=mode, **SHORT)
    assert env.metadata["autoreset_mode"] == AutoresetMode(mode)
    obs, _ = env.reset(seed=5)
    assert env.observation_space.contains(obs)
    t = env.world.layout.slices["time"]
    zero = np.zeros((env.num_envs, 2))
    for _ in range(SHORT["max_cycles"] - 1):
        env.step(zero)
    obs, rew, term, trunc, infos = env.step(zero)
    assert trunc.all() and not term.any()
    if mode == "SameStep":
        assert infos["_final_obs"].all() and obs[0, t][0] == 0.0
        assert infos["final_obs"][0][t][0] == pytest.approx(env.config.horizon)
    else:
        assert obs[0, t][0] == pytest.approx(env.config.horizon)
        obs, rew, term, trunc, _ = env.step(zero)  # the reset step
        assert obs[0, t][0] == 0.0 and np.all(rew == 0) and not (term | trunc).any()
    with pytest.raises(ValueError, match="autoreset_mode"):
        FormationGymVectorEnv("OrientedAggregation", 2, autoreset_mode="Disabled")


def test_gymnasium_vector_env_same_seed_same_episode():
    a = FormationGymVectorEnv("OrientedAggregation", 2, **SHORT)
    b = FormationGymVectorEnv("OrientedAggregation", 2, **SHORT)
    np.testing.assert_array_equal(a.reset(seed=3)[0], b.reset(seed=3)[0])


# ------------------------------------------------------------------- SuperSuit
def test_supersuit_path_rows_seeding_and_known_problems():
    pytest.importorskip("supersuit")
    env = make_supersuit_vec_env("OrientedAggregation", 2, seed=11, **SHORT)
    N = make_config("OrientedAggregation").n_agents
    assert env.num_envs == 2 * N
    obs = env.reset()
    # Copy k is seeded with seed + k: the two worlds differ, and equal the ParallelEnv's episodes.
    from formation_env import make_parallel

    for k in range(2):
        par = make_parallel("OrientedAggregation", **SHORT)
        o, _ = par.reset(seed=11 + k)
        np.testing.assert_array_equal(obs[k * N:(k + 1) * N], np.stack([o[a] for a in par.possible_agents]))
    zero = np.zeros((env.num_envs, 2))
    for _ in range(SHORT["max_cycles"]):
        _, _, done, infos = env.step(zero)
    assert done.all() and "terminal_observation" in infos[0]
    # Known problem, documented: the time limit is not reported, so SB3 cannot bootstrap it.
    assert "TimeLimit.truncated" not in infos[0]


def test_ppo_runs_on_the_supersuit_path_with_a_seed():
    pytest.importorskip("supersuit")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    env = VecMonitor(make_supersuit_vec_env("OrientedAggregation", 2, **SHORT))
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=256, n_epochs=1, seed=0, device="cpu")
    model.learn(2 * 128 * env.num_envs)
    assert model.num_timesteps == 2 * 128 * env.num_envs


def test_ppo_runs_on_the_native_env():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    env = VecMonitor(FormationVecEnv("OrientedAggregation", 2, **SHORT))
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=256, n_epochs=1, seed=0, device="cpu")
    model.learn(3 * 128 * env.num_envs)
    assert model.num_timesteps == 3 * 128 * env.num_envs
    assert len(model.ep_info_buffer) > 0
