"""Fixed, seeded evaluation splits: which episodes a variant is scored on.

Episode ``k`` (0-based) of variant ``V`` at version ``v`` (the ``-v<v>`` of
its registered id) is the episode the env draws after ``reset(seed=s_k)``,
with

    entropy = int.from_bytes(sha256(b"formation-env/benchmark/V-v<v>").digest()[:16], "big")
    s_k     = SeedSequence(entropy, spawn_key=(k,)).generate_state(1, uint64)[0]

That seed fixes everything the env draws at reset: the initial positions and
headings, the appearing obstacles (``RandomObstacles``), the failing robot
and its failure time (``FollowerFailure``); sensor and actuator noise
(``NoisyTracking``) and observation dropouts (``LossyComms``) continue from the
same generator during the episode.
The split depends only on the variant's name and version, so the numbers of
a split are comparable between runs, machines and papers; a change of a
variant's layout bumps its version and so its split. The split of size n is
the first n episodes, so a smaller split is a prefix of a larger one.

Stochastic policies get their own seed per episode, derived the same way
with ``spawn_key=(k, 1)`` (see :func:`policy_seed`), so a random policy's
actions do not depend on the worker that runs the episode.

Note that a shortened horizon (``max_cycles``) is a different task: the
appearing obstacles are placed along the goal path of the episode's
horizon, so compare numbers at equal horizon (the reference scores use
each variant's full one).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from ..registration import variant_name
from ..variants import VERSION

SPLIT_SIZE = 50
"""Episodes per variant in the standard evaluation split."""


def _entropy(name: str, version: int) -> int:
    tag = f"formation-env/benchmark/{name}-v{version}".encode()
    return int.from_bytes(hashlib.sha256(tag).digest()[:16], "big")


def episode_seed(variant: str, k: int, version: int = VERSION) -> int:
    """The ``reset`` seed of episode ``k`` of ``variant``'s split (a 64-bit integer)."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"episode index k must be an integer >= 0, got {k!r}.")
    ss = np.random.SeedSequence(_entropy(variant_name(variant), version), spawn_key=(int(k),))
    return int(ss.generate_state(1, np.uint64)[0])


def policy_seed(variant: str, k: int, version: int = VERSION) -> int:
    """The seed given to a stochastic policy in episode ``k`` of ``variant``'s split."""
    ss = np.random.SeedSequence(_entropy(variant_name(variant), version), spawn_key=(int(k), 1))
    return int(ss.generate_state(1, np.uint64)[0])


@dataclass(frozen=True)
class Split:
    """The first ``n_episodes`` episodes of a variant's evaluation split.

    | field | meaning |
    |---|---|
    | variant | variant name, e.g. ``"Tracking"`` |
    | version | the variant's version (``formation/<name>-v<version>``) |
    | seeds | (n,) reset seeds, episode k first |
    | policy_seeds | (n,) seeds for stochastic policies |
    """

    variant: str
    version: int
    seeds: tuple[int, ...]
    policy_seeds: tuple[int, ...]

    def __len__(self) -> int:
        return len(self.seeds)


def make_split(variant: str, n_episodes: int = SPLIT_SIZE, version: int = VERSION) -> Split:
    """The split of ``variant`` (a name or id) with ``n_episodes`` episodes."""
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}.")
    name = variant_name(variant)
    n = int(n_episodes)
    return Split(
        name, version,
        tuple(episode_seed(name, k, version) for k in range(n)),
        tuple(policy_seed(name, k, version) for k in range(n)),
    )
