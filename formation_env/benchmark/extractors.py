"""Features extractors for SB3 policies that the benchmark's safe loader can rebuild by name.

A policy's ``policy_kwargs`` may name one of :data:`EXTRACTORS` as
``features_extractor_class`` (a string, in the sidecar and the recipe); its
``features_extractor_kwargs`` are plain JSON. The loader resolves the name
here, so no pickled class is ever read.

**``"formation"``: robot-centric deep sets.** The flat observation of one
robot (layout: :class:`~formation_env.core.ObservationLayout`) is split into
fields, the vectors turned into the robot's own frame (x ahead, y left), and
the other robots and the obstacle slots each pass through a small shared MLP
and are pooled (mean and max over robots, max over valid obstacle slots):

| part | per item | pooled |
|---|---|---|
| other robot j | unit bearing (2), log(1 + d_ij), d_ij − δ_ij (clipped to ±2 m), exp(−(d_ij − 2r) / 0.1 m), δ_ij > 0; with a ``velocities`` field (``observe_velocities``) also v_j − v_i in the own frame (2) and the closing speed −u_ij · (v_j − v_i) [m/s] | mean ‖ max of φ (``hidden``) |
| nearby robot j (with a ``nearby`` field: ``observe_nearby``) | unit bearing (2), log(1 + d_ij), exp(−(d_ij − 2r) / 0.1 m); with ``nearby_velocities`` also v_j − v_i in the own frame (2) and the closing speed | mean ‖ max of χ (``hidden``) |
| obstacle slot k | unit bearing (2), log(1 + d_k), exp(−(d_k − r) / 0.1 m), valid | max over valid slots of ψ (``hidden``) |
| own | heading (cos, sin), last command over its bound (v / v_limit, ω / ω_limit), leader and goal in the own frame (unit bearing, log(1 + distance)), cos / sin of the desired bearing, θ_ref − θ as (cos, sin) and whether θ_ref is set, is_leader | as is |

d_ij is the distance to robot j [m], δ_ij its desired distance, r the robot
radius [m]. Nothing depends on the number or the order of the other robots,
so the same weights act for any N (issue: swarm transfer) and any neighbour
slot order. With a ``valid`` observation field (formation graphs, lossy
communication) padded and dropped-out slots are left out of the pooling.
``hidden`` (default 32) is the width of φ and ψ.
"""

from __future__ import annotations

import math

import numpy as np

from ..core import ObservationLayout

EXTRACTOR_KWARGS = ("layout", "n_agents", "obstacle_slots", "neighbours", "robot_radius", "command_scale", "hidden")
# The kwargs that describe the observation layout: set from the variant a model acts in.
LAYOUT_KWARGS = ("layout", "n_agents", "obstacle_slots", "neighbours")


def _formation_class():
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from torch import nn

    def mlp(n_in: int, hidden: int) -> nn.Module:
        return nn.Sequential(nn.Linear(n_in, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh())

    def polar(v):
        d = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
        return v / d.clamp_min(1e-6), d

    class FormationFeatures(BaseFeaturesExtractor):
        """Robot-centric deep-sets features (see the module docs)."""

        def __init__(self, observation_space, layout: dict | None = None, n_agents: int | None = None,
                     obstacle_slots: int | None = None, neighbours: int | None = None,
                     robot_radius: float = 0.1, command_scale=(1.0, 1.0), hidden: int = 32):
            if layout is None:  # the flat form of the first models
                layout = {"n_agents": n_agents, "obstacle_slots": obstacle_slots, "neighbours": neighbours}
            self.layout = ObservationLayout(**layout)
            n_own = 16
            self.nearby = "nearby" in self.layout.slices
            n_near = 2 * hidden if self.nearby else 0
            super().__init__(observation_space, features_dim=2 * hidden + hidden + n_own + n_near)
            self.r = float(robot_radius)
            self.register_buffer("cmd_scale", torch.as_tensor([float(x) for x in command_scale]), persistent=False)
            self.velocities = "velocities" in self.layout.slices
            self.phi = mlp(9 if self.velocities else 6, hidden)
            self.psi = mlp(5, hidden)
            if self.nearby:
                self.near_velocities = "nearby_velocities" in self.layout.slices
                self.chi = mlp(7 if self.near_velocities else 4, hidden)
            self.slices = self.layout.slices

        def field(self, obs, name):
            s = self.slices[name]
            return obs[..., s.start:s.stop]

        def forward(self, obs):
            B = obs.shape[0]
            c, s = self.field(obs, "heading").unbind(-1)

            def body(v):  # (..., 2) world → own frame
                cc, ss = c.view((B,) + (1,) * (v.dim() - 2)), s.view((B,) + (1,) * (v.dim() - 2))
                x, y = v[..., 0], v[..., 1]
                return torch.stack((cc * x + ss * y, -ss * x + cc * y), -1)

            others = body(self.field(obs, "others").reshape(B, -1, 2))
            u, d = polar(others)
            delta = self.field(obs, "desired_distances").reshape(B, -1, 1)
            parts = [u, torch.log1p(d), (d - delta).clamp(-2.0, 2.0),
                     torch.exp(-(d - 2 * self.r).clamp_min(0.0) / 0.1), (delta > 0).float()]
            if self.velocities:  # relative velocity in the own frame, and the closing speed
                vel = body(self.field(obs, "velocities").reshape(B, -1, 2))
                parts += [vel, -(u * vel).sum(-1, keepdim=True)]
            per = torch.cat(parts, -1)
            f = self.phi(per)
            if "valid" in self.slices:  # padding and dropped-out slots do not count
                ok = self.field(obs, "valid").reshape(B, -1, 1)
                mean = (f * ok).sum(1) / ok.sum(1).clamp_min(1.0)
                f = torch.where(ok > 0.5, f, torch.full_like(f, -1.0))
                pooled = torch.cat((mean, f.max(1).values), -1)
            else:
                pooled = torch.cat((f.mean(1), f.max(1).values), -1)
            if self.nearby:  # the nearest robots, whoever they are (collision sensing)
                un, dn = polar(body(self.field(obs, "nearby").reshape(B, -1, 2)))
                near = [un, torch.log1p(dn), torch.exp(-(dn - 2 * self.r).clamp_min(0.0) / 0.1)]
                if self.near_velocities:
                    vn = body(self.field(obs, "nearby_velocities").reshape(B, -1, 2))
                    near += [vn, -(un * vn).sum(-1, keepdim=True)]
                h = self.chi(torch.cat(near, -1))
                pooled = torch.cat((pooled, h.mean(1), h.max(1).values), -1)
            obst = self.field(obs, "obstacles").reshape(B, -1, 3)
            valid = obst[..., 2:3]
            # Acting (no gradients) with no obstacle in sight in the whole batch, every slot pools to -1;
            # training always runs ψ (its optimizer state then sees the same zero gradients as before).
            if torch.is_grad_enabled() or bool((valid > 0.5).any()):
                uo, do = polar(body(obst[..., :2]))
                g = self.psi(torch.cat((uo, torch.log1p(do), torch.exp(-(do - self.r).clamp_min(0.0) / 0.1) * valid,
                                        valid), -1))
                g = torch.where(valid > 0.5, g, torch.full_like(g, -1.0)).max(1).values
            else:
                g = obs.new_full((B, self.psi[-2].out_features), -1.0)
            cmd = self.field(obs, "command")
            ul, dl = polar(body(self.field(obs, "leader")))
            ug, dg = polar(body(self.field(obs, "goal")))
            bearing = self.field(obs, "bearing")
            tr = self.field(obs, "theta_ref")
            on = (tr.abs().sum(-1, keepdim=True) > 0).float()
            rel = torch.stack((c * tr[..., 0] + s * tr[..., 1], c * tr[..., 1] - s * tr[..., 0]), -1)
            own = torch.cat((c[:, None], s[:, None], cmd / self.cmd_scale,
                             ul, torch.log1p(dl), ug, torch.log1p(dg), torch.cos(bearing), torch.sin(bearing),
                             rel, on, self.field(obs, "is_leader")), -1)
            return torch.cat((pooled, g, own), -1)

    return FormationFeatures


_CLASSES: dict = {}
EXTRACTORS = {"formation": _formation_class}


def extractor_class(name: str):
    """The extractor class registered as ``name`` (built once; needs torch and SB3)."""
    if name not in EXTRACTORS:
        raise ValueError(f"Unknown features extractor {name!r}; the safe loader knows {sorted(EXTRACTORS)}.")
    if name not in _CLASSES:
        _CLASSES[name] = EXTRACTORS[name]()
    return _CLASSES[name]


def extractor_kwargs(config, hidden: int = 32) -> dict:
    """The plain ``features_extractor_kwargs`` of ``"formation"`` for a variant's config."""
    if isinstance(hidden, bool) or not isinstance(hidden, int) or not 1 <= hidden <= 4096:
        raise ValueError(f"hidden must be an integer in [1, 4096], got {hidden!r}.")
    from ..core.dynamics import robot_model

    high = robot_model(config.dynamics).command_bounds(config)[1]
    scale = [float(x) if math.isfinite(float(x)) and float(x) > 0 else 1.0 for x in np.broadcast_to(high, (2,))]
    return {"layout": layout_kwargs(config), "robot_radius": float(config.robot_radius), "command_scale": scale,
            "hidden": int(hidden)}


def layout_kwargs(config) -> dict:
    """The plain fields of the config's :class:`~formation_env.core.ObservationLayout`."""
    lay = ObservationLayout.from_config(config)
    return {k: (None if v is None else v if isinstance(v, bool) else int(v))
            for k, v in lay.__getstate__().items()}
