"""Every registered id through the PettingZoo and Gymnasium checkers, determinism, pickling, bad input."""

import pickle
import warnings

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

import formation_env
from formation_env import ENV_IDS

from ..conftest import every_env_id

# Short episodes keep the checkers fast; they still cover a truncation.
SHORT = {"max_cycles": 60}


def test_every_registered_id_is_covered():
    pz = {k for k in pettingzoo.parallel_registry if k.startswith("formation/")}
    gym = {k for k in gymnasium.registry if k.startswith("formation/")}
    assert pz == set(ENV_IDS) == gym
    assert len(ENV_IDS) >= 12


@pytest.mark.parametrize("env_id", every_env_id())
def test_parallel_api(env_id):
    env = pettingzoo.make("parallel", env_id, **SHORT)
    assert isinstance(env, pettingzoo.ParallelEnv)
    parallel_api_test(env, num_cycles=80)


@pytest.mark.parametrize("env_id", every_env_id())
def test_aec_api_dtypes_and_bounds(env_id):
    api_test(parallel_to_aec(pettingzoo.make("parallel", env_id, **SHORT)), num_cycles=20)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id):
    env = gymnasium.make(env_id, **SHORT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


def _rollout(env, seed, steps=500):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out_obs, out_rew = [np.stack(list(obs.values()))], []
    for _ in range(steps):
        if not env.agents:
            break
        act = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rew, *_ = env.step(act)
        out_obs.append(np.stack(list(obs.values())))
        out_rew.append(np.array(list(rew.values())))
    return np.stack(out_obs), np.stack(out_rew)


@pytest.mark.parametrize("env_id", every_env_id())
def test_same_seed_same_trajectory_bit_for_bit(env_id):
    a = _rollout(pettingzoo.make("parallel", env_id), seed=7)
    b = _rollout(pettingzoo.make("parallel", env_id), seed=7)
    assert a[0].shape[0] == 501
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    c = _rollout(pettingzoo.make("parallel", env_id), seed=8, steps=1)
    assert not np.array_equal(a[0][0], c[0][0])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_round_trip_mid_episode(env_id):
    env = pettingzoo.make("parallel", env_id)
    env.reset(seed=3)
    zero = {a: np.zeros(2, np.float32) for a in env.agents}
    for _ in range(5):
        env.step(zero)
    clone = pickle.loads(pickle.dumps(env))
    act = {a: np.full(2, 0.4, np.float32) for a in env.agents}
    for _ in range(10):
        o1, r1, *_ = env.step(act)
        o2, r2, *_ = clone.step(act)
        for a in o1:
            np.testing.assert_array_equal(o1[a], o2[a])
        assert r1 == r2


@pytest.fixture
def env():
    e = formation_env.make_parallel("Tracking")
    e.reset(seed=0)
    return e


def _act(env, **changes):
    act = {a: np.zeros(2, np.float32) for a in env.agents}
    act.update(changes)
    return act


def test_wrong_action_shape_raises(env):
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(_act(env, robot_0=np.zeros(3)))


def test_nan_action_raises(env):
    with pytest.raises(ValueError, match="NaN"):
        env.step(_act(env, robot_1=np.array([np.nan, 0.0])))


def test_unknown_agent_raises(env):
    with pytest.raises(ValueError, match="Unknown agent"):
        env.step(_act(env, robot_9=np.zeros(2)))
    with pytest.raises(ValueError, match="Unknown agent"):
        env.observation_space("robot_42")


def test_missing_agent_and_step_after_end_raise(env):
    act = _act(env)
    del act["robot_2"]
    with pytest.raises(ValueError, match="Missing actions"):
        env.step(act)
    short = formation_env.make_parallel("Tracking", max_cycles=2)
    short.reset(seed=0)
    short.step(_act(short))
    short.step(_act(short))
    assert short.agents == []
    with pytest.raises(ValueError, match="reset"):
        short.step(_act(env))


def test_gym_env_bad_action_raises():
    env = gymnasium.make("formation/Tracking-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(12,\)"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(12, np.inf))


def test_bad_config_overrides_raise():
    with pytest.raises(ValueError, match="Unknown FormationConfig key"):
        formation_env.make_parallel("Tracking", thetaref=1.0)
    with pytest.raises(ValueError, match=">= 0"):
        formation_env.make_parallel("Tracking", gains={"k_delta": -1.0})
    with pytest.raises(ValueError, match="dt must be > 0"):
        formation_env.make_parallel("Tracking", dt=0.0)
    with pytest.raises(ValueError, match="Unknown variant"):
        formation_env.make_parallel("NoSuchVariant")


def test_variant_kwargs_reach_the_config():
    env = pettingzoo.make("parallel", "formation/OrientedAggregation-v0", theta_ref=np.pi / 2)
    assert env.config.theta_ref == np.pi / 2
    obs, _ = env.reset(seed=0)
    s = env.world.layout.slices["theta_ref"]
    np.testing.assert_allclose(obs["robot_3"][s], [0.0, 1.0], atol=1e-7)


def test_state_and_infos(env):
    assert env.state().shape == env.state_space.shape
    _, rew, _, _, infos = env.step(_act(env))
    terms = infos["robot_0"]["reward_terms"]
    assert set(terms) == {"formation", "orientation", "tracking", "collision", "effort"}
    assert rew["robot_0"] == pytest.approx(sum(terms.values()))



@pytest.mark.parametrize("n", [1, 3, 65])  # written out agent by agent, and (> 64) comprehensions
def test_post_step_dicts_hold_each_agents_values(n):
    from formation_env.envs.parallel import _UNROLL, _post_step

    assert (n > _UNROLL) == (n == 65)
    names, agents = ("formation", "effort"), tuple(f"robot_{i}" for i in range(n))
    rng = np.random.default_rng(n)
    obs = rng.standard_normal((n, 4)).astype(np.float32)
    cols = rng.standard_normal((3, 1, n)).tolist()
    hits = rng.integers(0, 3, (2, 1, n)).tolist()
    fail_step = rng.integers(0, 10, (1, n)).tolist()
    o, r, te, tr, infos = _post_step(names, agents)(obs, cols, hits, fail_step, 5, True, False, True)
    assert list(o) == list(r) == list(te) == list(tr) == list(infos) == list(agents)
    for i, a in enumerate(agents):
        assert o[a].base is obs and np.array_equal(o[a], obs[i])
        assert r[a] == cols[0][0][i] and te[a] is False and tr[a] is True
        assert infos[a] == {"reward_terms": {"formation": cols[1][0][i], "effort": cols[2][0][i]},
                            "agent_contacts": hits[0][0][i], "obstacle_contacts": hits[1][0][i],
                            "failed": fail_step[0][i] <= 5, "left_arena": True}
    assert len({id(d) for d in infos.values()}) == n  # a dict of its own per agent

def _touching_config():
    """Four robots: 0 and 1 overlap, 2 touches the circle, 3 is alone (zero actions keep it so)."""
    from formation_env.core import FormationConfig, Obstacle, make_formation

    cfg = FormationConfig(formation=make_formation("line", 4, spacing=1.0), robot_radius=0.1,
                          obstacles=(Obstacle.circle((5.0, 0.0), 0.5),), max_cycles=5)
    poses = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [5.55, 0.0, 0.0], [-3.0, 0.0, 0.0]])
    return cfg, {"initial_poses": poses}


def test_contact_infos_count_what_touches_now_in_both_adapters():
    from formation_env.envs import FormationGymEnv, FormationParallelEnv

    cfg, options = _touching_config()
    par = FormationParallelEnv(cfg)
    par.reset(seed=0, options=options)
    gym_env = FormationGymEnv(cfg)
    gym_env.reset(seed=0, options=options)
    for _ in range(3):  # the contacts last: they are counted at every step (not only at onset)
        _, _, _, _, infos = par.step({a: np.zeros(2, np.float32) for a in par.agents})
        assert [infos[a]["agent_contacts"] for a in par.possible_agents] == [1, 1, 0, 0]
        assert [infos[a]["obstacle_contacts"] for a in par.possible_agents] == [0, 0, 1, 0]
        _, _, _, _, info = gym_env.step(np.zeros(8, np.float32))
        assert info["agent_contacts"] == 1 and info["obstacle_contacts"] == 1  # pairs touching
    for old in ("agent_collisions", "obstacle_collisions"):  # collisions are onsets (benchmark)
        assert old not in infos["robot_0"] and old not in info
