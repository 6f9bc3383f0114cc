"""``zoo add`` is a security boundary: validated before anything is written, all or nothing,
nothing outside the zoo root, one-line errors naming the file and the field (exit 2 on the CLI)."""

import json
import shutil
import zipfile

import pytest

pytest.importorskip("stable_baselines3")

from formation_env import zoo  # noqa: E402
from formation_env.cli import main as cli_main  # noqa: E402
from training.recipe import Recipe  # noqa: E402
from training.sweep import seed_dir, sweep  # noqa: E402

TINY = dict(total_timesteps=1536, n_envs=2, env_overrides={"max_cycles": 16}, eval_overrides={"max_cycles": 16},
            algo_kwargs={"n_steps": 64, "batch_size": 256, "n_epochs": 1}, eval_freq=768, eval_episodes=2,
            checkpoint_freq=0, net_arch=(16, 16), residual=True, residual_scale=0.5)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    sweep(Recipe(variant="Tracking", **TINY), [0], runs)
    return seed_dir(runs, 0)


@pytest.fixture
def run(finished_run, tmp_path):
    """A private copy of the finished run, to break."""
    dst = tmp_path / "run"
    shutil.copytree(finished_run, dst)
    return dst


def _files(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _edit_json(path, change):
    d = json.loads(path.read_text())
    change(d)
    path.write_text(json.dumps(d))


def _variant(value):
    return lambda d: d["settings"].__setitem__("variant", value)


def _scale(value):
    return lambda d: d.__setitem__("residual_scale", value)


CASES = {
    "variant_path": (lambda r: _edit_json(r / "best_model.json", _variant("../../x")), "not a registered variant"),
    "variant_absolute": (lambda r: _edit_json(r / "best_model.json", _variant("/tmp/x")), "not a registered variant"),
    "variant_unknown": (lambda r: _edit_json(r / "best_model.json", _variant("NoSuchVariant")),
                        "not a registered variant"),
    "seed_path": (lambda r: (r / "config.yaml").write_text((r / "config.yaml").read_text().replace(
        "seed: 0", 'seed: "/../../../../x"')), "config.yaml: seed must be an integer"),
    "truncated_zip": (lambda r: (r / "best_model.zip").write_bytes((r / "best_model.zip").read_bytes()[:500]),
                      "best_model.zip: not a readable zip"),
    "sidecar_list": (lambda r: (r / "best_model.json").write_text("[1, 2]"),
                     "best_model.json: must hold a JSON object"),
    "sidecar_broken": (lambda r: (r / "best_model.json").write_text("{bad"), "best_model.json: not valid JSON"),
    "config_broken": (lambda r: (r / "config.yaml").write_text("a: [1"), "config.yaml: not valid YAML"),
    "evaluations_broken": (lambda r: (r / "evaluations.jsonl").write_text(
        (r / "evaluations.jsonl").read_text() + "{oops\n"), "evaluations.jsonl line"),
    "negative_scale": (lambda r: _edit_json(r / "best_model.json", _scale(-1)), "does not load for Tracking"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_run_is_refused_and_nothing_is_written(case, run, tmp_path, capsys):
    breaks, message = CASES[case]
    breaks(run)
    root = tmp_path / "zoo"
    root.mkdir()
    with pytest.raises(ValueError, match=message):
        zoo.add(run, "entry", dest=root)
    assert _files(root) == [] or all(p.count("/") <= 1 for p in _files(root))  # at most empty folders
    assert not any((root / p).is_file() for p in _files(root))
    assert not (tmp_path / "x").exists() and not (run.parent.parent / "x").exists()
    # the CLI: one line, exit 2
    monkey_root = str(root)
    import os

    os.environ["FORMATION_ENV_ZOO"] = monkey_root
    try:
        assert cli_main(["zoo", "add", str(run), "--entry", "entry"]) == 2
    finally:
        del os.environ["FORMATION_ENV_ZOO"]
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]


def test_a_second_add_needs_replace_and_replace_swaps_the_whole_seed(run, tmp_path):
    root = tmp_path / "zoo"
    out = zoo.add(run, "entry", dest=root)
    first = (out / "model.zip").read_bytes()
    with pytest.raises(ValueError, match="exists already.*--replace"):
        zoo.add(run, "entry", dest=root)
    assert (out / "model.zip").read_bytes() == first
    again = zoo.add(run, "entry", dest=root, model="final_model", replace=True)
    assert again == out and json.loads((out / "training.json").read_text())["model"] == "final_model"
    assert [p.name for p in out.parent.iterdir()] == ["seed0"]  # no staging or replaced folder left


def test_a_write_that_fails_half_way_leaves_no_seed(run, tmp_path, monkeypatch):
    root = tmp_path / "zoo"
    real = zipfile.ZipFile.writestr
    calls = []

    def full_disk(self, *a, **k):
        calls.append(1)
        if len(calls) > 1:
            raise OSError(28, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(zipfile.ZipFile, "writestr", full_disk)
    with pytest.raises(OSError, match="No space left"):
        zoo.add(run, "entry", dest=root)
    assert not any(p.is_file() for p in root.rglob("*"))
    monkeypatch.undo()
    assert zoo.add(run, "entry", dest=root).name == "seed0"


def test_trust_pickle_loads_a_zoo_model_without_its_optimizer_state(run, tmp_path):
    from formation_env.benchmark.policies import load_sb3_policy
    from formation_env.registration import make_config

    out = zoo.add(run, "entry", dest=tmp_path / "zoo")
    assert "policy.optimizer.pth" not in zipfile.ZipFile(out / "model.zip").namelist()
    cfg = make_config("Tracking", max_cycles=16)
    full = load_sb3_policy(out / "model.zip", cfg, trust_pickle=True)
    safe = load_sb3_policy(out / "model.zip", cfg)
    from formation_env.core import FormationWorld

    w = FormationWorld(cfg, 2, seed=0)
    w.reset()
    assert (full.act_batch(w.observe()) == safe.act_batch(w.observe())).all()


# ------------------------------------------------------------------ the README's leaderboard block
from formation_env.zoo.leaderboard import END_MARK, START_MARK, write_readme  # noqa: E402


def test_markers_in_the_wrong_order_are_named(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"a\n{END_MARK}\nold\n{START_MARK}\nb\n")
    with pytest.raises(ValueError, match="end marker .line 2. comes before its start marker .line 4."):
        write_readme(readme, "| t |\n")
    assert readme.read_text() == f"a\n{END_MARK}\nold\n{START_MARK}\nb\n"


def test_markers_quoted_in_a_sentence_are_text(tmp_path):
    readme = tmp_path / "README.md"
    body = (f"The table sits between `{START_MARK}` and `{END_MARK}`.\n"
            f"{START_MARK}\nold\n{END_MARK}\nend\n")
    readme.write_text(body)
    write_readme(readme, "| new |\n")
    assert readme.read_text() == (f"The table sits between `{START_MARK}` and `{END_MARK}`.\n"
                                  f"{START_MARK}\n| new |\n{END_MARK}\nend\n")


def test_a_readme_write_that_fails_leaves_the_readme_whole(tmp_path, monkeypatch):
    from pathlib import Path

    readme = tmp_path / "README.md"
    text = f"intro\n{START_MARK}\nold\n{END_MARK}\n" + "rest of a long README\n" * 1000
    readme.write_text(text)
    real = Path.write_text

    def half_then_full_disk(self, data, *a, **k):
        real(self, data[: len(data) // 2], *a, **k)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_text", half_then_full_disk)
    with pytest.raises(OSError):
        write_readme(readme, "| new |\n")
    monkeypatch.undo()
    assert readme.read_text() == text
    assert [p.name for p in tmp_path.iterdir()] == ["README.md"]


def test_learning_curves_of_an_entry(run, tmp_path, monkeypatch):
    root = tmp_path / "zoo"
    zoo.add(run, "entry", dest=root)
    monkeypatch.setenv("FORMATION_ENV_ZOO", str(root))
    from formation_env.zoo.curves import plot_entry, reference_lines

    [entry] = zoo.entries()
    lines = reference_lines(entry, "final_distance_error")
    assert set(lines) == {"paper's controller", "detour_policy"} and all(v > 0 for v in lines.values())  # residual over the paper's
    png = plot_entry("zoo:Tracking/entry", tmp_path / "curves")
    import imageio.v3 as iio

    assert png.name == "Tracking_entry.png" and iio.imread(png).shape[0] > 100
