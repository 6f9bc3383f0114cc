"""Same seed, same rollout, bit for bit: in this process, a fresh interpreter and a worker process."""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import pickle
import subprocess
import sys

import numpy as np
import pytest

import formation_env

VARIANTS = ["NoisyTracking", "RandomObstacles", "FollowerFailure", "OrientedObstacleTracking"]


def rollout_digest(variant: str, seed: int, steps: int = 200, policy: str = "baseline") -> str:
    """sha256 of every observation, reward and pose of a rollout."""
    from baselines import PotentialFieldPolicy, RandomPolicy

    env = formation_env.make_parallel(variant)
    obs, _ = env.reset(seed=seed)
    pol = PotentialFieldPolicy(env) if policy == "baseline" else RandomPolicy(env, seed=seed)
    h = hashlib.sha256()
    for _ in range(steps):
        if not env.agents:
            break
        obs, rew, *_ = env.step(pol.act(obs))
        h.update(np.stack(list(obs.values())).tobytes())
        h.update(np.array(list(rew.values())).tobytes())
        h.update(env.world.pose.tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("variant", VARIANTS)
def test_fresh_interpreter_and_worker_process_agree(variant):
    here = rollout_digest(variant, 42)
    root = str(__import__("pathlib").Path(formation_env.__file__).parent.parent)
    code = (
        f"import sys; sys.path.insert(0, {root!r}); "
        "from tests.hardening.test_determinism import rollout_digest; "
        f"print(rollout_digest({variant!r}, 42))"
    )
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           cwd=root).stdout.strip()
    with mp.get_context("spawn").Pool(1) as pool:
        worker = pool.apply(rollout_digest, (variant, 42))
    assert here == fresh == worker
    assert rollout_digest(variant, 43) != here


def test_random_policy_rollouts_repeat():
    assert rollout_digest("Swarm", 5, 50, "random") == rollout_digest("Swarm", 5, 50, "random")


def test_unpickled_env_continues_like_the_original_mid_episode():
    from baselines import PotentialFieldPolicy

    env = formation_env.make_parallel("NoisyTracking")
    obs, _ = env.reset(seed=9)
    pol = PotentialFieldPolicy(env)
    for _ in range(30):
        obs, *_ = env.step(pol.act(obs))
    env2, pol2 = pickle.loads(pickle.dumps((env, pol)))
    obs2 = obs
    for _ in range(50):
        obs, r1, *_ = env.step(pol.act(obs))
        obs2, r2, *_ = env2.step(pol2.act(obs2))
        assert r1 == r2
        for a in obs:
            np.testing.assert_array_equal(obs[a], obs2[a])
