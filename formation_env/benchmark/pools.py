"""Waiting on a ``multiprocessing`` pool without hanging when one of its workers dies.

A ``multiprocessing.Pool`` replaces a worker that ended (killed, out of memory, or a spawned
worker that re-ran an unguarded script) and waits for the chunk it held forever. The
benchmark's waits poll instead and stop with :class:`WorkerDied`.

| name | what |
|---|---|
| :func:`worker_pids` | the process ids of a pool's workers now |
| :func:`check_workers` | :class:`WorkerDied` if one of them has ended or been replaced |
| :func:`wait` | an ``AsyncResult``'s ``get`` or an ``imap`` iterator's ``next``, polled |
"""

from __future__ import annotations


class WorkerDied(RuntimeError):
    """A worker process of a benchmark's pool ended while it had work (a pool would start another
    and wait for the lost chunk forever): the run stops with this instead."""


def worker_pids(pool) -> set:
    """The process ids of ``pool``'s workers now (empty for an object that is not a pool)."""
    return {p.pid for p in getattr(pool, "_pool", ())}


def check_workers(pool, pids: set) -> None:
    """Raise :class:`WorkerDied` if a worker of ``pool`` has ended or been replaced since its
    process ids were ``pids``."""
    for p in getattr(pool, "_pool", ()):
        if p.pid not in pids or p.exitcode is not None:
            code = p.exitcode if p.pid in pids else "unknown: it was replaced"
            raise WorkerDied(
                f"A benchmark worker process ended before finishing its work (exit code {code}). "
                "With the 'spawn' start method (the default once torch is imported) a script that calls "
                "benchmark() must guard its top level with `if __name__ == \"__main__\":`; otherwise a worker "
                "may have run out of memory: try fewer workers or a smaller batch.")


def wait(result, pool, pids: set, stop=None):
    """``result.get()`` of an ``AsyncResult`` (or ``result.next()`` of an ``imap`` iterator),
    polling: None once ``stop.hit``; :class:`WorkerDied` when a worker ends meanwhile."""
    import multiprocessing as mp

    take = result.next if hasattr(result, "next") else result.get
    while True:
        if stop is not None and stop.hit:
            return None
        try:
            return take(timeout=0.1)
        except mp.TimeoutError:
            check_workers(pool, pids)
