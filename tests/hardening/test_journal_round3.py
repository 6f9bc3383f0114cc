"""The benchmark journal and --out: resumes only what the same run would compute, one run per
folder, and a fresh run removes only the files a benchmark writes."""

import json
import os

import pytest

from formation_env.benchmark import benchmark
from formation_env.benchmark.api import _spec_identity
from formation_env.benchmark.journal import LOCK, config_digest
from formation_env.registration import make_config, register_variant
from formation_env.variants import VARIANTS

FAST = dict(variants="Aggregation", episodes=2, horizon=20, workers=1, progress=False)


def test_an_older_entry_without_a_metric_of_today_runs_again(tmp_path):
    first = benchmark("baseline", out=tmp_path, **FAST)
    entry = next((tmp_path / "journal").rglob("episode_0000.json"))
    d = json.loads(entry.read_text())
    del d["metrics"]["invalid_actions"]
    entry.write_text(json.dumps(d))
    again = benchmark("baseline", out=tmp_path, resume=True, **FAST)
    assert json.dumps([e.metrics for e in again.episodes]) == json.dumps([e.metrics for e in first.episodes])
    assert "invalid_actions" in json.loads(entry.read_text())["metrics"]


@pytest.fixture
def mine():
    name = "MyAggregation"
    register_variant(name, lambda **kw: make_config("Aggregation", **kw).replace(name=name))
    yield name
    import gymnasium

    from formation_env.registration import ENV_IDS, pettingzoo_has_registry
    from formation_env.variants import env_id

    VARIANTS.pop(name, None)
    if env_id(name) in ENV_IDS:
        ENV_IDS.remove(env_id(name))
    gymnasium.registry.pop(env_id(name), None)
    if pettingzoo_has_registry():
        import pettingzoo

        pettingzoo.parallel_registry.pop(env_id(name), None)
        pettingzoo.aec_registry.pop(env_id(name), None)


def test_a_variant_redefined_under_its_name_does_not_resume(tmp_path, mine):
    kw = {**FAST, "variants": mine}
    benchmark("baseline", out=tmp_path, **kw)
    register_variant(mine, lambda **k: make_config("Aggregation", **k).replace(name=mine, dt=0.02),
                     replace=True)
    with pytest.raises(ValueError, match="different benchmark run.*configs"):
        benchmark("baseline", out=tmp_path, resume=True, **kw)


def test_the_config_digest_sees_every_field():
    a = make_config("Tracking")
    assert config_digest(a) == config_digest(make_config("Tracking"))
    assert config_digest(a) != config_digest(a.replace(dt=0.02))
    assert config_digest(a) != config_digest(a.replace(rewards=a.rewards.replace(collision=11.0)))


def test_a_plugin_sidecar_is_part_of_the_policy_identity(tmp_path):
    folder = tmp_path / "export"
    folder.mkdir()
    (folder / "actor.pt").write_bytes(b"weights")
    (folder / "actor.json").write_text('{"a": 1}')
    before = _spec_identity(f"benchmarl:{folder}", "x")
    (folder / "actor.json").write_text('{"a": 2}')
    assert _spec_identity(f"benchmarl:{folder}", "x") != before


def test_a_folder_another_live_run_writes_into_is_refused(tmp_path):
    (tmp_path / LOCK).write_text(str(os.getppid()))  # a live process that is not us
    with pytest.raises(ValueError, match="Another benchmark .process"):
        benchmark("baseline", out=tmp_path, **FAST)
    assert not (tmp_path / "journal").exists()


def test_a_stale_lock_is_taken_over_and_released(tmp_path):
    (tmp_path / LOCK).write_text("999999999")  # no such process
    benchmark("baseline", out=tmp_path, **FAST)
    assert not (tmp_path / LOCK).exists()


def test_a_fresh_run_keeps_the_users_own_files(tmp_path):
    benchmark("baseline", out=tmp_path, render=1, **FAST)
    (tmp_path / "plots" / "my_figure.png").write_bytes(b"mine")
    (tmp_path / "gifs" / "holiday.gif").write_bytes(b"mine")
    ours = sorted(p.name for p in (tmp_path / "plots").iterdir())
    benchmark("baseline", out=tmp_path, **FAST)
    assert (tmp_path / "plots" / "my_figure.png").read_bytes() == b"mine"
    assert (tmp_path / "gifs" / "holiday.gif").read_bytes() == b"mine"
    assert [p.name for p in (tmp_path / "gifs").iterdir()] == ["holiday.gif"]  # the old replay went
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ours
