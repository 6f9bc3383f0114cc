"""What scoring costs: the batched episode runner against stepping alone and the per-episode path.

    python benchmarks/batched_scoring.py [--variants Tracking,...] [--episodes 50] [--repeats 2] [--skip-split]
                                         [--sb3 zoo:Tracking/residual_smooth] [--json out.json]

Three parts, each timed in this process (torch on one thread), nothing else running:

| part | what is timed |
|---|---|
| per variant | one policy row of the standard split (``--episodes``; 2 for the 1000-robot variants) scored as one batch (``run_episodes`` as the benchmark API calls it without an output folder: every metric and curve, no trajectory kept), the **bare cost** of the same rows (the same worlds stepped and the same policy called for the same decisions, nothing recorded or scored) and the ratio of the two (the target: ≤ 1.5) |
| the split | ``formation-env benchmark`` of the baseline on the variants with ≤ 24 robots (or ``--variants``), ``--workers 2``, batched and per episode (``--batch 1``, the path every evaluation took before), and the same command on one episode per row: the fixed cost (imports, process starts, plots) that neither path batches |
| an SB3 zoo entry | its seeds on its variant's held-out episodes at its settings, batched, per episode and on one episode (``--sb3``), from the command line and in this process through one warm shared pool (the leaderboard's way) |

The figures go to the performance page with the date, the commit and the machine.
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_NUM_THREADS", "1")


def _bare(config, policy, seeds, ends):
    """The rows of a batch stepped with the policy for as many decisions as their episodes took."""
    import numpy as np

    from formation_env.benchmark.batch import _actor
    from formation_env.core import FormationWorld

    world = FormationWorld(config, len(seeds), row_seeds=seeds)
    world.reset()
    act, _ = _actor(policy, [None] * len(seeds))
    T = int(max(ends))
    obs = world.observe()
    for _ in range(T):
        action = act(obs)
        world.step(np.clip(action, -1, 1))
        obs = world.observe()


def per_variant(variants, episodes, repeats=2):
    from baselines import PotentialFieldPolicy
    from formation_env.benchmark.batch import run_episodes
    from formation_env.benchmark.splits import make_split
    from formation_env.registration import make_config

    rows = []
    for v in variants:
        cfg = make_config(v)
        # The 1000 robots: 2 episodes (each runs alone within the memory budget, so the ratio
        # of 10 is that of 2), the rest ``episodes``.
        n = 2 if "HugeSwarm" in v else episodes
        split = make_split(v, n)
        seeds, pseeds = [int(s) for s in split.seeds[:n]], [int(s) for s in split.policy_seeds[:n]]
        run_episodes(cfg.replace(max_cycles=5), PotentialFieldPolicy(cfg), seeds[:2], pseeds[:2])  # warm
        scored = bare = float("inf")
        for _ in range(1 if cfg.n_agents >= 128 else repeats):  # the swarms: one run each
            t = time.perf_counter()
            res = run_episodes(cfg, PotentialFieldPolicy(cfg), seeds, pseeds, trajectories=False)
            scored = min(scored, time.perf_counter() - t)
            ends = [round(e.metrics["duration"] / cfg.decision_dt) for e in res]
            t = time.perf_counter()
            _bare(cfg, PotentialFieldPolicy(cfg), seeds, ends)
            bare = min(bare, time.perf_counter() - t)
        rows.append({"variant": v, "episodes": n, "robots": cfg.n_agents, "scored_s": scored, "bare_s": bare,
                     "ratio": scored / bare})
        print(f"| {v} | {n} | {cfg.n_agents} | {scored:.2f} | {bare:.2f} | {scored / bare:.2f} |", flush=True)
    return rows


def _same(a, b) -> bool:
    """Whether two runs' episodes have the same metrics, bit for bit (NaN equal to NaN)."""
    key = lambda eps: [(e["policy"], e["variant"], e["index"], json.dumps(e["metrics"], sort_keys=True))  # noqa: E731
                       for e in eps]
    return sorted(key(a)) == sorted(key(b))


def _cli(args):
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "formation_env", *args, "--no-progress"], cwd=ROOT,
                       capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    if r.returncode != 0:
        raise SystemExit(r.stderr[-2000:])
    return time.perf_counter() - t


def batched_and_single(args, out: Path, name: str):
    """``formation-env benchmark ARGS`` batched and with ``--batch 1``: (batched [s], per episode [s],
    whether every episode's metrics are equal, the fixed cost [s]: the same command with one
    episode per row, its imports, process starts and plots, which neither path can batch)."""
    batched = _cli([*args, "--out", str(out / f"{name}_batched")])
    single = _cli([*args, "--batch", "1", "--out", str(out / f"{name}_single")])
    a, b = (json.loads((out / f"{name}_{k}" / "episodes.json").read_text())["episodes"]
            for k in ("batched", "single"))
    one = list(args)
    if "--episodes" in one:
        one[one.index("--episodes") + 1] = "1"
    else:
        one += ["--episodes", "1"]
    fixed = _cli([*one, "--out", str(out / f"{name}_one")])
    return batched, single, _same(a, b), fixed


def _line(batched, single, fixed) -> str:
    beyond = f"{(single - fixed) / (batched - fixed):.1f}x" if batched > fixed else "batched within it"
    return (f"batched {batched:.1f} s, per episode {single:.1f} s, {single / batched:.1f}x; one episode per row "
            f"{fixed:.1f} s (beyond it: {single - fixed:.1f} s against {batched - fixed:.1f} s, {beyond})")


def split_runs(variants, out):
    batched, single, same, fixed = batched_and_single(
        ["benchmark", "--policy", "baseline", "--variants", ",".join(variants), "--workers", "2"], out, "split")
    print(f"the split ({len(variants)} variants, 2 workers): {_line(batched, single, fixed)}; every episode's "
          f"metrics equal: {same}", flush=True)
    return {"variants": variants, "batched_s": batched, "per_episode_s": single, "speedup": single / batched,
            "identical": same, "one_episode_s": fixed}


def sb3_runs(entry, out):
    from formation_env.zoo import find
    from formation_env.zoo.leaderboard import held_out_start

    e, _ = find(entry.removeprefix("zoo:"))
    batched, single, same, fixed = batched_and_single(
        ["benchmark", "--policy", entry, "--variants", e.variant, "--start", str(held_out_start(e)),
         "--episodes", "50", "--workers", "2"], out, "sb3")
    print(f"{entry} ({len(e.seeds)} seeds + baseline, 50 held-out episodes, 2 workers): "
          f"{_line(batched, single, fixed)}; equal: {same}", flush=True)
    return {"entry": entry, "batched_s": batched, "per_episode_s": single, "speedup": single / batched,
            "identical": same, "one_episode_s": fixed}


def sb3_warm(entry):
    """``entry`` scored in this process through one shared pool of 2 workers, after a first call
    that imported torch and loaded the models in them (what the leaderboard does for its entries):
    the same episodes batched and per episode (``batch=1``), without the fixed cost of a command."""
    from formation_env.benchmark import benchmark
    from formation_env.benchmark.api import shared_pool
    from formation_env.zoo import find
    from formation_env.zoo.leaderboard import held_out_start

    e, _ = find(entry.removeprefix("zoo:"))
    kw = dict(variants=[e.variant], start=held_out_start(e), workers=2, progress=False)
    with shared_pool(2):
        benchmark(entry, episodes=2, **kw)  # warm: the workers import torch and load the models
        t = time.perf_counter()
        a = benchmark(entry, episodes=50, **kw)
        batched = time.perf_counter() - t
        t = time.perf_counter()
        b = benchmark(entry, episodes=50, batch=1, **kw)
        single = time.perf_counter() - t
    same = _same(*([{"policy": x.policy, "variant": x.variant, "index": x.index, "metrics": x.metrics}
                     for x in r.episodes] for r in (a, b)))
    print(f"{entry} in a warm process (shared pool of 2): batched {batched:.1f} s, per episode {single:.1f} s, "
          f"{single / batched:.1f}x; equal: {same}", flush=True)
    return {"entry": entry, "batched_s": batched, "per_episode_s": single, "speedup": single / batched,
            "identical": same}


def eval_share(entry):
    """The training evaluation callback's cost for ``entry``'s recipe: ``evaluate`` of one of its
    models on the recipe's eval episodes at its settings, batched and per episode (as before), and
    the share of a training run's wall time that is, from the recipe's eval_freq and design rate."""
    import re

    from formation_env.benchmark.episode import run_episode
    from formation_env.benchmark.policies import load_policy
    from formation_env.benchmark.splits import make_split
    from formation_env.registration import make_config
    from formation_env.zoo import find
    from training.evaluate import evaluate

    e, _ = find(entry.removeprefix("zoo:"))
    folder = e.folder(e.seeds[0])
    side = json.loads((folder / "model.json").read_text())
    import yaml

    recipe = yaml.safe_load((folder / "recipe.yaml").read_text())
    cfg = make_config(e.variant, **side["settings"]["overrides"])
    policy = load_policy(f"zoo:{e.variant}/{e.name}/{e.seeds[0]}", cfg)
    n = int(recipe.get("eval_episodes", 5))
    t = time.perf_counter()
    evaluate(policy, cfg, n)
    batched = time.perf_counter() - t
    split = make_split(e.variant, n)
    t = time.perf_counter()
    for k in range(n):
        run_episode(cfg, policy, int(split.seeds[k]), int(split.policy_seeds[k]), index=k)
    single = time.perf_counter() - t
    header = (ROOT / "training" / "configs" / f"{e.name}_{re.sub(r'(?<!^)(?=[A-Z])', '_', e.variant).lower()}.yaml")
    rate = None
    if header.is_file():
        m = re.search(r"\(([\d.]+) k agent-steps/s", header.read_text())
        rate = float(m.group(1)) * 1e3 if m else None
    freq = int(recipe.get("eval_freq", 0))
    out = {"entry": entry, "episodes": n, "batched_s": batched, "per_episode_s": single}
    line = f"evaluation of {entry} ({n} episodes): batched {batched:.1f} s, per episode {single:.1f} s"
    if rate and freq:
        train = freq / rate
        out.update(share_before=single / (single + train), share_after=batched / (batched + train))
        line += (f"; every {freq / 1e6:g} M agent-steps ({train:.0f} s of training at {rate / 1e3:g} k/s): "
                 f"{100 * out['share_before']:.0f} % of the run's wall time before, {100 * out['share_after']:.0f} % now")
    print(line, flush=True)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variants", default=None, help="comma-separated (default: every variant)")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--repeats", type=int, default=2, help="runs of each variant up to 24 robots, the fastest kept")
    p.add_argument("--skip-split", action="store_true", help="no split run (the SB3 part runs unless --sb3 '')")
    p.add_argument("--sb3", default="zoo:Tracking/residual_smooth", help="a zoo entry ('' to skip)")
    p.add_argument("--out", default="results/batched_scoring")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from formation_env.registration import make_config
    from formation_env.variants import VARIANTS

    variants = args.variants.split(",") if args.variants else sorted(VARIANTS)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    print(f"{time.strftime('%Y-%m-%d')}, commit {commit}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    print("| variant | episodes | robots | scored [s] | bare [s] | ratio |\n|---|---|---|---|---|---|")
    report = {"commit": commit, "date": time.strftime("%Y-%m-%d"), "per_variant": per_variant(variants, args.episodes, args.repeats)}
    out = ROOT / args.out
    out.mkdir(parents=True, exist_ok=True)
    if not args.skip_split:
        small = [v for v in variants if make_config(v).n_agents <= 24]
        report["split"] = split_runs(small, out)
    if args.sb3:
        report["sb3"] = sb3_runs(args.sb3, out)
        report["sb3_warm"] = sb3_warm(args.sb3)
        report["eval_callback"] = eval_share(args.sb3)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
