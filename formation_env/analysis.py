"""Pictures of the registered variants (``formation-env render``)."""

from __future__ import annotations

from pathlib import Path

from .registration import make_config
from .variants import VARIANTS


def render_variants(out: str | Path, variants=None, seed: int = 0, steps: int | None = None) -> list[str]:
    """Roll the baseline out in each variant and save the last rendered frame as a PNG."""
    import imageio.v2 as imageio

    from baselines import PotentialFieldPolicy

    from .envs import FormationParallelEnv

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in variants or list(VARIANTS):
        cfg = make_config(name)
        if steps is not None:
            cfg = cfg.replace(max_cycles=steps)
        env = FormationParallelEnv(cfg, render_mode="rgb_array")
        pol = PotentialFieldPolicy(cfg)
        obs, _ = env.reset(seed=seed)
        frame = env.render()
        while env.agents:
            obs, *_ = env.step(pol.act(obs))
            if env.agents:
                frame = env.render() if env.world.cycles[0] % 50 == 0 else frame
        frame = env.render()
        path = out / f"{name}.png"
        imageio.imwrite(path, frame)
        env.close()
        paths.append(str(path))
    return paths
