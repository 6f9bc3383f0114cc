"""The baseline's numba path gives the numpy reference's actions and carts bit for bit.

Twin policies (same options) act on the same observations, one with
``accel.use_numba(False)`` (the reference), one with ``True``; the world is
driven by the reference's actions through several episode ends, so the
carts are re-initialised along the way. Actions, carts and ``last_v_r``
must be equal bit for bit on every variant and option.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines import PotentialFieldPolicy
from baselines import potential_field as pf_module
from formation_env.core import (
    FormationConfig,
    FormationWorld,
    Obstacle,
    accel,
    make_formation,
    wrap_angle,
)
from formation_env.variants import VARIANTS

from ..conftest import every_variant

pytest.importorskip("numba", reason="the numba path needs the fast extra")

OPTION_SETS = [
    {},
    {"gradient_at": "robots", "speed_mode": "saturate", "saturation_gain": 0.3,
     "turn_feedforward": True},
    {"leader_uses_shape": True, "k_alpha": 2.0, "theta_ref": 0.7},
    {"leader_uses_shape": False, "theta_ref": None, "k_o_leader": 0.0},
    {"k_sep": 3e4, "delta_sep": 0.6, "k_sep_obstacles": 3e4},
    {"k_sep": 3e4, "k_sep_obstacles": 3e4, "goal_cap": 0.3, "k_circulation": 2.0},
]


def _rollout_both(cfg, options, B=3, steps=120, seed=2, dtype=np.float32):
    """Step a world with the reference policy's actions; compare both policies every step."""
    world = FormationWorld(cfg, B, seed=seed)
    world.reset()
    ref, fast = PotentialFieldPolicy(cfg, **options), PotentialFieldPolicy(cfg, **options)
    ends = 0
    for _ in range(steps):
        obs = world.observe().astype(dtype)
        accel.use_numba(False)
        a_ref = ref.act_batch(obs)
        accel.use_numba(True)
        a_fast = fast.act_batch(obs)
        assert a_fast.dtype == np.float32 and a_fast.shape == a_ref.shape
        np.testing.assert_array_equal(a_fast, a_ref)
        np.testing.assert_array_equal(fast.carts, ref.carts)
        np.testing.assert_array_equal(fast.last_v_r, ref.last_v_r)
        res = world.step(a_ref)
        done = res.terminated | res.truncated
        if done.any():
            ends += int(done.sum())
            world.reset(env_ids=np.flatnonzero(done))
    return ends, np.abs(a_ref).max()


@pytest.mark.parametrize("options", OPTION_SETS, ids=["paper", "robots-saturate-ff",
                                                      "leader-shape-oriented", "no-orientation",
                                                      "separation", "detour"])
@pytest.mark.parametrize("variant", every_variant())
def test_numba_policy_is_bit_identical_on_every_variant(variant, options, restore_switch):
    cfg = VARIANTS[variant](max_cycles=40)  # three episode ends per env in 120 steps
    ends, biggest = _rollout_both(cfg, options)
    assert ends >= 3 and biggest > 0.0


@pytest.mark.parametrize("dynamics", ["unicycle", "holonomic"])
@pytest.mark.parametrize("n, k", [(6, 2), (12, 3), (40, 5)])
def test_numba_policy_matches_in_neighbour_mode(n, k, dynamics, restore_switch):
    cfg = VARIANTS["OrientedObstacleTracking"](
        formation=make_formation("grid", n, spacing=1.0), neighbours=k, max_cycles=30,
        dynamics=dynamics, spawn_half_extent=float(max(1.5, 0.5 * np.sqrt(n))),
        arena_half_size=40.0)
    ends, _ = _rollout_both(cfg, {}, B=2, steps=70)
    assert ends >= 2


def test_numba_policy_matches_with_anchors_capsules_float64_input_and_a_new_batch(restore_switch):
    cfg = FormationConfig(
        formation=make_formation("line", 5, spacing=0.5), offset=0.05, anchored=(2,),
        obstacles=(Obstacle(((0.0, 0.0, 1.0, 0.5, 0.3),)), Obstacle.circle((0.5, -0.5), 0.4)),
        spawn_half_extent=0.6, spawn_min_separation=0.0, robot_radius=0.3, theta_ref=0.3,
        max_cycles=25,
    )
    _rollout_both(cfg, {"turn_feedforward": True}, B=4, steps=60, dtype=np.float64)
    # A policy reused on another batch size starts its carts afresh on both paths.
    world = FormationWorld(cfg, 2, seed=9)
    world.reset()
    world.step(np.full((2, 5, 2), 0.5))
    obs = world.observe()  # time > 0: only the batch-size change re-initialises the carts
    out = {}
    for on in (False, True):
        accel.use_numba(on)
        pol = PotentialFieldPolicy(cfg)
        pol.act_batch(np.repeat(obs[:1], 3, 0))  # a batch of 3 first
        out[on] = pol.act_batch(obs), pol.carts
        assert pol.carts.shape == (2, 5, 3)
    np.testing.assert_array_equal(out[True][0], out[False][0])
    np.testing.assert_array_equal(out[True][1], out[False][1])
    assert np.abs(out[True][0]).max() > 0


def test_attributes_changed_after_construction_are_used_on_both_paths(restore_switch):
    cfg = VARIANTS["OrientedTracking"]()
    world = FormationWorld(cfg, 2, seed=5)
    world.reset()
    obs = world.observe()
    out = {}
    for on in (False, True):
        accel.use_numba(on)
        pol = PotentialFieldPolicy(cfg)
        pol.theta_ref = -0.4
        pol.speed_mode = "saturate"
        pol.gains = pol.gains.replace(k1=3.0, v_max=0.2)
        out[on] = pol.act_batch(obs), pol.carts
    np.testing.assert_array_equal(out[True][0], out[False][0])
    np.testing.assert_array_equal(out[True][1], out[False][1])
    accel.use_numba(True)
    default = PotentialFieldPolicy(cfg).act_batch(obs)
    assert not np.array_equal(default, out[True][0])  # the changes did something


def test_non_finite_observations_give_the_same_actions_on_both_paths(restore_switch):
    cfg = VARIANTS["ObstacleTracking"]()
    world = FormationWorld(cfg, 3, seed=1)
    world.reset()
    obs = world.observe()
    sl = world.layout.slices
    obs[0, 2, sl["others"].start] = np.nan  # NaN gradient in env 0
    obs[1, 0, sl["goal"].start] = np.inf  # infinite goal offset in env 1
    acts = {}
    for on in (False, True):
        accel.use_numba(on)
        with np.errstate(all="ignore"):
            acts[on] = PotentialFieldPolicy(cfg).act_batch(obs)
    np.testing.assert_array_equal(acts[True], acts[False])  # NaNs in the same places
    assert np.isnan(acts[True]).any()


def test_the_numpy_path_never_touches_the_kernels(restore_switch, monkeypatch):
    def boom():
        raise AssertionError("the numba kernels were used with numba switched off")

    monkeypatch.setattr(pf_module, "_policy_kernels", boom)
    cfg = VARIANTS["Tracking"]()
    world = FormationWorld(cfg, 1, seed=0)
    world.reset()
    accel.use_numba(False)
    assert PotentialFieldPolicy(cfg).act_batch(world.observe()).shape == (1, 6, 2)
    accel.use_numba(True)
    with pytest.raises(AssertionError, match="switched off"):
        PotentialFieldPolicy(cfg).act_batch(world.observe())


def test_kernel_wrap_is_numpys_wrap_angle_bit_for_bit():
    _wrap = accel.kernels().wrap_angle  # the public name, shared by the core and the baseline

    rng = np.random.default_rng(0)
    edge = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, -3 * math.pi,
            np.nextafter(math.pi, 0), np.nextafter(-math.pi, 0), np.nextafter(math.pi, 4),
            np.nextafter(-math.pi, -4), 1e-300, -1e-300, 1e6, -1e6, np.inf, -np.inf, np.nan]
    values = np.concatenate([edge, rng.uniform(-10, 10, 2000), rng.normal(0, 1e-3, 500)])
    got = np.array([_wrap(float(v)) for v in values])
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(got, wrap_angle(values))


@pytest.mark.parametrize("options", [{}, OPTION_SETS[-1]], ids=["paper", "detour"])
def test_a_batch_of_different_observed_tasks_gives_the_same_actions_on_both_paths(options,
                                                                                 restore_switch):
    # Per env: the variant's task; another θ_ref (no rounding of the config's) with robot 2
    # leading; no θ_ref and no goal with robot 3 leading; a NaN θ_ref. Both paths read each
    # env's task alike.
    cfg = VARIANTS["OrientedObstacleTracking"](max_cycles=30)
    world = FormationWorld(cfg, 4, seed=6)
    world.reset()
    sl = world.layout.slices
    th, goal, lead = sl["theta_ref"], sl["goal"], sl["is_leader"].start

    def doctor(obs):
        obs = obs.copy()
        obs[1, :, th] = np.array([math.cos(0.3), math.sin(0.3)], np.float32)
        obs[1, 2, goal] = obs[1, 0, goal]  # robot 2 leads env 1, with robot 0's goal
        obs[1, :, lead] = 0.0
        obs[1, 2, lead] = 1.0
        obs[2, :, th] = 0.0
        obs[2, :, goal] = 0.0
        obs[2, :, lead] = 0.0
        obs[2, 3, lead] = 1.0
        obs[3, :, th.start] = np.nan
        return obs

    ref, fast = PotentialFieldPolicy(cfg, **options), PotentialFieldPolicy(cfg, **options)
    for _ in range(40):
        obs = doctor(world.observe())
        accel.use_numba(False)
        with np.errstate(invalid="ignore"):
            a_ref = ref.act_batch(obs)
        accel.use_numba(True)
        a_fast = fast.act_batch(obs)
        np.testing.assert_array_equal(a_fast, a_ref)
        np.testing.assert_array_equal(fast.carts, ref.carts)
        assert np.isfinite(a_ref[:3]).all() and np.abs(a_ref[:3]).max() > 0
        world.step(np.nan_to_num(a_ref))  # (env 3's NaN gradient: eq. 21 gives speed 0 there)
    task = ref.task(ref.layout.unpack(obs.astype(np.float64)))
    assert list(task["leader"]) == [0, 2, 3, 0] and list(task["leader_shape"]) == [0, 0, 1, 0]
    assert task["theta_ref"][0] == cfg.theta_ref and task["theta_ref"][1] == np.arctan2(
        np.float64(np.float32(math.sin(0.3))), np.float64(np.float32(math.cos(0.3))))
    assert list(task["orient"]) == [True, True, False, True]


def test_a_bad_leader_mark_raises_before_the_carts_change(restore_switch):
    cfg = VARIANTS["Tracking"]()
    world = FormationWorld(cfg, 2, seed=1)
    world.reset()
    obs = world.observe()
    bad = obs.copy()
    bad[1, :, world.layout.slices["is_leader"]] = 1.0
    for on in (False, True):
        accel.use_numba(on)
        pol = PotentialFieldPolicy(cfg)
        pol.act_batch(obs)
        carts = pol.carts.copy()
        with pytest.raises(ValueError, match="exactly one robot per env"):
            pol.act_batch(bad)
        np.testing.assert_array_equal(pol.carts, carts)


SWARM_OPTIONS = [{"shape_term": "displacement", "speed_mode": "local"},
                 {"shape_term": "displacement", "theta_ref": 0.7, "k_alpha": 2.0,
                  "gradient_at": "robots"},
                 {"shape_term": "displacement", "speed_mode": "local", "k_sep": 1e4}]


@pytest.mark.parametrize("options", OPTION_SETS[:3] + SWARM_OPTIONS,
                         ids=["paper", "robots-saturate-ff", "leader-shape-oriented",
                              "displacement-local", "displacement-oriented", "swarm-separation"])
def test_numba_policy_matches_on_a_graph_with_padding_and_dropouts(options, restore_switch):
    cfg = VARIANTS["LargeSwarm"](formation=make_formation("disc", 30, graph="delaunay"),
                                 neighbours=4, dropout=0.2, max_cycles=40)
    ends, biggest = _rollout_both(cfg, options, B=2)
    assert ends >= 2 and biggest > 0.0
    # and on the paper's team with all pairs observed
    if "shape_term" in options:
        ends, _ = _rollout_both(VARIANTS["LossyComms"](max_cycles=40), options, B=2)
        assert ends >= 2


@pytest.mark.parametrize("variant, extra", [("Tracking", {"observe_nearby": 2}),
                                            ("LossyComms", {}),
                                            ("LargeSwarm", {"observe_nearby": 4, "neighbours": 4,
                                                            "dropout": 0.2})])
def test_numba_policy_matches_with_the_separation_term_on_each_source_of_offsets(variant, extra,
                                                                              restore_switch):
    """J_s reads the nearby field when observed, else the valid others slots: both paths alike."""
    if variant == "LargeSwarm":
        extra = dict(extra, formation=make_formation("disc", 30, graph="delaunay"))
    cfg = VARIANTS[variant](max_cycles=40, **extra)
    ends, biggest = _rollout_both(cfg, {"k_sep": 3e4, "delta_sep": 0.6}, B=2)
    assert ends >= 2 and biggest > 0.0


@pytest.mark.parametrize("gradient_at", ["carts", "robots"])
def test_numba_policy_matches_while_going_round_a_wall(gradient_at, restore_switch):
    # BlockedPath's wall moved next to the spawn, so the goal cap and the circulation act
    # from the first seconds (checked: the actions differ from the policy without them).
    cfg = VARIANTS["BlockedPath"](obstacles=(Obstacle.segment((-3.5, -1.5), (-3.5, 1.5)),),
                                  substeps=5, max_cycles=200)
    options = {"k_sep": 3e4, "k_sep_obstacles": 3e4, "goal_cap": 1.0, "k_circulation": 1.0,
               "gradient_at": gradient_at}
    _rollout_both(cfg, options, B=2, steps=200)
    world = FormationWorld(cfg, 2, seed=2)
    world.reset()
    plain = PotentialFieldPolicy(cfg, **{k: v for k, v in options.items()
                                        if k not in ("goal_cap", "k_circulation")})
    turning = PotentialFieldPolicy(cfg, **options)
    differ = 0
    for _ in range(200):
        obs = world.observe()
        a = turning.act_batch(obs)
        differ += int(not np.array_equal(a, plain.act_batch(obs)))
        world.step(a)
    assert differ > 50
