"""The swarm scenes at another team size (``n_agents``): the same scene, the same observation size."""

import numpy as np
import pytest

from formation_env import make_config
from formation_env.core import ObservationLayout


def test_large_swarm_default_is_unchanged_by_the_n_agents_parameter():
    assert make_config("LargeSwarm") == make_config("LargeSwarm", n_agents=200)
    assert make_config("HugeSwarm") == make_config("HugeSwarm", n_agents=1000)
    assert make_config("LargeSwarm").n_agents == 200


def test_n_agents_rebuilds_the_scene_scaled_and_keeps_the_observation_size():
    small, large = make_config("LargeSwarm", n_agents=24), make_config("LargeSwarm")
    assert small.n_agents == 24 and small.name == "LargeSwarm" and small.neighbours == large.neighbours == 8
    # The disc, its spawn square and the arena shrink with the team; the path stays.
    assert small.spawn_half_extent < large.spawn_half_extent and small.arena_half_size < large.arena_half_size
    assert small.trajectory == large.trajectory and small.gains == large.gains
    span = np.ptp(small.formation.coords, axis=0)
    assert np.all(span < np.ptp(large.formation.coords, axis=0))
    assert 2 * small.spawn_half_extent > span.max()  # spawned scattered over about the disc's width
    size = [ObservationLayout.from_config(c).size for c in (small, large)]
    assert size[0] == size[1]  # one policy's observation at both N
    # Other overrides still apply on top.
    assert make_config("LargeSwarm", n_agents=24, substeps=5).decision_dt == pytest.approx(0.05)


@pytest.mark.parametrize("bad", [8, 0, -3, 24.0, True, "24", 5001, 10_000])
def test_bad_n_agents_is_refused_with_the_range(bad):
    with pytest.raises(ValueError, match=r"LargeSwarm n_agents must be an integer in \[9, 5000\].*1.4 GiB"):
        make_config("LargeSwarm", n_agents=bad)
