"""A batched TorchRL env over the batched core: B worlds in one ``FormationWorld``, one call a step.

    from formation_env.integrations.torchrl_env import FormationTorchEnv
    env = FormationTorchEnv("Tracking", num_envs=64, seed=0, substeps=5, max_cycles=400)
    td = env.rollout(100, break_when_any_done=False)   # td["robot", "observation"]: (64, 100, 6, 42)

TorchRL's ``PettingZooWrapper`` steps one world per Python call (a ``SerialEnv`` of them for
B worlds) and builds dicts of tensors per robot; this env steps the B worlds together, with
the numba kernels when numba is installed, and converts each array once.

| key | shape | what |
|---|---|---|
| ``("robot", "observation")`` | (B, N, D) float32 | each robot's observation (the ParallelEnv's) |
| ``("robot", "action")`` | (B, N, 2) float32 in [-1, 1] | normalised (v, ω) or (vx, vy) |
| ``("robot", "reward")`` | (B, N, 1) float32 | each robot's reward (the ParallelEnv's) |
| ``("robot", "done" / "terminated" / "truncated")`` | (B, N, 1) bool | the world's end, for every robot |
| ``"done"``, ``"terminated"``, ``"truncated"`` | (B, 1) bool | the world's end |
| ``"state"`` | (B, 6N + 5) float32 | the global state for centralised critics (``FormationWorld.global_state``) |

**Resets.** ``reset()`` starts every world; a ``"_reset"`` mask (B, 1) (or the robots'
(B, N, 1)) starts only those, as TorchRL's collectors ask after an episode ends; the other
worlds go on untouched. **Seeds.** ``set_seed(s)`` restarts the generator of all B worlds
(one generator, as in every batched env here); the episodes then follow from it
deterministically. The benchmark's split episodes are each seeded on their own
(:mod:`formation_env.benchmark.splits`); to score on them use the benchmark.
"""

from __future__ import annotations

import numpy as np

from . import require

require("torchrl", "torchrl")

import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torchrl.data import Bounded, Categorical, Composite, Unbounded  # noqa: E402
from torchrl.envs import EnvBase  # noqa: E402

from ..core import FormationConfig, FormationWorld  # noqa: E402
from ..vector import resolve_config  # noqa: E402

GROUP = "robot"


class FormationTorchEnv(EnvBase):
    """B worlds of a variant as one TorchRL env with ``batch_size=[B]`` (see the module docs)."""

    def __init__(self, variant: str | FormationConfig = "Tracking", num_envs: int = 1, seed: int | None = None,
                 device="cpu", **overrides):
        cfg = resolve_config(variant, overrides)
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}.")
        super().__init__(device=device, batch_size=torch.Size([int(num_envs)]), allow_done_after_reset=False)
        self.config = cfg
        self.world = FormationWorld(cfg, int(num_envs), seed=seed)
        self.n_agents = N = cfg.n_agents
        self.group_map = {GROUP: [f"robot_{i}" for i in range(N)]}
        low, high = self.world.observation_bounds()
        obs = Bounded(low=torch.as_tensor(np.broadcast_to(low, (N, low.shape[-1])).copy(), dtype=torch.float32),
                      high=torch.as_tensor(np.broadcast_to(high, (N, high.shape[-1])).copy(), dtype=torch.float32),
                      shape=(N, self.world.obs_dim), dtype=torch.float32, device=self.device)
        self.full_observation_spec_unbatched = Composite(
            {GROUP: Composite({"observation": obs}, shape=(N,)),
             "state": Unbounded(shape=(self.world.state_dim,), dtype=torch.float32, device=self.device)})
        self.full_action_spec_unbatched = Composite(
            {GROUP: Composite({"action": Bounded(-1.0, 1.0, shape=(N, 2), dtype=torch.float32,
                                                 device=self.device)}, shape=(N,))})
        self.full_reward_spec_unbatched = Composite(
            {GROUP: Composite({"reward": Unbounded(shape=(N, 1), dtype=torch.float32, device=self.device)},
                              shape=(N,))})
        flag = Categorical(2, shape=(1,), dtype=torch.bool, device=self.device)
        per = Categorical(2, shape=(N, 1), dtype=torch.bool, device=self.device)
        self.full_done_spec_unbatched = Composite(
            {"done": flag.clone(), "terminated": flag.clone(), "truncated": flag.clone(),
             GROUP: Composite({"done": per.clone(), "terminated": per.clone(), "truncated": per.clone()},
                              shape=(N,))})
        self._started = False

    # ------------------------------------------------------------------ TorchRL hooks
    def _set_seed(self, seed: int | None):
        from ..core.validation import check_seed

        self.world.rng = np.random.default_rng(check_seed(seed))  # a bad seed: a ValueError naming it
        self._started = False
        return seed

    def _reset(self, tensordict: TensorDict | None = None, **kwargs) -> TensorDict:
        B = self.batch_size[0]
        mask = None
        if tensordict is not None:
            for key in ("_reset", (GROUP, "_reset")):
                m = tensordict.get(key, None)
                if m is not None:
                    m = m.reshape(B, -1).any(-1).cpu().numpy()
                    mask = m if mask is None else mask | m
        if mask is None or not self._started:
            self.world.reset()
            self._started = True
        elif mask.any():
            self.world.reset(env_ids=np.flatnonzero(mask))
        false = torch.zeros((B, 1), dtype=torch.bool, device=self.device)
        return self._out(self.world.observe(), None, false, false)

    def _step(self, tensordict: TensorDict) -> TensorDict:
        action = tensordict.get((GROUP, "action"))
        a = action.detach().to("cpu", torch.float64).numpy().reshape(self.batch_size[0], self.n_agents, 2)
        res = self.world.step(a)
        term = torch.as_tensor(res.terminated, device=self.device).reshape(-1, 1)
        trunc = torch.as_tensor(res.truncated, device=self.device).reshape(-1, 1)
        return self._out(self.world.observe(), res.rewards, term, trunc)

    def _out(self, obs: np.ndarray, rewards, term: torch.Tensor, trunc: torch.Tensor) -> TensorDict:
        B, N = self.batch_size[0], self.n_agents
        done = term | trunc
        robot = {"observation": torch.as_tensor(obs, device=self.device),
                 "done": done[:, None, :].expand(B, N, 1).clone(),
                 "terminated": term[:, None, :].expand(B, N, 1).clone(),
                 "truncated": trunc[:, None, :].expand(B, N, 1).clone()}
        if rewards is not None:
            robot["reward"] = torch.as_tensor(rewards.astype(np.float32)[..., None], device=self.device)
        return TensorDict(
            {GROUP: TensorDict(robot, batch_size=(B, N), device=self.device),
             "state": torch.as_tensor(self.world.global_state(), device=self.device),
             "done": done, "terminated": term, "truncated": trunc},
            batch_size=self.batch_size, device=self.device)
