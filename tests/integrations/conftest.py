"""A two-node Ray cluster over 127.0.0.1 for the Ray tests of this folder (one per session).

The nodes run in a loopback-only network namespace of their own (see
:mod:`formation_env.integrations.ray_cluster`), so every driver of the tests is a subprocess
started with ``ray_cluster.run`` beside them.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def ray_cluster():
    """Head + one more node (1 CPU each), with their own token; stopped by their own process groups."""
    pytest.importorskip("ray")
    from formation_env.integrations.ray_cluster import LocalRayCluster

    env = dict(os.environ, MPLBACKEND="Agg", OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    with LocalRayCluster(nodes=2, cpus_per_node=1, env=env) as cluster:
        yield cluster


def run_driver(cluster, args: list[str], timeout: float = 600):
    """``python ARGS`` beside the cluster from the repository root; (completed process, last-line JSON)."""
    r = cluster.run([sys.executable, *args], timeout=timeout, cwd=ROOT)
    assert r.returncode == 0, (r.stdout[-1500:], r.stderr[-3000:])
    return r, json.loads(r.stdout.strip().splitlines()[-1])


def cli(args, env=None, timeout=300):
    """``python ARGS`` from the repository root with this checkout first on the path (completed process)."""
    env = dict(os.environ if env is None else env, MPLBACKEND="Agg", OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=timeout)
