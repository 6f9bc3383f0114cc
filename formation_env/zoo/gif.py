"""A side-by-side replay: the same split episode under several policies, one panel each.

    python -m formation_env.zoo.gif --variant BlockedPath --policy baseline \\
        --policy zoo:BlockedPath/residual_ds/seed0 --episode 10 --out docs/blocked_path_learned.gif

Each policy acts in its own batch-of-one world reset with the split episode's
seed (at the settings the policy records, as the benchmark scores it); the
frames are drawn with :class:`~formation_env.rendering.Renderer` and put next
to each other with the policy's label above its panel.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def side_by_side(variant: str, specs: list, episode: int, out, n_frames: int = 80, fps: int = 15,
                 settings: dict | None = None) -> str:
    """Write the GIF/MP4 of split episode ``episode`` of ``variant`` under each of ``specs``; returns its path."""
    from ..benchmark.policies import load_policy, policy_label, recorded_settings
    from ..benchmark.settings import merge_overrides
    from ..benchmark.splits import make_split
    from ..core import FormationWorld, relabel_policy, reset_policy
    from ..registration import make_config
    from ..rendering import Renderer, save_animation

    split = make_split(variant, episode + 1)
    recorded = [recorded_settings(s) for s in specs]
    shared = next((dict(r.get("overrides") or {}) for r in recorded if r is not None), {})
    runs = []
    for spec, rec in zip(specs, recorded):
        overrides = merge_overrides(dict(rec.get("overrides") or {}) if rec is not None else shared, settings or {})
        cfg = make_config(variant, **overrides)
        policy = load_policy(spec, cfg, seed=int(split.policy_seeds[episode]))
        reset_policy(policy, int(split.policy_seeds[episode]))
        world = FormationWorld(cfg, 1, seed=int(split.seeds[episode]))
        world.reset()
        renderer = Renderer(cfg)
        renderer.ax.set_title(policy_label(spec), fontsize=9)  # before reset: part of the background
        runs.append((policy_label(spec), cfg, policy, world, renderer))
    horizon = max(cfg.max_cycles for _, cfg, *_ in runs)
    every = max(1, horizon // n_frames)
    frames = []
    for t in range(horizon + 1):
        if t:
            for _, cfg, policy, world, renderer in runs:
                if t <= cfg.max_cycles:
                    world.step(policy.act_batch(world.observe()))
                    if world.relabelled is not None:
                        relabel_policy(policy, world.relabelled)
                    renderer.record(world)
        else:
            for _, _, _, world, renderer in runs:
                renderer.reset(world)
        if t % every == 0 or t == horizon:
            panels = []
            for _, _, _, world, renderer in runs:
                panels.append(renderer.draw(world))
            h = min(p.shape[0] for p in panels)
            frames.append(np.concatenate([p[:h] for p in panels], axis=1))
    for *_, renderer in runs:
        renderer.close()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    return save_animation(frames, str(out), fps)


def main(argv=None) -> int:
    from ..cli import run_reporting_errors

    p = argparse.ArgumentParser(prog="python -m formation_env.zoo.gif", description=__doc__.splitlines()[0])
    p.add_argument("--variant", required=True)
    p.add_argument("--policy", action="append", required=True, help="repeatable: baseline, zoo:..., model.zip")
    p.add_argument("--episode", type=int, default=0, help="split episode index")
    p.add_argument("--frames", type=int, default=80)
    p.add_argument("--out", required=True, help=".gif (or .mp4 with the video extra)")
    p.add_argument("--debug", action="store_true")
    args = p.parse_args(argv)

    def run() -> int:
        print(side_by_side(args.variant, args.policy, args.episode, args.out, n_frames=args.frames))
        return 0

    return run_reporting_errors("formation_env.zoo.gif", args.debug, run)


if __name__ == "__main__":
    raise SystemExit(main())
