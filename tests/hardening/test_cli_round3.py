"""CLI and benchmark refusals: one line, exit 2, nothing created, before any episode runs."""

import io
import zipfile

import pytest

from formation_env.benchmark import benchmark
from formation_env.cli import main as cli_main


def _one_line_exit_2(args, capsys):
    assert cli_main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    return err[0]


def test_a_refused_horizon_creates_no_output_directory(tmp_path, capsys):
    out = tmp_path / "NEW"
    msg = _one_line_exit_2(["benchmark", "--policy", "baseline", "--variants", "Tracking", "--episodes", "1",
                            "--horizon", "nan", "--out", str(out)], capsys)
    assert "horizon" in msg and not out.exists()


def test_a_policy_spec_that_is_no_factory_is_named(capsys):
    msg = _one_line_exit_2(["benchmark", "--policy", "os:getcwd", "--variants", "Tracking", "--episodes", "1"],
                           capsys)
    assert "'os:getcwd'" in msg and "FormationConfig" in msg


def test_setting_the_config_name_is_refused_before_any_episode(capsys):
    msg = _one_line_exit_2(["benchmark", "--policy", "baseline", "--variants", "Tracking", "--episodes", "1",
                            "--set", "name=Evil"], capsys)
    assert "name" in msg and "register_variant" in msg


def test_a_start_far_past_the_split_is_refused_at_once():
    with pytest.raises(ValueError, match="goes past split episode 1000000"):
        benchmark("baseline", variants="Tracking", episodes=1, start=100_000_000, progress=False)


def test_trust_pickle_on_a_broken_pickle_is_a_one_line_error(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from formation_env.zoo import SHIPPED

    src = next(SHIPPED.glob("*/*/seed0/model.zip"))
    bad = tmp_path / "model.zip"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            if item.filename != "pytorch_variables.pth":
                zout.writestr(item, zin.read(item.filename))
        zout.writestr("pytorch_variables.pth", io.BytesIO(b"not a pickle").getvalue())
    (tmp_path / "model.json").write_text((src.with_suffix(".json")).read_text())
    msg = _one_line_exit_2(["benchmark", "--policy", str(bad), "--trust-pickle", "--variants",
                            src.parts[-4], "--episodes", "1"], capsys)
    assert "model.zip" in msg
