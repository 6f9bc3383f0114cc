"""Every fast path gives the same numbers as the straightforward way of computing them.

The references below are the plain versions (``take_along_axis`` gathers, a
float64 observation buffer clipped then cast, per-agent dict building); the
fast paths must match them bit for bit, noise draws included.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from formation_env.core import FormationWorld, Obstacle, make_formation
from formation_env.core.geometry import nearest_points, pack_obstacles
from formation_env.envs.parallel import FormationParallelEnv
from formation_env.variants import VARIANTS


# ----------------------------------------------------------------- references
def nearest_points_reference(p, parts, part_mask):
    a = parts[:, None, :, :, 0:2]
    ab = parts[:, None, :, :, 2:4] - a
    r = parts[:, None, :, :, 4]
    ap = p[:, :, None, None, :] - a
    ab2 = np.einsum("...k,...k->...", ab, ab)
    t = np.clip(np.einsum("...k,...k->...", ap, ab) / np.where(ab2 > 0, ab2, 1.0), 0.0, 1.0)
    q = a + t[..., None] * ab
    pq = p[:, :, None, None, :] - q
    dist_axis = np.sqrt(np.einsum("...k,...k->...", pq, pq))
    dist = np.where(part_mask[:, None], dist_axis - r, np.inf)
    k = np.argmin(dist, axis=-1)
    d = np.take_along_axis(dist, k[..., None], -1)[..., 0]
    qk = np.take_along_axis(q, k[..., None, None], -2)[..., 0, :]
    pqk = np.take_along_axis(pq, k[..., None, None], -2)[..., 0, :]
    rk = np.take_along_axis(np.broadcast_to(r, dist.shape), k[..., None], -1)[..., 0]
    dak = np.take_along_axis(dist_axis, k[..., None], -1)[..., 0]
    unit = pqk / np.where(dak > 0, dak, 1.0)[..., None]
    return qk + rk[..., None] * unit, d


def observe_reference(world: FormationWorld) -> np.ndarray:
    """The plain observation: a float64 buffer, noise added field by field, clip, cast."""
    cfg, sl = world.config, world.layout.slices
    sense = world.sense()
    B, N = world.batch_size, world.n_agents
    pos = world.pose[..., :2]
    obs = np.zeros((B, N, world.obs_dim))
    obs[..., sl["position"]] = pos
    obs[..., sl["heading"]] = np.stack([np.cos(world.pose[..., 2]), np.sin(world.pose[..., 2])], -1)
    obs[..., sl["command"]] = world.command
    off = pos[:, None, :, :] - pos[:, :, None, :]
    obs[..., sl["others"]] = off[:, np.arange(N)[:, None], world._others].reshape(B, N, -1)
    obs[..., sl["leader"]] = pos[:, :1] - pos
    obs[..., sl["desired_distances"]] = world._desired_all[0]
    obs[..., sl["bearing"]] = cfg.formation.bearings[:, None]
    if cfg.theta_ref is not None:
        obs[..., sl["theta_ref"]] = (np.cos(cfg.theta_ref), np.sin(cfg.theta_ref))
    obs[:, 0, sl["is_leader"]] = 1.0
    K = cfg.obstacle_slots
    if world._n_obstacles:
        d = sense["obstacle_dist"]
        order = np.argsort(d, axis=-1, kind="stable")[..., :K]
        dk = np.take_along_axis(d, order, -1)
        pk = np.take_along_axis(sense["nearest"], order[..., None], -2) - pos[:, :, None, :]
        valid = dk < cfg.sensing_range
        slots = np.zeros((B, N, K, 3))
        m = order.shape[-1]
        slots[:, :, :m, :2] = np.where(valid[..., None], pk, 0.0)
        slots[:, :, :m, 2] = valid
        obs[..., sl["obstacles"]] = slots.reshape(B, N, 3 * K)
    if world.has_goal:
        obs[..., sl["goal"]] = sense["goal"][:, None, :] - pos
    obs[..., sl["time"]] = world.time()[:, None, None]
    noise = cfg.sensor_noise
    if noise > 0:
        for name in ("position", "others", "leader", "goal"):
            s = sl[name]
            obs[..., s] += noise * world.rng.standard_normal(obs[..., s].shape)
        slots = obs[..., sl["obstacles"]].reshape(B, N, K, 3)
        slots[..., :2] += noise * world.rng.standard_normal(slots[..., :2].shape) * slots[..., 2:3]
        obs[..., sl["obstacles"]] = slots.reshape(B, N, 3 * K)
    low, high = world.observation_bounds()
    return np.clip(obs, low, high).astype(np.float32)


# ---------------------------------------------------------------------- tests
def test_nearest_points_matches_reference_on_mixed_obstacles():
    rng = np.random.default_rng(3)
    per_env = []
    for b in range(5):
        obs = [Obstacle.circle(rng.uniform(-3, 3, 2), rng.uniform(0.2, 1.0)),
               Obstacle.pi_shape(rng.uniform(-3, 3, 2), 2.0, 1.0, heading=rng.uniform(-3, 3)),
               Obstacle(((0.0, 0.0, 1.0, 1.0, 0.3),))]  # a capsule
        per_env.append(obs[: 1 + b % 3])  # envs with 1..3 obstacles: padding is exercised
    parts, mask = pack_obstacles(per_env)
    p = rng.uniform(-4, 4, (5, 7, 2))
    p[0, 0] = parts[0, 0, 0, :2]  # exactly on a circle's centre: the zero-length branch
    fast, d_fast = nearest_points(p, parts, mask)
    ref, d_ref = nearest_points_reference(p, parts, mask)
    np.testing.assert_array_equal(d_fast, d_ref)
    np.testing.assert_array_equal(fast, ref)
    assert np.isinf(d_fast[1, :, 2]).all()  # a padded obstacle has no part


@pytest.mark.parametrize("variant", ["ObstacleTracking", "OrientedObstacleTracking", "NoisyTracking",
                                     "RandomObstacles", "Aggregation", "NarrowGap",
                                     "FollowerFailure"])
def test_observe_matches_reference_bit_for_bit(variant):
    cfg = VARIANTS[variant](max_cycles=200)
    world = FormationWorld(cfg, batch_size=3, seed=11)
    world.reset()
    rng = np.random.default_rng(0)
    for t in range(25):
        gen = copy.deepcopy(world.rng)
        if t:
            world.step(rng.uniform(-1, 1, (3, cfg.n_agents, 2)))
            if cfg.actuator_noise > 0:  # the step's actuator draws come first ...
                gen.standard_normal((cfg.substeps, 2, 3, cfg.n_agents))
        twin = copy.deepcopy(world)  # the same state; its generator where the step's
        twin.rng, twin._ready_obs = gen, None  # ... sensor draws begin (the step makes them)
        fast = world.observe()
        ref = observe_reference(twin)
        assert fast.dtype == np.float32 and fast.shape == ref.shape
        np.testing.assert_array_equal(fast, ref)
        # Both consumed the same draws: the generators are still in step.
        assert world.rng.bit_generator.state == twin.rng.bit_generator.state
        low, high = world.observation_bounds()
        assert np.all(fast >= low) and np.all(fast <= high)


def test_observe_fills_the_constant_fields_in_every_env_and_is_a_fresh_array():
    cfg = VARIANTS["OrientedTracking"]()
    world = FormationWorld(cfg, batch_size=2, seed=0)
    world.reset()
    a, b = world.observe(), world.observe()
    assert a is not b and not np.shares_memory(a, b)
    a[:] = 0.0  # a caller writing into its copy must not change the next observation
    np.testing.assert_array_equal(world.observe(), b)
    u = world.layout.unpack(b)
    np.testing.assert_allclose(u["theta_ref"], np.broadcast_to(
        (np.cos(cfg.theta_ref), np.sin(cfg.theta_ref)), (2, cfg.n_agents, 2)), rtol=1e-6)
    np.testing.assert_array_equal(u["is_leader"], np.tile([1.0] + [0.0] * (cfg.n_agents - 1), (2, 1)))


def test_parallel_step_dicts_match_the_world_arrays():
    cfg = VARIANTS["ObstacleTracking"](formation=make_formation("triangle", 6, spacing=1.0))
    env = FormationParallelEnv(cfg)
    world_twin = None
    env.reset(seed=5)
    world_twin = copy.deepcopy(env.world)
    rng = np.random.default_rng(1)
    for _ in range(30):
        act = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, info = env.step(act)
        arr = np.stack([act[a] for a in env.possible_agents]).astype(np.float64)
        res = world_twin.step(arr[None])
        ref_obs = world_twin.observe()[0]
        for i, a in enumerate(env.possible_agents):
            np.testing.assert_array_equal(obs[a], ref_obs[i])
            assert rew[a] == float(res.rewards[0, i]) and type(rew[a]) is float
            assert term[a] is bool(res.terminated[0]) and trunc[a] is bool(res.truncated[0])
            assert info[a]["reward_terms"] == {k: float(v[0, i]) for k, v in res.terms.items()}
            assert info[a]["agent_contacts"] == int(res.sense["agent_hits"][0, i])
            assert type(info[a]["agent_contacts"]) is int
            assert info[a]["obstacle_contacts"] == int(res.sense["obstacle_hits"][0, i])
            assert info[a]["failed"] is False and info[a]["left_arena"] is bool(res.left_arena[0])


@pytest.mark.parametrize("bad, match", [
    ([0.0, float("nan")], "NaN or infinite"),
    ([0.0, 0.0, 0.0], "shape"),
    ("fast", "numeric"),
])
def test_parallel_fast_action_path_still_names_the_bad_agent(bad, match):
    env = FormationParallelEnv(VARIANTS["Tracking"]())
    env.reset(seed=0)
    act = {a: np.zeros(2, np.float32) for a in env.agents}
    act["robot_2"] = bad
    with pytest.raises(ValueError, match=match) as err:
        env.step(act)
    assert "robot_2" in str(err.value)


# ------------------------------------------------------- the compiled entry point
def _twins(variant="ObstacleTracking", B=2):
    from formation_env import make_config

    cfg = make_config(variant)
    worlds = [FormationWorld(cfg, B, seed=5) for _ in range(2)]
    for w in worlds:
        w.reset()
    return worlds


def test_a_steps_outputs_stay_valid_after_the_next_step():
    """The plan hands each step fresh output arrays: an earlier StepResult is not overwritten."""
    w, _ = _twins()
    rng = np.random.default_rng(0)
    first = w.step(rng.uniform(-1, 1, (2, 6, 2)))
    kept = (first.table.copy(), first.flags.copy(), first.contacts.copy(),
            {k: v.copy() for k, v in first.sense.items()})
    w.step(rng.uniform(-1, 1, (2, 6, 2)))
    np.testing.assert_array_equal(first.table, kept[0])
    np.testing.assert_array_equal(first.flags, kept[1])
    np.testing.assert_array_equal(first.contacts, kept[2])
    for k, v in first.sense.items():
        np.testing.assert_array_equal(v, kept[3][k])


@pytest.mark.parametrize("field", ["pose", "command", "steps", "fail_step", "part_mask"])
@pytest.mark.parametrize("replace", [np.asfortranarray, np.copy], ids=["fortran", "copy"])
def test_a_replaced_state_array_is_stepped_through_the_dispatcher(field, replace):
    """The entry point (and the plan's ``quick`` step, a closure over it) is bound to the
    world's arrays; a world whose state array was replaced, by a copy of another numba
    type (Fortran order) or of the same type, steps exactly as its twin."""
    from formation_env.core import accel

    if not accel.numba_enabled():
        pytest.skip("numba is off: no compiled step to bind")
    a, b = _twins()
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, (6, 2, 6, 2))
    for act in acts[:2]:
        a.step(act), b.step(act)
    assert a.plan.entry is not None and a.plan.bound[0] is a.pose
    assert a.plan.quick is not None  # ObstacleTracking's step takes the closure
    setattr(b, field, replace(getattr(b, field)))
    for act in acts[2:]:
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra.table, rb.table)
        np.testing.assert_array_equal(a.observe(), b.observe())
    np.testing.assert_array_equal(a.pose, b.pose)
    np.testing.assert_array_equal(a.steps, b.steps)
    assert getattr(b.plan.bound[0], "base", None) is None and b.plan.bound[0] is b.pose


def test_step_arrays_takes_only_the_array_it_would_not_convert():
    from formation_env import make_config

    worlds = [FormationWorld(make_config("Tracking"), 2, seed=4) for _ in range(2)]
    for w in worlds:
        w.reset()
    a = np.random.default_rng(0).uniform(-1, 1, (2, 6, 2))
    table, flags, contacts, record = worlds[0].step_arrays(a.copy())
    res = worlds[1].step(a)
    np.testing.assert_array_equal(table, res.table)
    np.testing.assert_array_equal(flags, res.flags)
    np.testing.assert_array_equal(contacts, res.contacts)
    np.testing.assert_array_equal(record.dict()["dist"], res.sense["dist"])
    for bad in (a.astype(np.float32), a[:1], np.asfortranarray(a), a.astype(">f8"), a.tolist()):
        with pytest.raises(ValueError, match="step_arrays takes a C-contiguous float64"):
            worlds[0].step_arrays(bad)


def test_a_stepped_world_is_freed_without_the_cycle_collector():
    """The plan's quick step takes the world as an argument (no world → plan → closure → world
    cycle), so a world made per episode goes when its last reference does."""
    import gc
    import weakref

    w, _ = _twins()
    for _ in range(2):
        w.step(np.zeros((2, 6, 2)))
    ref = weakref.ref(w)
    gc.disable()
    try:
        del w
        assert ref() is None
    finally:
        gc.enable()


def test_the_quick_step_of_one_world_does_not_step_another_sharing_its_plan():
    import copy

    a, b = _twins()
    a.step(np.zeros((2, 6, 2)))
    c = copy.copy(a)  # shares a's plan (and arrays, replaced below)
    c.pose, c.steps = a.pose.copy(), a.steps.copy()
    before = a.steps.copy()
    c.step(np.zeros((2, 6, 2)))
    np.testing.assert_array_equal(a.steps, before)
    np.testing.assert_array_equal(c.steps, before + a.config.substeps)


@pytest.mark.parametrize("variant", ["LossyComms", "NoisyTracking"])  # dropouts; both noises
def test_a_refused_step_draws_no_random_numbers(variant):
    """A NaN action is refused before the step's draws (as on the numpy path), so a world
    that refused one steps on exactly as its twin that never saw it."""
    a, b = _twins(variant)
    rng = np.random.default_rng(2)
    bad = np.zeros((2, 6, 2))
    bad[1, 3, 0] = np.nan
    for k in range(4):
        if k == 1:
            with pytest.raises(ValueError, match="NaN or infinite"):
                a.step(bad)
        act = rng.uniform(-1, 1, (2, 6, 2))
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra.table, rb.table)
        np.testing.assert_array_equal(a.observe(), b.observe())
    np.testing.assert_array_equal(a.rng.standard_normal(3), b.rng.standard_normal(3))


def test_a_state_array_replaced_with_other_shapes_is_refused_not_misread():
    """The kernel's views of its flat sensing buffer are laid out for the shapes the plan saw
    (set_state re-plans); a world whose obstacle arrays were replaced with more slots behind
    its back gets a ValueError naming set_state, not values read past the buffer."""
    from formation_env.core import accel

    if not accel.numba_enabled():
        pytest.skip("numba is off: the numpy path takes any number of obstacle slots")
    w, _ = _twins(B=1)
    w.step(np.zeros((1, 6, 2)))
    for name in ("parts", "part_mask", "appear_step"):
        setattr(w, name, np.ascontiguousarray(np.concatenate([getattr(w, name)] * 4, axis=1)))
    before = w.pose.copy()
    with pytest.raises(ValueError, match="set_state"):
        w.step(np.zeros((1, 6, 2)))
    np.testing.assert_array_equal(w.pose, before)  # refused before anything moved


@pytest.mark.parametrize("variant", ["ObstacleTracking", "NoisyTracking"])
def test_a_big_endian_action_is_converted_not_misread(variant):
    from formation_env.core import accel

    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (4, 2, 6, 2))
    poses = []
    for numba_on, order in ((accel.numba_enabled(), ">f8"), (accel.numba_enabled(), "<f8"),
                            (False, "<f8")):
        prev = accel.use_numba(numba_on)
        try:
            w, _ = _twins(variant)
            for k, act in enumerate(acts):
                w.step(act.astype(order) if k else act)  # bound on a native first step
            poses.append(w.pose.copy())
        finally:
            accel.use_numba(prev)
    np.testing.assert_array_equal(poses[0], poses[1])
    np.testing.assert_array_equal(poses[1], poses[2])
