import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from formation_env.core import FormationConfig, FormationWorld, Line, Obstacle, Waypoints
from formation_env.variants import obstacle_tracking


def test_core_imports_no_gym_or_pettingzoo():
    # Load the core as a stand-alone package (``import formation_env`` itself registers the
    # ids, which needs both registries): running a world must not pull either library in.
    import formation_env.core as core

    root = str(Path(core.__file__).parent.parent)
    code = (
        f"import sys; sys.path.insert(0, {root!r}); import numpy as np, core; "
        "w = core.FormationWorld(core.FormationConfig(trajectory=core.Line()), 2, seed=0); w.reset(); "
        "w.step(np.zeros((2, 6, 2))); w.observe(); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('gymnasium', 'pettingzoo')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _rollout(world, actions):
    obs = [world.observe()]
    for a in actions:
        world.step(a)
        obs.append(world.observe())
    return np.stack(obs)


def test_batched_and_single_runs_agree():
    cfg = obstacle_tracking()
    B = 3
    batch = FormationWorld(cfg, B, seed=0)
    batch.reset()
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (40, B, cfg.n_agents, 2))
    poses = batch.pose.copy()
    ob = _rollout(batch, actions)
    for b in range(B):
        single = FormationWorld(cfg, 1)
        single.reset(options={"initial_poses": poses[b]})
        os_ = _rollout(single, actions[:, b : b + 1])
        np.testing.assert_array_equal(os_[:, 0], ob[:, b])


def test_observation_layout_and_bounds():
    cfg = obstacle_tracking()
    w = FormationWorld(cfg, 2, seed=0)
    w.reset()
    obs = w.observe()
    assert obs.dtype == np.float32 and obs.shape == (2, 6, w.obs_dim)
    lo, hi = w.observation_bounds()
    assert np.all(obs >= lo) and np.all(obs <= hi)
    u = w.layout.unpack(obs)
    np.testing.assert_allclose(u["position"], w.pose[..., :2], atol=1e-5)
    np.testing.assert_allclose(u["others"][:, 0, 0], w.pose[:, 1, :2] - w.pose[:, 0, :2], atol=1e-5)
    assert np.all(u["is_leader"][:, 0] == 1) and np.all(u["is_leader"][:, 1:] == 0)


def test_initial_poses_option_and_nearest_obstacle_slot():
    cfg = FormationConfig(obstacles=(Obstacle.segment((0, 1), (4, 1)),), trajectory=Line())
    w = FormationWorld(cfg, 1)
    poses = np.array([[x, 0.0, 0.0] for x in range(6)], float)
    w.reset(options={"initial_poses": poses})
    u = w.layout.unpack(w.observe())
    np.testing.assert_allclose(u["obstacles"][0, 0, 0], [0.0, 1.0, 1.0])  # straight up, valid
    np.testing.assert_allclose(u["obstacles"][0, 5, 0], [-1.0, 1.0, 1.0])  # nearest is the end
    assert np.all(u["obstacles"][0, :, 1:] == 0)  # only one obstacle: the rest is padding


def test_bad_reset_options_raise():
    w = FormationWorld(FormationConfig(), 1)
    with pytest.raises(ValueError, match="initial_poses"):
        w.reset(options={"initial_poses": np.zeros((5, 3))})
    with pytest.raises(ValueError, match="Unknown reset option"):
        w.reset(options={"initial_pose": np.zeros((6, 3))})
    with pytest.raises(ValueError, match="no points|K>=1"):
        w.reset(options={"trajectory": Waypoints(())})


def test_pickle_mid_episode_continues_identically():
    cfg = obstacle_tracking(sensor_noise=0.01, actuator_noise=0.05)
    w = FormationWorld(cfg, 2, seed=5)
    w.reset()
    for _ in range(10):
        w.step(np.full((2, 6, 2), 0.3))
    w2 = pickle.loads(pickle.dumps(w))
    a = np.full((2, 6, 2), -0.2)
    for _ in range(20):
        w.step(a)
        w2.step(a)
        np.testing.assert_array_equal(w.observe(), w2.observe())


def test_appearing_obstacles_and_failures():
    cfg = obstacle_tracking(random_obstacles=3, failure_time=(0.05, 0.05), max_cycles=200)
    w = FormationWorld(cfg, 1, seed=2)
    w.reset()
    assert w.active_obstacles()[0].sum() == 1  # only the Π at first
    assert w.failed()[0].sum() == 0
    for _ in range(10):
        w.step(np.ones((1, 6, 2)))
    failed = w.failed()[0]
    assert failed.sum() == 1 and not failed[0]
    assert np.all(w.command[0, failed] == 0)
    appear = w.appear_step[0, 1:]
    assert np.all((appear > 0) & (appear < 200))


def test_sense_field_reads_what_the_sense_dict_holds():
    """One field of the sensing, read without building the dict (compiled and numpy steps alike)."""
    cfg = obstacle_tracking()
    w = FormationWorld(cfg, 3, seed=2)
    w.reset()
    rng = np.random.default_rng(0)
    names = ("obstacle_dist", "agent_hits", "obstacle_hits", "neighbours")
    for _ in range(3):
        w.step(rng.uniform(-1, 1, (3, cfg.n_agents, 2)))
        fields = {k: w.sense_field(k).copy() for k in names}
        full = w.sense()
        for k in names:
            np.testing.assert_array_equal(fields[k], full[k])
    with pytest.raises(KeyError):
        w.sense_field("no_such_field")
