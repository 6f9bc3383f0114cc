"""MARL-library and Ray throughput on this machine (a measurement script, not a test).

Prints two tables:

| table | rows |
|---|---|
| PPO training | RLlib 2.60 PPO with 0, 1 and 2 env runners; SB3 PPO on the native ``FormationVecEnv`` (same variant, episode length, batch of env steps per update) |
| benchmark episodes/s | ``formation-env benchmark`` with 1 worker, ``--workers 2`` (processes) and ``--backend ray`` with 2 workers on a 2-node local cluster (optionally also one at Ray's default worker niceness), ``--repeat`` alternating rounds |

An *env step* is one step of one world (all N robots act); an *agent step* is one robot's
transition (N per env step; SB3's ``num_timesteps`` counts these). Times include the PPO updates
(RLlib: after the first, warm-up iteration). The Ray runs use a
:class:`~formation_env.integrations.ray_cluster.LocalRayCluster` in a loopback-only network
namespace; cluster start-up and ``ray.init`` are not timed. The host is shared (2 cores, other
jobs), so the benchmark setups run in alternating rounds and each round's ratio to the 1-worker
run of the same round is printed beside the medians. On a kernel with autogroup scheduling
(``/proc/sys/kernel/sched_autogroup_enabled`` = 1, printed in the header) CPU time is shared
between sessions first: each Ray node is a session of its own, while the 1-worker run and the
``--workers 2`` pool share one session, so on a loaded host the Ray rows get more shares of the
CPU than the local ones (on an idle host it makes no difference).

    python benchmarks/marl_throughput.py                   # needs ray[rllib], stable-baselines3
    python benchmarks/marl_throughput.py --skip-rllib      # only the benchmark table
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def rllib_rate(cluster, variant: str, runners: int, batch: int, iterations: int, max_cycles: int) -> dict:
    code = r"""
import json, sys, time, ray
import formation_env.integrations.rllib as frl
variant, runners, batch, iters, cycles, address = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
ray.init(address=address, log_to_driver=False)
algo = frl.ppo_config(variant, num_env_runners=runners, env_config={"max_cycles": cycles},
                      train_batch_size_per_learner=batch, minibatch_size=500, num_epochs=1).build_algo()
algo.train()  # warm-up: actors up, first batch
s0 = algo.train()["env_runners"]["num_env_steps_sampled_lifetime"]
t = time.perf_counter()
for _ in range(iters):
    r = algo.train()
dt = time.perf_counter() - t
steps = r["env_runners"]["num_env_steps_sampled_lifetime"] - s0
algo.stop(); ray.shutdown()
print(json.dumps({"env_steps": steps, "seconds": dt}))
"""
    r = cluster.run([sys.executable, "-c", code, variant, str(runners), str(batch), str(iterations),
                     str(max_cycles), cluster.address], timeout=1800)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-3000:])
    out = json.loads(r.stdout.strip().splitlines()[-1])
    return {"env_steps_per_s": out["env_steps"] / out["seconds"], **out}


def sb3_rate(variant: str, n_envs: int, batch: int, timesteps_env: int, max_cycles: int) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from formation_env import make_config
    from formation_env.vector import FormationVecEnv

    torch.set_num_threads(1)
    n = make_config(variant).n_agents
    env = VecMonitor(FormationVecEnv(variant, n_envs, seed=0, max_cycles=max_cycles))
    n_steps = max(1, batch // n_envs)
    model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=500, n_epochs=1, seed=0, device="cpu",
                verbose=0, policy_kwargs={"net_arch": [256, 256]})
    model.learn(n_steps * env.num_envs)  # warm-up update
    t = time.perf_counter()
    model.learn(timesteps_env * n, reset_num_timesteps=False)
    dt = time.perf_counter() - t
    agent_steps = timesteps_env * n
    return {"env_steps_per_s": agent_steps / n / dt, "seconds": dt, "env_steps": agent_steps // n}


def bench_rate(policies, variants, episodes: int, horizon: int, workers: int, backend: str = "local",
               address: str | None = None) -> dict:
    from formation_env.benchmark import benchmark

    if backend == "ray":
        import ray

        ray.init(address=address, log_to_driver=False)
    t = time.perf_counter()
    res = benchmark(policies, variants=variants, episodes=episodes, horizon=horizon, workers=workers,
                    backend=backend, progress=False)
    dt = time.perf_counter() - t
    if backend == "ray":
        import ray

        ray.shutdown()
    return {"episodes": len(res.episodes), "seconds": dt, "episodes_per_s": len(res.episodes) / dt}


def cpu_check(n: int = 6 * 10**7) -> str:
    """How many cores this run really gets: one busy loop alone, then two at once (wall seconds)."""
    import subprocess

    cmd = [sys.executable, "-c", f"sum(range({n}))"]
    t = time.perf_counter()
    subprocess.run(cmd, check=True)
    one = time.perf_counter() - t
    t = time.perf_counter()
    procs = [subprocess.Popen(cmd) for _ in range(2)]
    for p in procs:
        p.wait()
    two = time.perf_counter() - t
    return (f"CPU check: one busy loop {one:.2f} s, two at once {two:.2f} s "
            f"(≈ {2 * one / two:.2f} cores available to this run)")


def autogroup() -> str:
    try:
        return Path("/proc/sys/kernel/sched_autogroup_enabled").read_text().strip()
    except OSError:
        return "n/a"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", default="Tracking")
    p.add_argument("--batch", type=int, default=2000, help="env steps per PPO update")
    p.add_argument("--iterations", type=int, default=3, help="timed RLlib iterations (after one warm-up)")
    p.add_argument("--max-cycles", type=int, default=100)
    p.add_argument("--bench-episodes", type=int, default=6, help="episodes per variant and policy")
    p.add_argument("--bench-horizon", type=int, default=None, help="decisions (default: the variants' full 6000)")
    p.add_argument("--skip-rllib", action="store_true")
    p.add_argument("--repeat", type=int, default=3, help="alternating rounds of the benchmark table")
    p.add_argument("--ray-default-niceness", action="store_true",
                   help="also a 2-node cluster whose workers run at Ray's default niceness 15")
    p.add_argument("--_bench", nargs=2, metavar=("WORKERS", "ADDRESS"), help=argparse.SUPPRESS)
    args = p.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    bench_kw = dict(policies=["baseline"], variants="Tracking,ObstacleTracking",
                    episodes=args.bench_episodes, horizon=args.bench_horizon)
    if args._bench:  # a fresh driver process (no torch loaded, so the pool forks as the CLI's does)
        workers, address = int(args._bench[0]), args._bench[1]
        backend = "local" if address == "-" else "ray"
        print(json.dumps(bench_rate(**bench_kw, workers=workers, backend=backend,
                                    address=None if address == "-" else address)))
        return 0

    from formation_env.integrations.ray_cluster import LocalRayCluster

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    print(f"# MARL throughput ({platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"python {platform.python_version()}; load average {os.getloadavg()[0]:.2f} at start; "
          f"sched_autogroup_enabled {autogroup()})\n")
    if not args.skip_rllib:
        import ray

        rows = []
        with LocalRayCluster(nodes=1, cpus_per_node=3, env=env) as cluster:
            for k in (0, 1, 2):
                rows.append((f"RLlib PPO, {k} env runner{'s' if k != 1 else ''}",
                             rllib_rate(cluster, args.variant, k, args.batch, args.iterations, args.max_cycles)))
        sb3 = sb3_rate(args.variant, 4, args.batch, args.batch * args.iterations, args.max_cycles)
        rows.append(("SB3 PPO, native FormationVecEnv (4 worlds)", sb3))
        print(f"## PPO training on {args.variant} (max_cycles {args.max_cycles}, {args.batch} env steps per "
              f"update, 1 epoch, minibatch 500 agent steps, MLP 256x256; ray {ray.__version__})\n")
        print("| setup | env steps/s | env steps timed | seconds |\n|---|---|---|---|")
        for name, r in rows:
            print(f"| {name} | {r['env_steps_per_s']:.0f} | {r['env_steps']:.0f} | {r['seconds']:.1f} |")
        print()
    import subprocess

    extra = ["--bench-episodes", str(args.bench_episodes)] + (
        ["--bench-horizon", str(args.bench_horizon)] if args.bench_horizon else [])

    def driver(run, workers, address):
        r = run([sys.executable, __file__, "--_bench", str(workers), address, *extra])
        if r.returncode != 0:
            raise RuntimeError(r.stderr[-3000:])
        return json.loads(r.stdout.strip().splitlines()[-1])

    def local(cmd):
        return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=1800)

    def ray_driver(cluster):
        return lambda workers, _: driver(lambda c: cluster.run(c, timeout=1800, cwd=ROOT), workers, cluster.address)

    setups = [("1 worker (in process)", lambda w, a: driver(local, w, a), 1),
              ("--workers 2 (processes)", lambda w, a: driver(local, w, a), 2)]
    clusters = [LocalRayCluster(nodes=2, cpus_per_node=1, env=env).start()]
    setups.append(("--backend ray, 2 workers on 2 local nodes", ray_driver(clusters[0]), 2))
    if args.ray_default_niceness:
        clusters.append(LocalRayCluster(nodes=2, cpus_per_node=1, env=env, worker_niceness=15).start())
        setups.append(("--backend ray, 2 local nodes at Ray's default worker niceness 15",
                       ray_driver(clusters[1]), 2))
    runs: dict[str, list] = {name: [] for name, _, _ in setups}
    try:
        for rep in range(args.repeat):  # alternating, so a change in the host's load hits every setup
            order = setups[rep % len(setups):] + setups[:rep % len(setups)]
            for name, run, workers in order:
                r = run(workers, "-")
                r["load"] = os.getloadavg()[0]
                runs[name].append(r)
                print(f"  round {rep + 1}: {name}: {r['episodes_per_s']:.2f} episodes/s "
                      f"(load {r['load']:.2f})", file=sys.stderr, flush=True)
    finally:
        for c in clusters:
            c.stop()
    print(cpu_check() + "\n")

    def median(xs):
        xs = sorted(xs)
        return 0.5 * (xs[(len(xs) - 1) // 2] + xs[len(xs) // 2])

    base_name = setups[0][0]
    base = median([r["episodes_per_s"] for r in runs[base_name]])
    print(f"## Benchmark episodes/s (baseline policy, Tracking + ObstacleTracking, {args.bench_episodes} "
          f"episodes each, horizon {args.bench_horizon or 'full'}; each run in a fresh driver process, "
          f"start-up not timed, the first episode's kernel loading in every worker timed; {args.repeat} "
          "alternating rounds, median)\n")
    print("| setup | episodes/s (median) | × 1 worker | per round (episodes/s) | × 1 worker, same round | "
          "load average after each |\n|---|---|---|---|---|---|")
    for name, _, _ in setups:
        rs = runs[name]
        rate = median([r["episodes_per_s"] for r in rs])
        same = [r["episodes_per_s"] / b["episodes_per_s"] for r, b in zip(rs, runs[base_name])]
        each = ", ".join(f"{r['episodes_per_s']:.2f}" for r in rs)
        loads = ", ".join(f"{r['load']:.1f}" for r in rs)
        print(f"| {name} | {rate:.2f} | {rate / base:.2f} | {each} | {', '.join(f'{x:.2f}' for x in same)} | {loads} |")
    print(f"\nload average at the end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
