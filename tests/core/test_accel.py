"""The numba kernels give the numpy reference's numbers; the switch and the neighbour mode.

The numpy path of :class:`FormationWorld` is the reference; with numba
installed (the ``dev`` extra has it) every variant is stepped on both paths
from the same state and compared bit for bit: poses, commands, observations,
rewards and their terms, sensing, and the generator's state (same draws).
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys

import numpy as np
import pytest

from formation_env.core import (
    FormationConfig,
    FormationWorld,
    ObservationLayout,
    Obstacle,
    accel,
    make_formation,
)
from formation_env.core.sensing import neighbour_indices
from formation_env.variants import VARIANTS

from ..conftest import every_variant

numba = pytest.importorskip("numba", reason="the numba path needs the fast extra")


def _step_both(cfg, B=3, steps=40, seed=1, action_scale=1.2):
    """Step twin worlds on the numpy and the numba path; yield both results each step."""
    ref = FormationWorld(cfg, B, seed=seed)
    ref.reset()
    fast = copy.deepcopy(ref)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        a = rng.uniform(-action_scale, action_scale, (B, cfg.n_agents, 2))
        accel.use_numba(False)
        r_ref, o_ref = ref.step(a), ref.observe()
        accel.use_numba(True)
        r_fast, o_fast = fast.step(a), fast.observe()
        yield ref, fast, r_ref, r_fast, o_ref, o_fast


def _assert_same(ref, fast, r_ref, r_fast, o_ref, o_fast):
    np.testing.assert_array_equal(fast.pose, ref.pose)
    np.testing.assert_array_equal(fast.command, ref.command)
    assert o_fast.dtype == np.float32
    np.testing.assert_array_equal(o_fast, o_ref)
    np.testing.assert_array_equal(r_fast.rewards, r_ref.rewards)
    assert list(r_fast.terms) == list(r_ref.terms)
    for k in r_ref.terms:
        np.testing.assert_array_equal(r_fast.terms[k], r_ref.terms[k], err_msg=k)
    for k in ("others", "dist", "nearest", "obstacle_dist", "obstacle_hits", "agent_hits",
              "clearance"):
        np.testing.assert_array_equal(r_fast.sense[k], r_ref.sense[k], err_msg=k)
    for k in ("terminated", "truncated", "left_arena"):
        np.testing.assert_array_equal(getattr(r_fast, k), getattr(r_ref, k))
    assert fast.rng.bit_generator.state == ref.rng.bit_generator.state


@pytest.mark.parametrize("variant", every_variant())
def test_numba_path_is_bit_identical_to_numpy_on_every_variant(variant, restore_switch):
    cfg = VARIANTS[variant](max_cycles=30)  # truncation happens inside the run
    hit_something = False
    for out in _step_both(cfg):
        _assert_same(*out)
        hit_something |= bool(out[2].truncated.any())
    assert hit_something


def test_numba_path_matches_on_collisions_capsules_and_anchors(restore_switch):
    # Robots spawned on top of each other and of a capsule, anchored robots, an offset point:
    # the hit counters and frozen-robot branches are exercised.
    cfg = FormationConfig(
        formation=make_formation("line", 5, spacing=0.5), offset=0.05, anchored=(2,),
        obstacles=(Obstacle(((0.0, 0.0, 1.0, 0.5, 0.3),)), Obstacle.circle((0.5, -0.5), 0.4)),
        spawn_half_extent=0.6, spawn_min_separation=0.0, robot_radius=0.3, theta_ref=0.3,
        terminate_on_collision=True, max_cycles=50,
    )
    hits = 0
    for out in _step_both(cfg, B=4, steps=30, action_scale=1.0):
        _assert_same(*out)
        hits += int(out[2].sense["agent_hits"].sum() + out[2].sense["obstacle_hits"].sum())
    assert hits > 0


@pytest.mark.parametrize("n, k", [(12, 3), (130, 5)])  # argpartition; k-d tree from N = 128
def test_neighbour_mode_is_the_same_on_both_paths(n, k, restore_switch):
    cfg = VARIANTS["ObstacleTracking"](
        formation=make_formation("grid", n, spacing=1.0), neighbours=k, max_cycles=100,
        spawn_half_extent=float(max(1.5, 0.5 * np.sqrt(n))), arena_half_size=40.0)
    for out in _step_both(cfg, B=2, steps=8):
        _assert_same(*out)


def test_use_numba_checks_its_argument_and_returns_the_previous_setting(restore_switch):
    with pytest.raises(ValueError, match="True or False"):
        accel.use_numba("yes")
    accel.use_numba(True)
    assert accel.use_numba(False) is True and accel.numba_enabled() is False


def test_environment_variable_turns_numba_off():
    code = "from formation_env.core import accel; print(accel.numba_enabled())"
    env = dict(os.environ, FORMATION_ENV_NUMBA="0")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=root, check=True)
    assert out.stdout.strip() == "False"


# ------------------------------------------------------------- neighbour mode
def test_neighbours_config_is_validated():
    cfg = FormationConfig()  # N = 6
    for bad in (0, 6, 1.5, True, "3"):
        with pytest.raises(ValueError, match="neighbours"):
            cfg.replace(neighbours=bad)
    assert cfg.replace(neighbours=5).neighbours == 5


def test_neighbour_layout_describes_the_k_slots_and_the_indices():
    lay = ObservationLayout(10, 4, neighbours=3)
    sl = lay.slices
    assert sl["others"].stop - sl["others"].start == 6
    assert sl["desired_distances"].stop - sl["desired_distances"].start == 3
    assert sl["neighbours"].stop - sl["neighbours"].start == 3
    assert lay.size == 6 + 6 + 2 + 3 + 3 + 4 + 12 + 3
    assert "neighbours" in lay.table() and "nearest other agents" in lay.table()
    assert "neighbours" not in ObservationLayout(10, 4).slices


@pytest.mark.parametrize("numba_on", [False, True])
def test_neighbour_mode_observes_the_k_nearest_agents(numba_on, restore_switch):
    accel.use_numba(numba_on)
    n, k = 20, 4
    f = make_formation("grid", n, spacing=1.0)
    cfg = FormationConfig(formation=f, neighbours=k, spawn_half_extent=3.0)
    w = FormationWorld(cfg, 2, seed=3)
    w.reset()
    u = w.layout.unpack(w.observe())
    pos = w.pose[..., :2]
    for b in range(2):
        for i in range(n):
            d = np.linalg.norm(pos[b] - pos[b, i], axis=-1)
            d[i] = np.inf
            ids = np.rint(u["neighbours"][b, i]).astype(int)
            np.testing.assert_allclose(np.sort(d[ids]), np.sort(d)[:k])  # the k nearest...
            assert np.all(np.diff(d[ids]) >= 0)  # ...nearest first
            np.testing.assert_allclose(u["others"][b, i], pos[b, ids] - pos[b, i], atol=1e-5)
            np.testing.assert_allclose(u["desired_distances"][b, i], f.distances[i, ids], rtol=1e-6)
    res = w.step(np.zeros((2, n, 2)))
    # The formation reward averages over those neighbours.
    d = np.linalg.norm(pos[:, None] - pos[:, :, None], axis=-1)  # before == after: zero action
    nbr = w.sense()["neighbours"]
    err = np.abs(np.take_along_axis(d, nbr, -1) - f.distances[np.arange(n)[None, :, None], nbr])
    np.testing.assert_allclose(res.terms["formation"], -cfg.rewards.formation * err.mean(-1),
                               rtol=1e-12)


def test_kdtree_neighbours_match_the_all_pairs_search():
    n, k = 150, 6
    cfg = FormationConfig(formation=make_formation("grid", n, spacing=1.0), neighbours=k,
                          spawn_half_extent=8.0)
    w = FormationWorld(cfg, 2, seed=0)
    w.reset()
    pos = w.pose[..., :2]
    tree = neighbour_indices(pos, w.config.neighbours)  # N >= 128: cKDTree
    d = np.linalg.norm(pos[:, None] - pos[:, :, None], axis=-1)
    d[:, np.arange(n), np.arange(n)] = np.inf
    np.testing.assert_allclose(np.take_along_axis(d, tree, -1), np.sort(d, -1)[..., :k])
    assert not np.any(tree == np.arange(n)[None, :, None])  # never itself


def test_kdtree_neighbours_on_coincident_robots_never_include_the_robot_itself():
    n, k = 130, 3
    cfg = FormationConfig(formation=make_formation("grid", n, spacing=1.0), neighbours=k)
    w = FormationWorld(cfg, 1, seed=0)
    pos = np.zeros((1, n, 2))  # every robot on one spot
    nbr = neighbour_indices(pos, w.config.neighbours)
    assert nbr.shape == (1, n, k) and not np.any(nbr == np.arange(n)[None, :, None])


def test_baseline_runs_in_neighbour_mode_and_is_exact_when_k_is_everyone():
    from baselines import PotentialFieldPolicy

    n = 6
    base = VARIANTS["ObstacleTracking"]()
    full = FormationWorld(base, 2, seed=4)
    local = FormationWorld(base.replace(neighbours=n - 1), 2, seed=4)
    full.reset()
    local.reset()
    p_full, p_local = PotentialFieldPolicy(base), PotentialFieldPolicy(local.config)
    for _ in range(20):
        a_full, a_local = p_full.act_batch(full.observe()), p_local.act_batch(local.observe())
        # k = N − 1 sums the same pairs in another order: equal to round-off.
        np.testing.assert_allclose(a_local, a_full, atol=1e-5)
        full.step(a_full)
        local.step(a_full)
    small = FormationWorld(base.replace(neighbours=2), 1, seed=4)
    small.reset()
    act = PotentialFieldPolicy(small.config).act_batch(small.observe())
    assert act.shape == (1, n, 2) and np.all(np.isfinite(act)) and np.abs(act).max() > 0


@pytest.mark.parametrize("n, k, spread", [(9, 8, 2.0), (40, 5, 3.0), (300, 8, 9.0), (200, 3, 0.0)])
def test_grid_neighbour_kernel_matches_the_exhaustive_search(n, k, spread):
    # (squared distance, index) order on random and on all-coincident robots (spread 0: ties).
    rng = np.random.default_rng(n)
    pose = np.zeros((3, n, 3))
    pose[..., :2] = rng.uniform(-spread, spread, (3, n, 2))
    pose[1, : n // 2, :2] = pose[1, 0, :2]  # a pile of robots on one spot
    f = make_formation("grid", n, spacing=0.7)
    dist = f.distances
    nbr, desired = accel.kernels().nearest_neighbours(pose, k, np.ascontiguousarray(f.coords))
    diff = pose[:, None, :, :2] - pose[:, :, None, :2]
    d2 = np.einsum("bijk,bijk->bij", diff, diff)
    d2[:, np.arange(n), np.arange(n)] = np.inf
    ref = np.argsort(d2, axis=-1, kind="stable")[..., :k]
    np.testing.assert_array_equal(nbr, ref)
    np.testing.assert_array_equal(desired, dist[np.arange(n)[None, :, None], ref])


@pytest.mark.parametrize("numba_on", [False, True])
@pytest.mark.parametrize("variant", every_variant())
def test_observing_a_subset_of_envs_gives_those_rows_of_the_full_observation(
        variant, numba_on, restore_switch):
    accel.use_numba(numba_on)
    cfg = VARIANTS[variant](max_cycles=30)
    if cfg.sensor_noise > 0 or cfg.dropout > 0:  # the draws depend on how many envs are observed
        cfg = cfg.replace(sensor_noise=0.0, dropout=0.0)
    for neighbours in (None, 3):
        w = FormationWorld(cfg.replace(neighbours=neighbours), 5, seed=2)
        w.reset()
        rng = np.random.default_rng(0)
        for t in range(12):
            w.step(rng.uniform(-1, 1, (5, cfg.n_agents, 2)))
            if t == 6:
                w.reset(env_ids=[1, 3])  # the subset then starts a new episode
            full = w.observe()
            for ids in ([1, 3], [4], np.array([0, 2, 3, 4])):
                sub = w.observe(ids)
                assert sub.shape == (len(ids),) + full.shape[1:]
                np.testing.assert_array_equal(sub, full[ids])
            # The subset is not cached: the full observation is unchanged afterwards.
            np.testing.assert_array_equal(w.observe(), full)


@pytest.mark.parametrize("sensor_noise", [0.0, 0.05])  # with noise observe() is a second call
def test_one_call_numba_step_matches_with_substeps_anchors_and_collisions(sensor_noise,
                                                                          restore_switch):
    # θ_ref unset and no actuator noise: the fused kernel runs (clip, 3 substeps, frozen
    # robots, hits, and without sensor noise the observation of the next observe()).
    cfg = FormationConfig(sensor_noise=sensor_noise,
        formation=make_formation("line", 5, spacing=0.5), offset=0.05, anchored=(2,),
        obstacles=(Obstacle(((0.0, 0.0, 1.0, 0.5, 0.3),)), Obstacle.circle((0.5, -0.5), 0.4)),
        spawn_half_extent=0.6, spawn_min_separation=0.0, robot_radius=0.3, substeps=3,
        terminate_on_collision=True, max_cycles=20, failure_time=(0.1, 0.5),
    )
    w = FormationWorld(cfg, 1)
    assert w.compiled and w.plan.one_call  # the one-call plan
    hits = ended = 0
    for out in _step_both(cfg, B=4, steps=30, action_scale=1.5):
        _assert_same(*out)
        ref, fast = out[0], out[1]
        np.testing.assert_array_equal(fast.steps, ref.steps)
        np.testing.assert_array_equal(fast.cycles, ref.cycles)
        hits += int(out[2].sense["agent_hits"].sum() + out[2].sense["obstacle_hits"].sum())
        done = out[2].terminated | out[2].truncated
        ended += int(done.sum())
        if done.any():
            ids = np.flatnonzero(done)
            ref.reset(env_ids=ids)
            fast.reset(env_ids=ids)
            # After a reset the step's ready observation is stale and is not handed out.
            accel.use_numba(False)
            o_ref = ref.observe()
            accel.use_numba(True)
            np.testing.assert_array_equal(fast.observe(), o_ref)
    assert hits > 0 and ended > 0


@pytest.mark.parametrize("variant, B, steps", [("LargeSwarm", 2, 8), ("HugeSwarm", 1, 3)])
def test_numba_path_is_bit_identical_on_the_large_graph_variants(variant, B, steps,
                                                                  restore_switch):
    # (The every-variant test above runs them with -m slow; this is its short form.)
    cfg = VARIANTS[variant](max_cycles=5)
    for out in _step_both(cfg, B=B, steps=steps):
        _assert_same(*out)
    # Without k the contacts are sensed over all pairs, and slots may drop out.
    cfg = VARIANTS[variant](max_cycles=5, neighbours=None, dropout=0.1)
    for out in _step_both(cfg, B=1, steps=2):
        _assert_same(*out)


@pytest.mark.parametrize("variant, kw", [("Tracking", {}), ("LossyComms", {}), ("NoisyTracking", {}),
                                         ("LargeSwarm", {"n_agents": 24}), ("Swarm", {})])
def test_observed_velocities_are_the_same_on_both_paths(variant, kw, restore_switch):
    """``observe_velocities``: all others, dropouts, sensor noise, a graph, neighbour mode."""
    from formation_env import make_config

    cfg = make_config(variant, observe_velocities=True, max_cycles=30, **kw)
    for out in _step_both(cfg, B=2, steps=12):
        _assert_same(*out)


def test_observed_velocities_are_v_j_minus_v_i():
    from formation_env import make_config

    cfg = make_config("Tracking", observe_velocities=True)
    w = FormationWorld(cfg, 1, seed=2)
    w.reset()
    w.step(np.random.default_rng(0).uniform(-1, 1, (1, 6, 2)))
    lay = w.layout
    obs = lay.unpack(w.observe())
    th, v = w.pose[0, :, 2], w.command[0, :, 0]
    vel = v[:, None] * np.stack([np.cos(th), np.sin(th)], -1)
    for i in range(6):
        others = [j for j in range(6) if j != i]
        np.testing.assert_allclose(obs["velocities"][0, i], vel[others] - vel[i], atol=1e-5)
    assert lay.size == ObservationLayout.from_config(make_config("Tracking")).size + 2 * 5
    with pytest.raises(ValueError, match="observe_velocities"):
        make_config("Tracking", observe_velocities=1)
    with pytest.raises(ValueError, match="unicycles only"):
        make_config("Tracking", observe_velocities=True, dynamics="holonomic")


@pytest.mark.parametrize("variant, kw", [("Tracking", {"observe_velocities": True}), ("LossyComms", {}),
                                         ("NoisyTracking", {}),
                                         ("LargeSwarm", {"n_agents": 24, "observe_velocities": True}),
                                         ("LargeSwarm", {"n_agents": 30})])
def test_observed_nearby_robots_are_the_same_on_both_paths(variant, kw, restore_switch):
    """``observe_nearby``: with and without velocities, dropouts and sensor noise (the field has
    neither), a formation graph."""
    from formation_env import make_config

    cfg = make_config(variant, observe_nearby=3, max_cycles=30, **kw)
    for out in _step_both(cfg, B=2, steps=12):
        _assert_same(*out)


def test_observed_nearby_robots_on_the_two_call_path_and_outside_the_step(restore_switch):
    """A numpy reward term between the kernels (``finish`` gets the nearby robots from Python),
    and ``observe`` outside the step: after a reset, a second call, a subset of envs."""
    from formation_env import make_config
    from formation_env.core import REWARD_TERMS
    from training.safety import register_clearance_terms

    before = list(REWARD_TERMS)
    terms = [t for t in register_clearance_terms() if t not in before]  # removed again below
    try:
        cfg = make_config("LargeSwarm", n_agents=24, observe_nearby=5, observe_velocities=True,
                          max_cycles=30, rewards={"agent_clearance": 1.0})
        for out in _step_both(cfg, B=2, steps=6):
            _assert_same(*out)
        ref, fast = out[0], out[1]
        assert not fast.plan.one_call  # the two-call plan ran
        for w in (ref, fast):
            w.reset(env_ids=np.array([1]))
        accel.use_numba(False)
        o_ref = (ref.observe(), ref.observe(), ref.observe(env_ids=np.array([1])))
        accel.use_numba(True)
        o_fast = (fast.observe(), fast.observe(), fast.observe(env_ids=np.array([1])))
        for got, want in zip(o_fast, o_ref):
            np.testing.assert_array_equal(got, want)
    finally:
        for t in terms:
            REWARD_TERMS.remove(t)


def test_observed_nearby_robots_are_the_nearest_whatever_the_slots_hold():
    from formation_env import make_config

    cfg = make_config("LargeSwarm", n_agents=24, observe_nearby=4, observe_velocities=True)
    w = FormationWorld(cfg, 1, seed=3)
    w.reset()
    w.step(np.random.default_rng(1).uniform(-1, 1, (1, 24, 2)))
    lay = w.layout
    obs = lay.unpack(w.observe())
    pos, th, v = w.pose[0, :, :2], w.pose[0, :, 2], w.command[0, :, 0]
    vel = v[:, None] * np.stack([np.cos(th), np.sin(th)], -1)
    d = np.linalg.norm(pos[None] - pos[:, None], axis=-1)
    np.fill_diagonal(d, np.inf)
    for i in range(24):
        near = np.argsort(d[i], kind="stable")[:4]
        np.testing.assert_allclose(obs["nearby"][0, i], pos[near] - pos[i], atol=1e-5)
        np.testing.assert_allclose(obs["nearby_velocities"][0, i], vel[near] - vel[i], atol=1e-5)
    # The graph's slots are other robots: the nearest are observed besides them.
    assert lay.nearby == 4 and "others" in obs
    plain = ObservationLayout.from_config(make_config("LargeSwarm", n_agents=24, observe_velocities=True))
    assert lay.size == plain.size + 4 * 4 and lay.size_formula().endswith("+ 4L")
    with pytest.raises(ValueError, match="observe_nearby must be an integer >= 0 and <= 5"):
        make_config("Tracking", observe_nearby=6)
    with pytest.raises(ValueError, match="observe_nearby"):
        make_config("Tracking", observe_nearby=True)


@pytest.mark.parametrize("n, k, spread", [(50, 3, 0.5), (300, 8, 2.0), (40, 8, 0.0), (200, 2, 12.0)])
def test_overlap_counts_equal_the_count_among_the_k_nearest(n, k, spread):
    """The graph variants count contacts with a radius search: min(k, robots within 2r) must be
    the count among the k nearest, also in piles where more than k overlap."""
    rng = np.random.default_rng(n + k)
    pose = np.zeros((2, n, 3))
    pose[..., :2] = rng.uniform(-spread, spread, (2, n, 2))
    pose[1, : n // 4, :2] = pose[1, 0, :2]  # coincident robots
    pose[1, n // 4: n // 4 + 3, 0] = pose[1, 0, 0] + 0.2  # exactly 2r away
    two_r = 0.2
    near, _ = accel.kernels().nearest_neighbours(pose, k, np.zeros((n, 2)))
    off = np.take_along_axis(pose[:, None, :, :2], near[..., None], 2) - pose[:, :, None, :2]
    want = (np.sqrt((off ** 2).sum(-1)) < two_r).sum(-1)
    got = np.empty((2, n), np.int64)
    accel.kernels().overlap_counts(pose, two_r, k, got)
    np.testing.assert_array_equal(got, want)
    assert spread > 1.0 or want.max() == k  # the piles exceed k


def test_contacts_on_a_dense_graph_swarm_are_the_same_on_both_paths(restore_switch):
    from formation_env import make_config

    cfg = make_config("LargeSwarm", n_agents=60, spawn_half_extent=1.5, spawn_min_separation=0.0,
                      max_cycles=10)
    hits = 0
    for out in _step_both(cfg, B=2, steps=6):
        _assert_same(*out)
        hits += int(out[2].sense["agent_hits"].sum())
    assert hits > 0
