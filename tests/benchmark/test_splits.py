import numpy as np
import pytest

from formation_env.benchmark import episode_seed, make_split, policy_seed
from formation_env.benchmark.splits import SPLIT_SIZE
from formation_env.variants import VARIANTS


def test_split_is_fixed_by_name_version_and_index():
    a = make_split("Tracking", 5)
    b = make_split("formation/Tracking-v0", 5)
    assert a == b
    assert a.seeds[3] == episode_seed("Tracking", 3)
    assert a.policy_seeds[3] == policy_seed("Tracking", 3)
    # The documented derivation, spelled out.
    import hashlib

    ent = int.from_bytes(hashlib.sha256(b"formation-env/benchmark/Tracking-v0").digest()[:16], "big")
    ss = np.random.SeedSequence(ent, spawn_key=(3,))
    assert a.seeds[3] == int(ss.generate_state(1, np.uint64)[0])


def test_smaller_split_is_a_prefix_and_seeds_differ():
    small, big = make_split("Swarm", 3), make_split("Swarm", SPLIT_SIZE)
    assert big.seeds[:3] == small.seeds
    assert len(set(big.seeds)) == SPLIT_SIZE
    assert set(big.seeds).isdisjoint(big.policy_seeds)
    all_first = {episode_seed(v, 0) for v in VARIANTS}
    assert len(all_first) == len(VARIANTS)
    assert episode_seed("Tracking", 0, version=1) != episode_seed("Tracking", 0)


def test_bad_split_input():
    with pytest.raises(ValueError, match="Unknown variant"):
        make_split("Trackin", 3)
    with pytest.raises(ValueError, match="n_episodes"):
        make_split("Tracking", 0)
    with pytest.raises(ValueError, match="episode index"):
        episode_seed("Tracking", -1)
