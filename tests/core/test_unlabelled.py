"""Unlabelled formations: the starts are given to the slots by an optimal assignment at reset."""

import itertools

import numpy as np
import pytest

from formation_env.core import FormationWorld, make_formation, metrics
from formation_env.core.episodes import assign_slots, reassigned_order, sample_poses
from formation_env.registration import make_config


@pytest.mark.parametrize("theta_ref", [None, 0.7])
@pytest.mark.parametrize("seed", range(5))
def test_the_assignment_is_optimal_against_brute_force(seed, theta_ref):
    cfg = make_config("Aggregation", formation=make_formation("wedge", 5), unlabelled=True, theta_ref=theta_ref)
    poses = sample_poses(np.random.default_rng(seed), cfg)
    got = assign_slots(poses, cfg)
    c = cfg.formation.coords - cfg.formation.coords.mean(0)
    if theta_ref is not None:
        r = np.array([[np.cos(theta_ref), -np.sin(theta_ref)], [np.sin(theta_ref), np.cos(theta_ref)]])
        c = c @ r.T
    target = poses[:, :2].mean(0) + c

    def cost(order):  # order[s] = the start given slot s
        return ((poses[list(order), :2] - target) ** 2).sum()

    best = min(cost(p) for p in itertools.permutations(range(5)))
    assert np.isclose(((got[:, :2] - target) ** 2).sum(), best, rtol=0, atol=1e-12)
    assert sorted(map(tuple, got.tolist())) == sorted(map(tuple, poses.tolist()))  # the same starts


def test_a_world_resets_unlabelled_from_the_same_draws():
    cfg = make_config("Aggregation")
    labelled, unlabelled = FormationWorld(cfg, 2, seed=3), FormationWorld(cfg.replace(unlabelled=True), 2, seed=3)
    labelled.reset()
    unlabelled.reset()
    for b in range(2):
        assert np.array_equal(unlabelled.pose[b], assign_slots(labelled.pose[b], cfg))
    assert np.array_equal(labelled.rng.random(3), unlabelled.rng.random(3))  # no extra draws


def test_unlabelled_is_checked():
    with pytest.raises(ValueError, match="unlabelled must be True or False"):
        make_config("Aggregation", unlabelled="yes")
    with pytest.raises(ValueError, match="cannot hold robots still"):
        make_config("AggregationAnchored", unlabelled=True)


# ------------------------------------------------------------------ re-assignment every T seconds
CYCLE = [0, 4, 1, 3, 2, 5]  # robot 1 in slot 4's place, 2 in 1's, 4 in 2's: a 3-cycle, not its own inverse


def _swapped_formation(cfg, swap=(1, 4), offset=(1.0, 0.5), order=None):
    """(N, 3) poses: the shape (turned by θ_ref) with robot i in the place of slot ``order[i]``
    (default: the robots of ``swap`` in each other's slots)."""
    c = cfg.formation.coords - cfg.formation.coords.mean(0)
    if cfg.theta_ref is not None:
        t = cfg.theta_ref
        c = c @ np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]).T
    if order is None:
        order = np.arange(len(c))
        order[list(swap)] = order[list(swap[::-1])]
    return np.concatenate([c[np.asarray(order)] + np.asarray(offset), np.zeros((len(c), 1))], -1)


def test_reassign_every_is_checked():
    with pytest.raises(ValueError, match="reassign_every=2.0 re-assigns the slots of an unlabelled"):
        make_config("Aggregation", reassign_every=2.0)
    for bad in (0.0, -1.0, float("nan"), "2"):
        with pytest.raises(ValueError, match="reassign_every"):
            make_config("UnlabelledAggregation", reassign_every=bad)
    assert make_config("UnlabelledAggregation", reassign_every=2).reassign_every == 2.0


@pytest.mark.parametrize("seed", range(5))
def test_the_reassignment_with_theta_ref_is_optimal_against_brute_force(seed):
    cfg = make_config("Aggregation", formation=make_formation("wedge", 5), unlabelled=True, theta_ref=0.7)
    p = sample_poses(np.random.default_rng(seed), cfg)[:, :2]
    got = reassigned_order(p, cfg)
    c = cfg.formation.coords - cfg.formation.coords.mean(0)
    r = np.array([[np.cos(0.7), -np.sin(0.7)], [np.sin(0.7), np.cos(0.7)]])
    target = p.mean(0) + c @ r.T

    def cost(order):
        return ((p[list(order)] - target) ** 2).sum()

    assert np.isclose(cost(got), min(cost(o) for o in itertools.permutations(range(5))), rtol=0, atol=1e-12)
    assert sorted(got.tolist()) == list(range(5))


@pytest.mark.parametrize("seed", range(5))
def test_the_reassignment_without_theta_ref_ends_optimal_for_its_own_fit(seed):
    """Without θ_ref fit and assignment alternate: the result is the best assignment to the shape
    fitted to it (brute force), and its fit is no worse than the fleet's own."""
    cfg = make_config("Aggregation", formation=make_formation("wedge", 5), unlabelled=True)
    p = sample_poses(np.random.default_rng(seed), cfg)[:, :2]
    got = reassigned_order(p, cfg)
    c = cfg.formation.coords - cfg.formation.coords.mean(0)

    def fitted(q):  # the slots of the best rotation of the shape or its mirror image onto q
        best = None
        for shape in (c, c * [1.0, -1.0]):
            ang, err = metrics._procrustes(q[None], shape[None])
            if best is None or err[0] < best[0]:
                rot = np.array([[np.cos(ang[0]), -np.sin(ang[0])], [np.sin(ang[0]), np.cos(ang[0])]])
                best = (err[0], q.mean(0) + shape @ rot.T)
        return best

    err, target = fitted(p[got])
    assert err <= fitted(p)[0] + 1e-12
    cost = [((p[list(o)] - target) ** 2).sum() for o in itertools.permutations(range(5))]
    assert np.isclose(((p[got] - target) ** 2).sum(), min(cost), rtol=0, atol=1e-12)


@pytest.mark.parametrize("mirror", [False, True])
def test_a_formed_fleet_keeps_its_slots(mirror):
    cfg = make_config("UnlabelledAggregation")
    c = cfg.formation.coords * ([1.0, -1.0] if mirror else [1.0, 1.0])
    rot = np.array([[np.cos(2.1), -np.sin(2.1)], [np.sin(2.1), np.cos(2.1)]])
    p = c @ rot.T + [3.0, -2.0] + np.random.default_rng(0).normal(0, 0.02, c.shape)
    assert reassigned_order(p, cfg).tolist() == list(range(cfg.n_agents))


def _swap_world(fast: bool, period: float = 0.5, substeps: int = 5):
    from formation_env.core import accel

    accel.use_numba(fast)
    cfg = make_config("UnlabelledAggregation", theta_ref=0.3, reassign_every=period, substeps=substeps,
                      failure_time=None)
    world = FormationWorld(cfg, 2, seed=0)
    start = _swapped_formation(cfg, order=CYCLE)
    world.reset(options={"initial_poses": start})
    world.fail_step[0, 4] = 10_000  # robot 4's failure moves with it
    return cfg, world, start


@pytest.mark.parametrize("fast", [False, True])
def test_the_world_moves_each_robots_state_to_its_new_slot(fast, restore_switch):
    cfg, world, start = _swap_world(fast)
    due = round(cfg.reassign_every / cfg.dt) // cfg.substeps  # decisions until the first re-assignment
    a = np.zeros((2, cfg.n_agents, 2))
    a[..., 0] = 0.01 * np.arange(cfg.n_agents)  # each robot its own command
    for _ in range(due - 1):
        world.step(a)
        assert world.relabelled is None
        assert world.robots.tolist() == [list(range(cfg.n_agents))] * 2
    world.step(a)
    moved = np.argsort(CYCLE).tolist()  # slot s now holds the robot that stood in slot s's place
    assert moved == [0, 2, 4, 3, 1, 5] and moved != CYCLE
    assert world.relabelled.tolist() == [moved] * 2 and world.robots.tolist() == [moved] * 2
    world2 = _swap_world(fast)[1]
    for _ in range(due):
        world2.plan.step(world2, a)  # the same step without the re-assignment
    assert np.array_equal(world.pose, world2.pose[:, moved])
    assert np.array_equal(world.command, world2.command[:, moved])
    assert world.fail_step[0, 2] == 10_000 and (world.fail_step[0, [0, 1, 3, 4, 5]] != 10_000).all()  # robot 4 holds slot 2
    # each slot's robot stands in that slot's place of the shape
    slots = _swapped_formation(cfg, order=range(6))[:, :2]
    assert np.abs(world.pose[0, :, :2] - world.pose[0, :, :2].mean(0) - (slots - slots.mean(0))).max() < 0.05
    world.step(a)  # the next decision: no re-assignment due
    assert world.relabelled is None and world.robots.tolist() == [moved] * 2


def test_the_observation_after_a_reassignment_is_of_the_new_slots(restore_switch):
    cfg, world, _ = _swap_world(True)
    due = round(cfg.reassign_every / cfg.dt) // cfg.substeps
    for _ in range(due):
        world.step(np.zeros((2, cfg.n_agents, 2)))
    assert world.relabelled is not None
    fresh = FormationWorld(cfg, 2, seed=0)
    fresh.reset(options={"initial_poses": world.pose[0]})
    fresh.set_state(pose=world.pose, steps=world.steps)
    fresh.command[...] = world.command
    assert np.array_equal(world.observe(), fresh.observe())


def test_reassignment_is_deterministic_and_the_same_on_both_paths(restore_switch):
    from formation_env.benchmark.batch import run_episodes
    from formation_env.benchmark.policies import load_policy

    cfg = make_config("UnlabelledAggregation", reassign_every=0.5, max_cycles=400)
    opts = {"initial_poses": _swapped_formation(cfg, swap=(2, 4), offset=(0.0, 0.0))}
    out = []
    for fast in (True, True, False):
        from formation_env.core import accel

        accel.use_numba(fast)
        e = run_episodes(cfg, load_policy("baseline", cfg), [3], options=opts)[0]
        out.append(e)
    for e in out[1:]:
        assert np.array_equal(list(e.metrics.values()), list(out[0].metrics.values()), equal_nan=True)
        for k in ("pose", "robots"):
            assert np.array_equal(e.trajectory[k], out[0].trajectory[k])


def test_a_pair_touching_across_a_reassignment_is_one_contact_onset():
    """Robots held still, two of them touching: the re-assignment swaps slots while they touch,
    and the benchmark follows the robots, so the pair's contact starts once."""
    from baselines import ZeroPolicy
    from formation_env.benchmark.batch import run_episodes

    cfg = make_config("UnlabelledAggregation", theta_ref=0.0, reassign_every=0.2, max_cycles=60)
    start = _swapped_formation(cfg, offset=(0.0, 0.0), order=CYCLE)
    start[3, :2] = start[1, :2] + [0.0, 0.15]  # robot 3 touches robot 1 (in slot 4's place)
    e = run_episodes(cfg, ZeroPolicy(cfg), [0], options={"initial_poses": start})[0]
    robots = e.trajectory["robots"]
    assert (robots[-1] != np.arange(cfg.n_agents)).any()  # the slots were re-assigned
    assert e.metrics["agent_collisions"] == 1.0
    assert e.metrics["path_length"] == 0.0
    # The slot-order poses jump at the re-assignment; by robot they stay put.
    pose = e.trajectory["pose"]
    assert not np.array_equal(pose[0], pose[-1])
    by_robot = np.empty_like(pose)
    np.put_along_axis(by_robot, robots[..., None], pose, axis=1)
    assert np.array_equal(by_robot[0], by_robot[-1])


def test_the_parallel_env_names_the_robot_in_each_slot():
    from formation_env.envs.parallel import FormationParallelEnv

    cfg = make_config("UnlabelledAggregation", theta_ref=0.3)
    env = FormationParallelEnv(cfg.replace(reassign_every=cfg.decision_dt))  # at every decision
    start = _swapped_formation(env.config)
    _, infos = env.reset(seed=0, options={"initial_poses": start})
    assert [infos[a]["robot"] for a in env.agents] == list(range(6))
    obs, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert [infos[a]["robot"] for a in env.possible_agents] == list(range(6))  # who acted in each slot
    assert env.world.robots[0].tolist() == [0, 4, 2, 3, 1, 5]  # who holds it now
    assert np.array_equal(np.stack([obs[a] for a in env.possible_agents]), env.world.observe()[0])
    _, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert [infos[a]["robot"] for a in env.possible_agents] == [0, 4, 2, 3, 1, 5]


@pytest.mark.parametrize("fast", [False, True])
def test_a_row_that_keeps_its_slots_draws_what_it_draws_alone(fast, restore_switch):
    """Row 0 re-assigns its slots, rows 1 and 2 keep theirs: with sensor noise and dropout every
    row's observations are those of the same row in a world of its own."""
    from formation_env.core import accel

    accel.use_numba(fast)
    cfg = make_config("UnlabelledAggregation", theta_ref=0.3, reassign_every=0.05, sensor_noise=0.02,
                      dropout=0.2)
    start = {"initial_poses": _swapped_formation(cfg, order=CYCLE)}
    seeds = [5, 6, 7]
    batch = FormationWorld(cfg, 3, row_seeds=seeds)
    batch.reset()
    batch.reset(env_ids=[0], options=start)
    alone = [FormationWorld(cfg, 1, row_seeds=[s]) for s in seeds]
    for k, w in enumerate(alone):
        w.reset()
        if k == 0:
            w.reset(options=start)
    rng = np.random.default_rng(0)
    changed = 0
    for _ in range(12):
        a = rng.uniform(-0.3, 0.3, (3, 6, 2))
        batch.step(a)
        changed += batch.relabelled is not None and batch.relabelled[1:].tolist() == [list(range(6))] * 2
        obs = batch.observe()
        for k, w in enumerate(alone):
            w.step(a[k:k + 1])
            assert np.array_equal(obs[k], w.observe()[0])
            assert np.array_equal(batch.pose[k], w.pose[0])
    assert changed >= 1  # a step where row 0 re-assigned and the others did not


def test_the_policies_move_their_state_with_the_robots():
    from baselines import PotentialFieldPolicy, SafetyFilter

    cfg = make_config("UnlabelledAggregation", reassign_every=1.0)
    world = FormationWorld(cfg, 2, seed=0)
    world.reset()
    inner = PotentialFieldPolicy(cfg)
    policy = SafetyFilter(inner, cfg)
    policy.act_batch(world.observe())
    world.step(np.zeros((2, 6, 2)))
    policy.act_batch(world.observe())
    carts, last = inner.carts.copy(), policy._last
    order = np.array([list(range(6)), CYCLE])
    policy.relabel(order)
    assert np.array_equal(inner.carts[0], carts[0]) and np.array_equal(inner.carts[1], carts[1][CYCLE])
    valid = policy._last[1].reshape(2, 6, -1)
    assert np.array_equal(valid[0], last[1].reshape(2, 6, -1)[0]) and not valid[1].any()
