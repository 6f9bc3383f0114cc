"""Formation graphs and lossy communication in the observation (``core/observation.py``).

The neighbour slots of a formation graph are fixed (each robot's graph neighbours in
index order, padded with itself); contacts are still sensed among the nearest robots;
dropouts come from the world's generator only and read (0, 0) with ``valid`` 0. Both
paths (numpy and numba) give the same numbers.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from formation_env.core import FormationWorld, ObservationLayout, accel, make_formation
from formation_env.variants import make_config


@pytest.fixture(params=[False, True], ids=["numpy", "numba"])
def numba_on(request, restore_switch):
    """Each test on both core paths (the numba one skipped without numba)."""
    if request.param:
        pytest.importorskip("numba")
    accel.use_numba(request.param)
    return request.param


def _graph_config(**kw):
    # LargeSwarm's scene at N = 30: a disc on its Delaunay graph, contacts among the 4 nearest.
    return make_config("LargeSwarm", formation=make_formation("disc", 30, graph="delaunay"),
                       neighbours=4, max_cycles=50, **kw)


def test_the_slots_are_the_graph_neighbours_whatever_the_robots_do(numba_on):
    cfg = _graph_config()
    nbr, desired, degree = cfg.formation.neighbour_table()
    lay = ObservationLayout.from_config(cfg)
    assert lay.observed_agents == nbr.shape[1] and lay.graph_slots == nbr.shape[1]
    assert "valid" in lay.slices and "neighbours" in lay.slices
    w = FormationWorld(cfg, 2, seed=4)
    w.reset()
    rng = np.random.default_rng(0)
    for _ in range(3):
        w.step(rng.uniform(-1, 1, (2, cfg.n_agents, 2)))
        o = lay.unpack(w.observe())
        np.testing.assert_array_equal(o["neighbours"], np.broadcast_to(nbr, o["neighbours"].shape))
        np.testing.assert_array_equal(o["desired_distances"],
                                      np.broadcast_to(desired, (2,) + desired.shape).astype(np.float32))
        valid = np.arange(nbr.shape[1])[None, :] < degree[:, None]
        np.testing.assert_array_equal(o["valid"], np.broadcast_to(valid, o["valid"].shape))
        pos = w.pose[..., :2]
        want = pos[:, nbr] - pos[:, :, None, :]
        np.testing.assert_array_equal(o["others"], want.astype(np.float32))
        assert not o["others"][:, ~valid].any()  # the padding reads (0, 0)


def test_contacts_are_sensed_among_the_nearest_not_the_graph(numba_on):
    cfg = _graph_config()
    nbr, _, _ = cfg.formation.neighbour_table()
    far = next(j for j in range(cfg.n_agents) if j not in nbr[0] and j != 0)
    w = FormationWorld(cfg, 1, seed=0)
    w.reset()
    pose = w.pose.copy()
    pose[0, far, :2] = pose[0, 0, :2] + (0.05, 0.0)  # a non-neighbour on top of robot 0
    w.set_state(pose=pose)
    hits = w.sense()["agent_hits"][0]
    assert hits[0] >= 1 and hits[far] >= 1
    # The formation term is over robot i's graph edges (the padding adds exactly 0).
    s = w.sense()
    res = FormationWorld(cfg, 1, seed=0)
    res.reset()
    res.set_state(pose=pose)
    r = res.step(np.zeros((1, cfg.n_agents, 2)))
    d = np.linalg.norm(res.pose[0, nbr, :2] - res.pose[0, :, None, :2], axis=-1)
    deg = cfg.formation.neighbour_table()[2]
    np.testing.assert_allclose(r.terms["formation"][0], -np.abs(d - cfg.formation.neighbour_table()[1]).sum(1) / deg)
    assert s["dist"].shape == (1, cfg.n_agents, nbr.shape[1])


def test_dropouts_come_from_the_worlds_generator_and_read_invalid(restore_switch):
    cfg = make_config("LossyComms", max_cycles=400)
    lay = ObservationLayout.from_config(cfg)
    assert cfg.dropout == 0.3 and lay.validity and lay.observed_agents == 5

    def run(config, seed):
        w = FormationWorld(config, 4, seed=seed)
        w.reset()
        rng = np.random.default_rng(1)
        obs, rewards = [], []
        for _ in range(200):
            rewards.append(w.step(rng.uniform(-1, 1, (4, 6, 2))).rewards)
            obs.append(w.observe())
        return np.array(obs), np.array(rewards)

    obs, rew = run(cfg, 7)
    again, _ = run(cfg, 7)
    other, _ = run(cfg, 8)
    np.testing.assert_array_equal(obs, again)  # deterministic per seed
    assert not np.array_equal(obs, other)
    o = lay.unpack(obs)
    dropped = o["valid"] == 0
    assert abs(dropped.mean() - 0.3) < 0.02  # 24 000 draws
    assert not o["others"][dropped].any() and o["others"][~dropped].all(axis=-1).mean() > 0.99
    # Only the observation is lossy: the same actions give the same rewards without dropout.
    _, clean = run(cfg.replace(dropout=0.0), 7)
    np.testing.assert_array_equal(rew, clean)
    with pytest.raises(ValueError, match="dropout must be a probability in"):
        cfg.replace(dropout=1.0)


def test_dropouts_and_graph_slots_are_bit_identical_on_both_paths(restore_switch):
    pytest.importorskip("numba")
    for cfg in (_graph_config(dropout=0.2, sensor_noise=0.02), make_config("LossyComms")):
        ref = FormationWorld(cfg, 2, seed=5)
        ref.reset()
        fast = copy.deepcopy(ref)
        rng = np.random.default_rng(2)
        for _ in range(15):
            a = rng.uniform(-1, 1, (2, cfg.n_agents, 2))
            accel.use_numba(False)
            r_ref, o_ref = ref.step(a), ref.observe()
            accel.use_numba(True)
            r_fast, o_fast = fast.step(a), fast.observe()
            np.testing.assert_array_equal(o_fast, o_ref)
            np.testing.assert_array_equal(r_fast.rewards, r_ref.rewards)
            np.testing.assert_array_equal(r_fast.sense["agent_hits"], r_ref.sense["agent_hits"])
        assert fast.rng.bit_generator.state == ref.rng.bit_generator.state
        # A second observe() of the same state draws afresh, on both paths alike.
        accel.use_numba(False)
        o_ref = ref.observe()
        accel.use_numba(True)
        np.testing.assert_array_equal(fast.observe(), o_ref)
