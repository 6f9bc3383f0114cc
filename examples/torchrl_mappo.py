"""MAPPO with TorchRL's own parts on the batched env (after TorchRL's multi-agent PPO tutorial).

    python examples/torchrl_mappo.py --variant Tracking --n-envs 32 --iterations 20

One shared actor for all robots (a ``MultiAgentMLP`` over each robot's observation), a
centralised critic that reads every robot's observation, ``ClipPPOLoss`` with GAE, a
``SyncDataCollector`` on :class:`~formation_env.integrations.torchrl_env.FormationTorchEnv`.
Prints one JSON line per iteration (frames, mean reward per robot and decision, frames/s).
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from tensordict.nn import TensorDictModule
from tensordict.nn.distributions import NormalParamExtractor
from torch import nn
from torchrl.collectors import SyncDataCollector
from torchrl.data import LazyTensorStorage, SamplerWithoutReplacement, TensorDictReplayBuffer
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from formation_env.integrations.torchrl_env import FormationTorchEnv


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="Tracking")
    ap.add_argument("--n-envs", type=int, default=32)
    ap.add_argument("--steps", type=int, default=100, help="decisions per world per iteration")
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--minibatch", type=int, default=800, help="frames per minibatch")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    env = FormationTorchEnv(args.variant, num_envs=args.n_envs, seed=args.seed, substeps=5, max_cycles=200)
    N, D = env.n_agents, env.world.obs_dim
    policy_net = nn.Sequential(MultiAgentMLP(D, 2 * 2, N, centralised=False, share_params=True, depth=2,
                                             num_cells=128, activation_class=nn.Tanh),
                               NormalParamExtractor())
    module = TensorDictModule(policy_net, in_keys=[("robot", "observation")],
                              out_keys=[("robot", "loc"), ("robot", "scale")])
    spec = env.full_action_spec_unbatched[("robot", "action")]
    actor = ProbabilisticActor(module, spec=env.full_action_spec_unbatched, in_keys=[("robot", "loc"), ("robot", "scale")],
                               out_keys=[("robot", "action")], distribution_class=TanhNormal,
                               distribution_kwargs={"low": spec.space.low, "high": spec.space.high},
                               return_log_prob=True, log_prob_key=("robot", "sample_log_prob"))
    critic = TensorDictModule(MultiAgentMLP(D, 1, N, centralised=True, share_params=True, depth=2, num_cells=128,
                                            activation_class=nn.Tanh),
                              in_keys=[("robot", "observation")], out_keys=[("robot", "state_value")])
    per_batch = args.n_envs * args.steps
    collector = SyncDataCollector(env, actor, frames_per_batch=per_batch,
                                  total_frames=per_batch * args.iterations, device="cpu")
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(per_batch), sampler=SamplerWithoutReplacement(),
                                    batch_size=args.minibatch)
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=0.2, entropy_coeff=1e-4,
                       normalize_advantage=False)
    loss.set_keys(reward=("robot", "reward"), action=("robot", "action"), value=("robot", "state_value"),
                  sample_log_prob=("robot", "sample_log_prob"), done=("robot", "done"),
                  terminated=("robot", "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), 3e-4)
    t0, frames = time.perf_counter(), 0
    for k, batch in enumerate(collector):
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
        buffer.extend(batch.reshape(-1))
        for _ in range(args.epochs):
            for _ in range(per_batch // args.minibatch):
                out = loss(buffer.sample())
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
                optim.zero_grad()
        collector.update_policy_weights_()
        frames += batch.numel()
        print(json.dumps({"iteration": k, "frames": frames,
                          "reward": float(batch["next", "robot", "reward"].mean()),
                          "frames_per_s": frames / (time.perf_counter() - t0)}), flush=True)
    collector.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
