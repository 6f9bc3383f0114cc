import sys

import numpy as np

import formation_env
from baselines import PotentialFieldPolicy
from formation_env.rendering import record_episode


def test_matplotlib_only_imported_when_rendering():
    import subprocess

    code = (
        "import sys, formation_env; e = formation_env.make_parallel('ObstacleTracking'); "
        "e.reset(seed=0); print('matplotlib' in sys.modules or 'pygame' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_rgb_array_frames_change_and_keep_their_shape():
    env = formation_env.make_parallel("OrientedObstacleTracking", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    assert f0.dtype == np.uint8 and f0.ndim == 3 and f0.shape[2] == 3
    for _ in range(30):
        env.step({a: np.array([1.0, 0.5], np.float32) for a in env.agents})
    f1 = env.render()
    assert f1.shape == f0.shape and np.any(f1 != f0)
    # The obstacle is drawn in dark grey, the leader in black.
    assert (f1.sum(-1) < 100).sum() > 50
    env.close()


def test_record_episode_writes_gif(tmp_path):
    env = formation_env.make_parallel("Tracking", render_mode="rgb_array", max_cycles=40)
    path = record_episode(env, PotentialFieldPolicy(env), str(tmp_path / "ep.gif"), every=10)
    import imageio.v2 as imageio

    frames = imageio.mimread(path)
    assert len(frames) == 5


def test_save_animation_writes_mp4(tmp_path):
    import imageio.v2 as imageio

    from formation_env.rendering import save_animation

    frames = [np.full((64, 64, 3), 20 * i, np.uint8) for i in range(8)]
    path = save_animation(frames, str(tmp_path / "ep.mp4"), fps=8)
    assert imageio.get_reader(path).count_frames() == 8


def test_human_mode_draws_headless_and_none_mode_warns():
    import warnings

    env = formation_env.make_parallel("Tracking", render_mode="human", max_cycles=5)
    env.reset(seed=0)
    env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert env.render() is None  # drawn into the (Agg) figure, nothing returned
    assert env._renderer is not None and env._renderer._n == 2  # the reset and one step recorded
    env.close()
    plain = formation_env.make_parallel("Tracking")
    plain.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert plain.render() is None
    assert any("render_mode" in str(w.message) for w in caught)
