"""BenchMARL (1.5): a ``Task`` for every registered variant, and MAPPO / IPPO from the command line.

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig
    from formation_env.integrations.benchmarl import FormationTask

    task = FormationTask.TRACKING.get_task({"max_cycles": 100})
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               critic_model_config=MlpConfig.get_from_yaml(), seed=0,
               config=ExperimentConfig.get_from_yaml()).run()

or, with small CPU settings and a one-line summary (the last line, JSON)::

    python -m formation_env.integrations.benchmarl --algorithm mappo --variant OrientedAggregation --frames 60000
    python -m formation_env.integrations.benchmarl --algorithm ippo  --variant OrientedAggregation --frames 60000

The env is :class:`~formation_env.integrations.torchrl_env.FormationTorchEnv`, BenchMARL's
``n_envs_per_worker`` worlds batched in one (MAPPO's critic sees its ``state``), continuous
actions. Task config keys: ``max_cycles`` and any other config override of the variant;
``env: pettingzoo`` for TorchRL's ``PettingZooWrapper`` over the ParallelEnv instead, with
``render_mode`` (default ``"rgb_array"``).
Install order keeping the CPU torch: see the README section "MARL libraries".

**Export.** :func:`export_actor` (``--export DIR``) writes the trained actor as plain files
(weights only, plus a JSON of its network, action mapping and training settings) that
``formation-env benchmark --policy benchmarl:DIR`` scores at those settings without BenchMARL
(:mod:`formation_env.integrations.benchmarl_actor`).
"""

from __future__ import annotations

import copy
import json
import math
import sys

from . import require

require("benchmarl", "benchmarl")

from benchmarl.environments.common import Task  # noqa: E402
from benchmarl.environments.pettingzoo.common import PettingZooClass  # noqa: E402
from torchrl.data import Composite  # noqa: E402

from ..registration import make_parallel  # noqa: E402
from ..variants import VARIANTS  # noqa: E402


def task_variant(task_name: str) -> str:
    """``"ORIENTEDAGGREGATION"`` → ``"OrientedAggregation"``."""
    for name in VARIANTS:
        if name.upper() == task_name:
            return name
    raise ValueError(f"No variant for BenchMARL task {task_name!r}; tasks are {[v.upper() for v in VARIANTS]}.")


class FormationTaskClass(PettingZooClass):
    """The BenchMARL task class: our env, continuous actions, the global state for the critic.

    The env is :class:`~formation_env.integrations.torchrl_env.FormationTorchEnv`: the
    ``num_envs`` BenchMARL asks for (``on_policy_n_envs_per_worker``) are rows of one batched
    world, as VMAS's tasks do, so BenchMARL steps them in one call instead of a ``SerialEnv``.
    The task key ``env: pettingzoo`` gives TorchRL's ``PettingZooWrapper`` over the ParallelEnv
    instead (one world per env, stepped in turn; kept to measure the difference).
    """

    def _settings(self):
        overrides = copy.deepcopy(self.config)
        render_mode = overrides.pop("render_mode", "rgb_array")
        kind = overrides.pop("env", "batched")
        if kind not in ("batched", "pettingzoo"):
            raise ValueError(f"task key env must be 'batched' or 'pettingzoo', got {kind!r}.")
        return overrides, render_mode, kind

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        if not continuous_actions:
            raise ValueError("formation tasks have continuous actions only; set prefer_continuous_actions=True.")
        overrides, render_mode, kind = self._settings()
        variant = task_variant(self.name)
        if kind == "pettingzoo":
            from torchrl.envs import PettingZooWrapper

            return lambda: PettingZooWrapper(make_parallel(variant, render_mode=render_mode, **overrides),
                                             return_state=True, categorical_actions=True, seed=seed,
                                             device=device)
        from .torchrl_env import FormationTorchEnv

        return lambda: FormationTorchEnv(variant, num_envs=num_envs, seed=seed, device=device, **overrides)

    def _batched(self, env) -> bool:
        return env.batch_size != ()

    def observation_spec(self, env):
        if not self._batched(env):
            return super().observation_spec(env)
        spec = env.full_observation_spec_unbatched.clone()
        del spec["state"]
        return spec

    def state_spec(self, env):
        if not self._batched(env):
            return super().state_spec(env)
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def info_spec(self, env):
        return None if self._batched(env) else super().info_spec(env)

    def action_mask_spec(self, env):
        return None if self._batched(env) else super().action_mask_spec(env)

    def action_spec(self, env):
        return env.full_action_spec_unbatched if self._batched(env) else super().action_spec(env)

    def group_map(self, env):
        return env.group_map

    def has_render(self, env) -> bool:
        return not self._batched(env)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_state(self) -> bool:
        return True

    def max_steps(self, env) -> int:
        return int(self.config.get("max_cycles") or VARIANTS[task_variant(self.name)]().max_cycles)

    @staticmethod
    def env_name() -> str:
        return "formation"


class FormationTask(Task):
    """One member per registered variant (``FormationTask.TRACKING`` …); ``get_task(config)`` needs no YAML."""

    AGGREGATION = None
    AGGREGATIONANCHORED = None
    ORIENTEDAGGREGATION = None
    TRACKING = None
    ORIENTEDTRACKING = None
    OBSTACLETRACKING = None
    ORIENTEDOBSTACLETRACKING = None
    RANDOMOBSTACLES = None
    NARROWGAP = None
    BLOCKEDPATH = None
    SWARM = None
    NOISYTRACKING = None
    FOLLOWERFAILURE = None
    LARGESWARM = None
    HUGESWARM = None
    LOSSYCOMMS = None
    UNLABELLEDAGGREGATION = None
    UNLABELLEDSWARM = None
    UNLABELLEDLARGESWARM = None
    UNLABELLEDHUGESWARM = None

    @staticmethod
    def associated_class():
        return FormationTaskClass

    def get_task(self, config: dict | None = None) -> FormationTaskClass:
        """The task with ``config`` (config overrides of the variant; {} = the variant as registered)."""
        return FormationTaskClass(name=self.name, config=dict(config or {}))

    def get_from_yaml(self, path: str | None = None) -> FormationTaskClass:
        """No YAML is shipped: the variant's own config (``path``: a YAML of overrides)."""
        if path is None:
            return self.get_task({})
        import yaml

        with open(path) as fh:
            return self.get_task(yaml.safe_load(fh) or {})


def _actor_parts(experiment, group: str):
    """(the actor's MLP model, its TanhNormal module) of a BenchMARL MAPPO/IPPO experiment's group."""
    from benchmarl.models.mlp import Mlp
    from tensordict.nn import ProbabilisticTensorDictModule
    from torchrl.modules import TanhNormal

    policy = experiment.algorithm.get_policy_for_loss(group)
    mlps = [m for m in policy.modules() if isinstance(m, Mlp)]
    dists = [m for m in policy.modules() if isinstance(m, ProbabilisticTensorDictModule)]
    if len(mlps) != 1 or len(dists) != 1:
        raise ValueError(f"export_actor needs an actor of one BenchMARL Mlp and one distribution; group {group!r} "
                         f"has {len(mlps)} Mlp and {len(dists)} distribution modules (use MlpConfig).")
    dist = dists[0]
    kwargs = dict(dist.distribution_kwargs or {})
    if dist.distribution_class is not TanhNormal or kwargs.get("tanh_loc", False):
        raise ValueError(f"export_actor supports BenchMARL's TanhNormal actor (use_tanh_normal=True), got "
                         f"{dist.distribution_class.__name__} {kwargs}.")
    return mlps[0], kwargs


def _mlp_layers(mlp) -> tuple[list, str]:
    """([(weight, bias) tensors], activation name) of a BenchMARL ``Mlp`` (plain Linear/activation stack)."""
    import torch

    from ..benchmark.sb3 import ACTIVATIONS

    net = mlp.mlp  # torchrl MultiAgentMLP
    if getattr(net, "centralized", False):
        raise ValueError("export_actor: the actor MLP is centralised (it reads every robot's observation); "
                         "the benchmark's policies act from each robot's own observation.")
    children = list(net._empty_net.children())
    names = {cls: name for name, cls in ACTIVATIONS.items()}
    linear = children[0::2]
    acts = children[1::2]
    if (len(children) % 2 != 1 or not all(type(m) is torch.nn.Linear for m in linear)
            or len({type(a) for a in acts}) > 1):
        raise ValueError(f"export_actor: the actor MLP must alternate Linear layers and one activation, got "
                         f"{[type(m).__name__ for m in children]}.")
    act_name = names.get(type(acts[0]).__name__) if acts else "tanh"
    if act_name is None or (acts and repr(acts[0]) != repr(getattr(torch.nn, ACTIVATIONS[act_name])())):
        raise ValueError(f"export_actor: activation {acts[0]!r} is not one of {sorted(ACTIVATIONS)} "
                         "with default arguments.")
    params = net.params
    layers = []
    for i in range(0, len(children), 2):
        w, b = params[str(i), "weight"], params[str(i), "bias"]
        layers.append((w.detach().to("cpu", torch.float32).clone().contiguous(),
                       b.detach().to("cpu", torch.float32).clone().contiguous()))
    return layers, act_name


def export_actor(experiment, folder, overrides: dict | None = None, variant: str | None = None,
                 training: dict | None = None, group: str = "robot"):
    """Write the experiment's actor to ``folder`` (``actor.pt`` weights only + ``actor.json``); returns it.

    ``overrides`` are the env settings the run trained at (default: the task's config, i.e. the
    ``get_task(config)`` overrides, without ``render_mode``; ``max_cycles``, ``substeps`` …): the
    benchmark scores the actor at them. The format is
    :mod:`formation_env.integrations.benchmarl_actor`'s; no code is pickled.
    """
    from pathlib import Path

    import torch

    from .._atomic import atomic_write, atomic_write_text
    from . import benchmarl_actor as fmt

    if group not in experiment.group_map or len(experiment.group_map) != 1:
        raise ValueError(f"export_actor: expected the one agent group {group!r}, got {list(experiment.group_map)}.")
    variant = variant or task_variant(experiment.task.name)
    mlp, kwargs = _actor_parts(experiment, group)
    layers, act_name = _mlp_layers(mlp)
    share = bool(mlp.mlp.share_params)
    n_agents = len(experiment.group_map[group])
    sizes = [int(layers[0][0].shape[-1])] + [int(w.shape[-2]) for w, _ in layers]
    low, high = kwargs.get("low", -1.0), kwargs.get("high", 1.0)
    # the action spec's bounds, per robot and component: the same for every robot
    low_t, high_t = (torch.as_tensor(x, dtype=torch.float32).reshape(-1, sizes[-1] // 2) for x in (low, high))
    if not (bool((low_t == low_t[0]).all()) and bool((high_t == high_t[0]).all())):
        raise ValueError("export_actor: the robots' action bounds differ; the export holds one [low, high].")
    source = experiment.task.config if overrides is None else overrides
    clean = {k: v for k, v in copy.deepcopy(dict(source)).items() if k != "render_mode"}
    meta = {
        "format": fmt.FORMAT, "version": fmt.VERSION,
        "network": {"sizes": sizes, "activation": act_name, "share_params": share, "n_agents": n_agents},
        "actions": {"distribution": "TanhNormal", "low": low_t[0].tolist(), "high": high_t[0].tolist()},
        "settings": {"variant": variant, "overrides": clean, "train_overrides": clean, "selected_on": None},
        "training": dict(training or {}),
    }
    state = {}
    for i, (w, b) in enumerate(layers):
        state[f"weight_{i}"], state[f"bias_{i}"] = w, b
    out = Path(folder)
    atomic_write(out / fmt.WEIGHTS, lambda p: torch.save(state, p))
    atomic_write_text(out / fmt.META, json.dumps(meta, indent=2) + "\n")
    return out


def build(algorithm: str = "mappo", variant: str = "Tracking", frames: int = 6000, seed: int = 0,
          max_cycles: int = 100, n_envs: int = 4, out: str | None = None, overrides: dict | None = None,
          frames_per_batch: int | None = None, minibatch: int = 400, minibatch_iters: int = 4,
          lr: float = 3e-4, gamma: float = 0.99, lmbda: float = 0.9, num_cells=(256, 256),
          scale_mapping: str | None = None, share_params: bool = True, env: str = "batched"):
    """(a BenchMARL ``Experiment`` of MAPPO or IPPO on CPU, {"overrides", "hyperparameters"}), not run yet.

    | argument | meaning |
    |---|---|
    | frames | env steps (frames: one step of the world, every robot acting) in all |
    | max_cycles, overrides | the episode length (decisions) and other config overrides (``{"substeps": 10}``) |
    | n_envs, frames_per_batch | envs stepped in turn, frames per PPO update (default ``max_cycles·n_envs``) |
    | minibatch, minibatch_iters | frames per minibatch; passes over the whole batch per update (BenchMARL sweeps the batch in ceil(batch / minibatch) minibatches each pass: epochs = minibatch_iters, optimizer steps = minibatch_iters · ceil(batch / minibatch)) |
    | lr, gamma, lmbda | Adam step, discount, GAE λ |
    | num_cells, scale_mapping | the MLPs' hidden sizes (actor and critic); the std mapping (BenchMARL's default ``biased_softplus_1.0``) |
    | share_params | one actor for every robot (BenchMARL's ``share_policy_params``), else one per robot |
    | env | ``batched`` (:class:`~formation_env.integrations.torchrl_env.FormationTorchEnv`, the n_envs in one world) or ``pettingzoo`` (a ``SerialEnv`` of TorchRL ``PettingZooWrapper`` envs) |
    | out | BenchMARL's save folder (its CSV logs) |
    """
    import torch
    from benchmarl.algorithms import IppoConfig, MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from ..registration import make_config, variant_name

    algos = {"mappo": MappoConfig, "ippo": IppoConfig}
    if algorithm not in algos:
        raise ValueError(f"algorithm must be one of {sorted(algos)}, got {algorithm!r}.")
    env_overrides = {**dict(overrides or {}), "max_cycles": int(max_cycles)}
    try:
        make_config(variant, **env_overrides)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"settings {env_overrides} do not make a {variant} config ({exc}).") from None
    per_batch = int(frames_per_batch) if frames_per_batch else int(max_cycles) * int(n_envs)
    if per_batch < 1 or per_batch % int(n_envs):
        raise ValueError(f"frames_per_batch ({per_batch}) must be a positive multiple of n_envs ({n_envs}).")
    if env not in ("batched", "pettingzoo"):
        raise ValueError(f"env must be 'batched' or 'pettingzoo', got {env!r}.")
    task = FormationTask[variant_name(variant).upper()].get_task({**env_overrides, "render_mode": None,
                                                                  "env": env})
    exp = ExperimentConfig.get_from_yaml()
    exp.sampling_device = exp.train_device = exp.buffer_device = "cpu"
    exp.max_n_frames = max(int(frames), per_batch)
    exp.on_policy_collected_frames_per_batch = per_batch
    exp.on_policy_n_envs_per_worker = int(n_envs)
    exp.on_policy_minibatch_size = min(int(minibatch), per_batch)
    exp.on_policy_n_minibatch_iters = int(minibatch_iters)
    exp.gamma = float(gamma)
    exp.evaluation = False
    exp.render = False
    exp.loggers = ["csv"]
    exp.create_json = False
    exp.checkpoint_at_end = False
    exp.lr = float(lr)
    exp.share_policy_params = bool(share_params)
    if out is not None:
        exp.save_folder = out
    algo = algos[algorithm].get_from_yaml()
    algo.lmbda = float(lmbda)
    if scale_mapping is not None:
        algo.scale_mapping = scale_mapping
    model = MlpConfig.get_from_yaml()
    model.num_cells = [int(c) for c in num_cells]
    torch.set_num_threads(1)
    experiment = Experiment(task=task, algorithm_config=algo, model_config=model,
                            critic_model_config=copy.deepcopy(model), seed=int(seed), config=exp)
    hyper = {"frames_per_batch": per_batch, "n_envs": int(n_envs), "minibatch": exp.on_policy_minibatch_size,
             "minibatch_iters": int(minibatch_iters), "lr": float(lr), "gamma": float(gamma),
             "lmbda": float(lmbda), "num_cells": model.num_cells, "scale_mapping": algo.scale_mapping,
             "clip_epsilon": algo.clip_epsilon, "entropy_coef": algo.entropy_coef,
             "share_params": bool(share_params)}
    return experiment, {"overrides": env_overrides, "hyperparameters": hyper}


def run(algorithm: str = "mappo", variant: str = "Tracking", frames: int = 6000, seed: int = 0,
        max_cycles: int = 100, n_envs: int = 4, out: str | None = None, export: str | None = None,
        **kwargs) -> dict:
    """Build (:func:`build`, ``kwargs`` are its) and run; {"algorithm", "variant", "frames", "seconds", "frames_per_s", …}.

    ``seconds`` is the wall time of ``experiment.run()`` (collection + updates; set-up not
    included). ``export``: a folder the trained actor is exported to (:func:`export_actor`).
    """
    import time

    from ..registration import variant_name

    experiment, info = build(algorithm, variant, frames, seed, max_cycles, n_envs, out, **kwargs)
    t0 = time.perf_counter()
    experiment.run()
    seconds = time.perf_counter() - t0
    frames_done = int(experiment.total_frames)
    mean_return = float(getattr(experiment, "mean_return", float("nan")))
    summary = {"algorithm": algorithm, "variant": variant_name(variant), "frames": frames_done,
               "seconds": seconds, "frames_per_s": frames_done / seconds,
               # BenchMARL's mean return of the episodes that ended in the last batch (None: none ended)
               "mean_return": mean_return if math.isfinite(mean_return) else None,
               "folder": str(experiment.folder_name), "seed": int(seed), "overrides": info["overrides"]}
    if export is not None:
        import benchmarl
        import torch
        import torchrl

        training = {"library": "benchmarl", "algorithm": algorithm, "frames": frames_done, "seed": int(seed),
                    "wall_time_s": round(seconds, 1), "benchmarl": benchmarl.__version__,
                    "torchrl": torchrl.__version__, "torch": torch.__version__,
                    "hyperparameters": info["hyperparameters"]}
        export_actor(experiment, export, info["overrides"], variant_name(variant), training)
        summary["export"] = str(export)
    return summary


def main(argv: list[str] | None = None) -> int:
    import argparse

    from ..benchmark.settings import parse_set, sets_to_overrides

    p = argparse.ArgumentParser(prog="python -m formation_env.integrations.benchmarl",
                                description="MAPPO or IPPO (BenchMARL) on a formation variant, on CPU.")
    p.add_argument("--algorithm", choices=["mappo", "ippo"], default="mappo")
    p.add_argument("--variant", default="Tracking")
    p.add_argument("--frames", type=int, default=6000, help="env steps (frames) in all")
    p.add_argument("--max-cycles", type=int, default=100, help="episode length (decisions)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a config override of the variant (repeatable), e.g. --set substeps=10")
    p.add_argument("--n-envs", type=int, default=4)
    p.add_argument("--frames-per-batch", type=int, default=None, help="frames per update (default max_cycles·n_envs)")
    p.add_argument("--minibatch", type=int, default=400, help="frames per minibatch")
    p.add_argument("--minibatch-iters", type=int, default=4, help="minibatches per update")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lmbda", type=float, default=0.9, help="GAE lambda")
    p.add_argument("--num-cells", default="256,256", help="hidden sizes of actor and critic, comma-separated")
    p.add_argument("--scale-mapping", default=None, help="BenchMARL scale_mapping (default biased_softplus_1.0)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="BenchMARL's save folder (default: the working directory)")
    p.add_argument("--export", default=None, metavar="DIR",
                   help="export the trained actor to DIR (a --policy benchmarl:DIR of formation-env benchmark)")
    args = p.parse_args(argv)
    try:
        overrides = sets_to_overrides([parse_set(t) for t in args.set])
        cells = [int(c) for c in args.num_cells.split(",") if c.strip()]
        if not cells or min(cells) < 1:
            raise ValueError(f"--num-cells must be positive integers, got {args.num_cells!r}.")
        summary = run(args.algorithm, args.variant, args.frames, args.seed, args.max_cycles, args.n_envs,
                      args.out, overrides=overrides, frames_per_batch=args.frames_per_batch,
                      minibatch=args.minibatch, minibatch_iters=args.minibatch_iters, lr=args.lr,
                      gamma=args.gamma, lmbda=args.lmbda, num_cells=cells, scale_mapping=args.scale_mapping,
                      export=args.export)
    except ValueError as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
