"""A centralised critic for the shared-parameter PPO (MAPPO style) in stable-baselines3.

IPPO (:mod:`training.train`) gives actor and critic the same per-robot
observation. Here the **critic** also sees the world's global state and which
robot the row is, while the **actor** still sees only the robot's own
observation, so the trained policy runs without the state (the benchmark, the
PettingZoo env, a user's loop). Two pieces:

| piece | what it does |
|---|---|
| :class:`CentralStateVecEnv` | a ``VecEnvWrapper`` that appends ``[state of the row's world, one-hot robot index]`` to every row |
| :class:`CentralCriticPolicy` | an ``ActorCriticPolicy`` whose actor MLP reads the first D dims of a row and whose value MLP reads all of it |
| :class:`CentralFeatures` | with a recipe's ``extractor`` (e.g. ``formation``): the extractor on the robot's observation, the state and index after its features; the actor reads the extractor's features, the critic all |

Row layout of the wrapped env (one row per robot, env-major like the native env):

| slice | size | content |
|---|---|---|
| ``[:D]`` | D | the robot's own observation (what :class:`~formation_env.vector.FormationVecEnv` returns) |
| ``[D:D+S]`` | S = 6N + 5 | ``FormationWorld.global_state()`` of the row's world (x, y, cos θ, sin θ, v, ω per robot; goal; cos/sin θ_ref; time) |
| ``[D+S:]`` | N | one-hot index of the robot |

The critic's input is thus the *agent-specific* global state of MAPPO (Yu et al.
2022, "The surprising effectiveness of PPO in cooperative multi-agent games"):
the global state plus the agent's own view and identity. The global state holds
no obstacles, the agent's own observation holds its obstacle sensing, so the
critic sees both.

**Why a wrapper and not a change of the env:** the native VecEnv stays the
training env of IPPO, unchanged; the wrapper is the only thing that knows about
the state. The terminal observation of a finished world (used by PPO to
bootstrap the value at a time limit) gets the state *at the end of the episode*:
the native env resets finished worlds inside its ``step_wait``, so the wrapper
reads the state at that moment (it intercepts ``world.reset(env_ids=...)`` for
the duration of the call). A ``terminal_state`` info in the native env would make
this interception unnecessary.

**Acting without the state:** :meth:`CentralCriticPolicy.obs_to_tensor` accepts
rows of D dims (zero-padded: the actor never reads the padding), so
``model.predict(obs_D)`` acts like the in-training actor. :func:`export_actor`
copies the actor (MLP, action head, log std) into a plain ``PPO`` ``MlpPolicy``
on the D-dim observation space, and :func:`save_actor` writes it with a sidecar:
``formation-env benchmark --policy run/final_actor.zip`` loads it like any IPPO
model. The exported model's value head is freshly initialised (the centralised
critic cannot run on D dims): continue training from the MAPPO checkpoint, not
from the export.

A recipe with ``critic: central`` runs with the centralised critic through
:func:`training.train.train` (``formation-train``). Its run directory is that of
an IPPO run except that the zips the benchmark reads hold the exported actor:

| file | content |
|---|---|
| ``config.yaml``, ``versions.json``, ``tb/`` | as for IPPO |
| ``final_model.zip``, ``best_model.zip`` (+ ``.json``) | the exported actor (plain ``MlpPolicy`` on D dims) |
| ``final_mappo.zip`` | the whole model (actor + centralised critic), to continue training |
| ``checkpoints/model_<steps>_steps.zip`` | whole models |
| ``evaluations.jsonl`` | the evaluation callback's lines (the actor scored on the eval split) |
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor
from stable_baselines3.common.vec_env import VecEnvWrapper

from formation_env.core import FormationConfig

from .recipe import Recipe


def state_dim(n_agents: int) -> int:
    """S, the size of ``FormationWorld.global_state()`` for N robots (the wrapper reads it from the world)."""
    return 6 * int(n_agents) + 5


# ------------------------------------------------------------------ env
class CentralStateVecEnv(VecEnvWrapper):
    """Appends ``[global state, one-hot robot index]`` to every row (see the module table).

    Wraps a :class:`~formation_env.vector.FormationVecEnv` or any SB3 wrapper of
    one (``ResidualShaping``, ``VecMonitor``, ``VecNormalize(norm_obs=False)``);
    it reaches the world through the wrapper chain. Rewards, dones and actions
    pass through unchanged; ``terminal_observation`` infos are augmented with the
    state of the world at the end of its episode.

    | attribute | meaning |
    |---|---|
    | obs_dim | D, the robot's own observation |
    | state_dim | S = 6N + 5 |
    | n_agents | N |
    """

    def __init__(self, venv):
        if not isinstance(getattr(venv, "observation_space", None), spaces.Box):
            raise ValueError("CentralStateVecEnv wraps a VecEnv with a Box observation space.")
        try:
            world = venv.world
        except AttributeError as exc:
            raise ValueError("CentralStateVecEnv wraps a FormationVecEnv (or an SB3 wrapper of one); "
                             f"{type(venv).__name__} has no world.") from exc
        self.n_agents = int(world.config.n_agents)
        self.n_worlds = int(world.batch_size)
        if venv.num_envs != self.n_worlds * self.n_agents:
            raise ValueError(f"CentralStateVecEnv expects one row per robot ({self.n_worlds} worlds x "
                             f"{self.n_agents} robots), got {venv.num_envs} rows.")
        self.obs_dim = int(venv.observation_space.shape[0])
        self.state_dim = int(world.global_state().shape[-1])  # 6N + 5 today (see state_dim)
        low = np.concatenate([venv.observation_space.low, np.full(self.state_dim, -np.inf),
                              np.zeros(self.n_agents)]).astype(np.float32)
        high = np.concatenate([venv.observation_space.high, np.full(self.state_dim, np.inf),
                               np.ones(self.n_agents)]).astype(np.float32)
        super().__init__(venv, observation_space=spaces.Box(low, high, dtype=np.float32))
        self._onehot = np.tile(np.eye(self.n_agents, dtype=np.float32), (self.n_worlds, 1))

    def _world(self):
        return self.venv.world

    def augment(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        """(B·N, D) rows and (B, S) states → (B·N, D + S + N) rows."""
        per_row = np.repeat(np.asarray(state, np.float32), self.n_agents, axis=0)
        return np.concatenate([np.asarray(obs, np.float32), per_row, self._onehot], axis=1)

    def reset(self):
        obs = self.venv.reset()
        return self.augment(obs, self._world().global_state())

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)

    def step_wait(self):
        world = self._world()
        final_state = np.zeros((self.n_worlds, self.state_dim), np.float32)  # where a world ends
        recorded = np.zeros(self.n_worlds, bool)
        reset = world.reset

        def recording_reset(*args, env_ids=None, **kwargs):
            if env_ids is not None:  # an auto-reset: keep the state the episode ended in
                ids = np.asarray(env_ids)
                final_state[ids] = world.global_state()[ids]
                recorded[ids] = True
            return reset(*args, env_ids=env_ids, **kwargs)

        world.reset = recording_reset  # an instance attribute, for this call only
        try:
            obs, rewards, dones, infos = self.venv.step_wait()
        finally:
            del world.reset
        state = world.global_state()
        N = self.n_agents
        ended = np.asarray(dones).reshape(self.n_worlds, N).any(1)
        if np.any(ended & ~recorded):
            raise RuntimeError("CentralStateVecEnv did not see the auto-reset of a finished world "
                               "(world.reset(env_ids=...)); the terminal state would be wrong. The native "
                               "env's reset path changed: give its terminal infos a 'terminal_state'.")
        for r in np.flatnonzero(dones):
            info = infos[r]
            term = info.get("terminal_observation")
            if term is not None:
                b, i = divmod(int(r), N)
                info["terminal_observation"] = np.concatenate(
                    [np.asarray(term, np.float32), final_state[b], self._onehot[i]])
        return self.augment(obs, state), rewards, dones, infos


def _check_actor_dim(actor_dim, full: int) -> None:
    """``ValueError`` unless ``actor_dim`` (D, the robot's own observation size) is an integer in
    [1, full − 1] of a row of ``full`` features."""
    if isinstance(actor_dim, bool) or not isinstance(actor_dim, (int, np.integer)) or not 0 < actor_dim < full:
        raise ValueError(f"actor_dim must be an integer in [1, {full - 1}] (the robot's own "
                         f"observation size D), got {actor_dim!r}.")


# ---------------------------------------------------------------- policy
class SplitMlpExtractor(torch.nn.Module):
    """Actor MLP on the first ``actor_dim`` features, value MLP on all of them.

    ``policy_net`` and ``value_net`` are built exactly as SB3's ``MlpExtractor``
    builds them (``Sequential`` of Linear + activation), so the actor's weights
    load into a plain ``MlpPolicy`` of input ``actor_dim`` (:func:`export_actor`).
    """

    def __init__(self, feature_dim: int, actor_dim: int, net_arch, activation_fn, device="auto"):
        super().__init__()
        if isinstance(net_arch, dict):
            pi, vf = list(net_arch.get("pi", [])), list(net_arch.get("vf", []))
        else:
            pi = vf = list(net_arch)
        self.actor_dim = int(actor_dim)
        actor = MlpExtractor(self.actor_dim, dict(pi=pi, vf=[]), activation_fn, device)
        critic = MlpExtractor(int(feature_dim), dict(pi=[], vf=vf), activation_fn, device)
        self.policy_net, self.value_net = actor.policy_net, critic.value_net
        self.latent_dim_pi, self.latent_dim_vf = actor.latent_dim_pi, critic.latent_dim_vf

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.policy_net(features[..., : self.actor_dim])

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value_net(features)


class CentralFeatures(BaseFeaturesExtractor):
    """Features of a row for the centralised critic with a named extractor (``extractor: formation``).

    The extractor (:mod:`formation_env.benchmark.extractors`) reads the robot's own
    observation (the row's first ``actor_dim`` dims); the state and the one-hot index
    follow its features unchanged: ``[extractor(obs), state, index]``. The actor reads
    the extractor's features only (``actor_features`` of them), the critic all, so the
    exported actor is a plain policy with that extractor on the D-dim observation.
    """

    def __init__(self, observation_space, actor_dim: int, extractor: str = "formation",
                 extractor_kwargs: dict | None = None):
        from formation_env.benchmark.extractors import extractor_class

        full = int(observation_space.shape[0])
        _check_actor_dim(actor_dim, full)
        own = spaces.Box(observation_space.low[:actor_dim], observation_space.high[:actor_dim], dtype=np.float32)
        inner = extractor_class(extractor)(own, **dict(extractor_kwargs or {}))
        super().__init__(observation_space, features_dim=int(inner.features_dim) + full - int(actor_dim))
        self.actor_dim, self.extractor, self.extractor_kwargs = int(actor_dim), extractor, dict(extractor_kwargs or {})
        self.inner = inner
        self.actor_features = int(inner.features_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.cat((self.inner(obs[..., :self.actor_dim]), obs[..., self.actor_dim:]), -1)


class CentralCriticPolicy(ActorCriticPolicy):
    """PPO policy: actor on the robot's observation (first ``actor_dim`` dims), critic on the whole row.

    ``actor_dim`` (D) is a required keyword (``policy_kwargs=dict(actor_dim=D)``);
    the observation space is that of :class:`CentralStateVecEnv`. Observations of
    D dims are accepted too (zero-padded; the actor never reads the padding, the
    values computed on them are meaningless), so ``predict`` works on the plain
    per-robot observations of the benchmark.
    """

    def __init__(self, observation_space, action_space, lr_schedule, *args, actor_dim: int, **kwargs):
        full = int(observation_space.shape[0])
        _check_actor_dim(actor_dim, full)
        self.actor_dim = int(actor_dim)
        if kwargs.get("share_features_extractor") is False:
            raise ValueError("CentralCriticPolicy slices the shared (flattened) features; "
                             "leave share_features_extractor at True.")
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        # With CentralFeatures the actor reads the extractor's features; else the raw D dims.
        actor = getattr(self.features_extractor, "actor_features", self.actor_dim)
        self.mlp_extractor = SplitMlpExtractor(self.features_dim, actor, self.net_arch,
                                               self.activation_fn, self.device)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data["actor_dim"] = self.actor_dim
        return data

    def obs_to_tensor(self, observation):
        obs = np.asarray(observation, dtype=np.float32)
        full = int(self.observation_space.shape[0])
        if obs.ndim >= 1 and obs.shape[-1] == self.actor_dim:
            pad = np.zeros(obs.shape[:-1] + (full - self.actor_dim,), np.float32)
            obs = np.concatenate([obs, pad], axis=-1)
        elif obs.ndim >= 1 and obs.shape[-1] != full:
            raise ValueError(f"CentralCriticPolicy takes rows of {self.actor_dim} (the robot's "
                             f"observation) or {full} dims (with state and index), got shape {obs.shape}.")
        return super().obs_to_tensor(obs)


# --------------------------------------------------------------- training
def make_env(recipe: Recipe, seed: int | None = None) -> CentralStateVecEnv:
    """The recipe's training env (:func:`training.train.make_env`) with the state appended."""
    from .build import make_vec_env

    return CentralStateVecEnv(make_vec_env(recipe, seed))


def make_model(recipe: Recipe, env: CentralStateVecEnv, tensorboard_log: str | None = None):
    """A PPO model with :class:`CentralCriticPolicy` for ``recipe`` (residual: mean action starts at 0)."""
    from stable_baselines3 import PPO

    from .build import zero_mean_action

    if recipe.algo != "ppo":
        raise ValueError(f"The centralised critic is a PPO policy; set algo: ppo (got {recipe.algo!r}).")
    if recipe.bc_steps:
        raise ValueError("The centralised-critic path has no behaviour-cloning warm start yet; "
                         "set bc_steps: 0.")
    kwargs = dict(recipe.algo_kwargs)
    kwargs.setdefault("n_steps", 128)
    kwargs.setdefault("batch_size", 2048)
    policy_kwargs = dict(net_arch=list(recipe.net_arch), log_std_init=recipe.log_std_init,
                         actor_dim=env.obs_dim)
    if recipe.extractor is not None:
        extractor = recipe.policy_kwargs()
        policy_kwargs.update(features_extractor_class=CentralFeatures, features_extractor_kwargs=dict(
            actor_dim=env.obs_dim, extractor=extractor["features_extractor_class"],
            extractor_kwargs=extractor["features_extractor_kwargs"]))
    model = PPO(CentralCriticPolicy, env, learning_rate=recipe.learning_rate, gamma=recipe.gamma,
                seed=recipe.seed, device="cpu", verbose=0, tensorboard_log=tensorboard_log,
                policy_kwargs=policy_kwargs, **kwargs)
    if recipe.residual:
        with torch.no_grad():
            zero_mean_action(model)
    return model


# ----------------------------------------------------------------- export
def export_actor(model, config: FormationConfig):
    """A plain ``PPO`` (``MlpPolicy`` on the D-dim observation) acting exactly like ``model``'s actor.

    Copies the actor MLP, the action head and the log std; the value head is
    left at its initialisation (see the module docs). ``config`` gives the
    observation space (the variant the model was trained on).
    """
    from stable_baselines3 import PPO

    from formation_env.vector import FormationVecEnv

    pol = model.policy
    if not isinstance(pol, CentralCriticPolicy):
        raise ValueError(f"export_actor takes a model with CentralCriticPolicy, got {type(pol).__name__}.")
    env = FormationVecEnv(config, 1, seed=0)
    if env.observation_space.shape != (pol.actor_dim,):
        raise ValueError(f"The model's actor takes {pol.actor_dim} dims but variant {config.name!r} "
                         f"has observations of shape {env.observation_space.shape}.")
    arch = pol.net_arch
    pi = list(arch.get("pi", [])) if isinstance(arch, dict) else list(arch)
    kwargs = dict(net_arch=dict(pi=pi, vf=pi), activation_fn=pol.activation_fn, log_std_init=0.0)
    features = pol.features_extractor
    if isinstance(features, CentralFeatures):  # the same extractor, on the robot's observation
        from formation_env.benchmark.extractors import extractor_class

        kwargs.update(features_extractor_class=extractor_class(features.extractor),
                      features_extractor_kwargs=features.extractor_kwargs)
    plain = PPO("MlpPolicy", env, device="cpu", seed=0, verbose=0, n_steps=8, batch_size=8 * env.num_envs,
                gamma=model.gamma, policy_kwargs=kwargs)
    new = plain.policy
    with torch.no_grad():
        if isinstance(features, CentralFeatures):
            new.features_extractor.load_state_dict(features.inner.state_dict())
        new.mlp_extractor.policy_net.load_state_dict(pol.mlp_extractor.policy_net.state_dict())
        new.action_net.load_state_dict(pol.action_net.state_dict())
        new.log_std.copy_(pol.log_std)
    env.close()
    return plain


def save_actor(model, path: str | Path, config: FormationConfig, recipe: Recipe | None = None,
               wall_time_s: float | None = None) -> Path:
    """Write :func:`export_actor`'s model to ``path`` (.zip) with the benchmark's sidecar (.json)."""
    from .persist import atomic_write_text, save_model_atomic, sidecar

    path = Path(path)
    zip_path = save_model_atomic(export_actor(model, config), path)
    side = sidecar(recipe, model, wall_time_s) if recipe is not None else {"algorithm": "PPO", "residual": False}
    atomic_write_text(path.with_suffix(".json"), json.dumps(side, indent=2))
    return zip_path


# ---------------------------------------------------------------- a run
def _actor_eval_callback_class():
    from .callbacks import FormationEvalCallback

    class ActorEvalCallback(FormationEvalCallback):
        """The evaluation callback, scoring (and saving as ``best_model.zip``) the exported actor."""

        def run_evaluation(self) -> dict:
            full = self.model
            self.model = export_actor(full, self.config)
            self.model.set_logger(full.logger)  # the callback logs through self.model
            self.model.num_timesteps = full.num_timesteps  # the sidecar records the run's env-steps
            try:
                return super().run_evaluation()
            finally:
                self.model = full

    return ActorEvalCallback


def __getattr__(name):  # ActorEvalCallback needs SB3 at class creation: built on first use
    if name == "ActorEvalCallback":
        cls = _actor_eval_callback_class()
        globals()[name] = cls
        return cls
    raise AttributeError(name)
