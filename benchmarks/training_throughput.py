"""Training throughput: the native FormationVecEnv against the SuperSuit path, in one process.

For the same variant, worlds and PPO settings, it measures

| column | meaning |
|---|---|
| env steps/s (no policy) | rows·steps per second of ``env.step`` with fixed random actions |
| PPO env steps/s | ``model.learn(T)`` timesteps per second (rollouts + updates) |

Both paths are run alternately ``--repeats`` times in the same process
(torch 1 thread) and the best run of each is reported, so a load spike from
another process hurts both alike.

    python benchmarks/training_throughput.py                # OrientedAggregation, 16 worlds
    python benchmarks/training_throughput.py --variant ObstacleTracking --n-envs 8
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _make(path: str, variant: str, n_envs: int, overrides: dict):
    from formation_env.vector import FormationVecEnv, make_supersuit_vec_env

    if path == "native":
        return FormationVecEnv(variant, n_envs, seed=0, **overrides)
    return make_supersuit_vec_env(variant, n_envs, seed=0, **overrides)


def env_rate(path, variant, n_envs, overrides, steps) -> float:
    import numpy as np

    env = _make(path, variant, n_envs, overrides)
    env.reset()
    act = np.random.default_rng(0).uniform(-1, 1, (steps, env.num_envs, 2)).astype(np.float32)
    t = time.perf_counter()
    for k in range(steps):
        env.step(act[k])
    return steps * env.num_envs / (time.perf_counter() - t)


def ppo_rate(path, variant, n_envs, overrides, timesteps) -> float:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    env = VecMonitor(_make(path, variant, n_envs, overrides))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64 * env.num_envs // 4, n_epochs=5,
                policy_kwargs={"net_arch": [64, 64]}, seed=0, device="cpu", verbose=0)
    t = time.perf_counter()
    model.learn(timesteps)
    return model.num_timesteps / (time.perf_counter() - t)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", default="OrientedAggregation")
    parser.add_argument("--n-envs", type=int, default=16, help="worlds (rows = worlds · N)")
    parser.add_argument("--substeps", type=int, default=10)
    parser.add_argument("--max-cycles", type=int, default=250)
    parser.add_argument("--env-steps", type=int, default=1000, help="batch steps for the no-policy rate")
    parser.add_argument("--ppo-timesteps", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json", help="also write the results here")
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    overrides = {"substeps": args.substeps, "max_cycles": args.max_cycles}
    best = {p: {"env": 0.0, "ppo": 0.0} for p in ("native", "supersuit")}
    for _ in range(args.repeats):
        for p in best:
            best[p]["env"] = max(best[p]["env"], env_rate(p, args.variant, args.n_envs, overrides, args.env_steps))
            best[p]["ppo"] = max(best[p]["ppo"], ppo_rate(p, args.variant, args.n_envs, overrides,
                                                          args.ppo_timesteps))
    print(f"{args.variant}, {args.n_envs} worlds, substeps {args.substeps}; {os.cpu_count()} CPUs "
          f"({platform.processor() or platform.machine()}), torch 1 thread, best of {args.repeats}\n")
    print("| path | env steps/s (no policy) | PPO env steps/s |")
    print("|---|---|---|")
    for p, r in best.items():
        print(f"| {p} | {r['env']:,.0f} | {r['ppo']:,.0f} |")
    print(f"\nnative / supersuit: env {best['native']['env'] / best['supersuit']['env']:.1f}x, "
          f"PPO {best['native']['ppo'] / best['supersuit']['ppo']:.1f}x")
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "results": best}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
