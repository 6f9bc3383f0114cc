"""A Ray cluster of several nodes on this machine, over 127.0.0.1 only (tests and measurements).

    with LocalRayCluster(nodes=2, cpus_per_node=1) as cluster:
        cluster.run([sys.executable, "-m", "formation_env", "benchmark", "--backend", "ray",
                     "--address", cluster.address])

Ray advertises a node by the machine's routable address even when told ``--node-ip-address
127.0.0.1``; so the nodes and every driver (:meth:`LocalRayCluster.run`) live in a network
namespace of their own that has only the loopback interface (``unshare -n``, entered with
``nsenter``; needs root or unprivileged user namespaces). All traffic is then on 127.0.0.1 by
construction. ``isolate=False`` (or a machine where namespaces are not allowed, see
:attr:`isolated`) runs on the host network instead.

Each node is one ``ray start --block`` process (``--head`` for the first, ``--address
127.0.0.1:PORT`` for the others) in a session of its own; :meth:`LocalRayCluster.stop` signals
exactly those process groups (SIGTERM, then SIGKILL after ``stop_timeout`` s): no ``ray stop``,
nothing else on the machine is touched. Every port is a free one picked on 127.0.0.1, and the
cluster has its own authentication token (``RAY_AUTH_MODE=token``, ``RAY_AUTH_TOKEN`` in
:attr:`env`), so it neither collides with nor admits another Ray on the machine. A driver joins
with ``ray.init(address=cluster.address)`` with :attr:`env`'s two variables in its environment.

Ray runs its worker processes at niceness 15 by default (the raylet's ``worker_niceness``), so on
a machine shared with other work (a training run, the driver, a ``--workers`` pool at niceness
0) they get only a sliver of a busy core and a distributed run looks as if it did not scale. The
nodes here start with ``RAY_worker_niceness`` = ``worker_niceness`` (0 by default: workers at the
priority of the process that started the cluster, as a local pool's are).
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ray_cli() -> str:
    exe = Path(sys.executable).with_name("ray")
    return str(exe) if exe.is_file() else (shutil.which("ray") or "ray")


class LocalRayCluster:
    """``nodes`` Ray nodes of ``cpus_per_node`` CPUs on 127.0.0.1 (see the module docs)."""

    def __init__(self, nodes: int = 2, cpus_per_node: int = 1, start_timeout: float = 90.0,
                 stop_timeout: float = 8.0, env: dict | None = None, isolate: bool = True,
                 worker_niceness: int = 0):
        if nodes < 1 or cpus_per_node < 1:
            raise ValueError(f"nodes and cpus_per_node must be >= 1, got {nodes}, {cpus_per_node}.")
        self.n_nodes, self.cpus_per_node = int(nodes), int(cpus_per_node)
        self.start_timeout, self.stop_timeout = float(start_timeout), float(stop_timeout)
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.token = secrets.token_hex(32)
        self.env = dict(os.environ if env is None else env)
        self.env.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=self.token, RAY_USAGE_STATS_ENABLED="0",
                        RAY_worker_niceness=str(int(worker_niceness)))
        self.env.pop("RAY_AUTH_TOKEN_PATH", None)
        self.env.pop("RAY_ADDRESS", None)
        self.env.pop("RAY_RUNTIME_ENV_HOOK", None)  # a driver setting; nodes need none
        self.procs: list[subprocess.Popen] = []
        self.log_dir = Path(tempfile.mkdtemp(prefix="formation_ray_"))
        self.isolate = bool(isolate)
        self._holder: subprocess.Popen | None = None  # the process holding the network namespace

    @property
    def isolated(self) -> bool:
        """True if the cluster runs in its own loopback-only network namespace."""
        return self._holder is not None

    def prefix(self) -> list[str]:
        """The command prefix entering the cluster's network namespace ([] if not isolated)."""
        return ["nsenter", "-t", str(self._holder.pid), "-n"] if self._holder is not None else []

    def run(self, cmd: list[str], timeout: float | None = 600, **kwargs) -> subprocess.CompletedProcess:
        """Run a driver ``cmd`` beside the cluster (its namespace, its token); output captured as text."""
        kwargs.setdefault("env", self.env)
        return subprocess.run(self.prefix() + list(cmd), capture_output=True, text=True,
                              timeout=timeout, stdin=subprocess.DEVNULL, **kwargs)

    def _make_namespace(self) -> None:
        if not self.isolate or not shutil.which("unshare") or not shutil.which("nsenter"):
            return
        holder = subprocess.Popen(
            ["unshare", "-n", "sh", "-c", "ip link set lo up 2>/dev/null || ifconfig lo up; exec sleep 86400"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True)
        time.sleep(0.3)
        self._holder = holder
        probe = self.run([sys.executable, "-c", "import socket; socket.create_server(('127.0.0.1', 0)).close()"],
                         timeout=30)
        if holder.poll() is not None or probe.returncode != 0:
            self._holder = None
            self._signal(holder, signal.SIGKILL)

    # ------------------------------------------------------------ lifecycle
    def start(self) -> LocalRayCluster:
        try:
            self._make_namespace()
            for k in range(self.n_nodes):
                self._start_node(k)
                if k == 0:
                    self._wait_port()
            self.wait_for_nodes(self.n_nodes)
        except BaseException:
            self.stop()
            raise
        return self

    def _start_node(self, k: int) -> None:
        cmd = [_ray_cli(), "start", "--block", "--node-ip-address", "127.0.0.1",
               "--num-cpus", str(self.cpus_per_node), "--disable-usage-stats",
               "--dashboard-agent-listen-port", str(free_port()),
               "--metrics-export-port", str(free_port()),
               "--runtime-env-agent-port", str(free_port())]
        if k == 0:
            cmd += ["--head", "--port", str(self.port), "--include-dashboard", "false",
                    "--ray-client-server-port", str(free_port())]
        else:
            cmd += ["--address", self.address]
        log = open(self.log_dir / f"node_{k}.log", "wb")  # noqa: SIM115 - the node owns it
        proc = subprocess.Popen(self.prefix() + cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                env=self.env, start_new_session=True)
        log.close()
        self.procs.append(proc)

    def _wait_port(self) -> None:
        deadline = time.monotonic() + self.start_timeout
        while time.monotonic() < deadline:
            self._check_alive()
            probe = self.run([sys.executable, "-c", "import socket,sys; socket.create_connection("
                              "('127.0.0.1', int(sys.argv[1])), timeout=1).close()", str(self.port)],
                             timeout=30)
            if probe.returncode == 0:
                return
            time.sleep(0.5)
        raise RuntimeError(f"Ray head did not open {self.address} within {self.start_timeout:g} s; "
                           f"see {self.log_dir}/node_0.log")

    def _check_alive(self) -> None:
        for k, p in enumerate(self.procs):
            if p.poll() is not None:
                tail = (self.log_dir / f"node_{k}.log").read_text(errors="replace")[-2000:]
                raise RuntimeError(f"Ray node {k} exited with {p.returncode}:\n{tail}")

    def wait_for_nodes(self, n: int) -> None:
        """Block until ``n`` nodes are alive (asked through a short-lived driver process)."""
        code = ("import ray,sys; ray.init(address=sys.argv[1], log_to_driver=False); "
                "print(sum(1 for x in ray.nodes() if x['Alive']))")
        deadline = time.monotonic() + self.start_timeout
        seen = None
        while time.monotonic() < deadline:
            self._check_alive()
            out = self.run([sys.executable, "-c", code, self.address], timeout=self.start_timeout)
            lines = out.stdout.strip().splitlines()
            seen = lines[-1] if lines else out.stderr[-500:]
            if lines and lines[-1].isdigit() and int(lines[-1]) >= n:
                return
            time.sleep(1.0)
        raise RuntimeError(f"Only {seen} of {n} Ray nodes came up within {self.start_timeout:g} s.")

    def kill_node(self, k: int) -> None:
        """SIGKILL node ``k``'s processes at once (a node dying under load)."""
        self._signal(self.procs[k], signal.SIGKILL)

    def stop(self) -> None:
        """SIGTERM every node's process group (last node first), SIGKILL what is left after the timeout."""
        for p in reversed(self.procs):
            self._signal(p, signal.SIGTERM)
        deadline = time.monotonic() + self.stop_timeout
        for p in self.procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in self.procs:
            self._signal(p, signal.SIGKILL)  # the group's leftovers (raylet, gcs_server, workers)
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:  # pragma: no cover
                pass
        self.procs = []
        if self._holder is not None:
            self._signal(self._holder, signal.SIGKILL)
            self._holder.wait(timeout=5)
            self._holder = None

    @staticmethod
    def _signal(proc: subprocess.Popen, sig) -> None:
        try:
            os.killpg(proc.pid, sig)  # the group this cluster created (start_new_session)
        except (ProcessLookupError, PermissionError):
            pass

    def __enter__(self) -> LocalRayCluster:
        return self.start()

    def __exit__(self, *exc) -> bool:
        self.stop()
        return False
