import numpy as np
import pytest

import formation_env
from baselines import PotentialFieldPolicy, RandomPolicy, ZeroPolicy
from baselines import potential_field as pf_module
from formation_env.core import (
    ControllerGains,
    FormationWorld,
    StaticGoal,
    accel,
    control,
    potentials,
)
from formation_env.core.metrics import distance_error, orientation_error
from formation_env.registration import make_config


def test_kanayama_zero_error_returns_reference_velocities():
    pose = np.array([1.0, 2.0, 0.4])
    v, w = control.kanayama_control(pose, pose.copy(), np.array(0.5), np.array(0.2), 10, 64, 16)
    assert v == pytest.approx(0.5) and w == pytest.approx(0.2)


def test_kanayama_converges_from_an_offset_start():
    from formation_env.core.dynamics import unicycle_step

    dt, v_r = 0.01, 0.5
    ref = np.array([0.0, 0.0, 0.0])
    pose = np.array([[-0.5, 0.4, 0.6]])
    for _ in range(1500):
        ref = ref + np.array([v_r * dt, 0.0, 0.0])
        v, w = control.kanayama_control(pose[0], ref, np.array(v_r), 0.0, 10, 64, 16)
        pose = unicycle_step(pose, np.array([v]), np.array([w]), dt)
    err = control.tracking_error(pose[0], ref)
    # What is left is the one-step lag of a sampled controller: the cart is v_r·Δt ahead.
    assert abs(err[0]) <= v_r * dt + 1e-9 and np.abs(err[1:]).max() < 1e-6


def test_cart_moves_along_negative_gradient():
    g = np.array([[[3.0, 4.0], [0.3, 0.0]]])
    theta, v = control.cart_velocity(g, 0.6)
    np.testing.assert_allclose(v, [[0.6, 0.6 * 0.3 / 5.0]])
    carts = control.advance_carts(np.zeros((1, 2, 3)), theta, v, 0.1)
    np.testing.assert_allclose(carts[0, 0, :2], -0.6 * 0.1 * np.array([0.6, 0.8]))
    # Saturation lets small gradients move slowly and never exceeds v_max.
    _, v_sat = control.cart_velocity(g, 0.6, mode="saturate", gain=0.1)
    np.testing.assert_allclose(v_sat, [[0.5, 0.03]])
    # All gradients zero: the carts stand still instead of dividing by zero.
    _, v0 = control.cart_velocity(np.zeros((1, 3, 2)), 0.6)
    assert np.all(v0 == 0)


@pytest.mark.parametrize("variant", ["OrientedObstacleTracking", "OrientedAggregation", "Tracking"])
def test_policy_gradients_equal_the_core(variant):
    env = formation_env.make_parallel(variant)
    obs, _ = env.reset(seed=1)
    pol = PotentialFieldPolicy(env, gradient_at="robots")
    arr = np.stack([obs[a] for a in env.possible_agents])[None].astype(float)
    u = pol.layout.unpack(arr)
    w = env.world
    p = w.pose[..., :2]
    grad = pol.gradients(p, u)
    cfg, g = env.config, env.config.gains
    core = g.k_delta * potentials.shape_gradient(p, cfg.formation.distances)
    if cfg.theta_ref is not None:
        core += g.k_alpha * potentials.orientation_gradient(p, cfg.formation.bearings, cfg.theta_ref)
    sense = w.sense()
    if cfg.obstacles:
        off = sense["nearest"] - p[:, :, None]
        go = potentials.obstacle_gradient_from_offsets(off, np.isfinite(sense["obstacle_dist"]), g.delta_io)
        core += np.where(np.arange(6)[None, :, None] == 0, g.k_o_leader, g.k_o_follower) * go
    if cfg.trajectory is not None:
        core[:, 0] = g.k_g * potentials.goal_gradient_from_offset(w.goal() - p[:, 0])
        if cfg.obstacles:
            core[:, 0] += g.k_o_leader * go[:, 0]
    np.testing.assert_allclose(grad, core, rtol=1e-4, atol=1e-3)


def test_policy_acts_on_dicts_and_batches_alike():
    env = formation_env.make_parallel("ObstacleTracking")
    obs, _ = env.reset(seed=0)
    a = PotentialFieldPolicy(env).act(obs)
    arr = np.stack([obs[k] for k in env.possible_agents])[None]
    b = PotentialFieldPolicy(env).act_batch(np.repeat(arr, 3, 0))
    for i, k in enumerate(env.possible_agents):
        np.testing.assert_array_equal(a[k], b[0, i])
        np.testing.assert_array_equal(b[1, i], b[2, i])
    assert all(v.dtype == np.float32 and np.all(np.abs(v) <= 1) for v in a.values())


def test_policy_parameters_default_to_the_variant_and_validate():
    env = formation_env.make_parallel("OrientedObstacleTracking")
    pol = PotentialFieldPolicy(env)
    assert pol.gains.k_alpha == 100 and pol.gains.k_o_follower == 3 and pol.theta_ref == "observed"
    obs, _ = env.reset(seed=0)
    task = pol.task(pol.layout.unpack(np.stack([obs[a] for a in env.possible_agents])[None]))
    assert task["theta_ref"][0] == -np.pi / 2 and task["orient"][0]  # the exact angle, observed
    assert task["leader"][0] == 0 and not task["leader_shape"][0]  # the leader has a goal
    assert PotentialFieldPolicy(env, k_alpha=5.0).gains.k_alpha == 5.0
    with pytest.raises(ValueError, match=r"k_delta must be finite and in \[0, 1e\+06\]"):
        PotentialFieldPolicy(env, k_delta=-1.0)
    with pytest.raises(ValueError, match="Unknown gain"):
        PotentialFieldPolicy(env, kdelta=1.0)
    with pytest.raises(ValueError, match="shape"):
        pol.act_batch(np.zeros((1, 6, 5)))


def test_baseline_forms_the_triangle_and_trivial_policies_do_not():
    env = formation_env.make_parallel("Aggregation", max_cycles=1500)
    errors = {}
    for name, pol in [("baseline", PotentialFieldPolicy(env)), ("zero", ZeroPolicy(env)),
                      ("random", RandomPolicy(env, seed=0))]:
        obs, _ = env.reset(seed=4)
        pol.reset()
        while env.agents:
            obs, *_ = env.step(pol.act(obs))
        errors[name] = distance_error(env.world.pose[..., :2], env.config.formation.distances)[0]
    assert errors["baseline"] < 0.05
    assert errors["zero"] > 0.3 and errors["random"] > 0.3


# ---------------------------------------------------------------- the task, read from the observation
def _episode(env, policy, seed=0, options=None):
    """Run one ParallelEnv episode; the leader's final position [m] and the actions taken."""
    obs, _ = env.reset(seed=seed, options=options)
    policy.reset()
    actions = []
    while env.agents:
        act = policy.act(obs)
        actions.append(np.stack([act[a] for a in env.possible_agents]))
        obs, *_ = env.step(act)
    return env.world.pose[0, 0, :2].copy(), np.array(actions)


@pytest.mark.parametrize("variant", ["Aggregation", "OrientedAggregation"])  # variants without a goal
def test_a_goal_given_at_reset_is_chased_as_one_given_to_make(variant):
    goal = StaticGoal((3.0, 3.0))
    pol = PotentialFieldPolicy(make_config(variant), k_g=1.0)  # the variants' own k_g is 0
    at_reset, acts_reset = _episode(formation_env.make_parallel(variant), pol,
                                    options={"trajectory": goal})
    at_make, acts_make = _episode(formation_env.make_parallel(variant, trajectory=goal), pol)
    no_goal, _ = _episode(formation_env.make_parallel(variant), pol)
    # Before the policy read the goal from the observation the leader ended ~5 m away.
    assert np.linalg.norm(at_reset - 3.0) < 0.1
    np.testing.assert_array_equal(acts_reset, acts_make)  # the same controller, step for step
    assert np.linalg.norm(no_goal - 3.0) > 4.0  # without the goal it gathers where it spawned


@pytest.mark.parametrize("theta_ref", [np.pi / 2, 0.3])
def test_the_observed_theta_ref_is_held_not_the_configs(theta_ref):
    built_for = make_config("OrientedAggregation")  # θ_ref = 0
    cfg = make_config("OrientedAggregation", theta_ref=theta_ref, max_cycles=1500)
    env = formation_env.make_parallel("OrientedAggregation", theta_ref=theta_ref, max_cycles=1500)
    _, acts = _episode(env, PotentialFieldPolicy(built_for), seed=2)
    final = env.world.pose[..., :2]
    assert orientation_error(final, cfg.formation.coords, theta_ref)[0] < 1e-3
    _, held_zero = _episode(env, PotentialFieldPolicy(built_for, theta_ref=0.0), seed=2)
    assert orientation_error(env.world.pose[..., :2], cfg.formation.coords, theta_ref)[0] > 0.25
    _, matched = _episode(env, PotentialFieldPolicy(cfg), seed=2)
    if theta_ref == np.pi / 2:  # atan2 of the float32 (cos, sin) gives π/2 exactly
        np.testing.assert_array_equal(acts, matched)
    else:  # the observation's float32 rounding of 0.3 rad, ~3e-9 rad off
        np.testing.assert_allclose(acts, matched, atol=1e-3)


def test_an_uncontrolled_observed_theta_ref_means_no_orientation_term():
    oriented = make_config("OrientedAggregation")
    world = FormationWorld(make_config("Aggregation"), 2, seed=3)  # θ_ref unset: observed (0, 0)
    world.reset()
    obs = world.observe()
    for on in (False, True):
        accel.use_numba(on)
        try:
            got = PotentialFieldPolicy(oriented).act_batch(obs)
            ref = PotentialFieldPolicy(oriented, theta_ref=None).act_batch(obs)
            forced = PotentialFieldPolicy(oriented, theta_ref=0.0).act_batch(obs)
        finally:
            accel.use_numba(accel.numba_available())
        np.testing.assert_array_equal(got, ref)
        assert not np.array_equal(got, forced)  # an explicit θ_ref overrides the observation


def test_the_leader_is_the_robot_the_observation_marks():
    cfg = make_config("Tracking")  # no obstacles, no θ_ref: the leader's gradient is J_g alone
    world = FormationWorld(cfg, 1, seed=1)
    world.reset()
    obs = world.observe().astype(np.float64)
    sl = world.layout.slices
    lead = sl["is_leader"].start
    obs[0, :, sl["goal"]] = world.goal()[0] - obs[0, :, sl["position"]]  # every robot sees the goal
    obs[0, 0, lead], obs[0, 2, lead] = 0.0, 1.0  # robot 2 is the leader now
    pol = PotentialFieldPolicy(cfg, gradient_at="robots")
    u = pol.layout.unpack(obs)
    grad = pol.gradients(u["position"], u)
    g = cfg.gains
    np.testing.assert_allclose(grad[0, 2], g.k_g * potentials.goal_gradient_from_offset(u["goal"][0, 2]))
    shape = g.k_delta * potentials.shape_gradient(u["position"], cfg.formation.distances)
    np.testing.assert_allclose(grad[0, 0], shape[0, 0])  # robot 0 is a follower
    acts = {}
    for on in (False, True):
        accel.use_numba(on)
        try:
            acts[on] = PotentialFieldPolicy(cfg).act_batch(obs)
        finally:
            accel.use_numba(accel.numba_available())
    np.testing.assert_array_equal(acts[True], acts[False])
    for marks in ((), (0, 2)):  # no leader, two leaders
        bad = obs.copy()
        bad[0, :, lead] = 0.0
        bad[0, list(marks), lead] = 1.0
        with pytest.raises(ValueError, match="is_leader"):
            PotentialFieldPolicy(cfg).act_batch(bad)


# ---------------------------------------------------------------- argument validation
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, "x", "variant", True, [0.5], 1 + 2j,
                                   10**400])
def test_invalid_theta_ref_is_refused(value):
    env = formation_env.make_parallel("OrientedAggregation")
    with pytest.raises(ValueError, match="theta_ref must be 'observed'"):
        PotentialFieldPolicy(env, theta_ref=value)


@pytest.mark.parametrize("gain", ["k_delta", "k_g", "k1", "v_max", "delta_io"])
@pytest.mark.parametrize("value", [-1.0, np.nan, np.inf, "1.0", True, None, 1e200, 10**400])
def test_invalid_gains_are_refused_with_name_and_range(gain, value):
    env = formation_env.make_parallel("ObstacleTracking")
    with pytest.raises(ValueError, match=rf"{gain} must be (a number|finite and) in .0, 1e\+06\]"):
        PotentialFieldPolicy(env, **{gain: value})


@pytest.mark.parametrize("kwargs, match", [
    ({"saturation_gain": 0.0}, "saturation_gain"), ({"saturation_gain": 1e200}, "saturation_gain"),
    ({"saturation_gain": "1"}, "saturation_gain"), ({"v_max": 0.0}, "v_max"),
    ({"delta_io": 0}, "delta_io"), ({"turn_feedforward": "False"}, "turn_feedforward"),
    ({"turn_feedforward": 1}, "turn_feedforward"), ({"turn_feedforward": None}, "turn_feedforward"),
    ({"leader_uses_shape": "no"}, "leader_uses_shape"), ({"leader_uses_shape": 0}, "leader_uses_shape"),
    ({"gradient_at": 5}, "gradient_at"), ({"speed_mode": None}, "speed_mode"),
    ({"shape_term": "bearing"}, "shape_term"),
])
def test_invalid_options_are_refused(kwargs, match):
    env = formation_env.make_parallel("ObstacleTracking")
    with pytest.raises(ValueError, match=match):
        PotentialFieldPolicy(env, **kwargs)


def test_numpy_scalars_are_numbers_and_numpy_bools_are_flags():
    env = formation_env.make_parallel("OrientedObstacleTracking")
    pol = PotentialFieldPolicy(env, theta_ref=np.float32(0.5), k_alpha=np.float32(5.5), k1=np.int64(3),
                               saturation_gain=np.float64(0.2), turn_feedforward=np.bool_(True),
                               leader_uses_shape=np.bool_(False))
    assert pol.theta_ref == 0.5 and type(pol.theta_ref) is float
    assert pol.gains.k_alpha == 5.5 and pol.gains.k1 == 3.0 and type(pol.gains.k1) is float
    assert pol.turn_feedforward is True and pol.leader_uses_shape is False
    assert PotentialFieldPolicy(env, k_g=0).gains.k_g == 0.0  # an int 0 is a valid gain


def test_gains_out_of_range_are_refused_by_the_config_and_by_the_policy():
    with pytest.raises(ValueError, match="k_g must be at most"):
        make_config("Tracking", gains=ControllerGains(k_g=1e200))
    cfg = make_config("Tracking")
    with pytest.raises(ValueError, match="k_g"):
        PotentialFieldPolicy(cfg, k_g=1e200)
    assert PotentialFieldPolicy(cfg, k_g=100.0).gains.k_g == 100.0


@pytest.mark.parametrize("variant", ["OrientedObstacleTracking", "OrientedAggregation"])
def test_the_largest_gains_keep_actions_finite_even_at_huge_coordinates(variant):
    big = {k: pf_module.MAX_GAIN for k in pf_module._GAIN_KEYS}
    cfg = make_config(variant, max_cycles=200)
    world = FormationWorld(cfg, 2, seed=0)
    world.reset()
    pols = {on: PotentialFieldPolicy(cfg, saturation_gain=pf_module.MAX_GAIN, **big) for on in (0, 1)}
    for _ in range(200):
        obs = world.observe()
        acts = {}
        for on, pol in pols.items():
            accel.use_numba(bool(on))
            with np.errstate(over="raise", invalid="raise", divide="raise"):  # numpy path: none
                acts[on] = pol.act_batch(obs)
        accel.use_numba(accel.numba_available())
        np.testing.assert_array_equal(acts[0], acts[1])
        assert np.isfinite(acts[0]).all()
        world.step(acts[0])
    # Observed coordinates far beyond any arena (1e30 m) still give finite actions.
    obs = world.observe().astype(np.float64)
    sl = world.layout.slices
    for name in ("position", "others", "goal"):
        obs[..., sl[name]] *= 1e30
    for on in (False, True):
        accel.use_numba(on)
        pol = PotentialFieldPolicy(cfg, saturation_gain=pf_module.MAX_GAIN, **big)
        pol.act_batch(world.observe())  # carts from a real observation, then the far one
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            assert np.isfinite(pol.act_batch(obs)).all()
    accel.use_numba(accel.numba_available())


def _any_value():
    from hypothesis import strategies as st

    numbers_ = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e7, 1e7),
        st.integers(-10**30, 10**30), st.sampled_from([0, 1e6, np.nextafter(1e6, 2e6), 1e200]))
    as_numpy = numbers_.flatmap(lambda v: st.sampled_from(
        [v, np.float32(v) if abs(v) < 3e38 or not np.isfinite(v) else v, np.float64(v)]))
    return st.one_of(as_numpy, st.text(max_size=4), st.booleans(), st.none(),
                     st.sampled_from(["observed", "nan", "1.0", "False"]))


def test_any_drawn_argument_is_refused_or_gives_finite_actions():
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    cfg = make_config("OrientedObstacleTracking", max_cycles=5)
    world = FormationWorld(cfg, 2, seed=0)
    world.reset()
    observations = []
    for _ in range(3):
        observations.append(world.observe())
        world.step(np.random.default_rng(0).uniform(-1, 1, (2, 6, 2)))
    keys = list(pf_module._GAIN_KEYS) + ["saturation_gain", "theta_ref"]

    @settings(max_examples=60, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.dictionaries(st.sampled_from(keys), _any_value(), min_size=1, max_size=4))
    def check(kwargs):
        try:
            pol = PotentialFieldPolicy(cfg, **kwargs)
        except ValueError as exc:
            assert any(k in str(exc) for k in kwargs), (kwargs, exc)  # names the argument
            return
        for obs in observations:
            act = pol.act_batch(obs)
            assert act.dtype == np.float32 and np.all(np.abs(act) <= 1.0), (kwargs, act)

    check()


def _edge_error(world):
    f = world.config.formation
    return distance_error(world.pose[..., :2], f.distances, f.edges)


@pytest.mark.parametrize("options, steps, drop", [
    ({}, 400, 0.1),  # the paper's J_δ over the graph (compiled)
    ({"shape_term": "displacement", "speed_mode": "local"}, 300, 0.18),  # the swarm options
])
def test_a_short_large_swarm_rollout_under_the_baseline_reduces_the_shape_error(options, steps,
                                                                                 drop):
    # N = 200 on its Delaunay graph, from scattered starts: the error over the graph's edges
    # falls (seed 0: 8.59 m → 7.49 m in 400 decisions with J_δ, → 6.75 m in 300 with the options).
    cfg = make_config("LargeSwarm", max_cycles=steps)
    world = FormationWorld(cfg, 1, seed=0)
    world.reset()
    pol = PotentialFieldPolicy(cfg, **options)
    before = _edge_error(world)[0]
    for _ in range(steps):
        world.step(pol.act_batch(world.observe()))
    assert _edge_error(world)[0] < (1 - drop) * before


def test_the_displacement_term_is_the_gradient_of_the_consensus_potential():
    cfg = make_config("LargeSwarm", formation=formation_env.core.make_formation(
        "disc", 12, graph="delaunay"), theta_ref=0.4)
    pol = PotentialFieldPolicy(cfg, shape_term="displacement", k_delta=1.0, k_o_follower=0.0)
    world = FormationWorld(cfg, 1, seed=3)
    world.reset()
    obs = pol.layout.unpack(world.observe().astype(float))
    p = world.pose[..., :2]
    task = pol.task(obs)
    assert task["theta_ref"][0] == pytest.approx(0.4)
    c, e = cfg.formation.coords, cfg.formation.edges
    rot = np.array([[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]])

    def potential(q):  # J_d = ½ Σ_edges ‖(q_j − q_i) − R(θ)(c_j − c_i)‖², both directions
        r = (q[e[:, 1]] - q[e[:, 0]]) - (c[e[:, 1]] - c[e[:, 0]]) @ rot.T
        return 0.5 * (r * r).sum()

    grad = pol.gradients(p, obs, task)[0, 1:]  # followers (the leader chases its goal)
    h = 1e-6
    num = np.zeros_like(grad)
    for i in range(1, 12):
        for k in range(2):
            q1, q0 = p[0].copy(), p[0].copy()
            q1[i, k] += h
            q0[i, k] -= h
            num[i - 1, k] = (potential(q1) - potential(q0)) / (2 * h)
    np.testing.assert_allclose(grad, num, rtol=1e-6, atol=1e-6)


# ------------------------------------------------ the robots as each other's obstacles (k_sep)
def _separation_only(cfg, **kw):
    """The policy's gradient with every potential but J_s switched off (k_delta etc. 0)."""
    return PotentialFieldPolicy(cfg, k_delta=0.0, k_alpha=0.0, k_g=0.0, k_o_leader=0.0,
                                k_o_follower=0.0, **kw)


@pytest.mark.parametrize("nearby", [0, 2])
def test_the_separation_term_is_the_gradient_of_j_s_and_pushes_close_robots_apart(nearby):
    cfg = make_config("Aggregation", observe_nearby=nearby)
    world = FormationWorld(cfg, 1, seed=0)
    world.reset()
    pose = world.pose.copy()
    pose[0, 1, :2] = pose[0, 0, :2] + [0.25, 0.1]  # robot 1 0.27 m from robot 0; the rest far
    for i in range(2, 6):
        pose[0, i, :2] = [10.0 * i, -10.0 * i]
    world.set_state(pose=pose)
    pol = _separation_only(cfg, k_sep=2.0, delta_sep=0.4)
    obs = pol.layout.unpack(world.observe().astype(float))
    grad = pol.gradients(world.pose[..., :2], obs)
    p = world.pose[0, :, :2]

    def potential(q):  # k_sep · ¼ Σ_i Σ_j≠i (‖q_i − q_j‖² − δ²)² over pairs closer than δ
        total = 0.0
        for i in range(6):
            for j in range(6):
                sq = ((q[i] - q[j]) ** 2).sum()
                if i != j and sq < 0.16:
                    total += 0.25 * (sq - 0.16) ** 2
        return 0.5 * 2.0 * total  # k_sep · ½ (robot i's gradient is half the double sum's)

    eps = 1e-6
    for i in (0, 1):
        for k in (0, 1):
            q1, q2 = p.copy(), p.copy()
            q1[i, k] += eps
            q2[i, k] -= eps
            assert grad[0, i, k] == pytest.approx((potential(q1) - potential(q2)) / (2 * eps), rel=1e-5)
    away = p[0] - p[1]
    assert np.dot(-grad[0, 0], away) > 0 and np.dot(-grad[0, 1], -away) > 0  # carts move apart
    np.testing.assert_array_equal(grad[0, 2:], 0.0)  # no robot within δ_s: no push
    assert np.abs(_separation_only(cfg).gradients(world.pose[..., :2], obs)).max() == 0.0


def test_the_separation_term_ignores_dropped_out_slots_but_not_the_nearby_field():
    cfg = make_config("LossyComms")
    pol = PotentialFieldPolicy(cfg, k_sep=1.0)
    others = np.zeros((1, 6, 5, 2))
    others[0, 0, 0] = [0.2, 0.0]
    valid = np.ones((1, 6, 5))
    # ∇J_s points at the robot at +x; the cart moves along −∇J, away from it
    assert pol._separation(None, others, valid)[0, 0, 0] > 0
    valid[0, 0, 0] = 0.0
    assert pol._separation(None, others, valid)[0, 0, 0] == 0.0  # a dropout does not push
    assert pol._separation(others, others, valid)[0, 0, 0] > 0  # nearby is exact: it does


@pytest.mark.parametrize("kwargs, match", [
    ({"k_sep": -1.0}, r"k_sep must be finite and in \[0, 1e\+06\]"),
    ({"k_sep": np.nan}, "k_sep"), ({"k_sep": "1"}, "k_sep must be a number"),
    ({"delta_sep": 0.0}, r"delta_sep must be finite and in \(0, 1e\+06\]"),
    ({"delta_sep": np.inf}, "delta_sep"), ({"k_sep": 1e7}, "k_sep"),
    ({"k_sep_obstacles": -3.0}, "k_sep_obstacles must be finite and in"),
])
def test_invalid_separation_options_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PotentialFieldPolicy(make_config("Tracking"), **kwargs)


def test_separated_policy_keeps_the_robots_apart_where_the_paper_controller_touches():
    # Tracking at 0.05 s decisions, world seeds 0 and 2: the paper's controller brings two
    # robots within 0.2 m (contact) in the transient (0.087 m, 0.079 m); with J_s
    # (separated_policy) none come within 0.3 m (0.391 m, 0.387 m).
    for seed in (0, 2):
        closest = {}
        for name, make in (("paper", PotentialFieldPolicy), ("separated", pf_module.separated_policy)):
            cfg = make_config("Tracking", substeps=5, max_cycles=300)
            world = FormationWorld(cfg, 1, seed=seed)
            world.reset()
            pol = make(cfg)
            low = np.inf
            for _ in range(300):
                world.step(pol.act_batch(world.observe()))
                d = np.linalg.norm(world.pose[0, :, None, :2] - world.pose[0, None, :, :2], axis=-1)
                low = min(low, d[np.triu_indices(6, 1)].min())
            closest[name] = low
        assert closest["paper"] < 0.2 and closest["separated"] > 0.3


def test_the_obstacle_separation_pushes_every_robot_off_a_close_obstacle_point_only():
    cfg = make_config("ObstacleTracking")
    world = FormationWorld(cfg, 1, seed=1)
    world.reset()
    pol = _separation_only(cfg, k_sep_obstacles=5.0, delta_sep=0.4)
    arr = world.observe().astype(float)
    u = pol.layout.unpack(arr)
    slots = u["obstacles"].copy()
    slots[...] = 0.0
    slots[0, 0, 0] = [0.0, 0.3, 1.0]  # the leader: an obstacle point 0.3 m above it
    slots[0, 3, 1] = [-0.1, 0.0, 1.0]  # a follower: one 0.1 m to its left
    slots[0, 4, 0] = [0.0, 0.5, 1.0]  # out of range (δ_s = 0.4 m): no push
    slots[0, 5, 0] = [0.0, 0.1, 0.0]  # not valid: no push
    obs = dict(u, obstacles=slots)
    grad = pol._obstacle_separation(slots)
    assert -grad[0, 0, 1] < 0 and grad[0, 0, 0] == 0.0  # the leader's cart moves down, away
    assert -grad[0, 3, 0] > 0  # the follower's moves right, away
    np.testing.assert_array_equal(grad[0, [1, 2, 4, 5]], 0.0)
    # −k_sep_obstacles · (0.09 − 0.16) · 0.3 along y: eq. 10's gradient with δ_s
    assert grad[0, 0, 1] == pytest.approx(-5.0 * (0.09 - 0.16) * 0.3)
    np.testing.assert_array_equal(pol.gradients(world.pose[..., :2], obs)[0, 0],
                                  grad[0, 0])  # the other potentials are off


def test_separated_policy_takes_an_env_or_a_config_and_refuses_none():
    env = formation_env.make_parallel("Tracking")
    import gymnasium as gym

    for source in (env, env.config, gym.make("formation/Tracking-v0")):
        pol = pf_module.separated_policy(source)
        assert pol.k_sep == 3e4 and pol.delta_sep == pytest.approx(0.4)
    with pytest.raises(ValueError, match="needs the variant's config or env"):
        pf_module.separated_policy(None)


# ------------------------------------------------ going round an obstacle (goal_cap, k_circulation)
def test_the_goal_cap_bounds_the_leaders_pull_and_keeps_it_below_the_cap():
    cfg = make_config("Tracking")
    world = FormationWorld(cfg, 1, seed=0)
    world.reset()
    obs = PotentialFieldPolicy(cfg).layout.unpack(world.observe().astype(float))
    points = world.pose[..., :2].copy()
    e = float(np.linalg.norm(obs["goal"][0, 0]))
    assert e > 0.5  # the goal starts away from the leader
    for cap in (0.5 * e, 2.0 * e):
        only_goal = PotentialFieldPolicy(cfg, k_delta=0.0, k_o_leader=0.0, goal_cap=cap)
        paper = PotentialFieldPolicy(cfg, k_delta=0.0, k_o_leader=0.0)
        got, full = only_goal.gradients(points, obs)[0, 0], paper.gradients(points, obs)[0, 0]
        if cap > e:  # below the cap: the paper's k_g·e²·(p_l − p_g), bit for bit
            np.testing.assert_array_equal(got, full)
        else:  # beyond it: the same direction, magnitude k_g·cap³
            assert np.linalg.norm(got) == pytest.approx(cfg.gains.k_g * cap ** 3, rel=1e-12)
            assert np.dot(got, full) / (np.linalg.norm(got) * np.linalg.norm(full)) == pytest.approx(1.0)


def test_the_circulation_turns_the_leaders_obstacle_term_only_while_an_obstacle_is_in_the_way():
    cfg = make_config("ObstacleTracking")
    world = FormationWorld(cfg, 4, seed=1)
    world.reset()
    pol = PotentialFieldPolicy(cfg, k_circulation=2.0)
    u = pol.layout.unpack(world.observe().astype(float))
    slots = np.zeros_like(u["obstacles"])
    slots[:, :, 0] = [1.0, 0.0, 1.0]  # every robot: an obstacle point 1 m ahead (+x)
    goal = np.zeros_like(u["goal"])
    goal[0, 0] = [3.0, 0.0]  # env 0: the goal beyond the obstacle point: turned
    goal[1, 0] = [0.5, 0.0]  # env 1: the goal in front of it: nothing
    goal[2, 0] = [-3.0, 0.0]  # env 2: the goal behind the leader: nothing
    # env 3: no goal (offset (0, 0)): the leader follows J_δ, nothing
    obs = dict(u, obstacles=slots, goal=goal)
    grad = np.random.default_rng(0).normal(size=(4, 6, 2))
    task, points = pol.task(obs), obs["position"]  # the robots' own observed positions
    assert list(task["leader_shape"]) == [False, False, False, True]
    got = pol._add_detour(grad, points, obs, task)
    g_o = cfg.gains.k_o_leader * potentials.obstacle_gradient_from_offsets(
        slots[0, 0, None, :, :2], slots[0, 0, None, :, 2] > 0.5, cfg.gains.delta_io)[0]
    assert g_o[0] > 0 and g_o[1] == 0.0  # ∇J_o points at the obstacle
    # env 0: obstacle and goal straight ahead (cosine 1): + 2 · R(+90°) g_o, descent −y
    np.testing.assert_allclose(got[0, 0], grad[0, 0] + 2.0 * np.array([0.0, g_o[0]]), rtol=1e-15)
    assert -(got[0, 0, 1] - grad[0, 0, 1]) < 0
    np.testing.assert_array_equal(got[0, 1:], grad[0, 1:])  # the followers are not turned
    np.testing.assert_array_equal(got[1:], grad[1:])
    off = PotentialFieldPolicy(cfg)._add_detour(grad, points, obs, task)
    assert off is grad  # both options off: nothing is touched


@pytest.mark.parametrize("kwargs, match", [
    ({"goal_cap": 0.0}, r"goal_cap must be finite and in \(0, 1e\+06\]"),
    ({"goal_cap": np.nan}, "goal_cap"), ({"goal_cap": "1"}, "goal_cap must be a number"),
    ({"k_circulation": -1.0}, r"k_circulation must be finite and in \[0, 1e\+06\]"),
    ({"k_circulation": np.inf}, "k_circulation"),
])
def test_invalid_detour_options_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PotentialFieldPolicy(make_config("BlockedPath"), **kwargs)


def test_detour_policy_goes_round_the_wall_that_the_paper_controller_drives_through():
    # BlockedPath at 0.05 s decisions, world seed 0: the paper's controller (and the separated
    # one) pulls the leader through the wall across its path; detour_policy stops short, slides
    # along the wall, goes round its end and ends behind it near the goal, without a contact.
    cfg = make_config("BlockedPath", substeps=5, max_cycles=1200)
    ends = {}
    for name, make in (("paper", PotentialFieldPolicy), ("detour", pf_module.detour_policy)):
        world = FormationWorld(cfg, 1, seed=0)
        world.reset()
        pol = make(cfg)
        contacts = 0
        for _ in range(1200):
            res = world.step(pol.act_batch(world.observe()))
            contacts += int(np.asarray(res.contacts)[1].sum())
        ends[name] = (contacts, world.pose[0, 0, 0], float(np.linalg.norm(
            pol.layout.unpack(world.observe().astype(float))["goal"][0, 0])))
    assert ends["paper"][0] > 0
    contacts, x_leader, to_goal = ends["detour"]
    assert contacts == 0 and x_leader > 4.0 and to_goal < 0.5
