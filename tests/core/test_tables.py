"""The reward-term and observation-field tables drive the numpy path, the kernels, the infos and docs."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from formation_env.core import (
    OBSERVATION_FIELDS,
    REWARD_TERMS,
    FormationWorld,
    ObservationLayout,
    RewardTerm,
    accel,
    register_reward_term,
    rewards,
)
from formation_env.core.dynamics import ROBOT_MODELS, Unicycle, register_robot_model
from formation_env.registration import make_config

ENVIRONMENT_PAGE = Path(__file__).resolve().parents[2] / "docs" / "environment.md"


@pytest.fixture
def speed_term():
    term = RewardTerm("speed", "−|v|", "m/s", "all", 0.1,
                      compute=lambda ctx: -np.abs(ctx.command[..., 0]))
    register_reward_term(term)
    yield term
    REWARD_TERMS.remove(term)


def _twins(cfg, steps=20):
    ref = FormationWorld(cfg, 2, seed=3)
    ref.reset()
    fast = copy.deepcopy(ref)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        a = rng.uniform(-1, 1, (2, cfg.n_agents, 2))
        before = accel.use_numba(False)
        r_ref, o_ref = ref.step(a), ref.observe()
        accel.use_numba(True)
        r_fast, o_fast = fast.step(a), fast.observe()
        accel.use_numba(before)
        yield r_ref, r_fast, o_ref, o_fast


def test_a_registered_reward_term_is_computed_weighted_and_reported(speed_term):
    cfg = make_config("OrientedTracking", rewards={"speed": 0.5})
    assert cfg.rewards.speed == 0.5 and make_config("Tracking").rewards.speed == 0.1
    w = FormationWorld(cfg, 2, seed=0)
    w.reset()
    res = w.step(np.full((2, 6, 2), 0.5))
    assert list(res.terms)[-1] == "speed"
    np.testing.assert_allclose(res.terms["speed"], -0.5 * 0.5 * cfg.v_limit)
    np.testing.assert_array_equal(res.rewards, sum(res.terms.values()))
    assert "| speed | −|v| [m/s] | all |" in rewards.reward_table()


@pytest.mark.skipif(not accel.numba_available(), reason="needs numba")
def test_a_registered_term_is_the_same_on_both_paths(speed_term):
    for variant in ("Tracking", "OrientedTracking"):
        for r_ref, r_fast, o_ref, o_fast in _twins(make_config(variant)):
            np.testing.assert_array_equal(r_fast.rewards, r_ref.rewards)
            for k in r_ref.terms:
                np.testing.assert_array_equal(r_fast.terms[k], r_ref.terms[k], err_msg=k)
            np.testing.assert_array_equal(o_fast, o_ref)



def test_a_term_named_by_a_str_subclass_reaches_the_parallel_env_infos():
    from formation_env.envs import FormationParallelEnv

    term = RewardTerm(np.str_("spin"), "−|ω|", "rad/s", "all", 0.1,
                      compute=lambda ctx: -np.abs(ctx.command[..., 1]))
    assert type(term.name) is str
    register_reward_term(term)
    try:
        env = FormationParallelEnv(make_config("Tracking"))
        env.reset(seed=0)
        _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
        assert infos["robot_1"]["reward_terms"]["spin"] == 0.0
    finally:
        REWARD_TERMS.remove(term)

def test_register_reward_term_refuses_duplicates_and_kernel_codes():
    with pytest.raises(ValueError, match="exists"):
        register_reward_term(RewardTerm("effort", "", "", "", 1.0, compute=lambda c: 0))
    with pytest.raises(ValueError, match="kernel"):
        register_reward_term(RewardTerm("x", "", "", "", 1.0, compute=lambda c: 0, kernel=2))
    with pytest.raises(ValueError, match="identifier"):
        RewardTerm("a b", "", "", "", 1.0, compute=lambda c: 0)


def test_observation_size_and_formula_come_from_the_field_table():
    lay = ObservationLayout(6, 4)
    assert lay.size == sum(lay.field_size(f) for f in OBSERVATION_FIELDS if f.present(lay)) == 42
    assert lay.size_formula() == "15 + 3(N−1) + 3K"
    nb = ObservationLayout(10, 4, neighbours=3)
    assert nb.size == 15 + 4 * 3 + 12 and nb.size_formula() == "15 + 4k + 3K"
    cfg = make_config("Swarm")
    assert FormationWorld(cfg, 1).obs_dim == ObservationLayout.from_config(cfg).size


def test_the_environment_page_carries_the_generated_tables():
    text = ENVIRONMENT_PAGE.read_text()
    assert ObservationLayout(6, 4).table() in text, "docs/environment.md observation table is stale"
    assert rewards.reward_table() in text, "docs/environment.md reward table is stale"
    assert ObservationLayout(6, 4).size_formula() in text


class _Crawler(Unicycle):
    """A unicycle at half speed, with no kernel: the world steps it on numpy."""

    name, kernel = "crawler", -1

    def advance(self, pose, a, cfg, frozen, z):
        return super().advance(pose, 0.5 * a, cfg, frozen, z)


def test_a_registered_robot_model_runs_through_the_same_world():
    register_robot_model(_Crawler())
    try:
        cfg = make_config("Tracking", dynamics="crawler")
        w = FormationWorld(cfg, 1, seed=0)
        assert not w.compiled
        w.reset()
        p0 = w.pose.copy()
        w.step(np.tile([1.0, 0.0], (1, 6, 1)))
        moved = np.linalg.norm(w.pose[0, :, :2] - p0[0, :, :2], axis=-1)
        np.testing.assert_allclose(moved, 0.5 * cfg.v_limit * cfg.dt, rtol=1e-12)
        with pytest.raises(ValueError, match="exists"):
            register_robot_model(_Crawler())
    finally:
        ROBOT_MODELS.pop("crawler")
