"""Soak test (not a CI test): many env steps over every variant under random and baseline policies.

    python benchmarks/soak.py                  # 10^6 ParallelEnv steps in all
    python benchmarks/soak.py --steps 20000    # a short run

Every step is checked: observations finite and inside their space, rewards
finite, no warning of any kind (warnings are errors here). The resident memory
is sampled after each (variant, policy) block; the script fails if it grows by
more than ``--max-growth-mb`` between the first block and the last. Prints a
table and writes JSON (``--out``).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import formation_env  # noqa: E402
from baselines import PotentialFieldPolicy, RandomPolicy  # noqa: E402


def rss_mb() -> float:
    """Current resident set size [MiB] (Linux /proc; falls back to the peak)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * resource.getpagesize() / 2**20
    except OSError:  # pragma: no cover
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def soak_block(variant: str, policy_name: str, steps: int, seed: int) -> dict:
    env = formation_env.make_parallel(variant)
    space = env.observation_space(env.possible_agents[0])
    low, high = space.low, space.high
    pol = PotentialFieldPolicy(env) if policy_name == "baseline" else RandomPolicy(env, seed=seed)
    done_steps, episodes, bad = 0, 0, 0
    while done_steps < steps:
        obs, _ = env.reset(seed=seed + episodes)
        pol.reset()
        episodes += 1
        while env.agents and done_steps < steps:
            obs, rew, *_ = env.step(pol.act(obs))
            done_steps += 1
            arr = np.stack(list(obs.values()))
            if not (np.all(np.isfinite(arr)) and np.all(arr >= low) and np.all(arr <= high)):
                bad += 1
            if not all(np.isfinite(r) for r in rew.values()):
                bad += 1
    env.close()
    return {"variant": variant, "policy": policy_name, "steps": done_steps, "episodes": episodes,
            "bad_steps": bad, "rss_mb": rss_mb()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="env steps in all")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-growth-mb", type=float, default=50.0)
    ap.add_argument("--out", default="results/soak.json")
    args = ap.parse_args(argv)
    warnings.simplefilter("error")
    np.seterr(all="raise")  # any float overflow/invalid operation is an error too
    blocks = [(v, p) for v in formation_env.VARIANTS for p in ("random", "baseline")]
    per = max(1, args.steps // len(blocks))
    rows, t0 = [], time.perf_counter()
    for k, (v, p) in enumerate(blocks):
        rows.append(soak_block(v, p, per, args.seed + 1000 * k))
        r = rows[-1]
        print(f"{v:26s} {p:8s} steps {r['steps']:8d} episodes {r['episodes']:4d} bad {r['bad_steps']} "
              f"rss {r['rss_mb']:.1f} MiB  ({time.perf_counter() - t0:.0f} s)", flush=True)
    total = sum(r["steps"] for r in rows)
    bad = sum(r["bad_steps"] for r in rows)
    growth = rows[-1]["rss_mb"] - rows[0]["rss_mb"]
    summary = {"total_steps": total, "bad_steps": bad, "warnings": 0, "rss_first_mb": rows[0]["rss_mb"],
               "rss_last_mb": rows[-1]["rss_mb"], "rss_growth_mb": growth,
               "seconds": time.perf_counter() - t0, "blocks": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(summary, indent=1))
    print(f"\n{total} steps, {bad} bad steps, no warnings, RSS {rows[0]['rss_mb']:.1f} → "
          f"{rows[-1]['rss_mb']:.1f} MiB (growth {growth:+.1f} MiB) in {summary['seconds']:.0f} s")
    return 0 if bad == 0 and growth <= args.max_growth_mb else 1


if __name__ == "__main__":
    sys.exit(main())
