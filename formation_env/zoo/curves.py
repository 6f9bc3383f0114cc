"""Learning curves of a zoo entry: its selection metric against agent-steps and wall time.

    python -m formation_env.zoo.curves zoo:Tracking/residual_smooth --out docs/entries

One PNG per entry (``<Variant>_<entry>.png``): every seed's evaluations (the episodes the
run selected on, at the model's settings) with the paper's controller, ``detour_policy`` and the entry's base
(if it has one) scored on the same episodes at the same settings as horizontal lines.
The selected evaluation of each seed is marked.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from . import find


def _recipe(entry, seed: str) -> dict:
    import yaml

    return yaml.safe_load((entry.folder(seed) / "recipe.yaml").read_text()) or {}


def reference_lines(entry, metric: str) -> dict[str, float]:
    """The paper's controller, detour_policy and the entry's base on the selection episodes, at the model's
    settings (on the variant the run was evaluated on: for an entry taken to another variant, its own)."""
    from ..benchmark.batch import run_episodes
    from ..benchmark.policies import load_policy
    from ..benchmark.splits import make_split
    from ..variants import make_config
    from .leaderboard import EntryBase, entry_base

    side = json.loads((entry.folder(entry.seeds[0]) / "model.json").read_text())
    settings = side["settings"]
    lo, hi = settings.get("selected_on") or [0, 10]
    variant = settings.get("variant") or entry.variant  # where the run evaluated (another, for a transfer)
    config = make_config(variant, **settings["overrides"])
    split = make_split(variant, hi)
    base = entry_base(entry)
    policies = {"paper's controller": lambda: load_policy("baseline", config),
                "detour_policy": lambda: load_policy("baselines.potential_field:detour_policy", config)}
    if base:
        policies["base alone"] = lambda: EntryBase(base)(config)
    out = {}
    for name, make in policies.items():
        vals = [e.metrics[metric] for e in run_episodes(config, make(), split.seeds[lo:hi],
                                                          split.policy_seeds[lo:hi], indices=range(lo, hi),
                                                          trajectories=False)]
        out[name] = float(np.nanmean(vals))
    return out


def plot_entry(spec: str, out_dir) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    entry, _ = find(spec.removeprefix("zoo:"))
    metric = _recipe(entry, entry.seeds[0]).get("best_metric", "final_distance_error")
    lines = reference_lines(entry, metric)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for seed, training in zip(entry.seeds, entry.training()):
        evals = training.get("evaluations") or []
        steps = np.array([e["timesteps"] for e in evals], float)
        wall = np.array([e.get("wall_time_s") or math.nan for e in evals], float)
        y = np.array([e["eval"].get(metric, math.nan) for e in evals], float)
        best = (training.get("best") or {}).get("timesteps")
        for ax, x in zip(axes, (steps / 1e6, wall / 60)):
            (line,) = ax.plot(x, y, marker="o", ms=3, label=seed)
            if best is not None and best in steps:
                k = int(np.flatnonzero(steps == best)[0])
                ax.plot(x[k], y[k], "*", ms=12, color=line.get_color())
    for ax in axes:
        for (name, v), style in zip(lines.items(), ("--", ":", "-.")):
            ax.axhline(v, ls=style, color="k", lw=1, label=name)
        ax.grid(alpha=0.3)
    axes[0].set_xlabel("agent-steps [M]")
    axes[1].set_xlabel("wall time [min]")
    axes[0].set_ylabel(metric)
    axes[1].legend(fontsize=8, loc="best")
    fig.suptitle(f"{entry.spec}: {metric} on the selection episodes (★ the selected evaluation)", fontsize=10)
    fig.tight_layout()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{entry.variant}_{entry.name}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("entries", nargs="+", help="zoo:<Variant>/<entry>")
    ap.add_argument("--out", default="docs/entries")
    args = ap.parse_args(argv)
    for spec in args.entries:
        print(plot_entry(spec, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
