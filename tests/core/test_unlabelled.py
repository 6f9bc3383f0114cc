"""Unlabelled formations: the starts are given to the slots by an optimal assignment at reset."""

import itertools

import numpy as np
import pytest

from formation_env.core import FormationWorld, make_formation
from formation_env.core.episodes import assign_slots, sample_poses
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
