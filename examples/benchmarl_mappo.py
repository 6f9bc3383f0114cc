"""BenchMARL: MAPPO (or IPPO) on a formation variant through the package's ``FormationTask``.

    pip install torch==2.13.0 && pip install -c constraints-cpu.txt benchmarl "formation-env"
    python examples/benchmarl_mappo.py                    # MAPPO, OrientedAggregation, 6000 frames
    python -m formation_env.integrations.benchmarl --algorithm ippo --variant OrientedAggregation --frames 60000 \
        --export runs/benchmarl_ippo
    formation-env benchmark --policy benchmarl:runs/benchmarl_mappo --variants OrientedAggregation

The trained actor is exported as weights + JSON (``export_actor``); the benchmark scores it at the
settings it records (here ``max_cycles`` 100) without BenchMARL.
"""

from benchmarl.algorithms import MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig

from formation_env.integrations.benchmarl import FormationTask, export_actor

config = ExperimentConfig.get_from_yaml()
config.sampling_device = config.train_device = config.buffer_device = "cpu"
config.max_n_frames = 6000
config.on_policy_collected_frames_per_batch = 1000
config.on_policy_n_envs_per_worker = 10
config.on_policy_minibatch_size = 500
config.evaluation = False
config.loggers = ["csv"]
experiment = Experiment(
    task=FormationTask.ORIENTEDAGGREGATION.get_task({"max_cycles": 100}),
    algorithm_config=MappoConfig.get_from_yaml(),
    model_config=MlpConfig.get_from_yaml(),
    critic_model_config=MlpConfig.get_from_yaml(),
    seed=0,
    config=config,
)
experiment.run()
print("mean return of the last batch:", experiment.mean_return)
export_actor(experiment, "runs/benchmarl_mappo")  # records the task's settings (max_cycles 100)
print("exported to runs/benchmarl_mappo: formation-env benchmark --policy benchmarl:runs/benchmarl_mappo")
