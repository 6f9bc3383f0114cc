"""benchmarks/transfer.py: a run scored at its training N and at another N with the benchmark."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from training.recipe import Recipe  # noqa: E402
from training.train import make_env, make_model, save_model  # noqa: E402

SCRIPT = Path(__file__).parents[2] / "benchmarks" / "transfer.py"


def _script():
    spec = importlib.util.spec_from_file_location("transfer_script", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(tmp_path, name="run") -> Path:
    """A run directory whose best_model is a zero residual over swarm_policy, trained at N = 12."""
    small = {"n_agents": 12, "substeps": 5, "max_cycles": 15}
    r = Recipe(variant="LargeSwarm", residual=True, residual_scale=0.5, extractor="formation",
               extractor_hidden=8, baseline={"shape_term": "displacement", "speed_mode": "local"},
               env_overrides=small, eval_overrides=small, n_envs=2, eval_episodes=1, net_arch=(8,),
               algo_kwargs={"n_steps": 8, "batch_size": 192})
    run = tmp_path / name
    save_model(make_model(r, make_env(r)), run / "best_model.zip", r)
    return run


def test_transfer_scores_the_run_at_both_n_beside_its_base(tmp_path):
    mod = _script()
    out = mod.transfer([_run(tmp_path)], n=20, episodes=1)
    assert (out["n_train"], out["n_eval"], out["episodes"]) == (12, 20, [1, 1])  # held out: selected on 0
    assert out["decision_dt"] == pytest.approx(0.05) and out["max_cycles"] == 15
    (name, learned), (base_name, base) = out["rows"].items()
    assert name.endswith("best_model.zip") and base_name == "swarm_policy"
    # A zero residual is its base: the benchmark rebuilt swarm_policy from the sidecar's baseline.
    for key in ("train", "eval"):
        assert learned[key] == base[key]
    assert learned["eval"]["n_agents"] == 20
    r = learned["ratio"]["final_distance_error"]
    assert r == pytest.approx(learned["eval"]["final_distance_error"] / learned["train"]["final_distance_error"])
    assert learned["eval"]["collisions_per_robot"] == learned["eval"]["agent_collisions"] / 20
    table = mod.markdown(out)
    assert "| swarm_policy |" in table and "N = 12 (training) and N = 20" in table
    assert np.isfinite(r)


def test_transfer_cli_errors_are_one_line(tmp_path, capsys):
    mod = _script()
    assert mod.main([str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err.strip()
    assert "No model" in err and "\n" not in err
    run = _run(tmp_path)
    assert mod.main([str(run), "--n", "3"]) == 2
    assert "--n must be an integer >= 4" in capsys.readouterr().err


def test_transfer_cli_writes_the_json(tmp_path, capsys):
    mod = _script()
    dest = tmp_path / "out" / "t.json"
    assert mod.main([str(_run(tmp_path)), "--n", "12", "--episodes", "1", "--json", str(dest)]) == 0
    out = json.loads(dest.read_text())
    assert out["n_eval"] == 12 and "| policy |" in capsys.readouterr().out
    row = out["rows"]["swarm_policy"]
    assert row["train"] == row["eval"]  # the same N twice: the same episodes, the same numbers
