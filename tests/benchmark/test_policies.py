"""Policy specs: built-ins, module:callable, SB3 models (spaces checked), residual sidecar."""

import json

import gymnasium as gym
import numpy as np
import pytest

from baselines import PotentialFieldPolicy, RandomPolicy, ZeroPolicy
from formation_env import make_config
from formation_env.benchmark import ResidualPolicy, SB3Policy, load_policy, register_policy
from formation_env.benchmark.policies import reset_policy
from formation_env.core import FormationWorld


def _cfg():
    return make_config("Tracking", max_cycles=5)


def test_builtin_specs():
    cfg = _cfg()
    assert isinstance(load_policy("baseline", cfg), PotentialFieldPolicy)
    assert isinstance(load_policy("zero", cfg), ZeroPolicy)
    r = load_policy("random", cfg, seed=7)
    assert isinstance(r, RandomPolicy)
    obs = np.zeros((1, 6, FormationWorld(cfg).obs_dim), np.float32)
    a1 = r.act_batch(obs)
    reset_policy(r, 7)
    np.testing.assert_array_equal(a1, r.act_batch(obs))


def zero_factory(config):
    return ZeroPolicy(config)


def test_module_callable_and_registered_name():
    cfg = _cfg()
    p = load_policy("tests.benchmark.test_policies:zero_factory", cfg)
    assert isinstance(p, ZeroPolicy)
    register_policy("my_zero", zero_factory)
    assert isinstance(load_policy("my_zero", cfg), ZeroPolicy)


@pytest.mark.parametrize(
    "spec, match",
    [
        ("baselin", "Unknown policy 'baselin'"),
        ("no_such_module_xyz:f", "cannot import module 'no_such_module_xyz'"),
        ("tests.benchmark.test_policies:nope", "has no attribute 'nope'"),
        ("/nonexistent/model.zip", "does not exist"),
        ("tests.benchmark.test_policies:_not_a_policy", "has no act_batch"),
    ],
)
def test_bad_specs_name_the_problem(spec, match):
    with pytest.raises(ValueError, match=match):
        load_policy(spec, _cfg())


def _not_a_policy(config):
    return object()


class _SpacesEnv(gym.Env):
    def __init__(self, obs_dim, act_dim=2):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1, 1, (act_dim,), np.float32)

    def reset(self, seed=None, options=None):
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, True, False, {}


def _save_model(tmp_path, obs_dim, act_dim=2, algo="PPO", name="model"):
    import stable_baselines3 as sb3

    cls = getattr(sb3, algo)
    kw = {"n_steps": 8, "batch_size": 8} if algo == "PPO" else {"learning_starts": 0, "buffer_size": 10}
    model = cls("MlpPolicy", _SpacesEnv(obs_dim, act_dim), seed=0, device="cpu", **kw)
    path = tmp_path / f"{name}.zip"
    model.save(path)
    return path


def test_sb3_model_acts_per_robot(tmp_path):
    pytest.importorskip("stable_baselines3")
    cfg = _cfg()
    D = FormationWorld(cfg).obs_dim
    path = _save_model(tmp_path, D)
    pol = load_policy(str(path), cfg)
    assert isinstance(pol, SB3Policy)
    world = FormationWorld(cfg, 2, seed=0)
    world.reset()
    obs = world.observe()
    a = pol.act_batch(obs)
    assert a.shape == (2, 6, 2) and np.all(np.abs(a) <= 1)
    # Per-robot: the action of robot (b, i) depends on its own observation only.
    single = pol.act_batch(obs[1:2, 3:4].repeat(6, axis=1))
    np.testing.assert_allclose(single[0, 0], a[1, 3], atol=1e-6)


def test_sb3_algorithm_is_read_from_the_zip(tmp_path):
    pytest.importorskip("stable_baselines3")
    from formation_env.benchmark.policies import guess_algorithm

    cfg = _cfg()
    D = FormationWorld(cfg).obs_dim
    assert guess_algorithm(_save_model(tmp_path, D, name="ppo")) == "PPO"
    sac = _save_model(tmp_path, D, algo="SAC", name="sac")
    assert guess_algorithm(sac) == "SAC"
    assert load_policy(str(sac), cfg).act_batch(np.zeros((1, 6, D), np.float32)).shape == (1, 6, 2)


def test_sb3_space_mismatch_names_it(tmp_path):
    pytest.importorskip("stable_baselines3")
    cfg = _cfg()
    D = FormationWorld(cfg).obs_dim
    with pytest.raises(ValueError, match=rf"observation space shape \({D + 1},\).*\({D},\)"):
        load_policy(str(_save_model(tmp_path, D + 1, name="wrong_obs")), cfg)
    with pytest.raises(ValueError, match=r"centralised"):
        load_policy(str(_save_model(tmp_path, 6 * D, name="central")), cfg)
    with pytest.raises(ValueError, match=r"action space shape \(3,\)"):
        load_policy(str(_save_model(tmp_path, D, act_dim=3, name="wrong_act")), cfg)


def test_residual_sidecar_adds_the_baseline(tmp_path):
    pytest.importorskip("stable_baselines3")
    cfg = _cfg()
    D = FormationWorld(cfg).obs_dim
    path = _save_model(tmp_path, D, name="res")
    path.with_suffix(".json").write_text(json.dumps({"residual": True, "residual_scale": 0.5}))
    pol = load_policy(str(path), cfg)
    assert isinstance(pol, ResidualPolicy)
    world = FormationWorld(cfg, 1, seed=0)
    world.reset()
    obs = world.observe()
    plain = SB3Policy(pol.residual.model, cfg).act_batch(obs)
    base = PotentialFieldPolicy(cfg).act_batch(obs)
    pol.reset()
    np.testing.assert_allclose(pol.act_batch(obs), np.clip(base + 0.5 * plain, -1, 1), atol=1e-6)
    path.with_suffix(".json").write_text(json.dumps({"residul": True}))
    with pytest.raises(ValueError, match="unknown key"):
        load_policy(str(path), cfg)
