"""The deep-sets features extractor (``extractors.py``): acting without obstacles skips ψ exactly."""

import numpy as np
import pytest

from formation_env.core import FormationWorld
from formation_env.registration import make_config

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")


def _extractor(cfg):
    import gymnasium as gym

    from formation_env.benchmark.extractors import extractor_class, layout_kwargs

    D = FormationWorld(cfg).obs_dim
    space = gym.spaces.Box(-np.inf, np.inf, (D,), np.float32)
    torch.manual_seed(0)
    ext = extractor_class("formation")(space, layout=layout_kwargs(cfg), robot_radius=cfg.robot_radius)
    with torch.no_grad():  # weights away from their initial values, ψ's biases included
        for p in ext.parameters():
            p.add_(0.2 * torch.randn_like(p))
    return ext


@pytest.mark.parametrize("variant", ["Tracking", "ObstacleTracking"])
def test_acting_gives_the_features_of_the_full_pass(variant):
    """Without gradients, a batch with no valid obstacle slot pools every slot to −1 without
    running ψ; the features equal, bit for bit, those of the full pass (with gradients), and a
    batch with obstacles in sight takes the full pass either way."""
    cfg = make_config(variant, max_cycles=5)
    ext = _extractor(cfg)
    world = FormationWorld(cfg, 3, seed=2)
    # Around (3, 0): below the Π of ObstacleTracking, within sensing range of it.
    poses = np.column_stack([3.0 + 0.4 * np.arange(6) - 1.0, np.zeros(6), np.zeros(6)])
    world.reset(options={"initial_poses": poses})
    obs = torch.as_tensor(world.observe().reshape(-1, world.obs_dim))
    valid = ext.field(obs, "obstacles").reshape(obs.shape[0], -1, 3)[..., 2]
    assert bool((valid > 0.5).any()) == (variant != "Tracking")
    full = ext(obs).detach()
    calls = []
    ext.psi.register_forward_hook(lambda module, args, out: calls.append(1))
    with torch.no_grad():
        acting = ext(obs)
    assert torch.equal(full, acting)
    assert bool(calls) == (variant != "Tracking")  # ψ skipped only where no slot is valid
    if variant == "Tracking":
        hidden = ext.psi[-2].out_features
        assert torch.equal(acting[:, 2 * hidden:3 * hidden], torch.full((obs.shape[0], hidden), -1.0))
