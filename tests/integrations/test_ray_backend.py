"""The benchmark's Ray backend and Ray sweeps on a real two-node cluster over 127.0.0.1."""

import json
import os
import subprocess
import sys
import time

import pytest

from formation_env.benchmark import benchmark

from .conftest import ROOT, cli, run_driver

KW = dict(variants="Tracking,ObstacleTracking", episodes=3, horizon=40, progress=False)


def test_without_ray_the_flags_fail_with_one_line_naming_the_extra(tmp_path):
    code = ("import sys; sys.modules['ray'] = None; from formation_env.cli import main; "
            "sys.exit(main(sys.argv[1:]))")
    r = cli(["-c", code, "benchmark", "--backend", "ray", "--episodes", "1", "--horizon", "2",
             "--variants", "Tracking", "--out", str(tmp_path), "--no-progress"])
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().count("\n") == 0
    assert "formation-env[ray]" in r.stderr and "Traceback" not in r.stderr
    code = "import sys; sys.modules['ray'] = None; from training.cli import main; sys.exit(main(sys.argv[1:]))"
    r = cli(["-c", code, "ppo_oriented_aggregation", "--seeds", "0-1", "--backend", "ray",
             "--out", str(tmp_path / "sw")])
    assert r.returncode == 2 and "formation-env[ray]" in r.stderr and r.stderr.strip().count("\n") == 0


def test_backend_arguments_are_checked():
    with pytest.raises(ValueError, match="backend must be one of"):
        benchmark("zero", backend="dask", **KW)
    with pytest.raises(ValueError, match="only used with backend='ray'"):
        benchmark("zero", address="127.0.0.1:1", **KW)


def test_unreachable_address_fails_clearly_within_the_timeout():
    pytest.importorskip("ray")
    from formation_env.benchmark.ray_backend import BackendError, connect
    from formation_env.integrations.ray_cluster import free_port

    address = f"127.0.0.1:{free_port()}"  # nothing listens there
    t0 = time.monotonic()
    with pytest.raises(BackendError, match=f"Cannot reach the Ray cluster at '{address}' within 2 s"):
        connect(address, workers=1, timeout=2.0)
    assert time.monotonic() - t0 < 10


def test_cluster_is_isolated_on_loopback(ray_cluster):
    assert ray_cluster.isolated, f"no network namespace for the cluster; see {ray_cluster.log_dir}"
    r = ray_cluster.run(["ip", "-4", "-o", "addr"])
    addrs = [line.split()[3] for line in r.stdout.splitlines()]
    assert addrs and all(a.startswith("127.") for a in addrs), addrs


def test_cluster_benchmark_is_bit_identical_to_serial_and_reruns_a_dead_worker(ray_cluster, tmp_path):
    marker = tmp_path / "crashed"
    _, out = run_driver(ray_cluster, ["-m", "tests.integrations.ray_drivers", "crash",
                                      ray_cluster.address, str(marker)])
    assert out["nodes"] == 2
    assert marker.exists(), "the crashing policy never ran"
    assert out["retried_batches"] == 1 and out["retried"] == 1  # the one episode whose worker died, run again
    assert out["episodes"] == out["serial_episodes"] == 3 * 2 * 3
    assert out["batches"] < out["episodes"]  # several episodes per Ray task while many are queued
    assert out["worker_niceness"] == 0  # the cluster's workers run at the driver's priority
    assert out["diff"] == []


def test_batches_are_guided_and_never_empty():
    from formation_env.benchmark.ray_backend import MAX_BATCH, batch_size

    assert batch_size(100, 2) == MAX_BATCH
    assert batch_size(9, 2) == 2 and batch_size(3, 2) == 1 and batch_size(0, 2) == 1
    assert batch_size(100, 2, max_batch=1) == 1
    sizes, left = [], 18
    while left:  # as run_tasks_ray takes them from its queue
        sizes.append(batch_size(left, 2))
        left -= sizes[-1]
    assert sizes == [4, 3, 2, 2, 1, 1, 1, 1, 1, 1, 1]


def test_cli_benchmark_on_the_cluster(ray_cluster, tmp_path):
    common = ["--variants", "Tracking", "--episodes", "2", "--horizon", "20", "--no-progress"]
    r = ray_cluster.run([sys.executable, "-m", "formation_env", "benchmark", "--backend", "ray",
                         "--address", ray_cluster.address, "--workers", "2", "--out", str(tmp_path / "ray"),
                         *common], cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    local = cli(["-m", "formation_env", "benchmark", "--workers", "1", "--out", str(tmp_path / "local"), *common])
    assert local.returncode == 0, local.stderr[-2000:]
    a = json.loads((tmp_path / "ray" / "episodes.json").read_text())
    b = json.loads((tmp_path / "local" / "episodes.json").read_text())
    assert a["episodes"] == b["episodes"] if isinstance(a, dict) and "episodes" in a else a == b


TINY = ["--set", "total_timesteps=768", "--set", "n_envs=2", "--set", "env_overrides={max_cycles: 16}",
        "--set", "eval_overrides={max_cycles: 16}", "--set", "eval_freq=0", "--set", "checkpoint_freq=0",
        "--set", "eval_episodes=2", "--set", "algo_kwargs={n_steps: 64, batch_size: 256, n_epochs: 1}"]


def test_two_seed_sweep_on_the_cluster_equals_serial_and_resumes(ray_cluster, tmp_path):
    pytest.importorskip("stable_baselines3")
    args = ["-m", "training.cli", "ppo_oriented_aggregation", "--seeds", "0-1", *TINY]
    r = ray_cluster.run([sys.executable, *args, "--backend", "ray", "--address", ray_cluster.address,
                         "--out", str(tmp_path / "ray")], cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    s = cli([*args, "--out", str(tmp_path / "serial")])
    assert s.returncode == 0, s.stderr[-2000:]
    ray_rep = json.loads((tmp_path / "ray" / "sweep.json").read_text())
    ser_rep = json.loads((tmp_path / "serial" / "sweep.json").read_text())
    assert ray_rep["seeds"] == ser_rep["seeds"] == [0, 1]
    assert [x["metrics"] for x in ray_rep["results"]] == [x["metrics"] for x in ser_rep["results"]]
    assert ray_rep["across_seeds"] == ser_rep["across_seeds"]
    assert ray_rep["results"][0]["metrics"] != ray_rep["results"][1]["metrics"]  # the seeds differ
    import torch
    from stable_baselines3 import PPO

    for seed in (0, 1):
        pa = PPO.load(tmp_path / "ray" / f"seed_{seed}" / "final_model.zip", device="cpu").policy.state_dict()
        pb = PPO.load(tmp_path / "serial" / f"seed_{seed}" / "final_model.zip", device="cpu").policy.state_dict()
        assert all(torch.equal(pa[k], pb[k]) for k in pa)
    assert "mean ± sd" in (tmp_path / "ray" / "sweep.md").read_text()
    # Resumable: a second run finds both seeds done and trains nothing.
    stamp = (tmp_path / "ray" / "seed_0" / "final_model.zip").stat().st_mtime_ns
    again = ray_cluster.run([sys.executable, *args, "--backend", "ray", "--address", ray_cluster.address,
                             "--out", str(tmp_path / "ray")], cwd=ROOT)
    assert again.returncode == 0, again.stderr[-2000:]
    assert (tmp_path / "ray" / "seed_0" / "final_model.zip").stat().st_mtime_ns == stamp
    assert json.loads((tmp_path / "ray" / "sweep.json").read_text())["across_seeds"] == ray_rep["across_seeds"]


def test_episodes_of_a_dead_node_are_rerun_on_the_others(tmp_path):
    """Its own 2-node cluster: the second node is SIGKILLed while its episodes hang there."""
    pytest.importorskip("ray")
    from formation_env.integrations.ray_cluster import LocalRayCluster

    env = dict(os.environ, MPLBACKEND="Agg", OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    marker = tmp_path / "hung"
    with LocalRayCluster(nodes=2, cpus_per_node=1, env=env) as cluster:
        proc = subprocess.Popen(cluster.prefix() + [sys.executable, "-m", "tests.integrations.ray_drivers",
                                                     "node_death", cluster.address, str(marker)],
                                cwd=ROOT, env=cluster.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        deadline = time.monotonic() + 300
        while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert marker.exists(), "no episode reached the second node"
        cluster.kill_node(1)
        out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-3000:]
    res = json.loads(out.strip().splitlines()[-1])
    assert res["retried"] >= 1, res  # (GCS may not have marked the node dead yet: alive_after is informative)
    assert res["episodes"] == 4 and res["diff"] == []
