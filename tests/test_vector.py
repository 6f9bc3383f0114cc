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
    env = FormationVecEnv(cfg, 2, seed=3, base_policy=PotentialFieldPolicy(cfg))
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


# ------------------------------------------------- reused infos, fresh arrays
_END_KEYS = {"terminal_observation", "TimeLimit.truncated", "episode_metrics"}


def _tagging_wrapper():
    """A VecEnvWrapper that records the inner env's infos, then writes into every row's info."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class Tagger(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.t = 0
            self.seen = []

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            obs, rew, done, infos = self.venv.step_wait()
            self.t += 1
            self.seen.append((done.copy(), [dict(i) for i in infos]))
            for r, info in enumerate(infos):  # every way of adding a key to a dict
                if r % 4 == 0:
                    info["tag"] = self.t
                elif r % 4 == 1:
                    info.update(tag=self.t)
                elif r % 4 == 2:
                    info.setdefault("tag", self.t)
                else:
                    info |= {"tag": self.t}
            return obs, rew, done, infos

    return Tagger


def test_reused_infos_never_carry_keys_into_a_later_step_under_vecmonitor():
    from stable_baselines3.common.vec_env import VecMonitor

    inner = FormationVecEnv("ObstacleTracking", 3, seed=1, substeps=5, max_cycles=4)
    N = inner.config.n_agents
    tagger = _tagging_wrapper()(inner)
    env = VecMonitor(tagger)
    env.reset()
    rng = np.random.default_rng(0)
    ends = 0
    for t in range(1, 15):
        push = rng.uniform(-1, 1, (env.num_envs, 2))
        push[:N] = [1.0, 0.0] if t > 8 else push[:N]  # world 0 may leave the arena: other ends
        _, _, done, infos = env.step(push)
        raw_done, raw = tagger.seen[-1]
        for r in range(env.num_envs):
            if raw_done[r]:
                assert set(raw[r]) == _END_KEYS  # a new dict with exactly the end-of-episode keys
                assert set(infos[r]) == _END_KEYS | {"tag", "episode"}
            else:
                assert raw[r] == {}  # nothing left from the tags written one step earlier
                assert set(infos[r]) == {"tag"}
            assert infos[r]["tag"] == t
        ends += int(done.sum())
    assert ends >= 3 * env.num_envs  # several episode ends of every row


def test_running_rows_reuse_their_dicts_and_done_rows_get_new_ones():
    env = FormationVecEnv("OrientedAggregation", 2, seed=0, **SHORT)
    env.reset()
    zero = np.zeros((env.num_envs, 2))
    _, _, _, first = env.step(zero)
    _, _, _, second = env.step(zero)
    assert second is not first and all(a is b for a, b in zip(first, second))
    second[3]["stale"] = 1  # a write into a reused dict...
    _, _, _, third = env.step(zero)
    assert third[3] == {} and third[3] is not second[3]  # ...gives that row a new one
    assert second[3] == {"stale": 1}  # the caller's dict is left as it was
    for _ in range(SHORT["max_cycles"] - 3):
        _, _, done, last = env.step(zero)
    assert done.all() and all(set(i) == _END_KEYS for i in last)
    assert not any(a is b for a, b in zip(last, third))
    _, _, _, after = env.step(zero)
    assert after == [{}] * env.num_envs
    import copy
    import pickle

    assert type(copy.copy(after[0])) is dict and type(pickle.loads(pickle.dumps(after[0]))) is dict
    clone = pickle.loads(pickle.dumps(env))
    _, _, _, infos = clone.step(zero)
    infos[0]["x"] = 1
    _, _, _, infos = clone.step(zero)
    assert infos[0] == {}


@pytest.mark.parametrize("base", [None, PotentialFieldPolicy])
def test_returned_arrays_are_not_changed_by_later_steps(base):
    # SB3's off-policy algorithms keep the previous step's observation until the next one.
    env = FormationVecEnv("ObstacleTracking", 2, seed=3, base_policy=base, **SHORT)
    obs = env.reset()
    kept = [(obs, obs.copy())]
    rng = np.random.default_rng(1)
    for _ in range(2 * SHORT["max_cycles"]):  # through an auto-reset
        prev = obs
        obs, rew, done, _ = env.step(rng.uniform(-0.3, 0.3, (env.num_envs, 2)))
        assert not np.shares_memory(obs, prev)
        kept += [(x, x.copy()) for x in (obs, rew, done)]
    for now, then in kept:
        np.testing.assert_array_equal(now, then)


def test_editing_returned_observations_does_not_change_the_residual_baseline():
    outs = []
    for scribble in (False, True):
        env = FormationVecEnv("ObstacleTracking", 2, seed=5, base_policy=PotentialFieldPolicy, **SHORT)
        obs = env.reset()
        zero = np.zeros((env.num_envs, 2))
        for _ in range(3):
            if scribble:
                obs[:] = 123.0  # a caller normalising in place
            obs, rew, _, _ = env.step(zero)
        outs.append((obs.copy(), rew.copy()))
    np.testing.assert_array_equal(outs[0][0], outs[1][0])
    np.testing.assert_array_equal(outs[0][1], outs[1][1])


def test_vecenv_steps_like_the_world_through_auto_resets_with_sensor_noise():
    # Observe, reset, observe in the order the world would be driven by hand: same draws.
    env = FormationVecEnv("NoisyTracking", 2, seed=7, substeps=5, max_cycles=3)
    N = env.config.n_agents
    world = FormationWorld(env.config, 2, seed=7)
    world.reset()
    np.testing.assert_array_equal(env.reset(), world.observe().reshape(2 * N, -1))
    rng = np.random.default_rng(2)
    for _ in range(8):
        a = rng.uniform(-1, 1, (2 * N, 2))
        obs, rew, done, infos = env.step(a)
        res = world.step(a.reshape(2, N, 2))
        d = res.terminated | res.truncated
        if d.any():
            terminal = world.observe()
            world.reset(env_ids=np.flatnonzero(d))
            for b in np.flatnonzero(d):
                np.testing.assert_array_equal(infos[b * N]["terminal_observation"], terminal[b, 0])
        np.testing.assert_array_equal(obs, world.observe().reshape(2 * N, -1))
        np.testing.assert_array_equal(rew, res.rewards.reshape(-1).astype(np.float32))
        np.testing.assert_array_equal(done, np.repeat(d, N))


@pytest.mark.parametrize("neighbours", [None, 2])
def test_episode_contact_steps_are_the_per_step_contacts_summed(neighbours):
    # Robots spawned on top of each other and of obstacles: many hits of both kinds.
    from formation_env.core import FormationConfig, Obstacle, make_formation

    cfg = FormationConfig(
        formation=make_formation("line", 5, spacing=0.5), neighbours=neighbours,
        obstacles=(Obstacle(((0.0, 0.0, 1.0, 0.5, 0.3),)), Obstacle.circle((0.5, -0.5), 0.4)),
        spawn_half_extent=0.6, spawn_min_separation=0.0, robot_radius=0.3, max_cycles=7,
        substeps=5)
    env = FormationVecEnv(cfg, 3, seed=2)
    world = FormationWorld(cfg, 3, seed=2)
    env.reset()
    world.reset()
    counts, reported = np.zeros(3, np.int64), []
    rng = np.random.default_rng(0)
    for _ in range(3 * cfg.max_cycles):
        a = rng.uniform(-1, 1, (env.num_envs, 2))
        _, _, done, infos = env.step(a)
        res = world.step(a.reshape(3, 5, 2))
        counts += res.sense["agent_hits"].sum(-1) // 2 + res.sense["obstacle_hits"].sum(-1)
        d = res.terminated | res.truncated
        for b in np.flatnonzero(d):
            assert infos[b * 5]["episode_metrics"]["contact_steps"] == counts[b]
            reported.append(int(counts[b]))
        counts[d] = 0
        world.reset(env_ids=np.flatnonzero(d))
    assert len(reported) >= 9 and sum(reported) > 0


def test_contact_steps_sum_the_steps_in_contact_not_the_onsets():
    from baselines import ZeroPolicy
    from formation_env.core import FormationConfig, Obstacle, make_formation

    cfg = FormationConfig(formation=make_formation("line", 4, spacing=1.0), robot_radius=0.1,
                          obstacles=(Obstacle.circle((5.0, 0.0), 0.5),), max_cycles=5)
    poses = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [5.55, 0.0, 0.0], [-3.0, 0.0, 0.0]])
    env = FormationVecEnv(cfg, 1, seed=0, base_policy=ZeroPolicy)
    env.set_options({"initial_poses": poses})
    env.reset()
    for _ in range(cfg.max_cycles):
        _, _, done, infos = env.step(np.zeros((env.num_envs, 2)))
    assert done.all()
    # One robot pair and one robot-obstacle pair touch for all 5 steps: 2 onsets, 10 contact-steps.
    assert infos[0]["episode_metrics"]["contact_steps"] == 10
    assert "collisions" not in infos[0]["episode_metrics"]


class _Constant:
    """A minimal batch policy (no base class): the same action everywhere; counts its resets."""

    def __init__(self, value):
        self.value, self.resets = value, 0

    def reset(self):
        self.resets += 1

    def act_batch(self, obs):
        return np.full(obs.shape[:-1] + (2,), self.value, np.float32)


def test_any_batch_policy_serves_as_base_policy():
    cfg = make_config("ObstacleTracking", **SHORT)
    base = _Constant(0.75)
    env = FormationVecEnv(cfg, 2, seed=1, base_policy=base)
    assert env.residual and env.base_policy is base
    env.reset()
    assert base.resets == 1
    world = FormationWorld(cfg, 2, seed=1)
    world.reset()
    a = np.random.default_rng(0).uniform(-0.5, 0.5, (env.num_envs, 2))
    env.step(a)
    world.step(np.clip(0.75 + a.reshape(2, -1, 2), -1, 1))  # clip(base(obs) + a, -1, 1)
    np.testing.assert_array_equal(env.world.pose, world.pose)


def test_a_policy_class_or_factory_is_built_from_the_envs_config():
    over = dict(substeps=5, max_cycles=20)
    cfg = make_config("OrientedObstacleTracking", **over)
    poses = []
    for base in (PotentialFieldPolicy, lambda c: PotentialFieldPolicy(c), PotentialFieldPolicy(cfg)):
        env = FormationVecEnv("OrientedObstacleTracking", 2, seed=2, base_policy=base, **over)
        assert isinstance(env.base_policy, PotentialFieldPolicy) and env.base_policy.config == cfg
        env.reset()
        for _ in range(10):
            env.step(np.zeros((env.num_envs, 2)))
        poses.append(env.world.pose.copy())
    np.testing.assert_array_equal(poses[0], poses[1])
    np.testing.assert_array_equal(poses[0], poses[2])
    gym_env = FormationGymVectorEnv(cfg, 2, seed=2, base_policy=PotentialFieldPolicy)
    gym_env.reset()
    for _ in range(10):
        gym_env.step(np.zeros((gym_env.num_envs, 2)))
    np.testing.assert_array_equal(gym_env.world.pose, poses[0])


def test_bad_base_policies_and_the_old_residual_flag_are_refused():
    with pytest.raises(ValueError, match="base_policy must have act_batch"):
        FormationVecEnv("ObstacleTracking", 2, base_policy=5)
    with pytest.raises(ValueError, match="base_policy must have act_batch"):
        FormationVecEnv("ObstacleTracking", 2, base_policy=lambda cfg: None)
    # Built for another robot model (here the decision step): it would act wrongly, silently.
    other = PotentialFieldPolicy(make_config("ObstacleTracking"))
    with pytest.raises(ValueError, match="substeps differ"):
        FormationVecEnv("ObstacleTracking", 2, base_policy=other, substeps=5)
    FormationVecEnv("ObstacleTracking", 2, base_policy=other, max_cycles=50)  # horizon: irrelevant
    for cls in (FormationVecEnv, FormationGymVectorEnv):
        with pytest.raises(ValueError, match="residual=... is gone.*base_policy=PotentialFieldPolicy"):
            cls("ObstacleTracking", 2, residual=True)


def test_the_vector_envs_run_residual_mode_without_the_baselines_package():
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys; sys.modules['baselines'] = None  # any import of it fails\n"
            "import numpy as np\n"
            "from formation_env.vector import FormationVecEnv, FormationGymVectorEnv\n"
            "class Half:\n"
            "    def act_batch(self, obs): return np.full(obs.shape[:-1] + (2,), 0.5, np.float32)\n"
            "for cls in (FormationVecEnv, FormationGymVectorEnv):\n"
            "    env = cls('ObstacleTracking', 2, base_policy=Half())\n"
            "    env.reset()\n"
            "    env.step(np.zeros((env.num_envs, 2)))\n"
            "    assert np.all(env.world.command[..., 0] > 0)\n")
    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-c", code], check=True, cwd=root,
                   env={"PYTHONPATH": str(root), "FORMATION_ENV_NUMBA": "0", "PATH": ""})


def test_the_vector_core_tells_its_base_policy_and_filter_of_a_reassignment():
    """With ``reassign_every`` the base policy's carts and the filter's velocity estimates follow
    the robots (``relabel``) when the slots change."""
    from baselines import PotentialFieldPolicy, SafetyFilter
    from formation_env.registration import make_config
    from formation_env.vector import _BatchedRows

    cfg = make_config("UnlabelledAggregation", theta_ref=0.3)
    cfg = cfg.replace(reassign_every=cfg.decision_dt)
    seen = []

    class Recording(PotentialFieldPolicy):
        def relabel(self, order):
            seen.append(order.copy())
            super().relabel(order)

    base = Recording(cfg)
    core = _BatchedRows(cfg, 2, 0, base_policy=base, action_filter=SafetyFilter(PotentialFieldPolicy(cfg), cfg))
    c = cfg.formation.coords - cfg.formation.coords.mean(0)
    rot = np.array([[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]])
    start = np.concatenate([(c @ rot.T)[[0, 4, 1, 3, 2, 5]], np.zeros((6, 1))], -1)
    core.reset_all(0, {"initial_poses": start})
    core.step_worlds(np.zeros((12, 2)))
    carts = base.carts.copy()
    assert core.world.relabelled is not None and len(seen) == 1
    assert np.array_equal(seen[0], core.world.relabelled)
    assert not core.action_filter._last[1].any()  # both rows re-assigned: their estimates restart
    core.step_worlds(np.zeros((12, 2)))
    assert len(seen) == 1 and carts.shape == base.carts.shape
