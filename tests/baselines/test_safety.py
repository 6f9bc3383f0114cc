"""The CBF safety filter: barriers stay non-negative, safe actions pass unchanged, bad parameters are refused."""

import itertools

import numpy as np
import pytest

from baselines import PotentialFieldPolicy, SafetyFilter
from formation_env.core import FormationWorld, Obstacle, make_formation
from formation_env.core.safety import CBFParams, project_half_planes
from formation_env.registration import make_config


class Towards:
    """Each robot drives at its own target at full speed (a unicycle turning towards it):
    a nominal policy that makes robots meet."""

    batch_rows = True

    def __init__(self, config, targets, speed=0.5, turn=3.0):
        self.config, self.targets, self.speed, self.turn = config, np.asarray(targets, float), speed, turn

    def act_batch(self, obs):
        from formation_env.core import ObservationLayout

        o = ObservationLayout.from_config(self.config).unpack(np.asarray(obs, float))
        to = self.targets[None] - o["position"]
        head = np.arctan2(o["heading"][..., 1], o["heading"][..., 0])
        err = np.arctan2(to[..., 1], to[..., 0]) - head
        err = (err + np.pi) % (2 * np.pi) - np.pi
        if self.config.dynamics == "holonomic":
            u = to / np.maximum(np.linalg.norm(to, axis=-1, keepdims=True), 1e-9) * self.speed
            return (u / self.config.v_limit).astype(np.float32)
        a = np.stack([np.full(err.shape, self.speed / self.config.v_limit), np.clip(self.turn * err / 20, -1, 1)], -1)
        return a.astype(np.float32)


def _config(n, dynamics="unicycle", obstacles=()):
    return make_config("Tracking", formation=make_formation("line", n), trajectory=None, dynamics=dynamics,
                       obstacles=obstacles, max_cycles=800)


ENCOUNTERS = {  # start poses (x, y, θ) and targets: head-on, crossing, overtaking, three at once
    "head-on": ([(-2, 0, 0), (2, 0.02, np.pi)], [(3, 0), (-3, 0)]),
    "crossing": ([(-2, 0, 0), (0, -2, np.pi / 2)], [(3, 0), (0, 3)]),
    "overtaking": ([(-2, 0, 0), (-1, 0.01, 0)], [(4, 0), (1, 0)]),
    "three": ([(-2, 0, 0), (2, 0, np.pi), (0, -2, np.pi / 2)], [(3, 0), (-3, 0), (0, 3)]),
}


def _run(cfg, poses, targets, filtered=True, world=None, speed=None, turn=3.0, **params):
    w = FormationWorld(cfg, 1, seed=0) if world is None else world
    w.reset(options={"initial_poses": np.asarray(poses, float)})
    speed = speed if speed is not None else 0.8 if cfg.dynamics == "unicycle" else 0.6
    nominal = Towards(cfg, targets, speed=speed, turn=turn)
    policy = SafetyFilter(nominal, cfg, **params) if filtered else nominal
    closest, h_min = np.inf, np.inf
    for _ in range(cfg.max_cycles):
        w.step(policy.act_batch(w.observe()))
        p = w.pose[0, :, :2]
        for i, j in itertools.combinations(range(len(p)), 2):
            closest = min(closest, float(np.linalg.norm(p[i] - p[j])))
        if cfg.obstacles:
            h_min = min(h_min, float(w.sense()["obstacle_dist"][0].min()))
    return closest, h_min


@pytest.mark.parametrize("dynamics", ["unicycle", "holonomic"])
@pytest.mark.parametrize("name", list(ENCOUNTERS))
def test_encounters_keep_the_robots_apart(name, dynamics):
    poses, targets = ENCOUNTERS[name]
    cfg = _config(len(poses), dynamics)
    unfiltered, _ = _run(cfg, poses, targets, filtered=False)
    assert unfiltered < 2 * cfg.robot_radius  # the nominal policy alone makes them touch
    closest, _ = _run(cfg, poses, targets)
    assert closest >= 2 * cfg.robot_radius  # the barrier (with its margin) held: never in contact


def _random_encounter(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 4))
    poses = np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    return poses, -poses[:, :2] + rng.normal(0, 0.2, (n, 2))  # through the middle


@pytest.mark.parametrize("seed", range(8))
def test_random_encounters_never_touch(seed):
    poses, targets = _random_encounter(seed)
    cfg = _config(len(poses))
    closest, _ = _run(cfg, poses, targets)
    assert closest >= 2 * cfg.robot_radius


@pytest.mark.parametrize("dynamics", ["unicycle", "holonomic"])
def test_a_head_on_deadlock_is_broken(dynamics):
    # Exactly head-on, each driving at the other's start: the pure projection holds them nose to
    # nose for good; the clockwise slide takes them round each other, still without contact.
    poses, targets = [(-1, 0, 0), (1, 0, np.pi)], [(1, 0), (-1, 0)]
    cfg = _config(2, dynamics)
    ends = {}
    for slide in (0.0, 1.0):
        w = FormationWorld(cfg, 1, seed=0)
        closest, _ = _run(cfg, poses, targets, world=w, slide=slide)
        assert closest >= 2 * cfg.robot_radius
        ends[slide] = np.linalg.norm(w.pose[0, :, :2] - np.asarray(targets), axis=-1).max()
    assert ends[0.0] > 0.5  # deadlocked: neither got near its target
    assert ends[1.0] < 0.2  # both arrived


def test_coarse_decisions_with_fast_turns_touch_far_less_with_the_held_decision_checked(monkeypatch):
    # 0.1 s decisions at 1.6 m/s with hard turns: the velocity constraints describe the start of a
    # decision, not the arc the robot then drives; the check over the held decision removes most
    # contacts (not all: a robot that only its speed can move cannot always get out of the way).
    import formation_env.core.safety as cbf

    def touching():
        n = 0
        for seed in range(30):
            poses, targets = _random_encounter(seed)
            cfg = make_config("Tracking", formation=make_formation("line", len(poses)), trajectory=None,
                              max_cycles=80, substeps=10)
            n += _run(cfg, poses, targets, speed=1.6, turn=40.0)[0] < 2 * cfg.robot_radius
        return n

    checked = touching()
    monkeypatch.setattr(cbf, "HOLD_FACTORS", (1.0,))  # the check can only keep the command
    unchecked = touching()
    assert checked <= 2 and unchecked >= 2 * checked


def test_next_to_a_wall():
    wall = Obstacle.segment((0.0, -3.0), (0.0, 3.0))
    cfg = _config(2, obstacles=(wall,))
    poses, targets = [(-2, 0.3, 0.2), (-2, -2.5, 0)], [(3, 0.5), (-2, -2.5)]  # robot 1 stays away
    _, clearance = _run(cfg, poses, targets)
    assert clearance >= cfg.robot_radius  # it stops at the wall instead of touching it
    _, unfiltered = _run(cfg, poses, targets, filtered=False)
    assert unfiltered < cfg.robot_radius


@pytest.mark.parametrize("dynamics", ["unicycle", "holonomic"])
def test_the_slide_acts_between_robots_not_at_obstacles(dynamics):
    # Into a wall the corrected action is the same with or without the slide; into another robot it is not.
    wall = Obstacle.segment((0.0, -3.0), (0.0, 3.0))
    cfg = _config(2, dynamics, obstacles=(wall,))
    cases = {"wall": ([(-0.4, 0.0, 0.0), (-2.5, -2.5, 0.0)], [(3, 0.0), (-2.5, -2.5)]),
             "robot": ([(-1.5, 0.0, 0.0), (-1.15, 0.0, np.pi)], [(-0.5, 0.0), (-2.5, 0.0)])}
    for name, (poses, targets) in cases.items():
        w = FormationWorld(cfg, 1, seed=0)
        w.reset(options={"initial_poses": np.asarray(poses, float)})
        obs = w.observe()
        nominal = Towards(cfg, targets, speed=0.8)
        a_nom = nominal.act_batch(obs)
        off, on = (SafetyFilter(nominal, cfg, slide=g).filter(obs, np.asarray(a_nom, float)) for g in (0.0, 1.0))
        assert not np.array_equal(off[0, 0], a_nom[0, 0])  # the filter corrected robot 0
        assert np.array_equal(off[0, 0], on[0, 0]) == (name == "wall")


def test_a_safe_nominal_action_passes_unchanged():
    cfg = make_config("Tracking")
    w = FormationWorld(cfg, 3, seed=1)
    w.reset()
    obs = w.observe()
    nominal = PotentialFieldPolicy(cfg)
    a_nom = nominal.act_batch(obs)
    nominal.reset()
    a = SafetyFilter(PotentialFieldPolicy(cfg), cfg, activation=0.3).act_batch(obs)
    d = np.linalg.norm(w.pose[:, :, None, :2] - w.pose[:, None, :, :2], axis=-1) + np.eye(6) * 10
    far = d.min(-1) > 0.6  # robots with nobody within the activation distance
    assert far.any() and np.array_equal(a[far], a_nom[far])


def test_the_qp_is_exact_on_small_cases():
    rng = np.random.default_rng(3)
    for _ in range(200):
        K = int(rng.integers(1, 4))
        A, b = rng.normal(size=(1, K, 2)), rng.normal(size=(1, K))
        u0 = rng.normal(size=(1, 2))
        u, relaxed, _ = project_half_planes(u0, A, b, np.ones((1, K), bool))
        grid = np.stack(np.meshgrid(np.linspace(-6, 6, 241), np.linspace(-6, 6, 241)), -1).reshape(-1, 2)
        ok = (grid @ A[0].T >= b[0] - 1e-9).all(-1)
        if relaxed[0]:
            continue
        assert (A[0] @ u[0] >= b[0] - 1e-7).all()
        best = ((grid[ok] - u0) ** 2).sum(-1).min() if ok.any() else np.inf
        assert ((u[0] - u0[0]) ** 2).sum() <= best + 1e-9


@pytest.mark.parametrize("bad", [{"gamma": -1.0}, {"gamma": 0.0}, {"margin": -0.1}, {"lookahead": float("nan")},
                                 {"activation": "1"}, {"gamma": True}, {"slide": -0.5}])
def test_bad_parameters_are_refused_by_name(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=f"CBF {name} must be"):
        CBFParams(**bad)
    with pytest.raises(ValueError, match=f"CBF {name} must be"):
        SafetyFilter(PotentialFieldPolicy(make_config("Tracking")), make_config("Tracking"), **bad)


@pytest.mark.parametrize("variant, overrides", [
    ("Tracking", {}), ("holonomic", {}), ("ObstacleTracking", {}), ("UnlabelledSwarm", {}),
    ("LossyComms", {}), ("Tracking", {"substeps": 20}),  # coarse decisions: relaxed checks too
])
def test_the_compiled_filter_gives_the_numpy_numbers(variant, overrides, restore_switch):
    """``SafetyFilter`` on the compiled kernel and on numpy: the same actions, bit for bit, and the
    same counts, over episodes that correct, slide, slow and relax."""
    from baselines.potential_field import swarm_policy
    from formation_env.core import accel

    if not accel.numba_available():
        pytest.skip("numba is not installed")
    options = None
    if variant == "holonomic":  # material points on a circle driving at their antipodes: all meet
        cfg = _config(6, "holonomic").replace(substeps=10)
        ang = np.linspace(0, 2 * np.pi, 6, endpoint=False)
        start = 1.5 * np.stack([np.cos(ang), np.sin(ang)], -1)
        options = {"initial_poses": np.concatenate([start, np.zeros((6, 1))], -1)}
    else:
        cfg = make_config(variant, **overrides)
    runs = []
    for numba in (False, True):
        accel.use_numba(numba)
        nominal = (Towards(cfg, -start) if variant == "holonomic" else
                   swarm_policy(cfg) if "Swarm" in variant else PotentialFieldPolicy(cfg))
        filt = SafetyFilter(nominal, cfg)
        world = FormationWorld(cfg, 3, seed=1)
        world.reset(options=options)
        acts = []
        for _ in range(150):
            acts.append(filt.act_batch(world.observe()))
            world.step(acts[-1])
        runs.append((np.array(acts), filt.row_stats()))
    (a, sa), (b, sb) = runs
    assert np.array_equal(a, b)
    assert all(np.array_equal(sa[k], sb[k]) for k in sa)
    assert sa["changed"].sum() > 0
    if overrides:
        assert sa["relaxed"].sum() > 0


def test_reset_passes_the_seed_when_the_policy_takes_one_and_keeps_its_errors():
    cfg = make_config("Tracking")

    class Seeded(PotentialFieldPolicy):
        def reset(self, seed=None):
            self.seen = seed
            if seed == 13:
                raise TypeError("a bug inside the policy's reset")

    class Plain(PotentialFieldPolicy):
        def reset(self):
            self.seen = "plain"

    for cls, want in ((Seeded, 7), (Plain, "plain")):
        f = SafetyFilter(cls(cfg), cfg)
        f.reset(seed=7)
        assert f.policy.seen == want
    with pytest.raises(TypeError, match="a bug inside"):  # not retried without the seed
        SafetyFilter(Seeded(cfg), cfg).reset(seed=13)
