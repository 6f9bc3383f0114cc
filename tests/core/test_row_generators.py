"""Per-row generators: row b of a world built with ``row_seeds`` is the batch-of-one world of its seed."""

import numpy as np
import pytest

from formation_env.core import FormationWorld, accel
from formation_env.variants import VARIANTS

from ..conftest import every_variant


@pytest.mark.parametrize("numba", [True, False] if accel.numba_available() else [False])
@pytest.mark.parametrize("variant", every_variant())
def test_each_row_draws_what_its_own_world_draws(variant, numba, restore_switch):
    accel.use_numba(numba)
    cfg = VARIANTS[variant]()
    seeds = [11, 5, 7]
    batch = FormationWorld(cfg, 3, row_seeds=seeds)
    batch.reset()
    alone = [FormationWorld(cfg, 1, seed=s) for s in seeds]
    for w in alone:
        w.reset()
    rng = np.random.default_rng(0)
    for _ in range(12):
        a = rng.uniform(-1, 1, (3, cfg.n_agents, 2))
        obs, res = batch.observe(), batch.step(a)
        for b, w in enumerate(alone):
            o1, r1 = w.observe(), w.step(a[b:b + 1])
            assert np.array_equal(o1[0], obs[b]) and np.array_equal(w.pose[0], batch.pose[b])
            assert np.array_equal(r1.table[:, 0], res.table[:, b])
    batch.reset(env_ids=[1])  # a partial reset draws from that row's generator
    alone[1].reset()
    assert np.array_equal(batch.pose[1], alone[1].pose[0])
    assert np.array_equal(batch.observe(env_ids=[1])[0], alone[1].observe()[0])


def test_row_seeds_are_checked():
    cfg = VARIANTS["Aggregation"]()
    with pytest.raises(ValueError, match="one seed .* per row, 2 here"):
        FormationWorld(cfg, 2, row_seeds=[1])
    with pytest.raises(ValueError, match="no seed"):
        FormationWorld(cfg, 2, seed=3, row_seeds=[1, 2])
    with pytest.raises(ValueError):
        FormationWorld(cfg, 2, row_seeds=[1, -2])
    w = FormationWorld(cfg, 2, row_seeds=[1, 2])
    with pytest.raises(ValueError, match="reset\\(seed=...\\) would replace them"):
        w.reset(seed=4)
