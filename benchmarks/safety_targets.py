"""The CBF safety filter's targets, measured on the standard splits (50 episodes, 10 for the 1000 robots).

    python benchmarks/safety_targets.py [--part paper|swarms|all] [--out results/safety]

| part | rows |
|---|---|
| paper | the paper's controller on the paper's 6-robot variants, unfiltered and through the filter (``--safety cbf``): contact onsets, final distance and mean tracking error (ratio filtered / unfiltered), success, how often the filter intervened |
| swarms | ``swarm_policy`` on LargeSwarm / HugeSwarm (labelled, unfiltered: today's) and on their unlabelled versions through the filter: contact onsets per episode, edge (distance) error ≤ 0.1 m, success |

Each row runs ``formation-env benchmark`` (batched, 2 workers); the table is printed with the
date, the commit and the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SWARM = "baselines.potential_field:swarm_policy"


def run(out: Path, policy: str, variants: str, episodes: int, safety: bool) -> list[dict]:
    args = [sys.executable, "-m", "formation_env", "benchmark", "--policy", policy, "--variants", variants,
            "--episodes", str(episodes), "--workers", "2", "--no-progress", "--out", str(out)]
    if safety:
        args += ["--safety", "cbf"]
    t = time.perf_counter()
    r = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    if r.returncode != 0:
        raise SystemExit(r.stderr[-2000:])
    print(f"  ({policy} on {variants}{' + cbf' if safety else ''}: {time.perf_counter() - t:.0f} s)", flush=True)
    return json.loads((out / "episodes.json").read_text())["episodes"]


def by_variant(eps):
    out = {}
    for e in eps:
        out.setdefault(e["variant"], []).append(e["metrics"])
    return out


def mean(rows, k):
    vals = np.array([r[k] for r in rows], float)
    return float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")


def paper(out: Path):
    plain = by_variant(run(out / "plain", "baseline", "paper", 50, False))
    cbf = by_variant(run(out / "cbf", "baseline", "paper", 50, True))
    print("| variant | contact onsets (50 episodes): unfiltered → filtered | final distance error [m] (ratio) "
          "| mean tracking error [m] (ratio) | success | filter intervened | relaxed |")
    print("|---|---|---|---|---|---|---|")
    for v in plain:
        p, c = plain[v], cbf[v]
        onsets = lambda rows: int(sum(r["agent_collisions"] + r["obstacle_collisions"] for r in rows))  # noqa: E731
        fde = (mean(p, "final_distance_error"), mean(c, "final_distance_error"))
        trk = (mean(p, "mean_tracking_error"), mean(c, "mean_tracking_error"))
        tr = "—" if not np.isfinite(trk[0]) else f"{trk[0]:.4f} → {trk[1]:.4f} ({trk[1] / trk[0]:.2f}x)"
        print(f"| {v} | {onsets(p)} → {onsets(c)} | {fde[0]:.4f} → {fde[1]:.4f} ({fde[1] / fde[0]:.2f}x) | {tr} "
              f"| {mean(p, 'success'):.2f} → {mean(c, 'success'):.2f} | {100 * mean(c, 'safety_interventions'):.1f} % "
              f"| {mean(c, 'safety_relaxed'):.1f} |", flush=True)


def swarms(out: Path):
    rows = [("LargeSwarm", 50, False), ("UnlabelledLargeSwarm", 50, True), ("HugeSwarm", 10, False),
            ("UnlabelledHugeSwarm", 10, True)]
    print("| variant | policy | episodes | contact onsets per episode | distance error ≤ 0.1 m | success |")
    print("|---|---|---|---|---|---|")
    for v, n, safety in rows:
        eps = by_variant(run(out / v, SWARM, v, n, safety))[v]
        ok = np.mean([r["final_distance_error"] <= 0.1 for r in eps])
        print(f"| {v} | swarm_policy{' + cbf' if safety else ''} | {n} | {mean(eps, 'agent_collisions'):.1f} "
              f"| {ok:.2f} | {mean(eps, 'success'):.2f} |", flush=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", choices=["paper", "swarms", "all"], default="all")
    p.add_argument("--out", default="results/safety")
    args = p.parse_args(argv)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    print(f"{time.strftime('%Y-%m-%d')}, commit {commit}, {platform.machine()}, {os.cpu_count()} cores")
    out = ROOT / args.out
    if args.part in ("paper", "all"):
        paper(out)
    if args.part in ("swarms", "all"):
        swarms(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
