import numpy as np
import pytest

import formation_env
from baselines import PotentialFieldPolicy, RandomPolicy, ZeroPolicy
from formation_env.core import control, potentials
from formation_env.core.metrics import distance_error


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
    sense = w._sense()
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
    assert pol.gains.k_alpha == 100 and pol.gains.k_o_follower == 3 and pol.theta_ref == -np.pi / 2
    assert PotentialFieldPolicy(env, k_alpha=5.0).gains.k_alpha == 5.0
    with pytest.raises(ValueError, match=">= 0"):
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
