"""TorchRL's PettingZooWrapper and the BenchMARL task (the library installed as documented)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from formation_env import VARIANTS, make_parallel

from .conftest import ROOT

torchrl = pytest.importorskip("torchrl")


def test_pettingzoo_wrapper_with_state_passes_check_env_specs():
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    env = PettingZooWrapper(make_parallel("ObstacleTracking", render_mode="rgb_array", max_cycles=12),
                            return_state=True, seed=0)
    assert env.group_map == {"robot": [f"robot_{i}" for i in range(6)]}
    check_env_specs(env)
    td = env.rollout(15, break_when_any_done=False)  # crosses one episode end (12 decisions)
    assert td["robot", "observation"].shape[:2] == (15, 6)
    assert td["state"].shape == (15, env.observation_spec["state"].shape[-1])
    assert bool(td["next", "truncated"][11]) and not bool(td["next", "truncated"][10])
    frame = env.render()
    assert frame.shape[2] == 3 and np.asarray(frame).std() > 0


def test_benchmarl_tasks_are_the_registered_variants():
    pytest.importorskip("benchmarl")
    from formation_env.integrations.benchmarl import FormationTask, task_variant

    assert [t.name for t in FormationTask] == [v.upper() for v in VARIANTS]
    task = FormationTask.ORIENTEDAGGREGATION.get_task({"max_cycles": 9})
    env = task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")()
    assert task.max_steps(env) == 9 and task.has_state() and task_variant(task.name) == "OrientedAggregation"
    assert "state" in task.state_spec(env).keys()
    assert set(task.group_map(env)) == {"robot"}
    assert FormationTask.TRACKING.get_from_yaml().config == {}
    with pytest.raises(ValueError, match="continuous actions only"):
        task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")


def test_benchmarl_install_kept_the_cpu_torch():
    """The documented install order (torch first, then BenchMARL under a torch constraint)."""
    pytest.importorskip("benchmarl")
    import torch

    assert torch.version.cuda is None, f"BenchMARL's install replaced the CPU torch: {torch.__version__}"


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["mappo", "ippo"])
def test_benchmarl_mappo_and_ippo_train(algorithm, tmp_path):
    pytest.importorskip("benchmarl")
    r = subprocess.run([sys.executable, "-m", "formation_env.integrations.benchmarl", "--algorithm", algorithm,
                        "--variant", "OrientedAggregation", "--frames", "400", "--max-cycles", "50",
                        "--n-envs", "2", "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["frames"] == 400 and np.isfinite(out["mean_return"]) and out["algorithm"] == algorithm


# ------------------------------------------------------------------ the batched TorchRL env
def _torch_env(**kw):
    from formation_env.integrations.torchrl_env import FormationTorchEnv

    return FormationTorchEnv(**kw)


def test_the_batched_env_passes_check_env_specs():
    from torchrl.envs.utils import check_env_specs

    env = _torch_env(variant="ObstacleTracking", num_envs=4, seed=0, max_cycles=12)
    assert env.batch_size == (4,) and env.group_map == {"robot": [f"robot_{i}" for i in range(6)]}
    check_env_specs(env)
    td = env.rollout(30, break_when_any_done=False)  # crosses two episode ends per world
    assert td["robot", "observation"].shape == (4, 30, 6, env.world.obs_dim)
    assert td["next", "robot", "reward"].shape == (4, 30, 6, 1)
    assert td["state"].shape == (4, 30, env.world.state_dim)
    assert bool(td["next", "truncated"][:, 11].all()) and not bool(td["next", "truncated"][:, 10].any())
    assert bool(td["next", "robot", "done"][:, 11].all())


@pytest.mark.parametrize("variant", ["Tracking", "LossyComms", "NoisyTracking", "OrientedAggregation"])
def test_the_batched_env_steps_the_parallel_envs_episodes(variant):
    import torch

    env = _torch_env(variant=variant, num_envs=1, seed=7, max_cycles=40)
    par = make_parallel(variant, max_cycles=40)
    obs, _ = par.reset(seed=7)
    td = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(40):
        for i, a in enumerate(par.possible_agents):
            np.testing.assert_array_equal(td["robot", "observation"][0, i].numpy(), obs[a])
        act = rng.uniform(-1, 1, (6 if variant != "Swarm" else 24, 2)).astype(np.float32)
        obs, rew, term, trunc, _ = par.step({a: act[i] for i, a in enumerate(par.possible_agents)})
        td["robot", "action"] = torch.as_tensor(act)[None]
        td = env.step(td)["next"]
        got = td["robot", "reward"][0, :, 0].numpy()
        np.testing.assert_array_equal(got, np.array([rew[a] for a in par.possible_agents], np.float32))
        assert bool(td["truncated"][0, 0]) == any(trunc.values())


def test_a_partial_reset_restarts_only_the_masked_worlds():
    import torch

    env = _torch_env(variant="Tracking", num_envs=3, seed=1, max_cycles=50)
    td = env.reset()
    for _ in range(5):
        td["robot", "action"] = torch.zeros(3, 6, 2)
        td = env.step(td)["next"]
    before = td["robot", "observation"].clone()
    time_slot = env.world.layout.slices["time"].start
    mask = torch.tensor([[True], [False], [False]])
    out = env.reset(td.clone().set("_reset", mask))
    assert float(out["robot", "observation"][0, 0, time_slot]) == 0.0
    assert torch.equal(out["robot", "observation"][1:], before[1:])
    assert float(out["robot", "observation"][1, 0, time_slot]) > 0


def test_the_same_seed_gives_the_same_rollout_and_the_state_is_the_worlds():
    import torch

    def zero(td):
        return td.set(("robot", "action"), torch.zeros(2, 6, 2))

    runs = []
    for _ in range(2):
        env = _torch_env(variant="RandomObstacles", num_envs=2, max_cycles=20)
        env.set_seed(11)
        runs.append(env.rollout(25, policy=zero, break_when_any_done=False))
    assert torch.equal(runs[0]["robot", "observation"], runs[1]["robot", "observation"])
    assert torch.equal(runs[0]["next", "robot", "reward"], runs[1]["next", "robot", "reward"])
    assert torch.equal(env.reset()["state"], torch.as_tensor(env.world.global_state()))


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        _torch_env(variant="Tracking", num_envs=0)
    with pytest.raises(ValueError):
        _torch_env(variant="Tracking", num_envs=2, no_such_field=1)
    with pytest.raises(ValueError, match="seed must be None or an integer >= 0"):
        _torch_env(variant="Tracking", num_envs=2)._set_seed(-3)


def test_the_benchmarl_task_batches_its_envs():
    pytest.importorskip("benchmarl")
    from formation_env.integrations.benchmarl import FormationTask
    from formation_env.integrations.torchrl_env import FormationTorchEnv

    task = FormationTask.TRACKING.get_task({"max_cycles": 9})
    env = task.get_env_fun(num_envs=8, continuous_actions=True, seed=0, device="cpu")()
    assert isinstance(env, FormationTorchEnv) and env.batch_size == (8,)
    assert task.observation_spec(env)["robot", "observation"].shape == (6, env.world.obs_dim)
    assert task.state_spec(env)["state"].shape == (env.world.state_dim,)
    assert task.action_spec(env)["robot", "action"].shape == (6, 2)
    old = FormationTask.TRACKING.get_task({"max_cycles": 9, "env": "pettingzoo"})
    assert old.get_env_fun(num_envs=8, continuous_actions=True, seed=0, device="cpu")().batch_size == ()


def test_torchrls_own_mappo_example_runs_on_the_batched_env():
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "torchrl_mappo.py"), "--n-envs", "4",
                        "--iterations", "2", "--steps", "25", "--minibatch", "50", "--epochs", "1"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
    assert [x["frames"] for x in lines] == [100, 200] and all(np.isfinite(x["reward"]) for x in lines)
