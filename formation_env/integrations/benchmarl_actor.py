"""A BenchMARL actor exported to plain files, as a benchmark policy: ``--policy benchmarl:<dir>``.

:func:`formation_env.integrations.benchmarl.export_actor` (``python -m
formation_env.integrations.benchmarl ... --export DIR``) writes two files into ``<dir>``:

| file | content |
|---|---|
| ``actor.pt`` | the actor MLP's weights: a ``dict`` of tensors only (``weight_<i>``, ``bias_<i>`` of layer i), read with ``torch.load(weights_only=True)`` |
| ``actor.json`` | what the weights mean and what they were made at (below) |

``actor.json``:

| key | meaning |
|---|---|
| ``format`` | ``"formation-env/benchmarl-actor"`` and ``version`` 1 |
| ``network`` | ``sizes`` (``[obs_dim, hidden…, 2·action_dim]``), ``activation`` (a name of :data:`~formation_env.benchmark.sb3.ACTIVATIONS`, between the layers, none after the last), ``share_params`` (one MLP for every robot, else one per robot: weights of shape ``(N, out, in)``), ``n_agents`` |
| ``actions`` | ``distribution`` ``"TanhNormal"``, ``low``, ``high`` (per action component) |
| ``settings`` | as an SB3 sidecar's (:mod:`formation_env.benchmark.settings`): ``variant``, ``overrides`` (every env override the run trained at, ``max_cycles`` and ``substeps`` included; the benchmark scores the actor at them), ``train_overrides``, ``selected_on`` (null: the final actor, no split episode chose it) |
| ``training`` | informative: ``algorithm``, ``frames``, ``seed``, ``wall_time_s``, the library versions, the hyper-parameters |

**The deterministic action** is BenchMARL's (TorchRL's ``ProbabilisticActor`` under
``ExplorationType.DETERMINISTIC`` with its ``TanhNormal``): with ``y`` the last layer's output,
``loc`` its first ``action_dim`` components (``NormalParamExtractor`` splits ``y`` into loc and
scale), the action is ``clamp(tanh(loc), -(1 - ε), 1 - ε)`` with ε the float32 resolution
(1e-6), mapped affinely onto ``[low, high]`` when that is not ``[-1, 1]``. The scale half of
``y`` is not used.

**No code from the files runs**: ``actor.pt`` is read with ``torch.load(weights_only=True)``
(tensors and plain containers only), ``actor.json`` is JSON; the network is rebuilt here from
``sizes`` and ``activation`` and every tensor's shape is checked against them and the variant's
observation size.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

import numpy as np

FORMAT, VERSION = "formation-env/benchmarl-actor", 1
WEIGHTS, META = "actor.pt", "actor.json"
META_KEYS = ("format", "version", "network", "actions", "settings", "training")


def _fail(path, what: str) -> ValueError:
    return ValueError(f"BenchMARL actor {str(path)!r}: {what}")


def folder(rest: str) -> Path:
    """The export folder of a ``benchmarl:<rest>`` spec (``<rest>`` may also name its ``actor.pt``/``.json``)."""
    if not rest:
        raise ValueError("Policy 'benchmarl:' needs the folder an export wrote: --policy benchmarl:<dir>.")
    root = Path(rest)
    if root.name in (WEIGHTS, META):
        root = root.parent
    if not root.is_dir():
        raise _fail(rest, "is not a directory; pass the folder that export_actor (--export DIR) wrote.")
    missing = [n for n in (WEIGHTS, META) if not (root / n).is_file()]
    if missing:
        raise _fail(rest, f"has no {' and no '.join(missing)}; pass the folder that export_actor "
                          "(--export DIR) wrote.")
    return root


NETWORK_KEYS = ("sizes", "activation", "share_params", "n_agents")
ACTION_KEYS = ("distribution", "low", "high")
FLOAT32_MAX = 3.4028234663852886e38  # the actions are float32: a larger bound is infinite there


def read_meta(root: Path) -> dict:
    """``actor.json`` of an export folder, validated (see the module table)."""
    path = root / META
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise _fail(path, f"is not valid JSON ({exc}).") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise _fail(path, f"is not a BenchMARL actor description (needs \"format\": \"{FORMAT}\").")
    if meta.get("version") != VERSION:
        raise _fail(path, f"has version {meta.get('version')!r}; this formation-env reads version {VERSION}.")
    unknown = set(meta) - set(META_KEYS)
    if unknown:
        raise _fail(path, f"has unknown key(s) {sorted(unknown)}; valid keys are {list(META_KEYS)}.")
    net, act = meta.get("network"), meta.get("actions")
    if not isinstance(net, dict) or not isinstance(act, dict):
        raise _fail(path, "needs the objects 'network' and 'actions'.")
    for name, given, valid in (("network", net, NETWORK_KEYS), ("actions", act, ACTION_KEYS)):
        extra = set(given) - set(valid)
        if extra:
            raise _fail(path, f"{name} has unknown key(s) {sorted(extra)}; valid keys are {list(valid)}.")
    sizes = net.get("sizes")
    if (not isinstance(sizes, list) or len(sizes) < 2
            or not all(isinstance(s, int) and not isinstance(s, bool) and s > 0 for s in sizes)):
        raise _fail(path, f"network.sizes must be a list of >= 2 positive integers, got {sizes!r}.")
    if sizes[-1] % 2:
        raise _fail(path, f"network.sizes must end with 2 x the action components (a location and a scale "
                          f"each), an even number; it ends with {sizes[-1]}.")
    from ..benchmark.sb3 import ACTIVATIONS

    if net.get("activation") not in ACTIVATIONS:
        raise _fail(path, f"network.activation must be one of {sorted(ACTIVATIONS)}, got {net.get('activation')!r}.")
    if not isinstance(net.get("share_params"), bool) or not isinstance(net.get("n_agents"), int):
        raise _fail(path, "network needs share_params (true/false) and n_agents (an integer).")
    if act.get("distribution") != "TanhNormal":
        raise _fail(path, f"actions.distribution must be \"TanhNormal\", got {act.get('distribution')!r}.")
    dim = sizes[-1] // 2
    for key in ("low", "high"):
        v = act.get(key)
        if (not isinstance(v, list) or len(v) != dim
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                           and abs(x) <= FLOAT32_MAX for x in v)):
            raise _fail(path, f"actions.{key} must be {dim} numbers (network.sizes ends with 2 x {dim}), "
                              f"finite in float32 (|x| <= {FLOAT32_MAX:.3g}), not booleans; got {v!r}.")
    if not all(h > lo for lo, h in zip(act["low"], act["high"])):
        raise _fail(path, "actions.high must be above actions.low in every component.")
    settings = meta.get("settings")
    if settings is not None:
        from ..benchmark.sb3 import _check_settings

        _check_settings(settings, path)
    return meta


def read_weights(root: Path, meta: dict) -> list[tuple]:
    """``[(weight, bias), …]`` of ``actor.pt`` (weights only), shapes checked against ``meta``."""
    import torch

    path = root / WEIGHTS
    try:
        with warnings.catch_warnings():  # torch warns about the pickle protocol of files it then refuses
            warnings.simplefilter("ignore", UserWarning)
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError … for a bad file
        raise _fail(path, f"is not a weights-only torch file of tensors ({type(exc).__name__}); nothing in it "
                          "was run. Export the actor again with export_actor (--export DIR).") from None
    sizes, net = meta["network"]["sizes"], meta["network"]
    lead = () if net["share_params"] else (net["n_agents"],)
    expected = {}
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        expected[f"weight_{i}"], expected[f"bias_{i}"] = (*lead, n_out, n_in), (*lead, n_out)
    if not isinstance(state, dict) or set(state) != set(expected):
        got = sorted(state) if isinstance(state, dict) else type(state).__name__
        raise _fail(path, f"must hold the tensors {sorted(expected)}, got {got}.")
    for key, shape in expected.items():
        t = state[key]
        if not isinstance(t, torch.Tensor) or tuple(t.shape) != shape or t.dtype != torch.float32:
            raise _fail(path, f"{key} must be a float32 tensor of shape {shape}, got "
                              f"{getattr(t, 'dtype', type(t).__name__)} {tuple(getattr(t, 'shape', ()))}.")
        if not bool(torch.isfinite(t).all()):
            raise _fail(path, f"{key} holds NaN or infinite values.")
    return [(state[f"weight_{i}"], state[f"bias_{i}"]) for i in range(len(sizes) - 1)]


class BenchMARLActor:
    """An exported BenchMARL actor acting for the robots (batch interface of the benchmark).

    ``act_batch(obs (B, N, D)) -> (B, N, action_dim)``: BenchMARL's deterministic action (module docs).
    ``settings`` holds the export's recorded settings (the benchmark scores it at them).
    """

    batch_rows = True  # deterministic and stateless (formation_env.benchmark.batch)

    def __init__(self, layers: list[tuple], meta: dict, name: str = "benchmarl"):
        import torch

        from ..benchmark.sb3 import ACTIVATIONS

        self.layers, self.meta, self.name = layers, meta, name
        self.activation = getattr(torch.nn, ACTIVATIONS[meta["network"]["activation"]])()
        self.share_params = bool(meta["network"]["share_params"])
        low = torch.tensor(meta["actions"]["low"], dtype=torch.float32)
        high = torch.tensor(meta["actions"]["high"], dtype=torch.float32)
        trivial = bool((low == -1).all() and (high == 1).all())
        self.affine = None if trivial else ((high + low) / 2, (high - low) / 2)
        self.settings = meta.get("settings")

    def reset(self, seed: int | None = None) -> None:
        """Stateless (deterministic actions)."""

    def _mlp(self, x, layers):
        import torch.nn.functional as F

        for i, (w, b) in enumerate(layers):
            x = F.linear(x, w, b)
            if i < len(layers) - 1:
                x = self.activation(x)
        return x

    def forward(self, obs):
        """The deterministic action of a float32 tensor ``(…, N, D)`` (torch in, torch out)."""
        import torch

        if self.share_params:
            y = self._mlp(obs, self.layers)
        else:
            y = torch.stack([self._mlp(obs[..., i, :], [(w[i], b[i]) for w, b in self.layers])
                             for i in range(obs.shape[-2])], dim=-2)
        loc = y.chunk(2, -1)[0]
        lim = 1.0 - torch.finfo(loc.dtype).resolution
        a = loc.tanh().clamp(-lim, lim)
        if self.affine is not None:
            a = self.affine[0] + self.affine[1] * a
        return a

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        import torch

        obs = np.ascontiguousarray(obs, dtype=np.float32)
        with torch.no_grad():
            return self.forward(torch.from_numpy(obs)).numpy()


def read_export(rest: str):
    """(folder, validated meta, weights) of a ``benchmarl:<rest>`` spec."""
    root = folder(rest)
    meta = read_meta(root)
    return root, meta, read_weights(root, meta)


# ----------------------------------------------------------------- the ``benchmarl:`` plug-in
def load(rest: str, config) -> BenchMARLActor:
    """The exported actor at ``rest`` for the variant ``config`` (the ``benchmarl:`` spec)."""
    from ..envs import FormationParallelEnv

    try:
        import torch  # noqa: F401
    except ImportError:
        raise ValueError(f"Policy 'benchmarl:{rest}' needs torch: pip install 'formation-env[train]'.") from None
    root, meta, layers = read_export(rest)
    net = meta["network"]
    env = FormationParallelEnv(config)
    obs_dim, act_dim = env.observation_space("robot_0").shape[0], env.action_space("robot_0").shape[0]
    if net["sizes"][0] != obs_dim or net["sizes"][-1] != 2 * act_dim:
        raise _fail(rest, f"takes observations of {net['sizes'][0]} and gives {net['sizes'][-1] // 2} action "
                          f"components, but {config.name} has {obs_dim} and {act_dim} per robot.")
    if not net["share_params"] and net["n_agents"] != config.n_agents:
        raise _fail(rest, f"has one network per robot for {net['n_agents']} robots, but {config.name} has "
                          f"{config.n_agents}.")
    return BenchMARLActor(layers, meta, name=root.name or "benchmarl")


def model_path(rest: str) -> Path:
    """The weights file of the spec (the benchmark journals its sha256)."""
    return folder(rest) / WEIGHTS


def settings(rest: str) -> dict | None:
    """The settings the export records (``actor.json``'s ``settings``)."""
    return read_meta(folder(rest)).get("settings")


def label(spec: str) -> str:
    """``benchmarl:runs/mappo_seed0`` → ``mappo_seed0``."""
    rest = spec.partition(":")[2].rstrip("/" + os.sep)
    root = Path(rest)
    return (root.parent.name if root.name in (WEIGHTS, META) else root.name) or "benchmarl"
