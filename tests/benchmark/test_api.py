"""The Python API and the CLI on tiny settings; parallel == serial."""

import json
import re

import numpy as np
import pytest

from baselines import ZeroPolicy
from formation_env import make_config
from formation_env.benchmark import benchmark, load_trajectory, register_policy, resolve_variants
from formation_env.benchmark.api import horizon_overrides
from formation_env.cli import main
from formation_env.variants import PAPER_VARIANTS, VARIANTS

TINY = dict(variants=["Aggregation", "RandomObstacles"], episodes=2, horizon=0.02, progress=False)


def _numbers(result):
    return json.dumps([(e.policy, e.variant, e.index, e.metrics) for e in result.episodes])


def test_parallel_gives_the_serial_numbers():
    pols = ["baseline", "random"]
    serial = benchmark(pols, workers=1, **TINY)
    forked = benchmark(pols, workers=2, **TINY)
    assert _numbers(serial) == _numbers(forked)
    assert serial.markdown() == forked.markdown()
    for a, b in zip(serial.episodes, forked.episodes):
        for k in a.curves:
            np.testing.assert_array_equal(a.curves[k], b.curves[k])


def test_spawned_workers_give_the_serial_numbers():
    serial = benchmark("random", workers=1, **{**TINY, "variants": ["Aggregation"]})
    spawned = benchmark("random", workers=2, mp_context="spawn", **{**TINY, "variants": ["Aggregation"]})
    assert _numbers(serial) == _numbers(spawned)


def test_same_call_same_numbers_and_policies_differ():
    a = benchmark(["baseline", "zero"], workers=1, **TINY)
    b = benchmark(["baseline", "zero"], workers=1, **TINY)
    assert _numbers(a) == _numbers(b)
    assert a.value("zero", "Aggregation", "path_length") == 0.0
    assert a.value("baseline", "Aggregation", "path_length") > 0.0
    assert a.reference == "baseline"
    assert a.ratio_to_reference("zero", "RandomObstacles", "mean_tracking_error") > 1.0


def test_outputs_are_written_and_replayable(tmp_path):
    res = benchmark(["baseline", "zero"], workers=1, out=tmp_path, render=1,
                    **{**TINY, "variants": ["ObstacleTracking"]})
    for name in ("summary.md", "summary.csv", "episodes.json", "plots/final_shape_error.png",
                 "plots/curves_ObstacleTracking.png", "gifs/baseline_ObstacleTracking_0.gif"):
        assert (tmp_path / name).is_file(), name
    data = json.loads((tmp_path / "episodes.json").read_text())
    assert len(data["episodes"]) == 4
    assert data["episodes"][0]["metrics"]["final_orientation_error"] is None  # NaN → null
    md = (tmp_path / "summary.md").read_text()
    assert "zero / baseline" in md
    csv_lines = (tmp_path / "summary.csv").read_text().splitlines()
    assert len(csv_lines) == 1 + 2 * len(res.summary[("zero", "ObstacleTracking")])
    meta, arr = load_trajectory(tmp_path / data["episodes"][1]["trajectory"])
    assert meta["variant"] == "ObstacleTracking" and meta["index"] == 1
    T = res.settings["max_cycles"]["ObstacleTracking"]
    assert arr["pose"].shape == (T + 1, 6, 3)
    ep = res.episodes[1]
    assert float(np.abs(arr["pose"][-1, :, :2] - arr["pose"][0, :, :2]).max()) > 0
    assert meta["seed"] == str(ep.seed)


def test_resolve_variants():
    assert resolve_variants("all") == list(VARIANTS)
    assert resolve_variants("paper") == PAPER_VARIANTS
    assert resolve_variants("Tracking,formation/Swarm-v0") == ["Tracking", "Swarm"]
    assert resolve_variants(["paper", "Tracking"]) == PAPER_VARIANTS
    assert resolve_variants(["Tracking,Swarm", "Aggregation"]) == ["Tracking", "Swarm", "Aggregation"]


def test_horizon_forms():
    assert horizon_overrides("Tracking", None) == {}
    assert horizon_overrides("Tracking", 100) == {"max_cycles": 100}
    assert horizon_overrides("Tracking", 0.1) == {"max_cycles": 600}
    assert horizon_overrides("Tracking", 1.0) == {"max_cycles": 6000}
    with pytest.raises(ValueError, match="fraction"):
        horizon_overrides("Tracking", 1.5)
    with pytest.raises(ValueError, match=">= 1"):
        horizon_overrides("Tracking", 0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(policies="nope"), "Unknown policy 'nope'"),
        (dict(policies="baseline", variants="Trackin"), "Unknown variant 'Trackin'"),
        (dict(policies="baseline", episodes=0), "episodes must be"),
        (dict(policies="baseline", workers=0), "workers must be"),
        (dict(policies="baseline", render=1), "render needs an output directory"),
        (dict(policies=[]), "at least one policy"),
    ],
)
def test_bad_input_is_a_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        benchmark(**{"variants": "Aggregation", "episodes": 1, "horizon": 2, "progress": False, **kwargs})


def test_cli_end_to_end(tmp_path, capsys):
    rc = main(["benchmark", "--policy", "baseline", "--policy", "zero", "--variants", "Aggregation",
               "Tracking", "--episodes", "2", "--horizon", "10", "--workers", "1", "--out",
               str(tmp_path), "--no-progress"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "| Aggregation | baseline |" in out and "zero / baseline" in out
    data = json.loads((tmp_path / "episodes.json").read_text())
    assert {(e["policy"], e["variant"]) for e in data["episodes"]} == {
        (p, v) for p in ("baseline", "zero") for v in ("Aggregation", "Tracking")
    }
    assert data["settings"]["max_cycles"] == {"Aggregation": 10, "Tracking": 10}


FAST = ["--episodes", "1", "--horizon", "3", "--workers", "1", "--no-progress", "--variants", "Aggregation"]


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--policy", "bogus", "--variants", "Aggregation"], "Unknown policy 'bogus'"),
        (["--variants", "Trackin"], "Unknown variant 'Trackin'"),
        (["--horizon", "abc"], "--horizon must be"),
        (["--horizon", "1.5"], "fraction"),
        (["--out", ""], "empty string"),
        (["--policy", "/no/such/model.zip"], "does not exist"),
        (["--resume"], "Nothing to resume"),
    ],
)
def test_cli_errors_are_one_line_with_exit_status_2(tmp_path, capsys, argv, match):
    if "--out" not in argv:
        argv = argv + ["--out", str(tmp_path / "o")]
    assert main(["benchmark", *FAST, *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("formation-env: error: ")
    assert re.search(match, err), err
    with pytest.raises(ValueError, match=match):  # --debug: the exception itself, with its traceback
        main(["benchmark", *FAST, *argv, "--debug"])


@pytest.mark.parametrize("argv", [["--render", "-1"], ["--episodes", "0"], ["--workers", "x"]])
def test_cli_refuses_bad_counts_as_argparse_errors(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["benchmark", *argv])
    assert exc.value.code == 2 and "expected an integer" in capsys.readouterr().err


def test_out_that_is_a_file_fails_before_running_anything(tmp_path, capsys):
    target = tmp_path / "results.txt"
    target.write_text("mine")
    calls = []
    register_policy("counting_zero", lambda cfg: calls.append(1) or ZeroPolicy(cfg))
    assert main(["benchmark", "--policy", "counting_zero", "--out", str(target), *FAST]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err
    assert calls == [] and target.read_text() == "mine"
    with pytest.raises(ValueError, match="render"):
        benchmark("zero", variants="Aggregation", episodes=1, horizon=2, out=tmp_path / "o", render=-1)


def test_comma_lists_of_variants_in_the_cli(tmp_path):
    assert main(["benchmark", "--policy", "zero", *FAST, "--variants", "Aggregation,Tracking", "Swarm",
                 "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "episodes.json").read_text())
    assert data["variants"] == ["Aggregation", "Tracking", "Swarm"]


def test_a_fresh_run_leaves_no_stale_episode_files(tmp_path):
    benchmark(["zero", "random"], variants="Aggregation", episodes=3, horizon=3, workers=1, out=tmp_path,
              progress=False)
    (tmp_path / "notes.txt").write_text("keep me")
    benchmark("zero", variants="Aggregation", episodes=1, horizon=3, workers=1, out=tmp_path, progress=False)
    npz = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*.npz"))
    assert npz == ["trajectories/zero/Aggregation/episode_0000.npz"]
    entries = sorted(str(p.relative_to(tmp_path)) for p in (tmp_path / "journal").rglob("episode_*.json"))
    assert entries == ["journal/zero/Aggregation/episode_0000.json"]
    assert (tmp_path / "notes.txt").read_text() == "keep me"


class _Named(ZeroPolicy):
    name = "../../escaped"


def test_policy_names_cannot_escape_out(tmp_path):
    out = tmp_path / "a" / "b"
    res = benchmark(_Named(make_config("Aggregation")), variants="Aggregation", episodes=1, horizon=2, workers=1, out=out,
                    progress=False)
    label = res.policies[0]
    assert "/" not in label and not label.startswith(".")
    written = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert written and all(out in p.parents for p in written)


class _NaNAfter:
    """Finite actions for 3 decisions, then NaN for robot 1 (a policy that diverges)."""

    name = "nan_policy"

    def reset(self, seed=None):
        self.t = 0

    def act_batch(self, obs):
        self.t += 1
        a = np.zeros(obs.shape[:2] + (2,))
        if self.t > 3:
            a[0, 1] = np.nan
        return a


def test_nan_actions_are_reported_per_episode_and_in_the_summary(tmp_path, capsys):
    res = benchmark([_NaNAfter(), "zero"], variants="Aggregation", episodes=2, horizon=10, workers=1,
                    progress=False, out=tmp_path)
    assert res.invalid == [("nan_policy", "Aggregation", 0, 1), ("nan_policy", "Aggregation", 1, 1)]
    assert res.value("nan_policy", "Aggregation", "invalid_actions") == 1.0
    assert res.value("nan_policy", "Aggregation", "success") == 0.0
    assert res.value("nan_policy", "Aggregation", "duration") == pytest.approx(3 * 0.01)  # stopped before step 4
    assert res.value("zero", "Aggregation", "invalid_actions") == 0.0
    md = (tmp_path / "summary.md").read_text()
    assert "## Invalid actions" in md and "| nan_policy | Aggregation | 2 | 2 | 0, 1 |" in md
    assert all(np.isfinite(e.metrics["final_distance_error"]) for e in res.episodes)
    register_policy("nan_after", lambda cfg: _NaNAfter())
    assert main(["benchmark", "--policy", "nan_after", *FAST, "--horizon", "10", "--out",
                 str(tmp_path / "cli")]) == 0
    assert "non-finite action on Aggregation episode 0" in capsys.readouterr().err


def test_resume_refuses_another_run_and_reuses_finished_episodes(tmp_path):
    kw = dict(variants="Aggregation", horizon=4, workers=1, out=tmp_path, progress=False)
    full = benchmark("random", episodes=3, **kw)
    # Lose episode 1 (as if the run had been killed before it finished), then resume.
    (tmp_path / "journal" / "random" / "Aggregation" / "episode_0001.json").unlink()
    kept = (tmp_path / "journal" / "random" / "Aggregation" / "episode_0000.json").stat().st_mtime_ns
    resumed = benchmark("random", episodes=3, resume=True, **kw)
    assert _numbers(resumed) == _numbers(full)
    assert (tmp_path / "journal" / "random" / "Aggregation" / "episode_0000.json").stat().st_mtime_ns == kept
    with pytest.raises(ValueError, match="different benchmark run.*max_cycles"):
        benchmark("random", episodes=3, resume=True, **{**kw, "horizon": 5})
    with pytest.raises(ValueError, match="different benchmark run.*policies"):
        benchmark("zero", episodes=3, resume=True, **kw)


@pytest.mark.parametrize("spec, variant", [("nope", "Aggregation"), ("zoo:Tracking/no_such_entry", "Tracking"),
                                           ("damaged.zip", "Tracking")])
def test_a_bad_policy_is_refused_alike_with_a_pool_and_without(spec, variant, tmp_path):
    """With workers the policy files are checked by the pool's processes: the same error as here,
    before any episode runs (no output directory made)."""
    if spec.endswith(".zip"):  # a sound sidecar beside a damaged model: only loading the model fails
        pytest.importorskip("stable_baselines3")
        from formation_env import zoo

        side = zoo.model_path("Tracking/residual_smooth/seed0").with_suffix(".json")
        (tmp_path / spec).with_suffix(".json").write_text(side.read_text())
        (tmp_path / spec).write_bytes(b"not a zip")
        spec = str(tmp_path / spec)
    messages = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        with pytest.raises(ValueError) as err:
            benchmark(spec, variants=variant, episodes=2, horizon=2, workers=workers, out=out, progress=False)
        messages.append(str(err.value))
        assert not out.exists()
    # (the names known may differ: a spawned process knows no name registered at run time here)
    assert messages[0].split(";")[0] == messages[1].split(";")[0], messages


def test_a_run_inside_a_shared_pool_of_another_size_does_not_start_it():
    from formation_env.benchmark import api

    with api.shared_pool(2):
        benchmark("zoo:Tracking/residual_smooth" if _has_sb3() else "baseline", variants="Tracking",
                  episodes=1, horizon=2, workers=1, progress=False)
        assert api._SHARED["pool"] is None  # workers=1 runs in this process, checks included


def _has_sb3() -> bool:
    import importlib.util

    return importlib.util.find_spec("stable_baselines3") is not None


def test_a_pool_takes_the_costliest_chunks_first_and_returns_task_order():
    from formation_env.benchmark.api import Task, chunk_cost, make_chunks, run_tasks
    from formation_env.benchmark.splits import make_split

    def tasks(variant, n, max_cycles):
        split = make_split(variant, n)
        return [Task("baseline", "baseline", variant, {"max_cycles": max_cycles}, k, int(split.seeds[k]),
                     int(split.policy_seeds[k]), 0.1, 0.1, None) for k in range(n)]

    small, big = tasks("Aggregation", 1, 3), tasks("Swarm", 3, 6)
    assert chunk_cost(big) > chunk_cost(small)  # more rows, robots and decisions
    todo = big + small  # the short chunk most likely ends first: results still come in task order
    assert [len(c) for c in make_chunks(todo, 2)] == [3, 1]
    seen = []
    out = run_tasks(todo, workers=2, on_result=seen.append)
    assert [(e.variant, e.index) for e in out] == [(t.variant, t.index) for t in todo]
    assert sorted((e.variant, e.index) for e in seen) == sorted((t.variant, t.index) for t in todo)
    alone = run_tasks(todo, workers=1)
    assert _numbers_of(out) == _numbers_of(alone)


def _numbers_of(episodes):
    return json.dumps([(e.policy, e.variant, e.index, e.metrics) for e in episodes])


def test_a_dead_worker_stops_the_run_instead_of_hanging(tmp_path):
    # A spawned worker re-runs an unguarded script's top level, fails in its bootstrap and is
    # replaced by the pool, forever: without the watch the benchmark waits for its chunk for ever.
    import subprocess
    import sys

    script = tmp_path / "unguarded.py"
    script.write_text("from formation_env.benchmark import benchmark\n"
                      "benchmark('baseline', variants=['Aggregation'], episodes=2, horizon=5, workers=2,\n"
                      "          mp_context='spawn', progress=False)\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert r.returncode != 0
    assert "WorkerDied" in r.stderr and 'if __name__ == "__main__":' in r.stderr, r.stderr[-2000:]


def test_check_workers_names_an_ended_or_replaced_worker():
    import multiprocessing as mp
    import time
    from types import SimpleNamespace

    from formation_env.benchmark.pools import WorkerDied, check_workers, worker_pids

    ctx = mp.get_context("fork")
    alive, ended = ctx.Process(target=time.sleep, args=(30,)), ctx.Process(target=int)
    for p in (alive, ended):
        p.start()
    ended.join()
    try:
        pool = SimpleNamespace(_pool=[alive])  # a pool's workers, as multiprocessing keeps them
        pids = worker_pids(pool)
        check_workers(pool, pids)  # all there: nothing raised
        with pytest.raises(WorkerDied, match="replaced"):
            check_workers(pool, set())
        pool._pool.append(ended)
        with pytest.raises(WorkerDied, match="exit code 0"):
            check_workers(pool, pids | {ended.pid})
    finally:
        alive.kill()
        alive.join()
