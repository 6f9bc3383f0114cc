"""ParallelEnv step time of every registered variant, here and (optionally) in another checkout.

    python benchmarks/variant_steps.py [--against ../old-checkout] [--rounds 2] [--clock cpu]

Each checkout is timed in its own fresh interpreter (``sys.path`` pointing at it), the
two alternating ``--rounds`` times so that both see the same machine; a variant's figure
is the best of its rounds (µs per ``step()`` of one env, cycling 8 random joint actions,
resets included). ``--against`` is how the README compares with an earlier version, e.g.
``git worktree add ../old <commit>`` then ``--against ../old``. ``--clock cpu`` times the
thread's CPU time instead of the wall clock: on a loaded host it leaves out the time the
process waited for a core (not the slowdown of sharing caches with the other load).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
clock = time.thread_time if sys.argv[2] == "cpu" else time.perf_counter
import numpy as np
import formation_env
from formation_env.envs.parallel import FormationParallelEnv
from formation_env.variants import VARIANTS
out = {}
for name in sorted(VARIANTS):
    env = FormationParallelEnv(formation_env.make_config(name))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.possible_agents} for _ in range(8)]
    def run(n):
        for i in range(n):
            if not env.agents:
                env.reset()
            env.step(acts[i % 8])
    run(300)
    best = float("inf")
    for _ in range(7):
        t0 = clock()
        run(1000)
        best = min(best, (clock() - t0) / 1000)
    out[name] = best * 1e6
print(json.dumps(out))
"""


def time_checkout(path: Path, clock: str = "wall") -> dict[str, float]:
    env = dict(os.environ, OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-c", _CHILD, str(path), clock], capture_output=True, text=True,
                       env=env, cwd=str(path), check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", type=Path, default=None, help="another checkout to time alongside")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="wall clock (default) or the thread's CPU time")
    args = ap.parse_args(argv)
    repos = [ROOT] + ([args.against.resolve()] if args.against else [])
    best = {r: {} for r in repos}
    for _ in range(max(1, args.rounds)):
        for r in repos:
            for k, v in time_checkout(r, args.clock).items():
                best[r][k] = min(v, best[r].get(k, float("inf")))
    here = best[ROOT]
    fastest_then = min(best[repos[-1]].values()) if args.against else None
    head = "| variant | this checkout [µs] |" + (" against [µs] | ratio | vs the fastest there |" if args.against else "")
    print(head)
    print("|---|---|" + ("---|---|---|" if args.against else ""))
    for k in sorted(here):
        row = f"| {k} | {here[k]:.1f} |"
        if args.against and k in best[repos[-1]]:
            then = best[repos[-1]][k]
            row += f" {then:.1f} | {here[k] / then:.2f} | {here[k] / fastest_then:.2f} |"
        print(row)
    print(f"\nload average {os.getloadavg()[0]:.2f}; best of {args.rounds} rounds per checkout; "
          f"{args.clock} clock")
    return 0


if __name__ == "__main__":
    sys.exit(main())
