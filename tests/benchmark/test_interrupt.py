"""A benchmark stopped by Ctrl-C (SIGINT) or killed (SIGKILL), then resumed, gives exactly the numbers of
an uninterrupted run; Ctrl-C exits cleanly (status 130, one line), also in-process (``--workers 1``)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from baselines import RandomPolicy
from formation_env.benchmark import benchmark, load_trajectory
from formation_env.cli import main

ROOT = Path(__file__).resolve().parents[2]
EPISODES, HORIZON = 6, 30


class SlowRandom:
    """The ``random`` policy, 10 ms slower per decision, so that a signal lands mid-run."""

    def __init__(self, config):
        self.inner = RandomPolicy(config)

    def reset(self, seed=None):
        self.inner.reset(seed=seed)

    def act_batch(self, obs):
        time.sleep(0.01)
        return self.inner.act_batch(obs)


def _argv(out, workers):
    return ["benchmark", "--policy", "tests.benchmark.test_interrupt:SlowRandom", "--variants", "Aggregation",
            "--episodes", str(EPISODES), "--horizon", str(HORIZON), "--workers", str(workers), "--out", str(out),
            "--batch", "2", "--no-progress"]  # chunks of 2 episodes: the signal lands between chunks


def _interrupt(out: Path, workers: int, sig: int) -> subprocess.CompletedProcess:
    """Start the benchmark in its own process group; send ``sig`` to that group after 2 finished episodes."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "formation_env", *_argv(out, workers)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    journal = out / "journal"
    deadline = time.time() + 120
    try:
        while len(list(journal.rglob("episode_*.json"))) < 2:
            assert proc.poll() is None, proc.communicate()
            assert time.time() < deadline, "the benchmark did not start"
            time.sleep(0.02)
        os.killpg(proc.pid, sig)  # the group this test started (a terminal's Ctrl-C reaches it all)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def _episodes(out: Path):
    data = json.loads((out / "episodes.json").read_text())
    return [(e["index"], e["seed"], e["metrics"]) for e in data["episodes"]]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole")
    benchmark("random", variants="Aggregation", episodes=EPISODES, horizon=HORIZON, workers=1, out=out,
              progress=False)
    return _episodes(out)


@pytest.mark.parametrize("workers, sig", [(1, signal.SIGINT), (2, signal.SIGINT), (2, signal.SIGKILL)],
                         ids=["sigint-in-process", "sigint-pool", "sigkill-pool"])
def test_interrupted_then_resumed_gives_the_uninterrupted_numbers(tmp_path, uninterrupted, workers, sig):
    out = tmp_path / "run"
    done = _interrupt(out, workers, sig)
    finished = len(list((out / "journal").rglob("episode_*.json")))
    assert 2 <= finished < EPISODES, "the signal should land mid-run"
    if sig == signal.SIGINT:
        assert done.returncode == 130, done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "--resume" in lines[0] and f"of {EPISODES} episodes" in lines[0], done.stderr
        assert "Traceback" not in done.stderr and "SystemError" not in done.stderr
    else:
        assert done.returncode == -signal.SIGKILL
    # Every journalled episode has an intact trajectory file (written atomically, before its entry).
    for entry in (out / "journal").rglob("episode_*.json"):
        rel = entry.relative_to(out / "journal").with_suffix(".npz")
        meta, arrays = load_trajectory(out / "trajectories" / rel)
        assert arrays["pose"].shape == (HORIZON + 1, 6, 3) and np.isfinite(arrays["pose"]).all()
    assert main([*_argv(out, 1), "--resume"]) == 0
    assert _episodes(out) == uninterrupted
    assert not list(out.rglob(".*.tmp*"))
