"""The benchmark's Ray backend: episodes spread over a Ray cluster (``--backend ray [--address A]``).

A Ray task runs a chunk of consecutive episode tasks (:class:`~formation_env.benchmark.api.Task`;
up to ``MAX_BATCH``, single episodes towards the end: :func:`batch_size`) through
:func:`~formation_env.benchmark.api.run_chunk`, exactly what a local worker runs (the chunk's
episodes as rows of one batched world), so the numbers are bit-identical to a serial run; a
chunk also saves a scheduling round trip per episode (about 70 ms on a node other than the
driver's, measured). At most
``workers`` Ray tasks are in flight; results are handed back in task order.

| event | what happens |
|---|---|
| a worker process or node dies during an episode | that episode's batch is submitted again (each episode up to ``max_attempts`` times in all); the dead attempt delivered nothing, so nothing is lost or counted twice |
| an episode raises (bad policy, …) | the error is raised here, as in a serial run |
| Ray is not installed | :class:`BackendError`: ``pip install 'formation-env[ray]'`` |
| ``address`` cannot be reached within ``connect_timeout`` s | :class:`BackendError` naming the address |

Ray runs its workers at niceness 15 unless the raylet is told otherwise (``worker_niceness``):
on a machine that also runs other work at niceness 0 (a training job, a local ``--workers``
pool) the episodes then get only a sliver of a busy core and the run does not scale. The
private local Ray started here runs them at 0; for a cluster of your own start the nodes with
``RAY_worker_niceness=0 ray start ...`` if they share their machines. The niceness the
episodes ran at is in :data:`last_run` (``worker_niceness``).

``address``: None starts a private local Ray on 127.0.0.1 (stopped afterwards); ``"auto"``,
``"host:port"`` (the head's GCS port) or ``"ray://host:port"`` (Ray Client) join a running
cluster, which stays up. Inside an already connected driver (``ray.is_initialized()``) the
connection is reused.
"""

from __future__ import annotations

import socket
import time

BACKENDS = ("local", "ray")
EXTRA_HINT = "pip install 'formation-env[ray]'"
CONNECT_TIMEOUT = 15.0  # [s]
MAX_ATTEMPTS = 3
MAX_BATCH = 25  # episodes per Ray task, at most


class BackendError(ValueError):
    """The Ray backend cannot run (Ray missing, cluster unreachable, attempts exhausted)."""


def check_backend(backend: str, address) -> None:
    """ValueError for an unknown backend or an ``address`` without ``backend="ray"``."""
    if backend not in BACKENDS:
        raise BackendError(f"backend must be one of {BACKENDS}, got {backend!r}.")
    if address is not None and backend != "ray":
        raise BackendError("address is only used with backend='ray' (--backend ray --address ADDR).")
    if backend == "ray":
        import_ray()  # fail before anything runs or is written


def import_ray():
    """``ray``, or :class:`BackendError` naming the extra to install."""
    try:
        import ray
    except ImportError:
        raise BackendError(f"--backend ray needs Ray, which is not installed: {EXTRA_HINT}.") from None
    return ray


def _host_port(address: str):
    """(host, port) of ``host:port`` / ``ray://host:port``; None for ``auto`` or a bare host."""
    text = address.split("://", 1)[-1]
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host or "127.0.0.1", int(port)


def connect(address: str | None, workers: int, timeout: float = CONNECT_TIMEOUT) -> bool:
    """Connect this process to Ray; True if we started (and must stop) a private local Ray."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    if address is None:
        ray.init(address="local", num_cpus=int(workers), include_dashboard=False,
                 _node_ip_address="127.0.0.1", _system_config={"worker_niceness": 0},
                 log_to_driver=False, configure_logging=False)
        return True
    hp = _host_port(address)
    if hp is not None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                with socket.create_connection(hp, timeout=min(2.0, timeout)):
                    break
            except OSError as exc:
                if time.monotonic() >= deadline:
                    raise BackendError(
                        f"Cannot reach the Ray cluster at {address!r} within {timeout:g} s ({exc}); "
                        "start it with `ray start --head --port PORT` or fix --address."
                    ) from None
                time.sleep(0.5)
    try:
        ray.init(address=address, log_to_driver=False, configure_logging=False)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise BackendError(f"Cannot connect to the Ray cluster at {address!r}: {exc}") from None
    return False


def _system_errors(ray):
    ex = ray.exceptions
    names = ("WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError", "ObjectLostError",
             "OwnerDiedError", "ObjectReconstructionFailedError", "TaskUnschedulableError")
    return tuple(getattr(ex, n) for n in names if hasattr(ex, n))


def batch_size(remaining: int, workers: int, max_batch: int = MAX_BATCH) -> int:
    """Episodes in the next Ray task: ``remaining // (2 workers)``, within [1, ``max_batch``].

    Guided: big batches while plenty is queued (fewer round trips), single episodes at the end
    (no worker idles while another finishes a long batch).
    """
    return max(1, min(int(max_batch), remaining // (2 * workers)))


def _run_batch(run_chunk, tasks: list) -> tuple:
    """What one Ray task runs: (this worker's niceness, ``run_chunk(tasks)``: the episodes as
    rows of batched worlds, one result per task)."""
    import os

    return os.nice(0), list(run_chunk(tasks))


def run_tasks_ray(tasks: list, run_chunk, workers: int = 2, address: str | None = None,
                  progress=None, on_result=None, max_attempts: int = MAX_ATTEMPTS,
                  connect_timeout: float = CONNECT_TIMEOUT, max_batch: int = MAX_BATCH) -> list:
    """Run ``tasks`` on Ray in chunks, ``run_chunk(list of tasks)`` each; the results in task
    order (``on_result`` called in that order).

    ``run_chunk`` is what a local worker runs (``api.run_chunk``: consecutive episodes of one
    policy row and variant as the rows of one batched world); ``progress`` a progress bar
    with ``update()``/``close()`` or None. ``workers``: Ray tasks in flight at once (each takes
    one CPU of the cluster). A Ray task runs a batch of consecutive episodes (see
    :func:`batch_size`; ``max_batch=1``: one episode per task), which saves the scheduling round
    trip per episode; a batch whose worker dies is run again in full. :data:`last_run` has
    ``retried`` (episodes run again), ``retried_batches``, ``batches`` and ``worker_niceness``
    (the highest niceness an episode ran at).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}.")
    if isinstance(max_batch, bool) or not isinstance(max_batch, int) or max_batch < 1:
        raise ValueError(f"max_batch must be an integer >= 1, got {max_batch!r}.")
    ray = import_ray()
    started = connect(address, workers, connect_timeout)
    remote = ray.remote(num_cpus=1, max_retries=0)(_run_batch)
    system = _system_errors(ray)
    bar = progress
    results: dict[int, object] = {}
    attempts = [0] * len(tasks)
    in_flight: dict = {}  # ObjectRef -> task indices of its batch
    queue = list(range(len(tasks)))[::-1]  # popped from the end: task order
    next_out = 0
    retried = retried_batches = batches = 0
    niceness = None
    try:
        while queue or in_flight:
            while queue and len(in_flight) < workers:
                batch = [queue.pop() for _ in range(batch_size(len(queue), workers, max_batch))]
                for i in batch:
                    attempts[i] += 1
                in_flight[remote.remote(run_chunk, [tasks[i] for i in batch])] = batch
                batches += 1
            done, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in done:
                batch = in_flight.pop(ref)
                try:
                    nice, res = ray.get(ref)
                except system as exc:
                    worst = max(batch, key=lambda i: attempts[i])
                    if attempts[worst] >= max_attempts:
                        t = tasks[worst]
                        raise BackendError(
                            f"Episode {worst} ({t.label}, {t.variant}, #{t.index}) "
                            f"failed {attempts[worst]} times on the cluster: {type(exc).__name__}: {exc}"
                        ) from None
                    retried += len(batch)
                    retried_batches += 1
                    queue.extend(reversed(batch))  # next out, in task order
                    continue
                except ray.exceptions.RayTaskError as exc:  # the episode itself raised: as serially
                    cause = getattr(exc, "cause", None)
                    raise (cause if isinstance(cause, Exception) else exc) from None
                if len(res) != len(batch):  # pragma: no cover - _run_batch returns one per task
                    raise BackendError(f"A Ray task returned {len(res)} results for {len(batch)} episodes.")
                niceness = nice if niceness is None else max(niceness, nice)
                for i, r in zip(batch, res):
                    if i in results:  # pragma: no cover - a ref delivers once; kept as the invariant
                        continue
                    results[i] = r
                    if bar is not None:
                        bar.update(1)
            while next_out in results and on_result is not None:
                on_result(results[next_out])
                next_out += 1
    finally:
        for ref in in_flight:
            ray.cancel(ref, force=True)
        if bar is not None:
            bar.close()
        if started:
            ray.shutdown()
    last_run.clear()
    last_run.update(episodes=len(tasks), retried=retried, attempts=sum(attempts), batches=batches,
                    retried_batches=retried_batches, worker_niceness=niceness)
    return [results[i] for i in range(len(tasks))]


last_run: dict = {}
