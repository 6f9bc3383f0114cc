"""Clearance terms: hinge values, registered terms computed by a real world, weights in configs."""

from __future__ import annotations

import numpy as np
import pytest

from formation_env import make_config
from formation_env.core import REWARD_TERMS, FormationWorld
from training import safety


@pytest.fixture
def registered():
    terms = safety.register_clearance_terms()
    yield terms
    for t in terms:
        REWARD_TERMS.remove(t)


def test_hinges_by_hand():
    r, m = 0.1, 0.2
    c = np.array([[np.inf, 0.5, 0.3, 0.2, 0.1, 0.0]])
    np.testing.assert_allclose(safety.obstacle_clearance(c, r, m), [[0, 0, 0, -0.5, -1.0, -1.5]], atol=1e-12)
    d = np.array([[[0.4, 1.0], [0.3, 0.2]]])  # robot 0: no one within 0.4 m; robot 1: 0.3 and 0.2 m
    np.testing.assert_allclose(safety.agent_clearance(d, r, m), [[0.0, -(0.5 + 1.0)]], atol=1e-12)
    for bad in (0, -0.1, float("nan"), True, "0.2"):
        with pytest.raises(ValueError, match="margin"):
            safety.clearance_terms(bad)


def test_registered_terms_are_computed_and_weighted(registered):
    cfg = make_config("BlockedPath", rewards={"clearance": 2.0, "agent_clearance": 0.5})
    plain = make_config("BlockedPath")
    assert plain.rewards.clearance == 0.0  # default weight: no existing reward changes
    worlds = [FormationWorld(c, 1, seed=3) for c in (cfg, plain)]
    for w in worlds:
        w.reset()
        pose = w.pose.copy()
        N = pose.shape[1]
        pose[0, :, 0] = -3.0 + 1.5 * np.arange(N)  # spread out, far from the wall at x = 3
        pose[0, :, 1] = -5.0
        pose[0, 0, :2] = (3.0 - 0.15, 0.0)  # 0.15 m from the wall: inside r + m = 0.3 m
        pose[0, 1, :2] = (-3.0, 0.25)  # robots 1 and 3 0.25 m apart: inside 2r + m = 0.4 m
        pose[0, 3, :2] = (-3.0, 0.0)
        w.set_state(pose=pose)
    res, res_plain = (w.step(np.zeros((1, N, 2))) for w in worlds)
    s = worlds[0].sense()
    want_c = 2.0 * safety.obstacle_clearance(s["clearance"], cfg.robot_radius, safety.CLEARANCE_MARGIN)
    want_a = 0.5 * safety.agent_clearance(s["dist"], cfg.robot_radius, safety.CLEARANCE_MARGIN)
    np.testing.assert_allclose(res.terms["clearance"], want_c, rtol=1e-12)
    np.testing.assert_allclose(res.terms["agent_clearance"], want_a, rtol=1e-12)
    assert want_c[0, 0] < 0 and np.all(want_c[0, 1:] == 0)
    assert want_a[0, 1] < 0 and want_a[0, 3] < 0 and want_a[0, 0] == 0
    np.testing.assert_allclose(res.rewards, res_plain.rewards + want_c + want_a, rtol=1e-9, atol=1e-12)


def test_agent_proximity_is_the_wider_hinge(registered):
    cfg = make_config("Tracking", rewards={"agent_clearance": 1.0, "agent_proximity": 1.0})
    w = FormationWorld(cfg, 1, seed=0)
    w.reset()
    pose = w.pose.copy()
    pose[0, :, 0] = 2.0 * np.arange(pose.shape[1])  # 2 m apart: no hinge is on
    pose[0, :, 1] = 0.0
    pose[0, 1, :2] = (0.5, 0.0)  # robots 0 and 1 0.5 m apart: inside 0.6 m, outside 0.4 m
    w.set_state(pose=pose)
    res = w.step(np.zeros((1, pose.shape[1], 2)))
    d = w.sense()["dist"]
    want = safety.agent_clearance(d, cfg.robot_radius, safety.PROXIMITY_MARGIN, w.sense()["desired"] > 0)
    np.testing.assert_allclose(res.terms["agent_proximity"], want, rtol=1e-12)
    assert want[0, 0] < 0 and want[0, 1] < 0 and np.all(want[0, 2:] == 0)
    assert np.all(res.terms["agent_clearance"] == 0)


def test_agent_approach_by_hand():
    r, m = 0.1, 0.2  # the hinge starts at 2r + m = 0.4 m
    rel = np.array([[[[0.5, 0.0], [0.5, 0.0], [0.5, 0.3], [2.0, 0.0], [0.35, 0.0], [0.5, 0.0],
                      [0.35, 0.0], [0.5, 0.0]]]])
    vel = np.array([[[[-1.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0], [0.0, 0.0], [-0.3, 0.0],
                      [0.0, 0.1], [-0.05, 0.0]]]])
    got = safety.agent_approach(rel, vel, r, m)
    want = [2.0,  # head-on, meeting at 0.5 s: d⁻ = 0
            0.0,  # moving apart from 0.5 m: d⁻ = 0.5
            0.5,  # passing 0.3 m apart at 0.5 s
            0.0,  # 2 m away at 1 m/s: still 1 m off after τ = 1 s
            0.25,  # at rest 0.35 m apart: the static hinge
            1.0,  # closing at 0.3 m/s from 0.5 m: 0.2 m apart at τ
            0.25,  # 0.35 m apart, moving sideways: the distance grows, d⁻ = 0.35
            0.0]  # closing at 0.05 m/s from 0.5 m: 0.45 m apart at τ
    np.testing.assert_allclose(got, [[-sum(want)]], atol=1e-12)
    np.testing.assert_allclose(safety.agent_approach(rel[..., :1, :], vel[..., :1, :], r, m), [[-2.0]], atol=1e-12)
    observed = np.zeros((1, 1, 8), bool)
    observed[..., 2] = True
    np.testing.assert_allclose(safety.agent_approach(rel, vel, r, m, observed=observed), [[-0.5]], atol=1e-12)
    # Continuous where a pair stops closing: the static hinge on both sides.
    p = np.array([[[[0.3, 0.0]]]])
    for vx in (-1e-9, 0.0, 1e-9):
        np.testing.assert_allclose(safety.agent_approach(p, np.array([[[[vx, 0.5]]]]), r, m), [[-0.5]], atol=1e-6)


def test_agent_approach_is_computed_from_the_world(registered):
    cfg = make_config("Tracking", rewards={"agent_approach": 2.0})
    w = FormationWorld(cfg, 1, seed=0)
    w.reset()
    pose = w.pose.copy()
    pose[0, :, 0] = 3.0 * np.arange(pose.shape[1])
    pose[0, :, 1] = 0.0
    pose[0, :, 2] = np.pi / 2  # the others head +y, side by side 3 m apart: none closes in
    pose[0, 1, :2] = (0.6, 0.0)
    pose[0, 0, 2], pose[0, 1, 2] = 0.0, np.pi  # robots 0 and 1 face each other 0.6 m apart
    w.set_state(pose=pose)
    a = np.zeros((1, pose.shape[1], 2))
    a[0, :2, 0] = 0.25  # 0.5 m/s forward each: they close at 1 m/s
    res = w.step(a)
    assert res.terms["agent_approach"][0, 0] < 0 and res.terms["agent_approach"][0, 1] < 0
    assert np.all(res.terms["agent_approach"][0, 2:] == 0)
    with pytest.raises(ValueError, match="unicycles only"):  # refused before any step
        FormationWorld(make_config("Tracking", dynamics="holonomic", rewards={"agent_approach": 1.0}), 1, seed=0)


def test_registering_is_idempotent_and_refuses_another_margin(registered):
    assert safety.register_clearance_terms() == registered
    with pytest.raises(ValueError, match="registered already"):
        safety.register_clearance_terms(margin=0.5)


def test_agent_clearance_leaves_out_a_graphs_padded_slots(registered):
    """A formation graph pads a robot's shorter row with itself (d = 0): not a contact."""
    d = np.array([[[0.3, 0.0, 0.0]]])
    np.testing.assert_allclose(safety.agent_clearance(d, 0.1, 0.2, np.array([[[True, False, False]]])),
                               [[-0.5]], atol=1e-12)
    cfg = make_config("LargeSwarm", n_agents=24, rewards={"agent_clearance": 1.0})
    w = FormationWorld(cfg, 1, seed=0)
    w.reset()
    sense = w.sense()
    assert np.any(sense["desired"] == 0)  # robots of degree < 6 have padded slots
    # Spread the robots 1 m apart (the lattice itself, scaled): nobody is within 0.4 m of anyone.
    pose = w.pose.copy()
    pose[0, :, :2] = cfg.formation.coords * 3.0
    w.set_state(pose=pose)
    w.step(np.zeros((1, 24, 2), np.float32))
    term = next(t for t in REWARD_TERMS if t.name == "agent_clearance")
    from formation_env.core.rewards import RewardContext

    ctx = RewardContext(cfg, w.pose, w.command, np.zeros((1, 24, 2)), w.sense(), True)
    np.testing.assert_array_equal(term.compute(ctx), np.zeros((1, 24)))
