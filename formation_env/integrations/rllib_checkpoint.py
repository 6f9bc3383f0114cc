"""An RLlib PPO checkpoint as a benchmark policy: ``formation-env benchmark --policy rllib:<dir>``.

``<dir>`` is what ``algo.save(dir)`` wrote (RLlib 2.60, new API stack), or its
``learner_group/learner/rl_module`` folder. The modules are mapped to robots by name:

| modules in the checkpoint | robot → module |
|---|---|
| ``shared`` (or any single module) | every robot |
| ``leader`` and ``followers`` (:func:`~formation_env.integrations.rllib.multi_agent` ``"roles"``) | ``robot_0`` → ``leader``, the others → ``followers`` |

Actions are deterministic: the mean of the Gaussian (the first half of ``action_dist_inputs``),
clipped to [-1, 1] as RLlib's env runner does for a [-1, 1] action space.

**No code from the checkpoint runs.** RLlib stores its files as pickles; this loader reads them
with an unpickler that only accepts numpy arrays, ``gymnasium`` ``Box`` spaces, numpy random
states, plain containers and the PPO module / catalog classes of RLlib
(:data:`ALLOWED_GLOBALS`). A checkpoint that needs anything else (a custom RLModule, say) is
refused with a ``ValueError`` naming the global; load such a checkpoint you trust with RLlib's
own ``RLModule.from_checkpoint`` and pass the policy object to
:func:`~formation_env.benchmark.benchmark`.
"""

from __future__ import annotations

import io
import os
import pickle
from pathlib import Path

import numpy as np

from . import require

ALLOWED_GLOBALS = {
    ("collections", "OrderedDict"),
    ("numpy", "dtype"),
    ("numpy", "ndarray"),
    ("numpy._core.numeric", "_frombuffer"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy.random._pickle", "__bit_generator_ctor"),
    ("numpy.random._pickle", "__generator_ctor"),
    ("numpy.random._pcg64", "PCG64"),
    ("numpy.random.bit_generator", "SeedSequence"),
    ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
    ("gymnasium.spaces.box", "Box"),
    ("ray.rllib.algorithms.ppo.ppo_catalog", "PPOCatalog"),
    ("ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module", "DefaultPPOTorchRLModule"),
}


class _SafeUnpickler(pickle.Unpickler):
    def __init__(self, data: bytes, path: Path):
        super().__init__(io.BytesIO(data))
        self._path = path

    def find_class(self, module, name):
        if (module, name) not in ALLOWED_GLOBALS:
            raise ValueError(
                f"{self._path} needs {module}.{name}, which the checkpoint loader does not run "
                "(only numpy arrays, Box spaces and RLlib's default PPO module are accepted); "
                "load a checkpoint you trust with RLlib's RLModule.from_checkpoint and pass the policy object."
            )
        return super().find_class(module, name)


def safe_load(path: Path):
    """Unpickle ``path`` accepting only :data:`ALLOWED_GLOBALS`."""
    try:
        return _SafeUnpickler(path.read_bytes(), path).load()
    except (pickle.UnpicklingError, EOFError) as exc:
        raise ValueError(f"{path} is not a readable RLlib checkpoint file ({exc}).") from exc


def module_dirs(path: str | Path) -> dict[str, Path]:
    """``{module_id: folder}`` of the RLModules in a checkpoint (an algorithm's or its rl_module's)."""
    root = Path(path)
    if not root.is_dir():
        raise ValueError(f"RLlib checkpoint {str(root)!r} is not a directory; pass what algo.save(dir) wrote.")
    for candidate in (root / "learner_group" / "learner" / "rl_module", root / "rl_module", root):
        found = {p.name: p for p in sorted(candidate.iterdir())
                 if p.is_dir() and (p / "module_state.pkl").is_file()} if candidate.is_dir() else {}
        if found:
            return found
    raise ValueError(
        f"No RLModule found in {str(root)!r} (looked for learner_group/learner/rl_module/<id>/module_state.pkl); "
        "pass the directory algo.save(dir) wrote."
    )


def _module_from_dir(folder: Path, obs_space, act_space, name: str):
    import torch

    ctor = safe_load(folder / "class_and_ctor_args.pkl")
    state = safe_load(folder / "module_state.pkl")
    if not isinstance(ctor, dict) or "class" not in ctor or not isinstance(state, dict):
        raise ValueError(f"{folder} is not an RLModule checkpoint (class_and_ctor_args.pkl / module_state.pkl).")
    _, kwargs = ctor["ctor_args_and_kwargs"]
    saved_obs, saved_act = kwargs.get("observation_space"), kwargs.get("action_space")
    if getattr(saved_obs, "shape", None) != obs_space.shape or getattr(saved_act, "shape", None) != act_space.shape:
        raise ValueError(
            f"{name}: module {folder.name!r} takes observations {getattr(saved_obs, 'shape', None)} and gives "
            f"actions {getattr(saved_act, 'shape', None)}, but the variant has per-robot observations "
            f"{obs_space.shape} and actions {act_space.shape}."
        )
    module = ctor["class"](observation_space=obs_space, action_space=act_space, inference_only=True,
                           model_config=kwargs.get("model_config"), catalog_class=kwargs.get("catalog_class"))
    module.set_state({k: torch.as_tensor(np.asarray(v)) for k, v in state.items()})
    module.eval()
    return module


class RLlibPolicy:
    """RLlib RLModules acting for the robots (batch interface of the benchmark)."""

    batch_rows = True  # deterministic and stateless (formation_env.benchmark.batch)

    def __init__(self, modules: dict, mapping: list[str], config, name: str = "rllib"):
        self.modules, self.mapping, self.config, self.name = modules, mapping, config, name

    def reset(self, seed: int | None = None) -> None:
        """Stateless (deterministic actions)."""

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        import torch

        obs = np.asarray(obs, dtype=np.float32)
        B, N, _ = obs.shape
        out = np.empty((B, N, 2), dtype=np.float32)
        with torch.no_grad():
            for module_id, module in self.modules.items():
                cols = [i for i, m in enumerate(self.mapping) if m == module_id]
                if not cols:
                    continue
                x = torch.from_numpy(obs[:, cols].reshape(B * len(cols), -1))
                logits = module.forward_inference({"obs": x})["action_dist_inputs"]
                mean = logits[:, : logits.shape[1] // 2].numpy()
                out[:, cols] = mean.reshape(B, len(cols), 2)
        return np.clip(out, -1.0, 1.0)


_CACHE: dict[tuple, dict] = {}


def load(path: str, config) -> RLlibPolicy:
    """The policy of the checkpoint at ``path`` for the variant ``config`` (the ``rllib:`` spec)."""
    from ..envs import FormationParallelEnv

    try:
        require("ray.rllib", "rllib")
    except ImportError as exc:
        raise ValueError(f"Policy 'rllib:{path}': {exc}") from None
    if not path:
        raise ValueError("Policy 'rllib:' needs a checkpoint directory: --policy rllib:<dir>.")
    dirs = module_dirs(path)
    if "shared" in dirs or len(dirs) == 1:
        only = "shared" if "shared" in dirs else next(iter(dirs))
        mapping = [only] * config.n_agents
    elif {"leader", "followers"} <= set(dirs):
        mapping = ["leader"] + ["followers"] * (config.n_agents - 1)
    else:
        raise ValueError(
            f"RLlib checkpoint {path!r} has modules {sorted(dirs)}; the benchmark maps 'shared' "
            "(or a single module) to every robot, or 'leader' and 'followers' by role."
        )
    env = FormationParallelEnv(config)
    obs_space, act_space = env.observation_space("robot_0"), env.action_space("robot_0")
    key = (os.path.abspath(path), obs_space.shape, config.n_agents,
           tuple(os.path.getmtime(dirs[m] / "module_state.pkl") for m in sorted(set(mapping))))
    if key not in _CACHE:
        _CACHE.clear()  # one checkpoint per worker
        _CACHE[key] = {m: _module_from_dir(dirs[m], obs_space, act_space, f"rllib:{path}")
                       for m in sorted(set(mapping))}
    return RLlibPolicy(_CACHE[key], mapping, config, name=Path(path).name or "rllib")

