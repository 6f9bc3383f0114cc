import numpy as np
import pytest

from baselines import CommandSmoothing, PotentialFieldPolicy, ZeroPolicy
from formation_env.core import FormationWorld, ObservationLayout
from formation_env.registration import make_config


def _obs_with_command(cfg, command):
    """An observation batch whose ``command`` field holds ``command`` (B, N, 2) [physical units]."""
    lay = ObservationLayout.from_config(cfg)
    obs = np.zeros(command.shape[:2] + (lay.size,), np.float32)
    obs[..., lay.slices["command"]] = command
    return obs


def test_filter_is_the_low_pass_against_the_applied_command():
    cfg = make_config("Tracking")
    f = CommandSmoothing(ZeroPolicy(cfg), cfg, alpha=0.75)
    now = np.array([[[1.0, -5.0]] * cfg.n_agents])  # v [m/s], omega [rad/s]
    a = np.full((1, cfg.n_agents, 2), 0.5)
    out = f.filter(_obs_with_command(cfg, now), a)
    limits = np.array([cfg.v_limit, cfg.omega_limit])
    np.testing.assert_allclose(out, 0.75 * now / limits + 0.25 * a)
    # a steady command passes unchanged; alpha 0 is the action itself
    steady = f.filter(_obs_with_command(cfg, a * limits), a)
    np.testing.assert_allclose(steady, a, atol=1e-7)
    np.testing.assert_array_equal(CommandSmoothing(ZeroPolicy(cfg), cfg, alpha=0.0).filter(
        _obs_with_command(cfg, now), a), a)


def test_act_batch_smooths_the_inner_policy_and_keeps_its_rows_separate():
    cfg = make_config("ObstacleTracking")
    inner = PotentialFieldPolicy(cfg)
    smooth = CommandSmoothing(PotentialFieldPolicy(cfg), cfg, alpha=0.5)
    assert smooth.batch_rows == inner.batch_rows
    w = FormationWorld(cfg, 2, seed=1)
    w.reset()
    inner.reset(0), smooth.reset(0)
    for _ in range(3):
        obs = w.observe()
        a = smooth.act_batch(obs)
        np.testing.assert_allclose(a, smooth.filter(obs, inner.act_batch(obs)))
        w.step(a)
    assert np.abs(w.command).max() > 0


def test_holonomic_commands_are_normalised_by_the_speed_limit():
    cfg = make_config("Tracking", dynamics="holonomic")
    f = CommandSmoothing(ZeroPolicy(cfg), cfg, alpha=0.5)
    now = np.full((1, cfg.n_agents, 2), 0.5 * cfg.v_limit)
    np.testing.assert_allclose(f.filter(_obs_with_command(cfg, now), np.zeros_like(now)), 0.25)


@pytest.mark.parametrize("alpha", [1.0, -0.1, float("nan"), True, "0.5"])
def test_bad_alpha_is_refused(alpha):
    cfg = make_config("Tracking")
    with pytest.raises(ValueError, match=r"smoothing alpha must be a number in \[0, 1\)"):
        CommandSmoothing(ZeroPolicy(cfg), cfg, alpha=alpha)


def test_needs_a_policy_and_a_config():
    with pytest.raises(ValueError, match="needs the variant's config"):
        CommandSmoothing(object())
    with pytest.raises(ValueError, match="wraps a policy with act_batch"):
        CommandSmoothing(object(), make_config("Tracking"))
