"""Policy specs: built-ins, module:callable, SB3 models (spaces checked, loaded safely), residual sidecar."""

import json
import os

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
        (":", "must be 'package.module:callable'"),
        ("os:", "must be 'package.module:callable'"),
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
    kw = {"PPO": {"n_steps": 8, "batch_size": 8}, "A2C": {"n_steps": 8}}.get(
        algo, {"learning_starts": 0, "buffer_size": 10})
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
    from formation_env.benchmark.sb3 import guess_algorithm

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


# ------------------------------------------------------------ safe loading (no pickle by default)
def _obs(cfg, seed=0):
    world = FormationWorld(cfg, 2, seed=seed)
    world.reset()
    return world.observe()


@pytest.mark.parametrize("algo", ["PPO", "SAC", "A2C", "TD3"])
def test_safe_load_acts_exactly_like_the_full_sb3_load(tmp_path, algo):
    pytest.importorskip("stable_baselines3")
    cfg = _cfg()
    path = _save_model(tmp_path, FormationWorld(cfg).obs_dim, algo=algo)
    safe = load_policy(str(path), cfg)
    full = load_policy(str(path), cfg, trust_pickle=True)
    import stable_baselines3 as sb3

    assert not isinstance(safe.model, sb3.common.base_class.BaseAlgorithm)  # only the network
    assert isinstance(full.model, sb3.common.base_class.BaseAlgorithm)
    obs = _obs(cfg)
    np.testing.assert_array_equal(safe.act_batch(obs), full.act_batch(obs))


def test_a_safely_loaded_model_only_acts_and_stays_cached(tmp_path):
    """The safe load builds no optimizer (torch's first one imports torch._dynamo: seconds per
    worker process), and a process keeps the models it loaded last: a leaderboard's worker that
    scores three seeds in turn loads each once."""
    pytest.importorskip("stable_baselines3")
    import subprocess
    import sys

    from formation_env.benchmark import sb3 as sb3_module

    cfg = _cfg()
    for k in range(3 + sb3_module.MODEL_CACHE_SIZE):
        (tmp_path / f"s{k}").mkdir()
    paths = [_save_model(tmp_path / f"s{k}", FormationWorld(cfg).obs_dim) for k in range(3)]
    code = ("import sys; from formation_env.benchmark.policies import load_policy; "
            "from formation_env.registration import make_config; "
            f"p = load_policy({str(paths[0])!r}, make_config('Tracking', max_cycles=5)); "
            "print(p.model.optimizer is None, 'torch._dynamo' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "False"], out.stdout + out.stderr
    sb3_module._MODEL_CACHE.clear()
    first = [load_policy(str(p), cfg).model for p in paths]
    again = [load_policy(str(p), cfg).model for p in paths]
    assert all(a is b for a, b in zip(first, again)) and len({id(m) for m in first}) == 3
    assert load_policy(str(paths[0]), cfg).model is first[0]  # used last: the newest again
    for k in range(sb3_module.MODEL_CACHE_SIZE - 1):  # the others make way, the one used last stays
        load_policy(str(_save_model(tmp_path / f"s{3 + k}", FormationWorld(cfg).obs_dim)), cfg)
    assert len(sb3_module._MODEL_CACHE) == sb3_module.MODEL_CACHE_SIZE
    assert load_policy(str(paths[0]), cfg).model is first[0]
    assert load_policy(str(paths[1]), cfg).model is not first[1]
    st = paths[2].stat()
    paths[2].write_bytes(paths[2].read_bytes())  # written again (same bytes, a new time)
    os.utime(paths[2], ns=(st.st_atime_ns, st.st_mtime_ns + 1))
    assert load_policy(str(paths[2]), cfg).model is not first[2]


@pytest.mark.parametrize("spec", ["zoo:Tracking/residual_smooth/seed0", "zoo:OrientedAggregation/ppo_scratch/seed0",
                                  "PPO", "A2C", "SAC"])
def test_the_mean_action_path_gives_predicts_actions(spec, tmp_path):
    """SB3Policy takes a Gaussian actor-critic's deterministic action from its head's mean, without
    ``predict``: the same actions bit for bit (a deep-sets extractor, a flat network, a safe load);
    other algorithms go through ``predict``."""
    pytest.importorskip("stable_baselines3")
    algo = None if spec.startswith("zoo:") else spec
    if algo:  # a flat network, safely loaded (the policy network alone)
        cfg = _cfg()
        spec = str(_save_model(tmp_path, FormationWorld(cfg).obs_dim, algo=algo))
    else:
        cfg = make_config(spec.split(":")[1].split("/")[0])
    pol = load_policy(spec, cfg)
    sb3 = pol if isinstance(pol, SB3Policy) else pol.residual
    obs = np.asarray(_obs(cfg, seed=3), np.float32)
    B, N, D = obs.shape
    want, _ = sb3.model.predict(obs.reshape(B * N, D), deterministic=True)
    want = np.clip(np.asarray(want, np.float32).reshape(B, N, 2), -1.0, 1.0)
    assert sb3._gaussian_actor() == (algo != "SAC")
    assert np.array_equal(sb3.act_batch(obs), want)


def _craft(path, marker, entry="lr_schedule"):
    """Rewrite ``path``'s ``data`` so that unpickling ``entry`` writes ``marker`` (a harmless payload)."""
    import base64
    import pickle
    import zipfile

    class Payload:
        def __reduce__(self):
            return (exec, (f"open({str(marker)!r}, 'w').write('code ran')",))

    with zipfile.ZipFile(path) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    data = json.loads(entries["data"])
    data[entry] = {":type:": "<class 'object'>", ":serialized:": base64.b64encode(pickle.dumps(Payload())).decode()}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for n, b in entries.items():
            zf.writestr(n, b)
    return path


def test_a_crafted_zip_runs_no_code_by_default(tmp_path):
    pytest.importorskip("stable_baselines3")
    from formation_env.cli import main

    cfg = _cfg()
    marker = tmp_path / "pwned.txt"
    evil = _craft(_save_model(tmp_path, FormationWorld(cfg).obs_dim, name="evil"), marker)
    pol = load_policy(str(evil), cfg)  # loads: the weights are fine, the pickle is never read
    assert pol.act_batch(_obs(cfg)).shape == (2, 6, 2)
    assert not marker.exists()
    rc = main(["benchmark", "--policy", str(evil), "--variants", "Tracking", "--episodes", "1", "--horizon", "3",
               "--workers", "1", "--out", str(tmp_path / "bench"), "--no-progress"])
    assert rc == 0 and not marker.exists()
    # The payload is live: SB3's full load (what --trust-pickle asks for) does run it.
    load_policy(str(evil), cfg, trust_pickle=True)
    assert marker.read_text() == "code ran"


def test_pickled_policy_kwargs_are_read_without_running_code(tmp_path):
    pytest.importorskip("stable_baselines3")
    cfg = _cfg()
    marker = tmp_path / "pwned.txt"
    evil = _craft(_save_model(tmp_path, FormationWorld(cfg).obs_dim, name="evil_kwargs"), marker,
                  entry="policy_kwargs")
    with pytest.raises(ValueError, match="trust-pickle"):
        load_policy(str(evil), cfg)
    assert not marker.exists()
    # The sidecar can say what the network is instead (SB3's default MlpPolicy here).
    evil.with_suffix(".json").write_text(json.dumps({"policy_kwargs": {}}))
    assert load_policy(str(evil), cfg).act_batch(_obs(cfg)).shape == (2, 6, 2)
    assert not marker.exists()


def test_a_neighbour_mode_model_fits_its_variant(tmp_path):
    """10 robots observing their 3 nearest: 39 values per robot (the layout comes from the world)."""
    pytest.importorskip("stable_baselines3")
    from formation_env.core import make_formation

    cfg = make_config("Aggregation", formation=make_formation("circle", 10), neighbours=3, max_cycles=3)
    assert FormationWorld(cfg).obs_dim == 39
    pol = load_policy(str(_save_model(tmp_path, 39, name="nbr")), cfg)
    world = FormationWorld(cfg, 1, seed=0)
    world.reset()
    assert pol.act_batch(world.observe()).shape == (1, 10, 2)
    with pytest.raises(ValueError, match=r"\(54,\).*neighbours = 3"):
        load_policy(str(_save_model(tmp_path, 54, name="all_pairs")), cfg)


@pytest.mark.parametrize(
    "sidecar, match",
    [
        ({"residual": "yes"}, "residual must be true or false"),
        ({"residual": True, "residual_scale": "0.5"}, "residual_scale must be a finite number"),
        ({"residual_scale": float("nan")}, "residual_scale must be a finite number"),
        ({"algorithm": "DQN"}, "algorithm must be one of"),
        ({"algorithm": "SAC"}, "not SAC's MlpPolicy"),
        ({"baseline": [1]}, "baseline must be a JSON object"),
        ({"policy_kwargs": {"net_arch": [8]}}, "weights do not fit"),
        ({"policy_kwargs": {"features_extractor_class": "x"}}, "Unknown features extractor"),
        ({"policy_kwargs": {"features_extractor_kwargs": {"hidden": 4}}}, "without features_extractor_class"),
        ({"policy_kwargs": {"activation_fn": "swish2"}}, "activation_fn"),
    ],
)
def test_bad_sidecars_give_clear_errors(tmp_path, sidecar, match):
    pytest.importorskip("stable_baselines3")
    cfg = _cfg()
    path = _save_model(tmp_path, FormationWorld(cfg).obs_dim, name="m")
    path.with_suffix(".json").write_text(json.dumps(sidecar))
    with pytest.raises(ValueError, match=match):
        load_policy(str(path), cfg)


def test_broken_model_files_give_clear_errors(tmp_path):
    pytest.importorskip("stable_baselines3")
    import zipfile

    cfg = _cfg()
    good = _save_model(tmp_path, FormationWorld(cfg).obs_dim, name="good")
    (tmp_path / "text.zip").write_text("not a zip")
    (tmp_path / "half.zip").write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    (tmp_path / "empty.zip").write_bytes(b"")
    with zipfile.ZipFile(tmp_path / "nodata.zip", "w") as zf:
        zf.writestr("policy.pth", b"")
    for name, match in (("text", "not a readable"), ("half", "not a (readable )?stable-baselines3 model"),
                        ("empty", "not a readable"),
                        ("nodata", "no \\['data'\\] entry")):
        with pytest.raises(ValueError, match=match):
            load_policy(str(tmp_path / f"{name}.zip"), cfg)
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "bad.zip").write_bytes(good.read_bytes())
    with pytest.raises(ValueError, match="not valid JSON"):
        load_policy(str(tmp_path / "bad.zip"), cfg)
