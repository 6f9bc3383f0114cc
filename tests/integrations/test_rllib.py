"""RLlib 2.60: creators, shared / per-role PPO on a two-node cluster, render, checkpoints as policies."""

import pickle

import numpy as np
import pytest

from formation_env import make_config, make_parallel

from .conftest import ROOT, cli, run_driver

pytest.importorskip("ray.rllib")
EXAMPLE = str(ROOT / "examples" / "rllib_ppo.py")


def test_render_through_rllibs_parallel_wrapper():
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    env = ParallelPettingZooEnv(make_parallel("Tracking", render_mode="rgb_array"))
    env.reset(seed=0)
    frame = env.render()  # calls par_env.render(self.render_mode) with the wrapper's None
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0
    with pytest.raises(ValueError, match="render_mode='human' instead"):
        env.par_env.render("human")
    env.close()


def test_creator_and_policy_sets():
    import formation_env.integrations.rllib as frl

    env = frl.make_env({"max_cycles": 7}, env_id="formation/OrientedTracking-v0")
    assert env.par_env.config.max_cycles == 7 and env.par_env.config.name == "OrientedTracking"
    assert frl.make_env({"variant": "Tracking"}).par_env.config.name == "Tracking"
    with pytest.raises(ValueError, match="needs a 'variant'"):
        frl.make_env({})
    assert frl.role_policy("robot_0") == "leader" and frl.role_policy("robot_3") == "followers"
    roles = frl.multi_agent("roles")
    assert roles["policies"] == {"leader", "followers"}
    assert set(roles["rl_module_spec"].rl_module_specs) == {"leader", "followers"}
    assert frl.multi_agent("shared")["policies"] == {"shared"}
    with pytest.raises(ValueError, match="policies must be one of"):
        frl.multi_agent("per_agent")
    names = frl.register_envs()
    from ray.tune.registry import ENV_CREATOR, _global_registry

    assert all(_global_registry.contains(ENV_CREATOR, n) for n in names) and "formation" in names


def test_user_lambda_creator_trains_with_an_env_runner_on_the_cluster(ray_cluster):
    """RLlib's PettingZoo-example style: the creator never names formation_env; workers import it anyway."""
    _, out = run_driver(ray_cluster, [EXAMPLE, "--creator", "lambda", "--env-runners", "1",
                                      "--iterations", "2", "--address", ray_cluster.address])
    assert out["env_steps"] == 2 * 600 and out["healthy_env_runners"] == 1
    assert out["modules"] == ["shared"]


def test_per_role_policies_train_and_their_checkpoint_is_a_benchmark_policy(ray_cluster, tmp_path):
    ckpt = tmp_path / "ckpt"
    _, out = run_driver(ray_cluster, [EXAMPLE, "--policies", "roles", "--env-runners", "1", "--iterations", "1",
                                      "--address", ray_cluster.address, "--checkpoint", str(ckpt)])
    assert out["modules"] == ["followers", "leader"] and out["env_steps"] == 600
    # Our loader (no pickled code runs) acts exactly as RLlib's own module restored from the checkpoint.
    from ray.rllib.core.rl_module.rl_module import RLModule

    from formation_env.integrations.rllib_checkpoint import load

    cfg = make_config("Tracking")
    policy = load(str(ckpt), cfg)
    env = make_parallel("Tracking")
    o, _ = env.reset(seed=3)
    obs = np.stack([o[a] for a in env.possible_agents])[None].astype(np.float32)
    ours = policy.act_batch(obs)
    import torch

    for module_id, rows in (("leader", [0]), ("followers", list(range(1, cfg.n_agents)))):
        ref = RLModule.from_checkpoint(ckpt / "learner_group" / "learner" / "rl_module" / module_id)
        with torch.no_grad():
            logits = ref.forward_inference({"obs": torch.from_numpy(obs[0, rows])})["action_dist_inputs"]
        np.testing.assert_array_equal(ours[0, rows], np.clip(logits[:, :2].numpy(), -1, 1))
    # … and through the benchmark CLI.
    r = cli(["-m", "formation_env", "benchmark", "--policy", f"rllib:{ckpt}", "--variants", "Tracking",
             "--episodes", "2", "--horizon", "10", "--workers", "1", "--out", str(tmp_path / "b"),
             "--no-progress"])
    assert r.returncode == 0, r.stderr[-2000:]
    assert "| Tracking | ckpt |" in r.stdout


def test_checkpoint_loader_runs_no_pickled_code(tmp_path):
    from formation_env.integrations.rllib_checkpoint import load

    mod = tmp_path / "learner_group" / "learner" / "rl_module" / "shared"
    mod.mkdir(parents=True)

    class Evil:
        def __reduce__(self):
            return (exec, (f"open({str(tmp_path / 'pwned')!r}, 'w').write('ran')",))

    (mod / "module_state.pkl").write_bytes(pickle.dumps({"w": Evil()}))
    (mod / "class_and_ctor_args.pkl").write_bytes(pickle.dumps({"class": Evil()}))
    with pytest.raises(ValueError, match="builtins.exec, which the checkpoint loader does not run"):
        load(str(tmp_path), make_config("Tracking"))
    assert not (tmp_path / "pwned").exists()
    with pytest.raises(ValueError, match="No RLModule found"):
        load(str(tmp_path / "learner_group" / "learner" / "rl_module" / "shared"), make_config("Tracking"))
