"""The batched TorchRL env against TorchRL's PettingZooWrapper path and VMAS, in one process.

    python benchmarks/torchrl_envs.py [--n-envs 32] [--frames 20000] [--mappo-frames 40000]

Two groups, each at the same number of envs B, torch on one thread:

* ``collection``: a ``SyncDataCollector`` with a random policy, frames/s (one frame: one world
  step, every robot acting), for ``FormationTorchEnv`` (B worlds in one), a ``SerialEnv`` of B
  ``PettingZooWrapper`` envs (what BenchMARL built before) and VMAS ``navigation`` (B envs,
  its 3 agents by default, ``--vmas-agents`` to change);
* ``mappo``: BenchMARL MAPPO end to end (collection and training) on the same three, the same
  hyperparameters (``formation_env.integrations.benchmarl.build``'s, MLP 256 x 256, one pass
  over each batch); frames/s.

Ratios are to the ``PettingZooWrapper`` path of the same group. Needs the ``benchmarl`` and
``compare`` extras (``make test-integrations`` builds such a venv).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import torch


def collect_rate(make_env, frames: int, n_envs: int) -> float:
    from torchrl.collectors import SyncDataCollector

    env = make_env()
    col = SyncDataCollector(env, None, frames_per_batch=n_envs * 50, total_frames=frames, device="cpu")
    it = iter(col)
    next(it)  # warm-up batch (compilation, first resets)
    t, n = time.perf_counter(), 0
    for td in it:
        n += td.numel()
    dt = time.perf_counter() - t
    col.shutdown()
    return n / dt


def ours(n_envs, variant):
    from formation_env.integrations.torchrl_env import FormationTorchEnv

    return lambda: FormationTorchEnv(variant, num_envs=n_envs, seed=0, max_cycles=100)


def wrapper(n_envs, variant):
    from torchrl.envs import PettingZooWrapper, SerialEnv

    from formation_env import make_parallel

    return lambda: SerialEnv(n_envs, lambda: PettingZooWrapper(make_parallel(variant, max_cycles=100),
                                                               return_state=True, seed=0))


def vmas_env(n_envs, agents):
    from torchrl.envs.libs.vmas import VmasEnv

    return lambda: VmasEnv("navigation", num_envs=n_envs, continuous_actions=True, max_steps=100, seed=0,
                           device="cpu", n_agents=agents)


def mappo_rate(kind: str, n_envs: int, frames: int, variant: str, agents: int) -> float:
    """BenchMARL MAPPO frames/s end to end (its logs go to a temporary folder, removed after)."""
    import shutil
    import tempfile

    out = tempfile.mkdtemp(prefix="torchrl_envs_")
    try:
        return _mappo_rate(kind, n_envs, frames, variant, agents, out)
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _mappo_rate(kind: str, n_envs: int, frames: int, variant: str, agents: int, out: str) -> float:
    from formation_env.integrations.benchmarl import build

    if kind == "vmas":
        from benchmarl.environments import VmasTask

        experiment, _ = build("mappo", variant, frames=frames, max_cycles=100, n_envs=n_envs,
                              minibatch=n_envs * 100, minibatch_iters=1, out=out)
        task = VmasTask.NAVIGATION.get_from_yaml()
        task.config.update({"max_steps": 100, "n_agents": agents})
        from benchmarl.experiment import Experiment

        experiment = Experiment(task=task, algorithm_config=experiment.algorithm_config,
                                model_config=experiment.model_config,
                                critic_model_config=experiment.critic_model_config, seed=0,
                                config=experiment.config)
    else:
        experiment, _ = build("mappo", variant, frames=frames, max_cycles=100, n_envs=n_envs,
                              minibatch=n_envs * 100, minibatch_iters=1, out=out,
                              env="pettingzoo" if kind == "wrapper" else "batched")
    t = time.perf_counter()
    experiment.run()
    return frames / (time.perf_counter() - t)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-envs", type=int, default=32)
    ap.add_argument("--frames", type=int, default=20000, help="collection frames per env kind")
    ap.add_argument("--mappo-frames", type=int, default=32000, help="MAPPO frames per env kind (0: skip)")
    ap.add_argument("--variant", default="Tracking")
    ap.add_argument("--vmas-agents", type=int, default=6, help="VMAS navigation's agents (our variants have 6)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    B = args.n_envs
    rows = []
    kinds = {"formation-env FormationTorchEnv": ours(B, args.variant),
             "formation-env via PettingZooWrapper + SerialEnv": wrapper(B, args.variant),
             f"VMAS navigation ({args.vmas_agents} agents)": vmas_env(B, args.vmas_agents)}
    coll = {name: collect_rate(make, args.frames, B) for name, make in kinds.items()}
    base = coll["formation-env via PettingZooWrapper + SerialEnv"]
    for name, r in coll.items():
        rows.append(("collection", name, r, r / base))
    if args.mappo_frames:
        mk = {"formation-env FormationTorchEnv": "ours", "formation-env via PettingZooWrapper + SerialEnv": "wrapper",
              f"VMAS navigation ({args.vmas_agents} agents)": "vmas"}
        rates = {name: mappo_rate(kind, B, args.mappo_frames, args.variant, args.vmas_agents)
                 for name, kind in mk.items()}
        base = rates["formation-env via PettingZooWrapper + SerialEnv"]
        rows += [("mappo", name, r, r / base) for name, r in rates.items()]
    print(f"| group | env (B = {B}) | frames/s | ratio to the PettingZooWrapper path |")
    print("|---|---|---|---|")
    for group, name, r, ratio in rows:
        print(f"| {group} | {name} | {r:,.0f} | {ratio:.2f}x |")
    import torchrl
    print(json.dumps({"machine": platform.processor() or platform.machine(), "torch": torch.__version__,
                      "torchrl": torchrl.__version__, "n_envs": B, "variant": args.variant}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
