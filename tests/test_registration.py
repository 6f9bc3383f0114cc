"""The ids in every registry (Gymnasium, PettingZoo's parallel and AEC), ``make_vec``, user variants.

PettingZoo < 1.27 has no registry; there the PettingZoo envs of each id come
from ``formation_v0`` (``make test-compat`` runs this file on 1.26).
"""

import os
import subprocess
import sys
import textwrap

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test

import formation_env
from formation_env import ENV_IDS, VARIANTS, formation_v0, register_variant
from formation_env.envs import FormationGymEnv, FormationParallelEnv
from formation_env.registration import env_id, make_config, pettingzoo_has_registry
from formation_env.vector import FormationGymVectorEnv

from .conftest import every_env_id

PZ_REGISTRY = pettingzoo_has_registry()
PZ_VERSION = tuple(int(x) for x in pettingzoo.__version__.split(".")[:2])


def _pz(kind: str, eid: str, **kw):
    """``pettingzoo.make(kind, eid)`` where PettingZoo has a registry, else the module convention."""
    if PZ_REGISTRY:
        return pettingzoo.make(kind, eid, **kw)
    return (formation_v0.env if kind == "aec" else formation_v0.parallel_env)(variant=eid, **kw)


def _ours(registry) -> set[str]:
    return {k for k in registry if k.startswith("formation/")}


def test_pettingzoo_registry_is_used_exactly_where_pettingzoo_has_one():
    assert PZ_REGISTRY == (PZ_VERSION >= (1, 27))
    assert _ours(gymnasium.registry) == set(ENV_IDS)
    assert ENV_IDS == [env_id(n) for n in VARIANTS] and len(ENV_IDS) >= 13
    if PZ_REGISTRY:
        assert _ours(pettingzoo.parallel_registry) == set(ENV_IDS) == _ours(pettingzoo.aec_registry)


def test_registering_again_changes_nothing():
    before = list(ENV_IDS)
    formation_env.register_all()
    assert ENV_IDS == before and _ours(gymnasium.registry) == set(before)


@pytest.mark.parametrize("eid", every_env_id())
def test_aec_env_of_every_id_passes_api_test(eid):
    env = _pz("aec", eid, max_cycles=25)
    assert isinstance(env.unwrapped, FormationParallelEnv)
    assert env.unwrapped.config.max_cycles == 25  # PettingZoo's max_cycles reaches the config
    api_test(env, num_cycles=30)


@pytest.mark.parametrize("eid", ENV_IDS)
def test_make_vec_gives_num_envs_copies_of_make_in_every_mode(eid):
    single = gymnasium.make(eid, max_cycles=6)
    for mode in ("vector_entry_point", "sync"):
        venv = gymnasium.make_vec(eid, num_envs=2, vectorization_mode=mode, max_cycles=6)
        assert venv.num_envs == 2, mode
        assert venv.single_observation_space == single.observation_space, mode
        assert venv.single_action_space == single.action_space, mode
        if mode == "vector_entry_point":
            assert isinstance(venv, FormationGymVectorEnv) and venv.config.max_cycles == 6
            assert venv.spec.id == eid
        obs, _ = venv.reset(seed=0)
        assert venv.observation_space.contains(obs)
        trunc = np.zeros(2, bool)
        for _ in range(6):
            obs, rew, term, trunc, _ = venv.step(venv.action_space.sample())
            assert rew.shape == term.shape == trunc.shape == (2,), mode
        assert trunc.all(), mode
        venv.close()
    single.close()


def test_the_vector_entry_point_steps_the_episodes_of_make_with_the_team_reward():
    from formation_env.envs import FormationGymEnv

    venv = gymnasium.make_vec("formation/Tracking-v0", num_envs=1, max_cycles=20)
    env = FormationGymEnv(make_config("Tracking", max_cycles=20))
    ov, _ = venv.reset(seed=3)
    oe, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(20):
        np.testing.assert_array_equal(ov[0], oe)
        a = rng.uniform(-1, 1, (1, env.action_space.shape[0])).astype(np.float32)
        ov, rv, tv, cv, _ = venv.step(a)
        oe, re_, te, ce, _ = env.step(a[0])
        assert rv[0] == re_ and bool(tv[0]) == te and bool(cv[0]) == ce
    with pytest.raises(ValueError, match=r"actions must have shape \(1, 12\)"):
        venv.step(np.zeros((6, 2)))


def test_make_vec_per_robot_gives_the_training_rows(eid="formation/Tracking-v0"):
    n = make_config(eid).n_agents
    venv = gymnasium.make_vec(eid, num_envs=2, vectorization_mode="vector_entry_point",
                              per_robot=True, max_cycles=6)
    assert venv.num_envs == 2 * n and venv.single_action_space.shape == (2,)
    venv.reset(seed=0)
    _, rew, term, _, _ = venv.step(venv.action_space.sample())
    assert rew.shape == term.shape == (2 * n,)
    with pytest.raises(ValueError, match="per_robot must be True or False"):
        FormationGymVectorEnv("Tracking", 2, per_robot="yes")


def test_make_vec_matches_the_vector_env_built_directly_bit_for_bit():
    from baselines import PotentialFieldPolicy

    kw = dict(theta_ref=0.5, base_policy=PotentialFieldPolicy, autoreset_mode="SameStep")
    a = gymnasium.make_vec("formation/OrientedTracking-v0", num_envs=3, per_robot=True, **kw)
    b = FormationGymVectorEnv("OrientedTracking", n_envs=3, **kw)
    assert isinstance(a, FormationGymVectorEnv) and a.config == b.config
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(30):
        act = rng.uniform(-0.2, 0.2, (a.num_envs, 2))
        np.testing.assert_array_equal(oa, ob)
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(ra, rb)
    np.testing.assert_array_equal(oa, ob)


def test_make_vec_max_episode_steps_and_the_sync_mode():
    venv = gymnasium.make_vec("formation/Tracking-v0", num_envs=2, max_episode_steps=9)
    assert venv.config.max_cycles == 9
    sync = gymnasium.make_vec("formation/Tracking-v0", num_envs=2, vectorization_mode="sync")
    assert isinstance(sync, gymnasium.vector.SyncVectorEnv)  # of the centralised Env
    assert sync.single_observation_space == FormationGymEnv(make_config("Tracking")).observation_space
    sync.close()


# ------------------------------------------------------------- user variants
def _my_factory(**kw):
    return make_config("Tracking", max_cycles=80, theta_ref=0.25).replace(name="MyTracking", **kw)


@pytest.fixture
def my_variant():
    """``MyTracking`` registered for one test, then removed from every registry."""
    name = "MyTracking"
    yield name
    eid = env_id(name)
    VARIANTS.pop(name, None)
    if eid in ENV_IDS:
        ENV_IDS.remove(eid)
    gymnasium.registry.pop(eid, None)
    if PZ_REGISTRY:
        pettingzoo.parallel_registry.pop(eid, None)
        pettingzoo.aec_registry.pop(eid, None)


def test_register_variant_reaches_every_registry(my_variant):
    eid = register_variant(my_variant, _my_factory)
    assert eid == "formation/MyTracking-v0" and eid in ENV_IDS and VARIANTS[my_variant] is _my_factory
    genv = gymnasium.make(eid, max_cycles=30)
    assert isinstance(genv.unwrapped, FormationGymEnv) and genv.unwrapped.config.theta_ref == 0.25
    check_env(genv.unwrapped, skip_render_check=True)
    venv = gymnasium.make_vec(eid, num_envs=2)
    assert isinstance(venv, FormationGymVectorEnv) and venv.config.max_cycles == 80
    par = _pz("parallel", eid)
    assert isinstance(par, FormationParallelEnv) and par.config.name == "MyTracking"
    api_test(_pz("aec", eid, max_cycles=20), num_cycles=25)
    assert formation_v0.parallel_env(variant=my_variant).config.max_cycles == 80
    from formation_env.benchmark.api import resolve_variants

    assert resolve_variants([eid]) == [my_variant]  # the benchmark knows it by id or name


def test_register_variant_twice_and_replace(my_variant):
    eid = register_variant(my_variant, _my_factory)
    assert register_variant(my_variant, _my_factory) == eid  # the same factory: nothing happens
    other = lambda **kw: _my_factory(**{"max_cycles": 5, **kw})  # noqa: E731
    with pytest.raises(ValueError, match="already registered.*replace=True"):
        register_variant(my_variant, other)
    register_variant(my_variant, other, replace=True)
    assert gymnasium.make(eid).unwrapped.config.max_cycles == 5
    assert _pz("parallel", eid).config.max_cycles == 5
    assert ENV_IDS.count(eid) == 1


@pytest.mark.parametrize(("name", "factory", "match"), [
    ("my-variant", _my_factory, "letters, digits"),
    ("formation/X-v0", _my_factory, "letters, digits"),
    ("Good", "not callable", "must be a callable"),
    ("Good", lambda **kw: {"max_cycles": 3}, "must return a FormationConfig, got dict"),
    ("paper", _my_factory, "selects variants in the benchmark"),
    ("All", _my_factory, "selects variants in the benchmark"),
    ("Good", lambda: make_config("Tracking").replace(name="Good"), "must take \\*\\*overrides"),
    ("Good", lambda **kw: make_config("Tracking", **kw), "named 'Tracking', not 'Good'"),
    ("Good", lambda **kw: make_config("Tracking", max_cycles=3000, **kw).replace(name="Good"),
     "multiple values"),
    ("Good", lambda **kw: make_config("Tracking").replace(name="Good"), "did not apply the override"),
])
def test_register_variant_rejects_bad_input(name, factory, match):
    with pytest.raises(ValueError, match=match):
        register_variant(name, factory)
    assert "Good" not in VARIANTS and env_id("Good") not in gymnasium.registry


def test_a_users_own_package_registers_its_variant(tmp_path):
    """The README's recipe, in a fresh interpreter: importing the user's package registers it,
    also through Gymnasium's ``"module:id"`` form, which imports the package first."""
    pkg = tmp_path / "my_formations"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent("""
        import formation_env

        def wide_tracking(**kw):
            return formation_env.make_config("Tracking", **{"spawn_half_extent": 3.0, **kw}).replace(
                name="WideTracking")

        formation_env.register_variant("WideTracking", wide_tracking)
    """))
    script = textwrap.dedent("""
        import gymnasium, pettingzoo
        from formation_env import formation_v0
        from formation_env.registration import pettingzoo_has_registry
        env = gymnasium.make("my_formations:formation/WideTracking-v0")
        assert env.unwrapped.config.spawn_half_extent == 3.0
        par = formation_v0.parallel_env(variant="WideTracking")
        assert par.config.spawn_half_extent == 3.0
        if pettingzoo_has_registry():
            assert "formation/WideTracking-v0" in pettingzoo.aec_registry
            pettingzoo.make("parallel", "formation/WideTracking-v0").reset(seed=0)
        print("ok", env.unwrapped.config.name)
    """)
    out = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.getcwd()}"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok WideTracking"


def test_the_readme_variant_table_has_a_row_per_registered_variant():
    from pathlib import Path

    from formation_env.variants import VARIANTS, env_id, make_config

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    for name in VARIANTS:
        cfg = make_config(name)
        row = (f"| `{env_id(name)}` | {cfg.n_agents} | {cfg.dynamics} | {cfg.max_cycles} | ")
        assert row in readme, f"README's variant table lacks (or misstates) {row!r}"


def test_the_documented_variant_factory_takes_the_benchmarks_overrides(my_variant):
    from formation_env.benchmark import benchmark

    def factory(**kw):  # the README's pattern
        return make_config("Tracking", **{"max_cycles": 12000, **kw}).replace(name=my_variant)

    register_variant(my_variant, factory)
    res = benchmark("zero", variants=my_variant, episodes=1, horizon=5, workers=1, progress=False)
    assert res.settings["max_cycles"][my_variant] == 5
