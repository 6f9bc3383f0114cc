"""Resume integrity: the run's recipe only, damaged checkpoints skipped, no pickle loaded, the best kept.

Also: recipe values refused before anything is written, and one-line CLI errors.
"""

import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

import training.callbacks as callbacks_mod  # noqa: E402
import training.train as train_mod  # noqa: E402
from training.cli import main as train_cli  # noqa: E402
from training.persist import read_best  # noqa: E402
from training.recipe import REPORTED, Recipe, load_recipe  # noqa: E402

from .test_train import TINY, tiny  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _killed_after_checkpoints(r: Recipe, out: Path, monkeypatch) -> None:
    """Train ``r`` into ``out`` but die before the final save (after the last checkpoint)."""
    def killed(*a, **k):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(train_mod, "save_model", killed)
        with pytest.raises(KeyboardInterrupt):
            train_mod.train(r, out, progress_bar=False)


# ------------------------------------------------------------------ recipe values
@pytest.mark.parametrize(
    "changes, match",
    [
        ({"algo_kwargs": {"n_step": 64}}, "unknown key 'n_step' for PPO. Did you mean 'n_steps'"),
        ({"algo_kwargs": {"learning_rate": 1e-3}}, "recipe key 'learning_rate'"),
        ({"algo_kwargs": {"gamma": 0.9}}, "recipe key 'gamma'"),
        ({"algo_kwargs": {"policy_kwargs": {}}}, "net_arch / log_std_init"),
        ({"algo_kwargs": {"batch_size": 0}}, "batch_size must be an integer >= 2"),
        ({"algo_kwargs": {"n_epochs": 2.5}}, "n_epochs must be an integer"),
        ({"algo_kwargs": {"ent_coef": "auto"}}, "ent_coef must be a number >= 0 for PPO"),
        ({"algo_kwargs": {"rollout_buffer_class": "x"}}, "Python object"),
        ({"gamma": "0.99"}, "gamma must be a finite number in \\(0, 1\\], got '0.99' \\(a quoted string"),
        ({"net_arch": 64}, "net_arch must be a list"),
        ({"net_arch": [64, 0]}, "net_arch must be a list of layer sizes"),
        ({"seed": 2**70}, "seed must be an integer in \\[0, 4294967295\\]"),
        ({"seed": -1}, "seed must be an integer"),
        ({"learning_rate": math.inf}, "learning_rate must be a finite number > 0"),
        ({"learning_rate": math.nan}, "learning_rate must be a finite number > 0"),
        ({"log_std_init": math.nan}, "log_std_init must be a finite number"),
        ({"residual": "false"}, "residual must be true or false"),
        ({"normalize_reward": "no"}, "normalize_reward must be true or false"),
        ({"variant": 5}, "variant must be a variant name"),
        ({"best_constraints": {"success": math.inf}}, "ratio > 0"),
        ({"best_tiebreak": "speed"}, "best_tiebreak must be null or one of"),
        ({"best_tiebreak": "final_distance_error"}, "other than best_metric"),
    ],
)
def test_recipe_values_are_refused_up_front(tmp_path, capsys, changes, match):
    with pytest.raises(ValueError, match=match):
        Recipe(**{"variant": "OrientedAggregation", **TINY, **changes})
    # From a YAML file through the CLI: one line, exit 2, nothing written.
    import yaml

    data = {**tiny().to_dict(), **changes}
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(data) if not isinstance(changes.get("seed"), int)
                                     else yaml.safe_dump(data).replace(str(data["seed"]) + ".0", str(data["seed"])))
    out = tmp_path / "run"
    assert train_cli([str(tmp_path / "r.yaml"), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("formation-train: error: recipe"), err
    assert not out.exists()


def test_sac_kwargs_are_checked_against_sac():
    with pytest.raises(ValueError, match="unknown key 'n_epochs' for SAC"):
        Recipe(variant="Tracking", algo="sac", algo_kwargs={"n_epochs": 8})
    with pytest.raises(ValueError, match="tau must be a number in \\(0, 1\\]"):
        Recipe(variant="Tracking", algo="sac", algo_kwargs={"tau": 2})
    assert Recipe(variant="Tracking", algo="sac", algo_kwargs={"ent_coef": "auto_0.1", "tau": 0.01})


def test_malformed_yaml_and_bad_overrides_are_one_line_errors(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("variant: OrientedAggregation\nnet_arch: [64, 64\nseed: 1\n")
    assert train_cli([str(bad), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "is not valid YAML at line" in err
    good = tmp_path / "good.yaml"
    good.write_text("variant: OrientedAggregation\n")
    assert train_cli([str(good), "--out", str(tmp_path / "run"), "--set", "seed"]) == 2
    assert "--set expects key=value" in capsys.readouterr().err
    assert train_cli([str(good), "--out", str(tmp_path / "run"), "--set", "n_envs=[1"]) == 2
    assert "is not a YAML value" in capsys.readouterr().err
    with pytest.raises(ValueError, match="not valid YAML"):
        train_cli([str(bad), "--out", str(tmp_path / "run"), "--debug"])
    assert not (tmp_path / "run").exists()


# ------------------------------------------------------------------ resume integrity
def test_resume_with_another_recipe_is_refused_and_config_yaml_kept(tmp_path, monkeypatch, capsys):
    r = tiny(eval_freq=0)
    _killed_after_checkpoints(r, tmp_path, monkeypatch)
    before = (tmp_path / "config.yaml").read_bytes()
    with pytest.raises(ValueError, match="different recipe.*variant: 'OrientedAggregation' in the run, 'Tracking' now"):
        train_mod.train(tiny("Tracking", eval_freq=0), tmp_path, resume="last", progress_bar=False)
    with pytest.raises(ValueError, match="learning_rate"):
        train_mod.train(r.replace(learning_rate=1e-3), tmp_path, resume="last", progress_bar=False)
    import yaml

    (tmp_path / "other.yaml").write_text(yaml.safe_dump(tiny("Tracking", eval_freq=0).to_dict()))
    assert train_cli([str(tmp_path / "other.yaml"), "--out", str(tmp_path), "--resume", "last"]) == 2
    assert "different recipe" in capsys.readouterr().err
    assert (tmp_path / "config.yaml").read_bytes() == before
    # What may change: the length of the run.
    final = train_mod.train(r.replace(total_timesteps=3072), tmp_path, resume="last", progress_bar=False)
    assert final.is_file() and load_recipe(tmp_path / "config.yaml").total_timesteps == 3072


@pytest.mark.parametrize("damage", ["zip-truncated", "zip-empty", "stats-empty", "stats-truncated"])
def test_resume_last_skips_a_damaged_latest_checkpoint(tmp_path, monkeypatch, capsys, damage):
    from stable_baselines3 import PPO

    r = tiny(eval_freq=0)
    _killed_after_checkpoints(r, tmp_path, monkeypatch)
    ck = tmp_path / "checkpoints"
    target = ck / ("model_2304_steps.zip" if damage.startswith("zip") else "model_vecnormalize_2304_steps.json")
    raw = target.read_bytes()
    target.write_bytes(b"" if damage.endswith("empty") else raw[: len(raw) // 2])
    # An explicit resume from the damaged one is refused, naming the problem.
    with pytest.raises(ValueError, match="cannot be resumed from"):
        train_mod.train(r.replace(total_timesteps=3072), tmp_path, resume=ck / "model_2304_steps.zip",
                        progress_bar=False)
    capsys.readouterr()
    final = train_mod.train(r.replace(total_timesteps=3072), tmp_path, resume="last", progress_bar=False)
    err = capsys.readouterr().err
    assert "skipping damaged checkpoint model_2304_steps.zip" in err
    assert "resuming from model_1152_steps.zip, the newest intact checkpoint" in err
    assert PPO.load(str(final)).num_timesteps >= 3072


def test_resume_last_with_every_checkpoint_damaged_says_so(tmp_path, monkeypatch):
    r = tiny(eval_freq=0)
    _killed_after_checkpoints(r, tmp_path, monkeypatch)
    for p in (tmp_path / "checkpoints").glob("model_*_steps.zip"):
        p.write_bytes(b"")
    with pytest.raises(ValueError, match="no intact checkpoint"):
        train_mod.train(r, tmp_path, resume="last", progress_bar=False)


def test_pickled_statistics_of_older_runs_need_trust_pickle(tmp_path, monkeypatch, capsys):
    from stable_baselines3.common.vec_env import VecNormalize

    r = tiny(eval_freq=0)
    _killed_after_checkpoints(r, tmp_path, monkeypatch)
    env = train_mod.make_env(r)
    assert isinstance(env, VecNormalize)
    for js in (tmp_path / "checkpoints").glob("model_vecnormalize_*_steps.json"):  # as an older run saved them
        env.save(str(js.with_suffix(".pkl")))
        js.unlink()
    with pytest.raises(ValueError, match="no intact checkpoint"):
        train_mod.train(r.replace(total_timesteps=3072), tmp_path, resume="last", progress_bar=False)
    assert "loading it needs --trust-pickle" in capsys.readouterr().err
    final = train_mod.train(r.replace(total_timesteps=3072), tmp_path, resume="last", progress_bar=False,
                            trust_pickle=True)
    assert final.is_file()


def test_resume_runs_no_code_from_the_checkpoint(tmp_path, monkeypatch):
    from tests.benchmark.test_policies import _craft

    r = tiny(eval_freq=0)
    _killed_after_checkpoints(r, tmp_path, monkeypatch)
    marker = tmp_path / "pwned.txt"
    _craft(tmp_path / "checkpoints" / "model_2304_steps.zip", marker)
    final = train_mod.train(r.replace(total_timesteps=3072), tmp_path, resume="last", progress_bar=False)
    assert final.is_file() and not marker.exists()
    # Resumed from the checkpoint's weights and step count.
    from stable_baselines3 import PPO

    assert PPO.load(str(final)).num_timesteps == 3072
    train_mod.train(r.replace(total_timesteps=3840), tmp_path, resume=tmp_path / "checkpoints" / "model_2304_steps.zip",
                    progress_bar=False, trust_pickle=True)
    assert marker.read_text() == "code ran"  # the payload was live: only --trust-pickle runs it


def test_safe_resume_restores_the_weights_and_the_step_count(tmp_path, monkeypatch):
    import numpy as np
    from stable_baselines3 import PPO

    r = tiny(eval_freq=0)
    _killed_after_checkpoints(r, tmp_path, monkeypatch)
    ckpt = tmp_path / "checkpoints" / "model_2304_steps.zip"
    env = train_mod.make_env(r)
    model = train_mod.load_for_resume(r, ckpt, env, str(tmp_path / "tb"))
    ref = PPO.load(str(ckpt), device="cpu")
    assert model.num_timesteps == ref.num_timesteps == 2304
    for a, b in zip(model.policy.state_dict().values(), ref.policy.state_dict().values()):
        np.testing.assert_array_equal(a.numpy(), b.numpy())
    saved = json.loads((tmp_path / "checkpoints" / "model_vecnormalize_2304_steps.json").read_text())
    assert float(env.ret_rms.var) == saved["ret_rms"]["var"] and env.ret_rms.count == saved["ret_rms"]["count"]


# ------------------------------------------------------------------ the best model across a resume
def _scripted(values):
    """A stand-in for the learned policy's scores: the next value of ``values`` for every metric."""
    it = iter(values)

    def evaluate(policy, config, n_episodes, start=0):
        v = next(it)
        return {m: v for m in REPORTED}

    return evaluate


def test_a_resume_never_replaces_the_best_model_by_a_worse_one(tmp_path, monkeypatch):
    r = tiny(eval_freq=1152)
    with monkeypatch.context() as m:
        m.setattr(callbacks_mod, "evaluate", _scripted([0.3, 0.2]))
        _killed_after_checkpoints(r, tmp_path, monkeypatch)
    best = tmp_path / "best_model.zip"
    sha = _sha(best)
    assert read_best(tmp_path, "final_distance_error") == 0.2
    # Resumed: the next evaluation (0.5) is worse than the persisted best, so best_model.zip stays.
    with monkeypatch.context() as m:
        m.setattr(callbacks_mod, "evaluate", _scripted([0.5]))
        train_mod.train(r.replace(total_timesteps=3072), tmp_path, resume="last", progress_bar=False)
    assert _sha(best) == sha and read_best(tmp_path, "final_distance_error") == 0.2
    # A better one (0.1) does replace it, and its metric is persisted with it (0.15 then does not).
    with monkeypatch.context() as m:
        m.setattr(callbacks_mod, "evaluate", _scripted([0.1, 0.15]))
        train_mod.train(r.replace(total_timesteps=3840), tmp_path, resume="last", progress_bar=False)
    assert _sha(best) != sha and read_best(tmp_path, "final_distance_error") == 0.1


@pytest.mark.parametrize("tiebreak, best", [(None, 0.3), ("final_distance_error", 0.1)])
def test_a_tie_on_best_metric_is_broken_by_best_tiebreak_and_survives_a_resume(tmp_path, monkeypatch,
                                                                              tiebreak, best):
    # Every evaluation has 0 contacts; without a tie-break the first stays best, with one the
    # lowest final distance error among them wins (and a resume keeps that record).
    r = tiny(eval_freq=1152, best_metric="obstacle_collisions", best_tiebreak=tiebreak)
    seq = [{**{m: 0.0 for m in REPORTED}, "final_distance_error": v} for v in (0.3, 0.1, 0.2, 0.25)]
    it = iter(seq)
    with monkeypatch.context() as m:
        m.setattr(callbacks_mod, "evaluate", lambda *a, **k: next(it))
        train_mod.train(r.replace(total_timesteps=3456), tmp_path, progress_bar=False)
    rows = [json.loads(x) for x in (tmp_path / "evaluations.jsonl").read_text().splitlines()]
    assert [x["eval"]["final_distance_error"] for x in rows] == [0.3, 0.1, 0.2, 0.25][:len(rows)]
    assert len(rows) >= 3  # (a 4th at the end when PPO's last rollout went past an evaluation)
    assert json.loads((tmp_path / "best.json").read_text()).get("tiebreak_value", 0.3) == best
    if tiebreak:
        assert read_best(tmp_path, "obstacle_collisions", tiebreak) == (0.0, 0.1)
        assert read_best(tmp_path, "obstacle_collisions", "control_effort") is None  # another tie-break
        cb = callbacks_mod.FormationEvalCallback(r, tmp_path, 1152, resume=True)
        assert cb.restore_best() == (0.0, 0.1)
    else:
        assert "tiebreak" not in json.loads((tmp_path / "best.json").read_text())
        assert read_best(tmp_path, "obstacle_collisions") == 0.0


def test_a_stale_best_record_is_rebuilt_by_scoring_best_model_again(tmp_path, monkeypatch, capsys):
    r = tiny(eval_freq=1152)
    _killed_after_checkpoints(r, tmp_path, monkeypatch)
    rows = [json.loads(x) for x in (tmp_path / "evaluations.jsonl").read_text().splitlines()]
    best_value = min(x["eval"]["final_distance_error"] for x in rows)
    assert read_best(tmp_path, "final_distance_error") == best_value
    (tmp_path / "best.json").unlink()  # e.g. killed between writing best_model.zip and best.json
    cb = callbacks_mod.FormationEvalCallback(r, tmp_path, 1152, resume=True)
    cb.baseline = {}
    assert cb.restore_best() == (best_value, 0.0)  # the same deterministic episodes give the same number
    assert "scored again" in capsys.readouterr().err
    assert read_best(tmp_path, "final_distance_error") == best_value


def test_a_training_killed_and_resumed_keeps_the_best_model_and_its_metric(tmp_path):
    """A real SIGKILL of ``formation-train`` mid-run, then ``--resume last``."""
    import yaml

    r = tiny(total_timesteps=6912, eval_freq=1152, checkpoint_freq=1152)
    (tmp_path / "r.yaml").write_text(yaml.safe_dump(r.to_dict()))
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "training.cli", str(tmp_path / "r.yaml"), "--out", str(out), "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.time() + 300
        while not ((out / "best.json").is_file() and (out / "checkpoints" / "model_2304_steps.zip").is_file()):
            assert proc.poll() is None, proc.communicate()
            assert time.time() < deadline
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)  # the group this test started
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert not (out / "final_model.zip").exists(), "killed before the end"
    # None when the kill fell between writing best_model.zip and best.json (a busy host): the
    # resume then scores best_model.zip again (test_a_stale_best_record_is_rebuilt_...).
    before = read_best(out, r.best_metric)
    assert train_cli([str(tmp_path / "r.yaml"), "--out", str(out), "--no-progress", "--resume", "last"]) == 0
    rows = [json.loads(x) for x in (out / "evaluations.jsonl").read_text().splitlines()]
    after = read_best(out, r.best_metric)  # also checks that best.json belongs to this best_model.zip
    best_row = min(x["eval"][r.best_metric] for x in rows)
    if before is None:  # the re-scored best_model.zip (its row may not have been written) or a better row
        assert after is not None and after <= best_row
    else:
        assert after == best_row <= before
    assert rows[-1]["timesteps"] >= 6912  # PPO stops at the first whole rollout past total_timesteps


def test_evaluate_cli_errors_are_one_line(tmp_path, capsys):
    from training.evaluate import main as evaluate_main

    assert evaluate_main([str(tmp_path / "nope.zip")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "No config.yaml next to" in err


def test_a_resumed_runs_wall_time_goes_on_from_its_checkpoints(tmp_path, monkeypatch):
    """The evaluations and the final model of a resumed run count the wall time trained before the
    checkpoint (``latest.json`` records it; without it, the last evaluation at or before the
    checkpoint's env-steps), so curves against wall time do not restart at a resume."""
    r = tiny(eval_freq=1152)
    with monkeypatch.context() as m:
        m.setattr(callbacks_mod, "evaluate", _scripted([0.3, 0.2]))
        _killed_after_checkpoints(r, tmp_path, monkeypatch)
    rows = [json.loads(x) for x in (tmp_path / "evaluations.jsonl").read_text().splitlines()]
    latest_path = tmp_path / "checkpoints" / "latest.json"
    latest = json.loads(latest_path.read_text())
    ckpt, name = latest["num_timesteps"], tmp_path / "checkpoints" / latest["model"]
    assert 0.0 < latest["wall_time_s"] <= rows[-1]["wall_time_s"]
    assert train_mod.wall_time_before(tmp_path, ckpt, name) == latest["wall_time_s"]
    # Without the record: the last evaluation at or before the checkpoint (a line cut short skipped).
    (tmp_path / "evaluations.jsonl").write_text("".join(
        json.dumps({**x, "wall_time_s": x["wall_time_s"] + 7200.0}) + "\n" for x in rows) + '{"timesteps": 1, "wall\n')
    before = max(x["wall_time_s"] for x in rows if x["timesteps"] <= ckpt) + 7200.0
    assert train_mod.wall_time_before(tmp_path, ckpt, tmp_path / "checkpoints" / "other.zip") == before
    assert train_mod.wall_time_before(tmp_path, 0) == 0.0
    # Pretend the run had trained an hour before its checkpoint.
    latest_path.write_text(json.dumps({**latest, "wall_time_s": 3600.0}))
    with monkeypatch.context() as m:
        m.setattr(callbacks_mod, "evaluate", _scripted([0.5]))
        train_mod.train(r.replace(total_timesteps=3072), tmp_path, resume="last", progress_bar=False)
    new = [json.loads(x) for x in (tmp_path / "evaluations.jsonl").read_text().splitlines()[len(rows) + 1:]]
    assert new and all(3600.0 <= x["wall_time_s"] < 7200.0 for x in new)
    final = json.loads((tmp_path / "final_model.json").read_text())["training"]["wall_time_s"]
    assert 3600.0 <= final < 7200.0
    assert json.loads(latest_path.read_text())["wall_time_s"] >= 3600.0  # its checkpoints too
