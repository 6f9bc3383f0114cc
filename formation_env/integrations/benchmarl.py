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

The env is TorchRL's ``PettingZooWrapper`` over the variant's ParallelEnv with
``return_state=True`` (MAPPO's critic sees ``state()``), continuous actions, rendered as
``rgb_array``. Task config keys: ``max_cycles`` and any other config override of the variant.
Install order keeping the CPU torch: see the README section "MARL libraries".
"""

from __future__ import annotations

import copy
import json
import sys

from . import require

require("benchmarl", "benchmarl")

from benchmarl.environments.common import Task  # noqa: E402
from benchmarl.environments.pettingzoo.common import PettingZooClass  # noqa: E402

from ..registration import make_parallel  # noqa: E402
from ..variants import VARIANTS  # noqa: E402


def task_variant(task_name: str) -> str:
    """``"ORIENTEDAGGREGATION"`` → ``"OrientedAggregation"``."""
    for name in VARIANTS:
        if name.upper() == task_name:
            return name
    raise ValueError(f"No variant for BenchMARL task {task_name!r}; tasks are {[v.upper() for v in VARIANTS]}.")


class FormationTaskClass(PettingZooClass):
    """The BenchMARL task class: PettingZoo's spec handling, our env, continuous actions."""

    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        from torchrl.envs import PettingZooWrapper

        if not continuous_actions:
            raise ValueError("formation tasks have continuous actions only; set prefer_continuous_actions=True.")
        overrides = copy.deepcopy(self.config)
        variant = task_variant(self.name)
        return lambda: PettingZooWrapper(make_parallel(variant, render_mode="rgb_array", **overrides),
                                         return_state=True, categorical_actions=True, seed=seed,
                                         device=device)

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


def run(algorithm: str = "mappo", variant: str = "Tracking", frames: int = 6000, seed: int = 0,
        max_cycles: int = 100, n_envs: int = 4, out: str | None = None) -> dict:
    """A small CPU run of MAPPO or IPPO; {"algorithm", "variant", "frames", "seconds", "mean_return"}."""
    import time

    from benchmarl.algorithms import IppoConfig, MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from ..registration import variant_name

    algos = {"mappo": MappoConfig, "ippo": IppoConfig}
    if algorithm not in algos:
        raise ValueError(f"algorithm must be one of {sorted(algos)}, got {algorithm!r}.")
    task = FormationTask[variant_name(variant).upper()].get_task({"max_cycles": int(max_cycles)})
    exp = ExperimentConfig.get_from_yaml()
    per_batch = int(max_cycles) * int(n_envs)
    exp.sampling_device = exp.train_device = exp.buffer_device = "cpu"
    exp.max_n_frames = max(int(frames), per_batch)
    exp.on_policy_collected_frames_per_batch = per_batch
    exp.on_policy_n_envs_per_worker = int(n_envs)
    exp.on_policy_minibatch_size = min(400, per_batch)
    exp.on_policy_n_minibatch_iters = 4
    exp.evaluation = False
    exp.render = False
    exp.loggers = ["csv"]
    exp.create_json = False
    exp.checkpoint_at_end = False
    exp.lr = 3e-4
    if out is not None:
        exp.save_folder = out
    experiment = Experiment(task=task, algorithm_config=algos[algorithm].get_from_yaml(),
                            model_config=MlpConfig.get_from_yaml(),
                            critic_model_config=MlpConfig.get_from_yaml(), seed=int(seed), config=exp)
    t0 = time.perf_counter()
    experiment.run()
    seconds = time.perf_counter() - t0
    return {"algorithm": algorithm, "variant": variant_name(variant), "frames": int(experiment.total_frames),
            "seconds": seconds, "mean_return": float(experiment.mean_return)
            if hasattr(experiment, "mean_return") else None, "folder": str(experiment.folder_name)}


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m formation_env.integrations.benchmarl",
                                description="MAPPO or IPPO (BenchMARL) on a formation variant, on CPU.")
    p.add_argument("--algorithm", choices=["mappo", "ippo"], default="mappo")
    p.add_argument("--variant", default="Tracking")
    p.add_argument("--frames", type=int, default=6000, help="env steps (frames) in all")
    p.add_argument("--max-cycles", type=int, default=100, help="episode length (decisions)")
    p.add_argument("--n-envs", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="BenchMARL's save folder (default: the working directory)")
    args = p.parse_args(argv)
    try:
        summary = run(args.algorithm, args.variant, args.frames, args.seed, args.max_cycles, args.n_envs,
                      args.out)
    except ValueError as exc:
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
