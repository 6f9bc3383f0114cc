"""Episodes as rows of one batched world give each episode's numbers alone, bit for bit."""

import numpy as np
import pytest

from baselines import PotentialFieldPolicy, RandomPolicy
from formation_env.benchmark.batch import chunk_rows, row_bytes, run_episodes
from formation_env.benchmark.policies import load_policy
from formation_env.benchmark.splits import make_split
from formation_env.core import FormationWorld, Obstacle, accel
from formation_env.variants import VARIANTS


def _same(a, b):
    assert a.index == b.index and a.seed == b.seed
    for m in a.metrics:
        x, y = a.metrics[m], b.metrics[m]
        assert x == y or (np.isnan(x) and np.isnan(y)), (m, x, y)
    for k in a.curves:
        assert np.array_equal(a.curves[k], b.curves[k], equal_nan=True), k
    for k in a.trajectory:
        assert np.array_equal(a.trajectory[k], b.trajectory[k]), k


def _check(variant, make_policy, episodes=5, **overrides):
    cfg = VARIANTS[variant](**overrides)
    split = make_split(variant, episodes)
    seeds, pseeds = [int(s) for s in split.seeds[:episodes]], [int(s) for s in split.policy_seeds[:episodes]]
    batch = run_episodes(cfg, make_policy(cfg), seeds, pseeds, indices=range(episodes))
    for k in range(episodes):
        alone = run_episodes(cfg, make_policy(cfg), [seeds[k]], [pseeds[k]], indices=[k])[0]
        _same(alone, batch[k])
    return batch


@pytest.mark.parametrize("numba", [True, False] if accel.numba_available() else [False])
@pytest.mark.parametrize("variant", ["Tracking", "ObstacleTracking", "LossyComms", "NoisyTracking",
                                     "FollowerFailure", "RandomObstacles", "OrientedAggregation"])
def test_the_baseline_batched_gives_each_episode_alone(variant, numba, restore_switch):
    accel.use_numba(numba)
    _check(variant, PotentialFieldPolicy, max_cycles=150)


def test_a_stochastic_policy_acts_per_row_with_its_own_seed():
    batch = _check("Aggregation", RandomPolicy, max_cycles=60)
    assert len({e.metrics["control_effort"] for e in batch}) == len(batch)  # five different episodes


class NaNAtRow:
    """The baseline, but a NaN action for one robot at decision 20 in the episode whose
    first observed x of robot 0 is the smallest: rows end at different times."""

    def __init__(self, config):
        self.inner, self.t = PotentialFieldPolicy(config), 0

    def reset(self, seed=None):
        self.inner.reset(seed=seed)
        self.t, self.seed = 0, seed

    def act_batch(self, obs):
        a = self.inner.act_batch(obs)
        self.t += 1
        if self.t == 20 and self.seed is not None and self.seed % 2 == 0:
            a = a.copy()
            a[:, 1, 0] = np.nan
        return a


class EndsAt(NaNAtRow):
    """The baseline, but a NaN action at decision ``stops[policy seed]`` in those episodes."""

    def __init__(self, config, stops):
        super().__init__(config)
        self.stops = stops

    def act_batch(self, obs):
        a = self.inner.act_batch(obs)
        self.t += 1
        if self.stops.get(self.seed) == self.t:
            a = a.copy()
            a[:, 1, 0] = np.nan
        return a


def test_rows_of_different_lengths_and_invalid_actions():
    batch = _check("Tracking", NaNAtRow, episodes=6, max_cycles=80)
    durations = {e.metrics["duration"] for e in batch}
    stopped = [e for e in batch if e.metrics["invalid_actions"] > 0]
    assert stopped and len(stopped) < len(batch) and len(durations) == 2


class Straight:
    """Full speed ahead, no turning: each robot leaves the arena along its start heading."""

    batch_rows = True

    def act_batch(self, obs):
        a = np.zeros(obs.shape[:-1] + (2,), np.float32)
        a[..., 0] = 0.3
        return a


def test_rows_that_leave_the_arena_end_there():
    batch = _check("Aggregation", lambda cfg: Straight(), episodes=4, max_cycles=3000, arena_half_size=4.0)
    assert any(e.metrics["left_arena"] for e in batch) and len({e.metrics["duration"] for e in batch}) > 1


def test_an_sb3_model_batched_gives_each_episode_alone():
    pytest.importorskip("stable_baselines3")
    _check("Tracking", lambda cfg: load_policy("zoo:Tracking/residual_smooth/seed0", cfg), episodes=3,
           max_cycles=200)


def test_chunks_bound_the_memory():
    small, huge = VARIANTS["Tracking"](), VARIANTS["HugeSwarm"]()
    assert chunk_rows(small) >= 50 and chunk_rows(huge, budget=row_bytes(huge) * 3) == 3
    assert chunk_rows(huge, budget=1) == 1
    cfg = VARIANTS["Aggregation"](max_cycles=30)
    seeds = list(range(7))
    whole = run_episodes(cfg, PotentialFieldPolicy(cfg), seeds)
    pieces = run_episodes(cfg, PotentialFieldPolicy(cfg), seeds, budget=row_bytes(cfg) * 3)  # chunks of 3
    for a, b in zip(whole, pieces):
        _same(a, b)


@pytest.mark.parametrize("variant", ["Swarm", "ObstacleTracking"])
def test_row_bytes_bound_what_each_further_row_takes(variant, monkeypatch):
    import tracemalloc

    from formation_env.benchmark import batch

    cfg = VARIANTS[variant](max_cycles=300)
    monkeypatch.setattr(batch, "BLOCK_POINTS", 64 * cfg.n_agents)  # blocks of about 64 states either way
    run_episodes(cfg.replace(max_cycles=3), PotentialFieldPolicy(cfg), [0])  # compiled, warm

    def peak(rows):
        tracemalloc.start()
        try:
            run_episodes(cfg, PotentialFieldPolicy(cfg), list(range(rows)))
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    grown = peak(8) - peak(4)  # the blocks' temporaries are about the same for both
    assert 0 < grown <= 4 * row_bytes(cfg), (grown / 4, row_bytes(cfg))


def test_mismatched_seed_lists_are_refused():
    cfg = VARIANTS["Aggregation"](max_cycles=5)
    with pytest.raises(ValueError, match="as many policy seeds, indices and trajectory flags as seeds"):
        run_episodes(cfg, PotentialFieldPolicy(cfg), [1, 2], [3])


def test_benchmarks_in_a_shared_pool_reuse_it_and_give_the_same_numbers():
    from formation_env.benchmark import api, benchmark

    kw = dict(variants="Aggregation", episodes=4, horizon=20, workers=2, progress=False)
    alone = benchmark("baseline", **kw)
    with api.shared_pool(2):
        first = benchmark("baseline", **kw)
        pool = api._SHARED["pool"]
        second = benchmark("random", **kw)
        assert pool is not None and api._SHARED["pool"] is pool  # the same worker processes
    assert not api._SHARED  # closed on exit
    for a, b in zip(first.episodes, alone.episodes):
        assert all(a.metrics[m] == b.metrics[m] or (np.isnan(a.metrics[m]) and np.isnan(b.metrics[m]))
                   for m in a.metrics)
    assert len(second.episodes) == 4


@pytest.mark.parametrize("variant", ["OrientedTracking", "ObstacleTracking", "Aggregation", "Swarm"])
def test_the_errors_in_blocks_of_states_are_those_of_the_whole(variant, monkeypatch):
    """``_per_state`` cuts the states into blocks (uneven ones here, 64 states and up): every
    number equals the one a single block of all states gives."""
    from formation_env.benchmark import batch

    cfg = VARIANTS[variant]()
    world = FormationWorld(cfg, 3, seed=1)
    world.reset()
    rng = np.random.default_rng(0)
    poses = np.ascontiguousarray(world.pose[None] + rng.normal(0, 0.3, (130, 3, cfg.n_agents, 3))).reshape(
        390, cfg.n_agents, 3)
    goals = rng.normal(0, 1, (390, 2))
    monkeypatch.setattr(batch, "BLOCK_POINTS", 10**9)
    whole = batch._per_state(cfg, poses, goals)
    monkeypatch.setattr(batch, "BLOCK_POINTS", 70 * cfg.n_agents)  # 5 blocks of 78 states
    blocks = batch._per_state(cfg, poses, goals)
    assert whole[0].keys() == blocks[0].keys()
    for k in whole[0]:
        assert np.array_equal(whole[0][k], blocks[0][k], equal_nan=True), k
    for a, b in zip(whole[1:], blocks[1:]):
        assert (a is None and b is None) or np.array_equal(a, b)


@pytest.mark.parametrize("shape", [(601, 7, 6), (300, 1, 3), (130, 3, 24), (40, 2, 1000)])
def test_the_rows_path_lengths_are_those_of_each_row(shape, monkeypatch):
    """``_path_lengths`` (all rows at once, in blocks of states, rows of different lengths) gives,
    bit for bit, ``metrics.path_length`` of each row alone."""
    from formation_env.benchmark import batch
    from formation_env.core import metrics

    S, B, N = shape
    rng = np.random.default_rng(3)
    pose = rng.normal(0, 0.05, (S, B, N, 3)).cumsum(0)
    ends = rng.integers(0, S, B)  # a row may end at its first state
    ends[0] = S - 1
    for block in (batch.BLOCK_POINTS, 7 * B * N, B * N):  # one block, uneven blocks of 7 states, one state each
        monkeypatch.setattr(batch, "BLOCK_POINTS", block)
        lengths = batch._path_lengths(pose, ends)
        for b in range(B):
            p = np.ascontiguousarray(pose[:int(ends[b]) + 1, b, :, :2])
            assert np.array_equal(lengths[b], metrics.path_length(p))


def test_rows_without_a_trajectory_keep_their_metrics():
    cfg = VARIANTS["ObstacleTracking"](max_cycles=40)
    full = run_episodes(cfg, PotentialFieldPolicy(cfg), [4, 5, 6])
    some = run_episodes(cfg, PotentialFieldPolicy(cfg), [4, 5, 6], trajectories=[False, True, False])
    none = run_episodes(cfg, PotentialFieldPolicy(cfg), [4, 5, 6], trajectories=False)  # no command record at all
    assert [bool(e.trajectory) for e in some] == [False, True, False] and not any(e.trajectory for e in none)
    for a, b, c in zip(full, some, none):
        for x in (b, c):
            assert all(a.metrics[k] == x.metrics[k] or (np.isnan(a.metrics[k]) and np.isnan(x.metrics[k]))
                       for k in a.metrics)
            assert all(np.array_equal(a.curves[k], x.curves[k], equal_nan=True) for k in a.curves)
        # The effort summed decision by decision is ∫ Σ v² + ω² dt of the commands the trajectory keeps.
        cmd = a.trajectory["command"].astype(float)
        assert np.isclose(a.metrics["control_effort"], (cmd ** 2).sum() * cfg.decision_dt, rtol=1e-6)
        assert a.metrics["control_effort"] > 0
    assert all(np.array_equal(full[1].trajectory[k], some[1].trajectory[k]) for k in full[1].trajectory)
    with pytest.raises(ValueError, match="trajectory flags"):
        run_episodes(cfg, PotentialFieldPolicy(cfg), [4, 5], trajectories=[True])
    gen = run_episodes(cfg, PotentialFieldPolicy(cfg), [4, 5], trajectories=(k == 1 for k in range(2)))
    assert [bool(e.trajectory) for e in gen] == [False, True]


# Slots re-assigned every 0.5 s, and two walls across the aggregation's start area: robots touch them.
WALLS = {"reassign_every": 0.5, "obstacles": (Obstacle.segment((-3.0, 0.0), (3.0, 0.0), name="w1"),
                                              Obstacle.segment((0.0, -3.0), (0.0, 3.0), name="w2"))}


@pytest.mark.parametrize("variant, cycles, random", [
    ("ObstacleTracking", 160, False), ("Swarm", 160, False), ("UnlabelledSwarm", 160, False),
    ("LargeSwarm", 150, False), ("FollowerFailure", 160, False),
    ("RandomObstacles", 150, True), ("LargeSwarm", 150, True),  # random actions: contacts
    ("UnlabelledAggregation", 160, False)])  # with WALLS
def test_states_scored_block_by_block_give_each_episode_alone(variant, cycles, random, monkeypatch):
    """The runner scores the states in blocks as the rows step (here blocks of 7 states, 64 for the
    swarms' row-by-row contact search, against rows that end at different decisions): every number
    is the one of the episode alone, whose states make one block; contacts across block edges count once."""
    from formation_env.benchmark import batch

    cfg = VARIANTS[variant](max_cycles=cycles, **(WALLS if variant == "UnlabelledAggregation" else {}))
    split = make_split(variant, 4)
    seeds, pseeds = [int(s) for s in split.seeds[:4]], [int(s) for s in split.policy_seeds[:4]]
    keep = [True, False, False, True]
    stops = {pseeds[1]: 23, pseeds[2]: 50}  # mid-block: the blocks hold states 0-6, 7-13, …

    def policy():
        return RandomPolicy(cfg) if random else EndsAt(cfg, stops)
    alone = [run_episodes(cfg, policy(), [s], [p], indices=[k], trajectories=keep[k])[0]
             for k, (s, p) in enumerate(zip(seeds, pseeds))]
    monkeypatch.setattr(batch, "BLOCK_POINTS", 7 * 4 * cfg.n_agents)
    blocks = run_episodes(cfg, policy(), seeds, pseeds, indices=range(4), trajectories=keep)
    for a, b in zip(alone, blocks):
        _same(a, b)
    if random:  # contacts, some of them on and off across blocks
        assert sum(e.metrics["agent_collisions"] + e.metrics["obstacle_collisions"] for e in blocks) >= 3
    else:
        assert len({e.metrics["duration"] for e in blocks}) == 3  # rows of three lengths
    if variant == "UnlabelledAggregation":  # a row whose robots swapped slots touched a wall (counted per robot)
        assert any((e.trajectory["robots"] != np.arange(cfg.n_agents)).any() and e.metrics["obstacle_collisions"] >= 1
                   for e in blocks if e.trajectory)


@pytest.mark.parametrize("block", [1, 2, 5, 64])
def test_onsets_block_by_block_are_those_of_the_whole(block):
    """``_onsets`` over blocks of states (carrying the last state of each) adds up to
    ``metrics.count_onsets`` of each row's valid states."""
    from formation_env.benchmark import batch
    from formation_env.core import metrics

    rng = np.random.default_rng(5)
    S, B, P = 40, 5, 7
    active = rng.random((S, B, P)) < 0.4
    ends = np.array([39, 0, 12, 13, 27])
    total, before = np.zeros(B, np.int64), None
    for lo in range(0, S, block):
        hi = min(S, lo + block)
        valid = np.arange(lo, hi)[:, None] <= ends[None, :]
        total += batch._onsets(active[lo:hi], before, valid)
        before = active[hi - 1]
    assert total.tolist() == [metrics.count_onsets(active[:e + 1, b]) for b, e in enumerate(ends)]
    assert total.min() > 0


@pytest.mark.parametrize("points", [7 * 24, 1])  # blocks of 7, 7 and 1 states; of 2 states (the least)
def test_a_last_block_of_one_state_gives_the_numbers_of_one_block(points, monkeypatch):
    """A row alone whose last block holds one state: that state's errors are those it has in a
    block of many (a single state would sum its 276 pairs' errors in another order: on Swarm,
    in most states a last bit apart)."""
    from formation_env.benchmark import batch

    cfg = VARIANTS["Swarm"](max_cycles=14)  # states 0 … 14
    whole = run_episodes(cfg, PotentialFieldPolicy(cfg), [3], [4])[0]
    monkeypatch.setattr(batch, "BLOCK_POINTS", points)
    _same(whole, run_episodes(cfg, PotentialFieldPolicy(cfg), [3], [4])[0])
