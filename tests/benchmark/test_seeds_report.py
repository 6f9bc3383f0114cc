"""The multi-seed report: rliable's IQM, CIs, probability of improvement and profiles on small sets."""

from __future__ import annotations

import importlib.util
import json
import sys

import numpy as np
import pytest

from formation_env.benchmark import seeds_report as sr


def test_missing_rliable_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "rliable", None)  # as if it were not installed
    with pytest.raises(ImportError, match=r"formation-env\[report\]"):
        sr.seeds_report({"a": [[1.0, 2.0]]})


needs_rliable = pytest.mark.skipif(importlib.util.find_spec("rliable") is None,
                                   reason="rliable (the 'report' extra) is not installed")


def _ordered_set():
    """3 seeds x 10 episodes holding 1 … 30 (shuffled): IQM = mean of 8 … 23 = 15.5."""
    rng = np.random.default_rng(1)
    return rng.permutation(np.arange(1.0, 31.0)).reshape(3, 10)


@needs_rliable
def test_iqm_is_the_hand_computed_value_and_inside_its_ci():
    x = _ordered_set()
    rep = sr.seeds_report({"run": x}, "return", baseline=None, reps=300)
    assert rep.iqm["run"] == pytest.approx(15.5, abs=1e-12)
    lo, hi = rep.iqm_ci["run"]
    assert lo < 15.5 < hi
    assert rep.n_runs == {"run": 3} and rep.n_episodes == {"run": 10}
    assert rep.improvement == {}


@needs_rliable
def test_the_mean_aggregate_for_zero_one_scores():
    x = np.array([[1.0, 1, 1, 0, 1, 1, 0, 1], [1, 1, 0, 1, 1, 1, 1, 0]])  # 75 % ones: the IQM would be 1
    rep = sr.seeds_report({"run": x}, "success", baseline=None, reps=300, aggregate="mean")
    assert rep.iqm["run"] == pytest.approx(0.75, abs=1e-12) and rep.aggregate_name == "mean"
    lo, hi = rep.iqm_ci["run"]
    assert lo < 0.75 < hi and "| mean |" in rep.markdown()
    with pytest.raises(ValueError, match="aggregate must be one of"):
        sr.seeds_report({"run": x}, "success", baseline=None, aggregate="median")


@needs_rliable
def test_probability_of_improvement():
    base = np.linspace(0.0, 1.0, 10)[None, :]  # the controller: one run
    better = base + 5.0 + np.arange(3.0)[:, None]  # every seed better on every episode
    same = np.repeat(base, 3, axis=0)
    rep = sr.seeds_report({"baseline": base, "better": better, "same": same, "twin": base.copy()},
                          "return", reps=300)
    assert rep.improvement["better"] == 1.0 and rep.improvement_ci["better"] == (1.0, 1.0)
    assert rep.improvement["same"] == 0.5 and rep.improvement["twin"] == 0.5
    assert rep.improvement_ci["same"][0] <= 0.5 <= rep.improvement_ci["same"][1]
    assert "baseline" not in rep.improvement
    # an error metric: lower is better, so the shifted-up set is now the worse one
    err = sr.seeds_report({"baseline": base, "worse": better, "lower": better - 100}, "final_distance_error",
                          reps=300)
    assert not err.higher_is_better
    assert err.improvement["worse"] == 0.0 and err.improvement["lower"] == 1.0


@needs_rliable
def test_vectorised_improvement_matches_rliable():
    from rliable import metrics as rly_metrics

    rng = np.random.default_rng(7)
    for shape_x, shape_y in [((3, 10), (1, 10)), ((4, 6), (5, 6)), ((2, 3), (2, 3))]:
        x = rng.integers(0, 4, shape_x).astype(float)  # many ties
        y = rng.integers(0, 4, shape_y).astype(float)
        assert sr._poi(x, y)[0] == pytest.approx(rly_metrics.probability_of_improvement(x, y), abs=1e-12)


@needs_rliable
@pytest.mark.parametrize("aggregate", ["iqm", "mean"])
@pytest.mark.parametrize("zero_one", [False, True])
def test_vectorised_bootstrap_gives_rliables_numbers(aggregate, zero_one, monkeypatch):
    """The resamples stacked and their statistics vectorised: every CI, P(improvement) and
    profile band equal to rliable's own per-resample loop, bit for bit."""
    pytest.importorskip("rliable")
    rng = np.random.default_rng(int(zero_one))
    scores = {"baseline": rng.normal(size=(1, 40)), "entry": rng.normal(size=(3, 40)) + 0.2,
              "other": np.round(rng.normal(size=(2, 40)), 1)}  # ties
    if zero_one:
        scores = {k: (v > 0).astype(float) for k, v in scores.items()}
    fast = sr.seeds_report(scores, "final_distance_error", reps=200, aggregate=aggregate)
    monkeypatch.setattr(sr, "_RLIABLE_LOOP", True)
    slow = sr.seeds_report(scores, "final_distance_error", reps=200, aggregate=aggregate)
    assert fast.iqm == slow.iqm and fast.iqm_ci == slow.iqm_ci
    assert fast.improvement == slow.improvement and fast.improvement_ci == slow.improvement_ci
    for k in slow.profiles:
        assert np.array_equal(fast.profiles[k], slow.profiles[k]) and np.array_equal(fast.profile_ci[k], slow.profile_ci[k])
    assert len({fast.iqm_ci["entry"], fast.iqm_ci["other"]}) == 2  # not one number for all


def test_a_labels_ci_does_not_depend_on_the_labels_after_it():
    """The leaderboard takes a hand-made controller's CI from a report of it alone: the same
    numbers as beside an entry (its draws come first), with or without the profiles."""
    pytest.importorskip("rliable")
    rng = np.random.default_rng(3)
    alone, runs = rng.normal(size=(1, 30)), rng.normal(size=(3, 30))
    one = sr.seeds_report({"baseline": alone}, "final_distance_error", reps=100, baseline=None, profiles=False)
    both = sr.seeds_report({"baseline": alone, "entry": runs}, "final_distance_error", reps=100)
    assert one.iqm_ci["baseline"] == both.iqm_ci["baseline"] and one.iqm["baseline"] == both.iqm["baseline"]
    assert not one.profiles and not one.improvement
    lean = sr.seeds_report({"baseline": alone, "entry": runs}, "final_distance_error", reps=100, profiles=False)
    assert lean.iqm_ci == both.iqm_ci and lean.improvement_ci == both.improvement_ci


def test_profiles_count_scores_beyond_tau():
    x = _ordered_set()
    rep = sr.seeds_report({"run": x}, "return", baseline=None, reps=100, taus=[0.0, 10.5, 30.0])
    np.testing.assert_allclose(rep.profiles["run"], [1.0, 20 / 30, 0.0])
    low = sr.seeds_report({"run": x}, "control_effort", baseline=None, reps=100, taus=[0.0, 10.5, 31.0])
    np.testing.assert_allclose(low.profiles["run"], [0.0, 10 / 30, 1.0])  # fraction below τ
    lo, hi = rep.profile_ci["run"]
    assert np.all(lo <= rep.profiles["run"] + 1e-12) and np.all(rep.profiles["run"] <= hi + 1e-12)


@needs_rliable
def test_bootstrap_is_deterministic_and_leaves_the_global_stream_alone():
    x = {"baseline": np.zeros((1, 10)), "run": _ordered_set()}
    np.random.seed(123)
    state = np.random.get_state()
    a = sr.seeds_report(x, "return", reps=200, seed=5)
    after = np.random.get_state()
    assert all(np.array_equal(u, v) if isinstance(u, np.ndarray) else u == v for u, v in zip(state, after))
    b = sr.seeds_report(x, "return", reps=200, seed=5)
    c = sr.seeds_report(x, "return", reps=200, seed=6)
    assert a.iqm_ci == b.iqm_ci and a.improvement_ci == b.improvement_ci
    np.testing.assert_array_equal(a.profile_ci["run"], b.profile_ci["run"])
    assert a.iqm_ci != c.iqm_ci


@needs_rliable
def test_report_files(tmp_path):
    rep = sr.seeds_report({"baseline": np.zeros((1, 10)), "run": _ordered_set()}, "return", reps=200,
                          notes=["variant Tracking"])
    paths = rep.save(tmp_path)
    png = tmp_path / "performance_profile.png"
    assert paths["plot"] == str(png) and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (tmp_path / "seeds_report.md").read_text()
    assert "| run | 3 | 10 | 15.5 |" in md and "(reference)" in md and "- variant Tracking" in md
    data = json.loads((tmp_path / "seeds_report.json").read_text())
    assert data["iqm"]["run"] == pytest.approx(15.5) and data["improvement"]["run"] == 1.0


@needs_rliable
@pytest.mark.parametrize("scores, match", [
    ({"run": [[1.0, float("nan")]]}, "NaN"),
    ({"run": [[1.0, 2.0], [3.0]]}, "rectangular"),
    ({"run": [[1.0, 2.0]], "other": [[1.0, 2.0, 3.0]]}, "same episodes"),
    ({"run": [[1.0, 2.0]]}, "baseline 'baseline' is not among"),
    ({}, "non-empty"),
])
def test_bad_scores_are_refused(scores, match):
    with pytest.raises(ValueError, match=match):
        sr.seeds_report(scores, "return", reps=50)


@needs_rliable
def test_bad_settings_are_refused():
    x = {"run": _ordered_set()}
    for kw, match in [({"reps": 3}, "reps"), ({"seed": -1}, "seed"), ({"confidence": 95}, "confidence"),
                      ({"taus": [1.0]}, "taus")]:
        with pytest.raises(ValueError, match=match):
            sr.seeds_report(x, "return", baseline=None, **kw)


# --------------------------------------------------------------- from the benchmark
@pytest.fixture(scope="module")
def bench_run(tmp_path_factory):
    """A real benchmark run (baseline and the zero policy, 3 short episodes): its episodes.json."""
    from formation_env.benchmark import benchmark

    out = tmp_path_factory.mktemp("bench")
    benchmark(["baseline", "zero"], variants="OrientedAggregation", episodes=3, horizon=20, workers=1,
              out=out, progress=False)
    return json.loads((out / "episodes.json").read_text())


def _write(tmp_path, name, data) -> str:
    p = tmp_path / name
    p.mkdir()
    (p / "episodes.json").write_text(json.dumps(data))
    return str(p)


@needs_rliable
def test_load_runs_from_benchmark_files(bench_run, tmp_path):
    seed0 = _write(tmp_path, "s0", bench_run)
    other = json.loads(json.dumps(bench_run))
    for e in other["episodes"]:
        if e["policy"] == "zero":
            e["metrics"]["final_distance_error"] *= 0.5  # a second "training seed"
    seed1 = _write(tmp_path, "s1", other)
    scores, notes = sr.load_runs({"zero": [seed0, seed1 + "/episodes.json"]}, "final_distance_error")
    assert set(scores) == {"zero", "baseline"}
    assert np.shape(scores["zero"]) == (2, 3) and np.shape(scores["baseline"]) == (1, 3)
    want = [e["metrics"]["final_distance_error"] for e in bench_run["episodes"] if e["policy"] == "zero"]
    assert scores["zero"][0] == want
    assert "OrientedAggregation" in notes[0] and "3 split episodes" in notes[0]
    rep = sr.seeds_report(scores, "final_distance_error", reps=100, notes=notes)
    assert set(rep.improvement) == {"zero"}


def test_load_runs_refuses_incomparable_files(bench_run, tmp_path):
    seed0 = _write(tmp_path, "s0", bench_run)
    moved = json.loads(json.dumps(bench_run))
    for e in moved["episodes"]:
        if e["policy"] == "baseline":
            e["metrics"]["success"] = 1.0 - e["metrics"]["success"]
    with pytest.raises(ValueError, match="different settings"):
        sr.load_runs({"zero": [seed0, _write(tmp_path, "s1", moved)]}, "success")
    fewer = json.loads(json.dumps(bench_run))
    fewer["episodes"] = [e for e in fewer["episodes"] if e["index"] < 2]
    with pytest.raises(ValueError, match="other episodes"):
        sr.load_runs({"zero": [seed0, _write(tmp_path, "s2", fewer)]}, "success")
    with pytest.raises(ValueError, match="unknown metric"):
        sr.load_runs({"zero": [seed0]}, "speed")
    with pytest.raises(ValueError, match="does not exist"):
        sr.load_runs({"zero": [str(tmp_path / "nowhere")]}, "success")
    alone = json.loads(json.dumps(bench_run))
    alone["episodes"] = [e for e in alone["episodes"] if e["policy"] == "zero"]
    with pytest.raises(ValueError, match="--policy baseline"):
        sr.load_runs({"zero": [_write(tmp_path, "s3", alone)]}, "success")


@needs_rliable
def test_command_line(bench_run, tmp_path, capsys):
    seed0 = _write(tmp_path, "s0", bench_run)
    out = tmp_path / "report"
    assert sr.main(["--run", f"zero={seed0},{seed0}", "--metric", "final_distance_error", "--reps", "100",
                    "--out", str(out)]) == 0
    assert (out / "performance_profile.png").is_file() and (out / "seeds_report.md").is_file()
    assert sr.main(["--run", f"zero={tmp_path / 'missing'}", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "does not exist" in err[0]
