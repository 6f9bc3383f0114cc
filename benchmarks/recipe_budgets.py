"""What each shipped recipe can train in 30 minutes on this machine: its design figure.

    python benchmarks/recipe_budgets.py [--steps 200000] [--write]

Each recipe in ``training/configs`` trains for ``--steps`` agent-steps with its own settings
(envs, batch, epochs, extractor, residual base, critic) and no evaluation, in a fresh temporary
run directory; the rate after the first rollout is its end-to-end agent-steps/s with torch on
one thread. The design figure is that rate x 1800 s: the agent-steps one run gets in 30 min on
one core (two runs side by side on 2 cores get about that each). ``--write`` puts the figure in
each recipe's header as ``# Design figure (30 min): ...``, replacing an older one.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from training.recipe import load_recipe  # noqa: E402
from training.train import train  # noqa: E402

CONFIGS = ROOT / "training" / "configs"
LINE = re.compile(r"^# Design figure \(30 min\):.*\n", re.M)


def rate(path: Path, steps: int) -> float:
    """End-to-end agent-steps/s of ``path``: two runs, one rollout and one rollout + ``steps``;
    the difference of their steps over the difference of their times (set-up taken out)."""
    recipe = load_recipe(path)
    n = int(recipe.n_envs) * recipe_agents(recipe)
    per_rollout = n * int(recipe.algo_kwargs.get("n_steps", 2048)) if recipe.algo == "ppo" else n * 64
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, total in enumerate((per_rollout, per_rollout + max(steps, 2 * per_rollout))):
            run = recipe.replace(total_timesteps=total, eval_freq=0, checkpoint_freq=0)
            t = time.perf_counter()
            train(run, Path(tmp) / f"run{k}", progress_bar=False)
            times.append((total, time.perf_counter() - t))
    (s0, t0), (s1, t1) = times
    return (s1 - s0) / max(t1 - t0, 1e-9)


def recipe_agents(recipe) -> int:
    from formation_env.registration import make_config

    return make_config(recipe.variant, **recipe.env_overrides).n_agents


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--write", action="store_true")
    ap.add_argument("recipes", nargs="*", help="recipe names (default: all shipped)")
    args = ap.parse_args(argv)
    paths = [CONFIGS / f"{r}.yaml" for r in args.recipes] or sorted(CONFIGS.glob("*.yaml"))
    print("| recipe | agent-steps/s | in 30 min |\n|---|---|---|")
    for p in paths:
        try:
            r = rate(p, args.steps)
        except Exception as exc:  # a recipe this machine cannot run now: say so, go on
            print(f"| {p.stem} | failed: {type(exc).__name__}: {exc} | |", flush=True)
            continue
        figure = r * 1800
        print(f"| {p.stem} | {r:,.0f} | {figure / 1e6:.1f} M |", flush=True)
        if args.write:
            text = LINE.sub("", p.read_text())
            line = (f"# Design figure (30 min): {figure / 1e6:.0f} M agent-steps in 30 min on one core "
                    f"({r / 1e3:.1f} k agent-steps/s end to end without evaluations, benchmarks/recipe_budgets.py, "
                    f"{time.strftime('%Y-%m-%d')}); "
                    f"total_timesteps is {load_recipe(p).total_timesteps / 1e6:g} M.\n")
            lines = text.splitlines(keepends=True)  # the line goes at the end of the header comments
            k = next((i for i, ln in enumerate(lines) if not ln.startswith("#")), len(lines))
            lines.insert(k, line)
            p.write_text("".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
