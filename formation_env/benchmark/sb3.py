"""Stable-baselines3 model files: the sidecar, safe loading, and the per-robot policy.

**Safe by default.** An SB3 ``.zip`` holds the network weights (``*.pth``,
tensors) and a ``data`` entry whose non-JSON values are *pickles*
(cloudpickle): unpickling them can run any code the file's author chose.
:func:`load_sb3_model` therefore, unless ``trust_pickle=True``:

1. reads ``data`` as plain JSON and never unpickles its ``:serialized:``
   entries (only the JSON-plain fields are used: the spaces' shapes, the
   policy class's module name, ``use_sde``, ``policy_kwargs`` when plain);
2. rebuilds the network (SB3's ``MlpPolicy`` of the algorithm) from the
   sidecar's ``policy_kwargs`` (else the plain ones of ``data``; a pickled
   ``policy_kwargs`` is read with a restricted unpickler that resolves only
   torch activation and optimizer classes and calls nothing) and the
   variant's spaces;
3. loads ``policy.pth`` with ``torch.load(weights_only=True)`` (tensors only)
   into it, strictly (every weight must fit).

``trust_pickle=True`` (``--trust-pickle``) uses SB3's full ``load``, which
unpickles ``data``: only for files you made or trust. The safe path covers
``MlpPolicy`` models of PPO, A2C, SAC, TD3 and DDPG, which is what
``formation-train`` saves.

**Sidecar** ``<model>.json`` next to ``<model>.zip`` (optional):

| key | meaning | default |
|---|---|---|
| ``algorithm`` | ``"PPO"``, ``"A2C"``, ``"SAC"``, ``"TD3"`` or ``"DDPG"`` | read from the zip |
| ``residual`` | the model's action is added to the baseline's, then clipped to [-1, 1] | false |
| ``residual_scale`` | factor (> 0) on the model's action before adding it | 1.0 |
| ``safety`` | the CBF safety filter the model was trained through (:class:`baselines.SafetyFilter`'s parameters): the benchmark acts through it too | none |
| ``smoothing`` | α in [0, 1) of the low-pass filter on the commands the model was trained through (:class:`baselines.CommandSmoothing`, before the safety filter): the benchmark acts through it too | none |
| ``baseline`` | keyword arguments of :class:`~baselines.PotentialFieldPolicy` | {} |
| ``policy_kwargs`` | the network: ``net_arch``, ``log_std_init``, ``activation_fn`` (``"tanh"``, ``"relu"``, …), ``use_sde``, …, ``features_extractor_class`` (a name of :mod:`.extractors`, e.g. ``"formation"``) with plain ``features_extractor_kwargs`` | read from the zip |
| ``settings`` | what the model was made at: ``variant``, ``overrides`` (the env settings it was evaluated and selected at; the benchmark applies them), ``train_overrides`` (the training env's), ``selected_on`` ([first, last + 1] split episodes that chose it) | none: the benchmark uses the variant's settings |
| ``training`` | ``timesteps`` (env-steps: robot-decisions), ``wall_time_s``, … (informative) | {} |
"""

from __future__ import annotations

import io
import json
import math
import os
import pickle
import re
import zipfile
from pathlib import Path

import numpy as np

from ..core import FormationConfig, FormationWorld

SB3_ALGORITHMS = ("PPO", "A2C", "SAC", "TD3", "DDPG")
SIDECAR_KEYS = ("algorithm", "residual", "residual_scale", "baseline", "policy_kwargs", "settings", "training",
                "safety", "smoothing")
SETTINGS_KEYS = ("variant", "overrides", "train_overrides", "selected_on")
# The policy class module each algorithm saves (MlpPolicy); anything else needs trust_pickle.
POLICY_MODULES = {"PPO": "stable_baselines3.common.policies", "A2C": "stable_baselines3.common.policies",
                  "SAC": "stable_baselines3.sac.policies", "TD3": "stable_baselines3.td3.policies",
                  "DDPG": "stable_baselines3.td3.policies"}
ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "silu": "SiLU",
               "gelu": "GELU", "sigmoid": "Sigmoid", "identity": "Identity"}
# policy_kwargs that shape the network (what inference needs); optimizer settings are dropped.
NETWORK_KWARGS = ("net_arch", "activation_fn", "log_std_init", "use_sde", "ortho_init", "full_std",
                  "use_expln", "squash_output", "share_features_extractor", "n_critics", "clip_mean",
                  "features_extractor_class", "features_extractor_kwargs")

_TRAINING_ONLY = ("optimizer_class", "optimizer_kwargs")


# ----------------------------------------------------------------- sidecar
def read_sidecar(path: str | Path) -> dict:
    """The ``<model>.json`` next to ``<model>.zip``, validated ({} if there is none)."""
    side = Path(path).with_suffix(".json")
    if not side.is_file():
        return {}
    try:
        data = json.loads(side.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"Sidecar {side} is not valid JSON: {exc}.") from exc
    if not isinstance(data, dict):
        raise ValueError(f"Sidecar {side} must hold a JSON object, got {type(data).__name__}.")
    unknown = set(data) - set(SIDECAR_KEYS)
    if unknown:
        raise ValueError(f"Sidecar {side} has unknown key(s) {sorted(unknown)}; valid keys are "
                         f"{sorted(SIDECAR_KEYS)}.")
    algo = data.get("algorithm")
    if algo is not None and (not isinstance(algo, str) or algo.upper() not in SB3_ALGORITHMS):
        raise ValueError(f"Sidecar {side}: algorithm must be one of {SB3_ALGORITHMS}, got {algo!r}.")
    if "residual" in data and not isinstance(data["residual"], bool):
        raise ValueError(f"Sidecar {side}: residual must be true or false, got {data['residual']!r}.")
    if "residual_scale" in data:
        s = data["residual_scale"]
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or s <= 0:
            raise ValueError(f"Sidecar {side}: residual_scale must be a finite number > 0, got {s!r}.")
    if "smoothing" in data:
        a = data["smoothing"]
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) or not 0 <= a < 1:
            raise ValueError(f"Sidecar {side}: smoothing must be a number in [0, 1), got {a!r}.")
    if "settings" in data:
        _check_settings(data["settings"], side)
    for key in ("baseline", "policy_kwargs", "training"):
        if key in data and not isinstance(data[key], dict):
            raise ValueError(f"Sidecar {side}: {key} must be a JSON object, got {data[key]!r}.")
    bad = set(data.get("policy_kwargs", {})) - set(NETWORK_KWARGS) - set(_TRAINING_ONLY)
    if bad:
        raise ValueError(f"Sidecar {side}: unknown policy_kwargs {sorted(bad)}; valid are {list(NETWORK_KWARGS)}.")
    return data


def _check_settings(st, side: Path) -> None:
    if not isinstance(st, dict):
        raise ValueError(f"Sidecar {side}: settings must be a JSON object, got {st!r}.")
    unknown = set(st) - set(SETTINGS_KEYS)
    if unknown:
        raise ValueError(f"Sidecar {side}: unknown settings key(s) {sorted(unknown)}; valid are {list(SETTINGS_KEYS)}.")
    if "variant" in st and not isinstance(st["variant"], str):
        raise ValueError(f"Sidecar {side}: settings.variant must be a variant name, got {st['variant']!r}.")
    for key in ("overrides", "train_overrides"):
        if key in st and not isinstance(st[key], dict):
            raise ValueError(f"Sidecar {side}: settings.{key} must be a JSON object of config overrides, "
                             f"got {st[key]!r}.")
    sel = st.get("selected_on")
    if sel is not None and not (isinstance(sel, list) and len(sel) == 2
                                and all(isinstance(x, int) and not isinstance(x, bool) for x in sel)
                                and 0 <= sel[0] <= sel[1]):
        raise ValueError(f"Sidecar {side}: settings.selected_on must be [first, end] split episode indices "
                         f"with 0 <= first <= end, got {sel!r}.")


# ----------------------------------------------------------------- the zip, read as JSON only
def read_zip_data(path: str | Path) -> dict:
    """The zip's ``data`` entry as plain JSON (pickled values left as the strings they are)."""
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            missing = [n for n in ("data", "policy.pth") if n not in names]
            if missing:
                raise ValueError(f"{path} is not a stable-baselines3 model zip: no {missing} entry "
                                 f"(it has {sorted(names)}).")
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, OSError, EOFError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not a readable stable-baselines3 model zip ({exc}).") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: its 'data' entry is not a JSON object; not a stable-baselines3 model.")
    return data


def guess_algorithm(path: str | Path, data: dict | None = None) -> str:
    """The SB3 algorithm that saved ``path``, read from the zip's ``data`` entry (JSON only)."""
    data = read_zip_data(path) if data is None else data
    pc = data.get("policy_class")
    module = str(pc.get("__module__", "")) if isinstance(pc, dict) else ""
    for algo in ("sac", "td3"):
        if f".{algo}." in module:
            return algo.upper()
    if "clip_range" in data:
        return "PPO"
    if "gae_lambda" in data:
        return "A2C"
    raise ValueError(
        f"Cannot tell which algorithm saved {path} (policy module {module!r}); "
        f"write {{\"algorithm\": ...}} (one of {SB3_ALGORITHMS}) into {Path(path).with_suffix('.json')}."
    )


def _saved_shape(data: dict, key: str):
    space = data.get(key)
    shape = space.get("_shape") if isinstance(space, dict) else None
    if isinstance(shape, list) and all(isinstance(x, int) for x in shape):
        return tuple(shape)
    return None


def _saved_bounds(data: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The saved action space's low/high (their printed forms are plain strings), else [-1, 1]."""
    space = data.get("action_space")
    out = []
    for key, default in (("low", -1.0), ("high", 1.0)):
        text = space.get(key) if isinstance(space, dict) else None
        nums = re.findall(r"[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|inf)", str(text)) if text else []
        try:
            v = np.array([float(x) for x in nums], np.float32)
        except ValueError:
            v = np.array([])
        out.append(v if v.shape == (n,) and np.all(np.isfinite(v)) else np.full(n, default, np.float32))
    return out[0], out[1]


class _NetworkUnpickler(pickle.Unpickler):
    """Resolves only torch activation / optimizer classes; any other global is refused."""

    def find_class(self, module, name):
        import torch

        if module.startswith("torch.nn.modules.activation") and hasattr(torch.nn, name):
            return getattr(torch.nn, name)
        if module.startswith(("torch.optim", "stable_baselines3.common.sb2_compat")):
            return _Placeholder  # training-only; inference ignores the optimizer
        raise pickle.UnpicklingError(f"refused to load {module}.{name}")


class _Placeholder:
    def __init__(self, *a, **k):
        pass


def _plain_policy_kwargs(data: dict, path) -> dict:
    pk = data.get("policy_kwargs", {}) or {}
    if isinstance(pk, dict) and ":serialized:" in pk:
        import base64

        try:
            pk = _NetworkUnpickler(io.BytesIO(base64.b64decode(pk[":serialized:"]))).load()
        except Exception as exc:  # noqa: BLE001 - any failure of the restricted reader means "not plain"
            raise ValueError(
                f"{path}: its policy_kwargs are pickled with objects the safe loader does not read "
                f"({exc}); write them into {Path(path).with_suffix('.json')} as "
                "{\"policy_kwargs\": {\"net_arch\": [...], \"activation_fn\": \"tanh\", ...}} or load a "
                "file you trust with --trust-pickle (trust_pickle=True)."
            ) from None
    if not isinstance(pk, dict):
        raise ValueError(f"{path}: policy_kwargs must be a mapping, got {type(pk).__name__}.")
    return dict(pk)


def _network_kwargs(pk: dict, path, config: FormationConfig | None = None) -> dict:
    import torch

    from .extractors import EXTRACTOR_KWARGS, LAYOUT_KWARGS, extractor_class, layout_kwargs

    out = {}
    for k, v in pk.items():
        if k in _TRAINING_ONLY:
            continue
        if k not in NETWORK_KWARGS:
            raise ValueError(f"{path}: policy_kwargs key {k!r} is not supported by the safe loader "
                             f"(supported: {list(NETWORK_KWARGS)}); use --trust-pickle for a file you trust.")
        if k == "activation_fn":
            if isinstance(v, str):
                if v.lower() not in ACTIVATIONS:
                    raise ValueError(f"{path}: activation_fn {v!r} must be one of {sorted(ACTIVATIONS)}.")
                v = getattr(torch.nn, ACTIVATIONS[v.lower()])
            elif not (isinstance(v, type) and issubclass(v, torch.nn.Module)):
                raise ValueError(f"{path}: activation_fn must be a name such as 'tanh', got {v!r}.")
        if k == "features_extractor_class":
            if not isinstance(v, str):
                raise ValueError(f"{path}: features_extractor_class must be the name of an extractor of "
                                 f"formation_env.benchmark.extractors, got {v!r}; use --trust-pickle for a "
                                 "file you trust.")
            v = extractor_class(v)
        if k == "features_extractor_kwargs":
            bad = set(v) - set(EXTRACTOR_KWARGS) if isinstance(v, dict) else {"(not a JSON object)"}
            if bad:
                raise ValueError(f"{path}: unknown features_extractor_kwargs {sorted(bad)}; valid are "
                                 f"{list(EXTRACTOR_KWARGS)}.")
            if config is not None:  # the layout of the variant it acts in (the weights do not depend on it)
                v = {**{k: x for k, x in v.items() if k not in LAYOUT_KWARGS}, "layout": layout_kwargs(config)}
        out[k] = v
    if "features_extractor_kwargs" in out and "features_extractor_class" not in out:
        raise ValueError(f"{path}: features_extractor_kwargs without features_extractor_class.")
    return out


def _any_n(pk: dict) -> bool:
    """Whether the network acts for any number of robots (a named, permutation-invariant extractor)."""
    return isinstance(pk, dict) and isinstance(pk.get("features_extractor_class"), str)


def read_policy_weights(path) -> dict:
    """The ``policy.pth`` state dict of an SB3 zip, read as tensors only (``torch.load(weights_only=True)``:
    no pickled code runs); ValueError naming the file when it is not a plain tensor file."""
    import torch

    try:
        with zipfile.ZipFile(path) as zf, zf.open("policy.pth") as fh:
            return torch.load(io.BytesIO(fh.read()), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a bad or hostile file
        raise ValueError(f"{path}: its policy.pth is not a plain tensor file ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''}).") from None


def _safe_load(path: str, algorithm: str, config: FormationConfig, data: dict, side: dict):
    """Rebuild the MlpPolicy network and load its weights (tensors only); see the module docs."""
    import stable_baselines3 as sb3
    from gymnasium import spaces

    module = data.get("policy_class", {}).get("__module__") if isinstance(data.get("policy_class"), dict) else None
    if module != POLICY_MODULES[algorithm]:
        raise ValueError(
            f"{path} was saved with a policy class from {module!r}, not {algorithm}'s MlpPolicy "
            f"({POLICY_MODULES[algorithm]}); the sidecar's algorithm is wrong or the model uses a custom "
            "policy, which only --trust-pickle (trust_pickle=True) can load."
        )
    D = _layout(config).size
    pk = side.get("policy_kwargs") if "policy_kwargs" in side else _plain_policy_kwargs(data, path)
    obs_shape, act_shape = _saved_shape(data, "observation_space"), _saved_shape(data, "action_space")
    # A named extractor acts for any N: the saved observation size is then not the variant's.
    _check_shapes((D,) if _any_n(pk) else obs_shape, act_shape, config, Path(path).stem)
    low, high = _saved_bounds(data, 2)
    obs_space = spaces.Box(-np.inf, np.inf, (D,), np.float32)
    act_space = spaces.Box(low, high, dtype=np.float32)
    kwargs = _network_kwargs(pk, path, config)
    if algorithm in ("PPO", "A2C") and isinstance(data.get("use_sde"), bool):
        kwargs.setdefault("use_sde", data["use_sde"])
    cls = getattr(sb3, algorithm).policy_aliases["MlpPolicy"]
    # A loaded policy only acts: it gets no optimizer (torch's first optimizer imports torch._dynamo,
    # seconds per process).
    kwargs["optimizer_class"] = _no_optimizer
    try:
        policy = cls(obs_space, act_space, lambda _: 0.0, **kwargs)
    except (TypeError, ValueError, AssertionError) as exc:
        raise ValueError(f"{path}: cannot build the {algorithm} network from policy_kwargs {pk}: {exc}.") from exc
    state = read_policy_weights(path)
    try:
        policy.load_state_dict(state, strict=True)
    except (RuntimeError, TypeError, AttributeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"{path}: the weights do not fit the network rebuilt from policy_kwargs {pk} "
                         f"({first}); give the right policy_kwargs in {Path(path).with_suffix('.json')}.") from None
    policy.set_training_mode(False)
    return policy


def _no_optimizer(params, lr=None, **kwargs) -> None:
    """The ``optimizer_class`` of a policy rebuilt to act: none (its ``optimizer`` is None)."""
    return None


#: The models a process loaded last (a leaderboard's worker scores each entry's seeds in turn).
_MODEL_CACHE: dict[tuple, object] = {}
MODEL_CACHE_SIZE = 8


def load_sb3_model(path: str | Path, config: FormationConfig, trust_pickle: bool = False):
    """(model or policy with ``predict``, sidecar dict) of a saved SB3 zip; safe unless ``trust_pickle``."""
    path = str(path)
    if not os.path.isfile(path):
        raise ValueError(f"Model file {path!r} does not exist.")
    side = read_sidecar(path)
    data = read_zip_data(path)
    algorithm = str(side.get("algorithm") or guess_algorithm(path, data)).upper()
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as exc:
        raise ValueError("Loading a model needs stable-baselines3: pip install 'formation-env[train]'.") from exc
    from .extractors import layout_kwargs

    st = os.stat(path)  # a file written again is loaded again
    key = (os.path.abspath(path), st.st_mtime_ns, st.st_size, algorithm, bool(trust_pickle),
           json.dumps(layout_kwargs(config), sort_keys=True), json.dumps(side, sort_keys=True))
    if key not in _MODEL_CACHE:
        if trust_pickle:
            import stable_baselines3 as sb3

            model = _full_load(getattr(sb3, algorithm), path)
        else:
            model = _safe_load(path, algorithm, config, data, side)
        while len(_MODEL_CACHE) >= MODEL_CACHE_SIZE:
            _MODEL_CACHE.pop(next(iter(_MODEL_CACHE)))  # the oldest
        _MODEL_CACHE[key] = model
    else:
        _MODEL_CACHE[key] = _MODEL_CACHE.pop(key)  # the newest again
    return _MODEL_CACHE[key], side


def _full_load(cls, path: str):
    """SB3's full load (it unpickles), also of a zip saved without the optimizer state (the
    zoo's): SB3's own ``load`` insists on ``policy.optimizer.pth``, inference needs only the
    weights."""
    from stable_baselines3.common.save_util import load_from_zip_file

    try:
        data, params, variables = load_from_zip_file(path, device="cpu")
    except Exception as exc:  # a broken pickle is the file's fault: a one-line error
        raise ValueError(f"{path}: SB3 could not unpickle it ({type(exc).__name__}: {exc}).") from exc
    if data is None or "policy" not in params:
        raise ValueError(f"{path}: not an SB3 model (no data or no policy weights in it).")
    if "policy.optimizer" in params:
        return cls.load(path, device="cpu")
    model = cls(policy=data["policy_class"], env=None, device="cpu", _init_setup_model=False)
    model.__dict__.update(data)
    model._setup_model()
    model.policy.load_state_dict(params["policy"])
    for name, value in (variables or {}).items():  # e.g. SAC's log_ent_coef
        if hasattr(model, name):
            getattr(model, name).data.copy_(value.data)
    return model


# ----------------------------------------------------------------- the policy
def _layout(config: FormationConfig):
    """The variant's observation layout, as its world builds it (the one place it is defined)."""
    return FormationWorld(config, 1).layout


def _check_shapes(obs_shape, act_shape, config: FormationConfig, name: str) -> None:
    d = _layout(config).size
    problems = []
    if obs_shape != (d,):
        hint = ""
        if obs_shape == (config.n_agents * d,):
            hint = " (it looks like a centralised model of all robots; the benchmark needs a shared per-robot policy)"
        problems.append(
            f"observation space shape {obs_shape} but variant {config.name!r} has per-robot "
            f"observations of shape ({d},) (N = {config.n_agents}, obstacle_slots = "
            f"{config.obstacle_slots}, neighbours = {config.neighbours}){hint}"
        )
    if act_shape != (2,):
        problems.append(f"action space shape {act_shape} but each robot takes a (2,) action")
    if problems:
        raise ValueError(f"{name} does not match variant {config.name!r}: " + "; ".join(problems) + ".")


def check_model_spaces(model, config: FormationConfig, name: str = "model") -> None:
    """ValueError unless ``model`` takes one robot's observation (D,) and gives a (2,) action."""
    obs_shape = tuple(getattr(model.observation_space, "shape", None) or ())
    act_shape = tuple(getattr(model.action_space, "shape", None) or ())
    _check_shapes(obs_shape, act_shape, config, name)


def _gaussian_actor(model):
    """The policy network of ``model`` (an algorithm, or its policy network alone) when it is an
    actor-critic with a Gaussian head (PPO, A2C), whose deterministic action is the head's mean
    (:meth:`SB3Policy._mean_actions`); else None (``predict`` acts)."""
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.policies import ActorCriticPolicy

    pol = getattr(model, "policy", model)
    gaussian = (isinstance(pol, ActorCriticPolicy) and isinstance(pol.action_dist, DiagGaussianDistribution)
                and not pol.squash_output)
    return pol if gaussian else None


class SB3Policy:
    """A stable-baselines3 model (or its policy network) used as a shared per-robot policy.

    Deterministic actions; ``model`` needs ``predict``, ``observation_space`` and ``action_space``.
    """

    batch_rows = True  # deterministic, per robot (formation_env.benchmark.batch)

    def __init__(self, model, config: FormationConfig, name: str = "sb3"):
        check_model_spaces(model, config, name)
        self.model = model
        self.config = config
        self.name = name
        self._actor = _gaussian_actor(model)

    def reset(self, seed: int | None = None) -> None:
        """Stateless (deterministic predict)."""

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        B, N, D = obs.shape
        if self._gaussian_actor():
            act = self._mean_actions(obs.reshape(B * N, D))
        else:
            act, _ = self.model.predict(obs.reshape(B * N, D), deterministic=True)
        return np.clip(np.asarray(act, dtype=np.float32).reshape(B, N, 2), -1.0, 1.0)

    def _gaussian_actor(self) -> bool:
        """Whether :meth:`act_batch` takes the head's mean (:func:`_gaussian_actor`) instead of ``predict``."""
        return self._actor is not None

    def _mean_actions(self, obs: np.ndarray) -> np.ndarray:
        """``model.predict(obs, deterministic=True)`` of a Gaussian actor-critic: the same tensors
        (features, the actor's latent, the head's mean, clipped to the action space) without
        building the distribution or the checks of ``predict`` (a third of its time here)."""
        import torch as th

        pol = self._actor
        with th.no_grad():
            features = pol.extract_features(th.as_tensor(obs, device=pol.device), pol.pi_features_extractor)
            mean = pol.action_net(pol.mlp_extractor.forward_actor(features))
        act = mean.cpu().numpy().reshape((-1, *pol.action_space.shape))
        return np.clip(act, pol.action_space.low, pol.action_space.high)


__all__ = ["SB3Policy", "SB3_ALGORITHMS", "check_model_spaces", "guess_algorithm", "load_sb3_model",
           "read_sidecar", "read_zip_data"]
