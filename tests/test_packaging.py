"""The wheel: what it carries (recipes, every module the CLIs need, LICENSE, the version ranges)
and, in ``-m slow``, a clean venv that installs it and runs the CLIs from it."""

import os
import shutil
import subprocess
import sys
import venv
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
RECIPES = sorted(p.name for p in (ROOT / "training" / "configs").glob("*.yaml"))
PAPER_TITLE = ("Potential Field Based Formation Control in Trajectory Tracking and Obstacle "
               "Avoidance Tasks")


def _tracked_tree(dst: Path) -> Path:
    """The repository's files that git would commit (tracked or new, not ignored), copied."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         cwd=ROOT, capture_output=True, check=True).stdout
    for name in filter(None, out.decode().split("\0")):
        src = ROOT / name
        if src.is_file():
            (dst / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / name)
    return dst


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built from a copy of the tracked tree, offline (the installed setuptools)."""
    src = _tracked_tree(tmp_path_factory.mktemp("src"))
    dist = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                    "--no-build-isolation", "-w", str(dist), str(src)], check=True, timeout=300)
    (whl,) = dist.glob("formation_env-*.whl")
    return whl


def _metadata(whl: Path):
    with zipfile.ZipFile(whl) as z:
        (name,) = [n for n in z.namelist() if n.endswith(".dist-info/METADATA")]
        return Parser().parsestr(z.read(name).decode())


def test_wheel_carries_the_recipes_and_every_package(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    assert RECIPES and {f"training/configs/{r}" for r in RECIPES} <= names
    zoo = ROOT / "formation_env" / "zoo" / "models"
    shipped = {str(p.relative_to(ROOT)) for p in zoo.rglob("*") if p.is_file()} if zoo.is_dir() else set()
    assert shipped <= names, sorted(shipped - names)[:5]  # every zoo model file (`zoo:` specs after pip install)
    for module in ("formation_env/formation_v0.py", "formation_env/registration.py", "formation_env/zoo/__init__.py",
                   "formation_env/zoo/leaderboard.py",
                   "formation_env/cli.py", "formation_env/core/world.py",
                   "formation_env/benchmark/api.py", "baselines/__init__.py", "training/cli.py"):
        assert module in names, module
    assert not any(n.startswith("tests/") for n in names)
    assert any(n.endswith(".dist-info/LICENSE") or "/licenses/LICENSE" in n for n in names)
    entry = zipfile.ZipFile(wheel).read(
        next(n for n in names if n.endswith(".dist-info/entry_points.txt"))).decode()
    assert "formation-env = formation_env.cli:main" in entry
    assert "formation-train = training.cli:main" in entry


def test_wheel_declares_the_supported_ranges(wheel):
    meta = _metadata(wheel)
    # The base requirements: those without an ``extra == ...`` marker (extras may pin more).
    base = {r.split(";")[0].replace(" ", "") for r in meta.get_all("Requires-Dist")
            if "extra" not in r}
    for want in ("gymnasium", "pettingzoo"):
        (spec,) = [r for r in base if r.split("<")[0].split(">")[0].split("=")[0] == want]
        assert set(spec[len(want):].split(",")) == {
            "gymnasium": {">=1.2", "<2"}, "pettingzoo": {">=1.26", "<2"}}[want], spec
    assert any(r.startswith("numpy>=") for r in base)


def test_license_and_citation_match_the_package_and_the_paper(wheel):
    meta = _metadata(wheel)  # pyproject's license and version, as the wheel declares them
    assert meta["License"] == "MIT"
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["license"] == "MIT"
    assert cff["version"] == meta["Version"]
    assert cff["preferred-citation"]["title"] == PAPER_TITLE
    assert PAPER_TITLE in " ".join((ROOT / "README.md").read_text().split())


def _venv_with(tmp_path: Path, *requirements: str) -> Path:
    """A fresh venv with ``requirements`` installed from the index; ``pip check`` must pass."""
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    bin_ = env_dir / "bin"
    subprocess.run([bin_ / "pip", "install", "--quiet", *requirements], check=True, timeout=1200)
    subprocess.run([bin_ / "pip", "check"], check=True, timeout=120)
    return bin_


@pytest.mark.slow  # installs ray from the index: ~3 min
def test_the_wheel_co_installs_with_rllib_2_60(wheel, tmp_path):
    bin_ = _venv_with(tmp_path, str(wheel), "ray[rllib]==2.60.*")
    code = ("import gymnasium, formation_env; from ray.rllib.env.wrappers.pettingzoo_env import "
            "ParallelPettingZooEnv; ParallelPettingZooEnv(formation_env.formation_v0.parallel_env());"
            "print(gymnasium.__version__)")
    out = subprocess.run([bin_ / "python", "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1].startswith("1.2.")  # RLlib 2.60 pins gymnasium 1.2.2


@pytest.mark.slow  # a fresh venv that installs the wheel's dependencies from the index: ~1-2 min
def test_clean_venv_installs_the_wheel_and_the_clis_work(wheel, tmp_path):
    bin_ = _venv_with(tmp_path, str(wheel))
    run = dict(cwd=tmp_path, capture_output=True, text=True, timeout=600,
               env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"MPLBACKEND": "Agg"})
    listed = subprocess.run([bin_ / "formation-train", "--list"], **run)
    assert listed.returncode == 0, listed.stderr
    shown = [Path(line) for line in listed.stdout.split()]
    assert sorted(p.name for p in shown) == RECIPES and all(p.is_file() for p in shown)
    assert "site-packages" in str(shown[0])  # from the installed wheel, not this checkout
    ids = subprocess.run([bin_ / "formation-env", "list"], **run)
    assert "formation/Tracking-v0" in ids.stdout.split()
    out = tmp_path / "x"
    rep = subprocess.run([bin_ / "formation-env", "reproduce", "--seeds", "1", "--horizon-scale",
                          "0.05", "--experiments", "4a", "6a", "--no-gif", "--out", str(out)], **run)
    assert rep.returncode == 0, rep.stderr
    assert (out / "scores.md").is_file() and (out / "fig6a_trajectories.png").is_file()
    code = ("import pettingzoo, gymnasium, formation_env; from formation_env import formation_v0;"
            "formation_v0.env().reset(seed=0); gymnasium.make_vec('formation/Tracking-v0', 2)")
    assert subprocess.run([bin_ / "python", "-c", code], **run).returncode == 0
