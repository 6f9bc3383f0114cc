"""The benchmark's Python API: score policies on variants over their evaluation splits.

    from formation_env.benchmark import benchmark
    result = benchmark(["baseline", "zero"], variants="paper", episodes=10, out="results/bench")
    print(result.markdown())

Every episode is an independent :class:`Task` (policy, variant, episode
index) run in a batch-of-one world with a freshly built policy that is reset
with the episode's policy seed. :func:`run_tasks` runs a list of tasks (in
this process or spread over worker processes) and returns their results in
task order, so a parallel run gives exactly the numbers of a serial one.

With ``out``, every finished episode is journalled as it completes
(:mod:`.journal`): a run stopped by Ctrl-C (which finishes cleanly:
:class:`BenchmarkInterrupted`) or killed continues with ``resume=True``
(``--resume``) and gives exactly the numbers of an uninterrupted run.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import math
import os
import re
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._gc import old_objects_frozen
from .._versions import package_versions
from ..core.safety import parse_params as parse_safety  # ``safety`` of benchmark() checked
from ..registration import make_config, variant_name
from ..variants import PAPER_VARIANTS, VARIANTS, VERSION
from .aggregate import aggregate, ratio
from .batch import Abandoned, chunk_rows, run_episodes
from .episode import METRICS, ORIENTATION_TOL, SAFETY_METRICS, SHAPE_TOL, EpisodeResult
from .journal import Journal, OutLock, check_out_dir, config_digest, inside
from .policies import expand_spec, load_policy, model_file, policy_label, recorded_settings
from .pools import WorkerDied, wait, worker_pids
from .report import markdown_report, save_trajectory, write_all
from .settings import (
    canonical,
    merge_overrides,
    plan_rows,
    reference_spec_index,
    row_info,
    sets_to_overrides,
)
from .splits import SPLIT_SIZE, make_split


def resolve_variants(variants) -> list[str]:
    """``"all"``, ``"paper"``, a name/id, a comma-separated string or a list → variant names."""
    if variants is None:
        variants = "paper"
    if isinstance(variants, str):
        variants = [variants]
    out: list[str] = []
    for v in (part for item in variants for part in str(item).split(",") if part.strip()):
        v = v.strip()
        names = list(VARIANTS) if v == "all" else PAPER_VARIANTS if v == "paper" else [variant_name(v)]
        out += [n for n in names if n not in out]
    if not out:
        raise ValueError("No variants given; use 'all', 'paper' or a list of names/ids.")
    return out


def horizon_overrides(variant: str, horizon, overrides: dict | None = None) -> dict:
    """Config overrides for ``horizon``.

    None: the variant's ``max_cycles``; an int: that many decisions; a float
    in (0, 1]: that fraction of the ``max_cycles`` of the variant at
    ``overrides`` (so ``1`` is one decision and ``1.0`` the full horizon).
    """
    if horizon is None:
        return {}
    if isinstance(horizon, bool) or not isinstance(horizon, (int, float, np.integer, np.floating)):
        raise ValueError(f"horizon must be an int (decisions) or a fraction in (0, 1], got {horizon!r}.")
    if isinstance(horizon, (int, np.integer)):
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1 decision, got {horizon}.")
        return {"max_cycles": int(horizon)}
    h = float(horizon)
    if 0.0 < h <= 1.0:
        return {"max_cycles": max(1, int(round(make_config(variant, **(overrides or {})).max_cycles * h)))}
    if h > 1.0 and h.is_integer():
        return {"max_cycles": int(h)}
    raise ValueError(f"horizon {horizon!r} must be an int >= 1 (decisions) or a fraction in (0, 1].")


@dataclass
class Task:
    """One episode to run: what a backend (worker pool, …) needs, picklable."""

    policy: object  # spec string or picklable policy object / factory
    label: str
    variant: str
    overrides: dict
    index: int
    seed: int
    policy_seed: int
    shape_tol: float
    orientation_tol: float
    traj_path: str | None
    keep_trajectory: bool = False
    trust_pickle: bool = False
    safety: dict | None = None  # the CBF filter's parameters (baselines.SafetyFilter), or none


def run_task(task: Task) -> EpisodeResult:
    """Run one task; saves its trajectory (atomically) if ``traj_path`` is set."""
    return run_chunk([task])[0]


def _same_run(a: Task, b: Task) -> bool:
    """Whether two tasks can be rows of one batch (same policy row, variant and settings)."""
    return (a.label == b.label and a.variant == b.variant and a.overrides == b.overrides
            and a.shape_tol == b.shape_tol and a.orientation_tol == b.orientation_tol
            and a.trust_pickle == b.trust_pickle and a.policy is b.policy and a.safety == b.safety)


def run_chunk(tasks: list[Task], should_stop=None) -> list[EpisodeResult]:
    """Run tasks (also the worker entry point): consecutive tasks of one policy row, variant
    and settings as the rows of one batched world (:mod:`.batch`), the policy loaded once per
    run of them; saves each trajectory (atomically) whose ``traj_path`` is set.
    ``should_stop`` as in :func:`.batch.run_episodes`. The objects alive before it stay out of
    the collector's passes while it runs (:func:`~formation_env._gc.old_objects_frozen`)."""
    with old_objects_frozen():
        return _run_chunk(tasks, should_stop)


def _run_chunk(tasks: list[Task], should_stop) -> list[EpisodeResult]:
    out: list[EpisodeResult] = []
    k = 0
    while k < len(tasks):
        first, j = tasks[k], k + 1
        while j < len(tasks) and _same_run(first, tasks[j]):
            j += 1
        group = tasks[k:j]
        cfg = make_config(first.variant, **first.overrides)
        spec = first.policy if isinstance(first.policy, str) else copy.deepcopy(first.policy)
        policy = load_policy(spec, cfg, seed=first.policy_seed, trust_pickle=first.trust_pickle)
        if first.safety is not None:
            from baselines import SafetyFilter

            policy = SafetyFilter(policy, cfg, **first.safety)
        results = run_episodes(cfg, policy, [t.seed for t in group], [t.policy_seed for t in group],
                               policy_name=first.label, indices=[t.index for t in group],
                               shape_tol=first.shape_tol, orientation_tol=first.orientation_tol,
                               should_stop=should_stop,
                               trajectories=[t.traj_path is not None or t.keep_trajectory for t in group])
        for t, res in zip(group, results):
            if t.traj_path is not None:
                save_trajectory(t.traj_path, res, t.overrides)
            if not t.keep_trajectory:
                res.trajectory = {}
        out.extend(results)
        k = j
    return out


def make_chunks(tasks: list[Task], workers: int, batch: int | None = None) -> list[list[Task]]:
    """Tasks cut into the chunks a worker runs as one batch: each policy row and variant's
    episodes (consecutive in ``tasks``) in pieces of ``ceil(n / w)``, w = the workers per group
    (so ``workers`` processes share the rows when there are fewer groups than workers), each
    within the memory budget of :func:`.batch.chunk_rows` and at most ``batch`` rows."""
    groups: list[list[Task]] = []
    for t in tasks:
        if groups and _same_run(groups[-1][0], t):
            groups[-1].append(t)
        else:
            groups.append([t])
    per = max(1, workers // max(1, len(groups)))
    chunks = []
    for g in groups:
        size = min(-(-len(g) // per), chunk_rows(make_config(g[0].variant, **g[0].overrides)),
                   batch or len(g))
        chunks += [g[i:i + size] for i in range(0, len(g), size)]
    return chunks


def _init_worker() -> None:
    # Ctrl-C reaches the whole process group: the parent decides, workers keep going until told.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    # torch (when a model loads it later) reads OMP_NUM_THREADS; importing it here cost every
    # worker 2.3 s of CPU. A forked worker that has it already is set to one thread.
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


class BenchmarkInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a benchmark; the finished episodes are journalled (see ``message``)."""

    def __init__(self, message: str, done: int, total: int):
        super().__init__(message)
        self.message, self.done, self.total = message, done, total


@dataclass
class BenchmarkResult:
    """Every episode's metrics plus their aggregates.

    | attribute | meaning |
    |---|---|
    | episodes | list of :class:`EpisodeResult` in (policy, variant, index) order |
    | summary | {(policy, variant): {metric: {mean, std, ci_low, ci_high, n}}} |
    | policies, variants | labels in the order given |
    | reference | the policy the ratios refer to (``baseline`` if given, else the first) |
    | settings | episodes, horizon, tolerances, version, … and ``rows``: {label: {variant: what the row states, see :func:`.settings.row_info`}} |
    | invalid | episodes stopped at a non-finite action: [(policy, variant, index, robots)] |
    """

    episodes: list
    policies: list
    variants: list
    settings: dict
    summary: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.summary:
            self.summary = aggregate(self.episodes, self.metric_names)

    @property
    def metric_names(self) -> tuple[str, ...]:
        """The metrics of the tables: :data:`.episode.METRICS`, then the safety filter's when it ran."""
        extra = tuple(m for m in SAFETY_METRICS if self.episodes and all(m in e.metrics for e in self.episodes))
        return METRICS + extra

    @property
    def reference(self) -> str:
        """The reference row of the first settings group (the one ratios refer to with one group)."""
        for p in self.policies:
            for v in self.variants:
                ref = self.reference_of(p, v)
                if ref is not None:
                    return ref
        return "baseline" if "baseline" in self.policies else self.policies[0]

    def row(self, policy: str, variant: str) -> dict:
        """What row (``policy``, ``variant``) states: settings, decision interval, horizon, split, … ({} if unknown)."""
        return self.settings.get("rows", {}).get(policy, {}).get(variant, {})

    def reference_of(self, policy: str, variant: str) -> str | None:
        """The reference policy's row at the same settings as (``policy``, ``variant``); None if there is none."""
        row = self.row(policy, variant)
        if not row:
            return "baseline" if "baseline" in self.policies else self.policies[0]
        return row.get("reference")

    @property
    def warnings(self) -> list[tuple[str, str, str]]:
        """(policy, variant, warning) for every marked row: unequal settings, not held out, no reference."""
        return [(p, v, w) for p in self.policies for v in self.variants for w in self.row(p, v).get("warnings", [])]

    @property
    def invalid(self) -> list[tuple[str, str, int, int]]:
        return [(e.policy, e.variant, e.index, int(e.metrics["invalid_actions"]))
                for e in self.episodes if e.metrics.get("invalid_actions", 0) > 0]

    def value(self, policy: str, variant: str, metric: str, stat: str = "mean") -> float:
        return self.summary[(policy, variant)][metric][stat]

    def ratio_to_reference(self, policy: str, variant: str, metric: str) -> float:
        """value / the reference row's at the same settings (NaN when there is no such row)."""
        ref = self.reference_of(policy, variant)
        if ref is None or (ref, variant) not in self.summary:
            return math.nan
        return ratio(self.value(policy, variant, metric), self.value(ref, variant, metric))

    def markdown(self) -> str:
        return markdown_report(self)

    def save(self, out, render: int = 0, pool=None) -> dict:
        """Write tables, JSON, plots (and ``render`` GIFs per policy and variant) under ``out``
        (``pool``: a ``multiprocessing`` pool that draws the plots side by side)."""
        return write_all(self, out, render=render, pool=pool)


MAX_SPLIT_EPISODES = 1_000_000  # the split episodes a run may reach (their seeds are derived one by one)


def _check_int(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}.")
    return int(value)


def _spec_identity(spec, label: str) -> dict:
    """What a policy is, for the journal: the spec, and the sha256 of its model file and sidecar
    (or of every file of a plug-in's folder)."""
    if not isinstance(spec, str):
        return {"label": label, "object": type(spec).__qualname__}
    out = {"label": label, "spec": spec}
    path = model_file(spec)
    path = path if path is not None else (Path(spec) if os.path.isfile(spec) else None)
    if path is not None and path.is_file():
        with open(path, "rb") as fh:
            out["sha256"] = hashlib.file_digest(fh, "sha256").hexdigest()
        side = path.with_suffix(".json")
        if side.is_file() and side != path:  # a zip's sidecar, BenchMARL's actor.json beside actor.pt
            out["sidecar_sha256"] = hashlib.sha256(side.read_bytes()).hexdigest()
    elif ":" in spec and Path(spec.partition(":")[2]).is_dir():  # a plug-in's folder (benchmarl:, rllib:)
        folder = Path(spec.partition(":")[2])
        out["files_sha256"] = {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
                               for p in sorted(folder.rglob("*")) if p.is_file()}
    return out


def benchmark(policies, variants="paper", episodes: int = SPLIT_SIZE, horizon=None,
              workers: int | None = None, out=None, render: int = 0, progress: bool = True,
              shape_tol: float = SHAPE_TOL, orientation_tol: float = ORIENTATION_TOL,
              keep_trajectories: bool = False, mp_context: str | None = None,
              resume: bool = False, trust_pickle: bool = False, backend: str = "local",
              address: str | None = None, settings: dict | None = None, start: int = 0,
              batch: int | None = None, safety=None) -> BenchmarkResult:
    """Score ``policies`` on the first ``episodes`` episodes of each variant's split.

    | argument | meaning |
    |---|---|
    | policies | a spec or list of specs (see :func:`~formation_env.benchmark.policies.load_policy`) |
    | variants | ``"all"``, ``"paper"``, names/ids (list, comma-separated, or both) |
    | episodes | episodes per variant (split episodes ``start`` … ``start + episodes − 1``; the standard split is 50) |
    | start | the first split episode (e.g. a model's ``selected_on`` end, to score it on held-out episodes) |
    | settings | config overrides on top of every row's (``--set``), e.g. ``{"substeps": 5}``; see :mod:`.settings` |
    | horizon | None (the variant's ``max_cycles``), an int (decisions) or a fraction in (0, 1] |
    | workers | processes; default ``os.cpu_count()``; 1 runs in this process |
    | safety | ``"cbf"`` (or a dict of its parameters, e.g. ``{"gamma": 5.0}``, or ``"cbf:gamma=5,margin=0.03"``): every policy acts through the CBF safety filter (:class:`baselines.SafetyFilter`; rows labelled ``+cbf``, episodes report ``safety_interventions``, ``safety_correction``, ``safety_relaxed``); None: unfiltered |
    | batch | episodes per batched world, at most (:func:`make_chunks`; None: each policy row and variant's episodes shared between the workers, within :data:`.batch.MEMORY_BUDGET`; 1: one at a time). The numbers do not depend on it |
    | out | directory for tables, JSON, plots, trajectories and the journal (None: nothing written); a fresh run first removes the files a previous benchmark wrote there |
    | render | GIFs of the first ``render`` episodes per policy and variant (needs ``out``) |
    | shape_tol, orientation_tol | success / settling tolerances [m], [rad] |
    | keep_trajectories | keep each episode's arrays in memory (``EpisodeResult.trajectory``) |
    | mp_context | ``"fork"``, ``"spawn"`` or ``"forkserver"``; default: ``fork`` where available unless torch is loaded, else ``spawn`` |
    | resume | continue the run journalled in ``out`` (same settings): only missing episodes run |
    | trust_pickle | load ``.zip`` models with SB3's full load, which runs the pickles inside (only for trusted files); default: weights only |
    | backend, address | ``"local"`` (processes) or ``"ray"`` (:mod:`~formation_env.benchmark.ray_backend`; ``workers`` tasks in flight) on the cluster at ``address`` |

    **Settings.** A model that records its settings (sidecar ``settings``) is
    scored at them; policies without (the baseline) are scored at every
    model's settings, in rows of their own, so each model's ratios compare it
    with the reference at equal settings (:mod:`.settings`). Rows at other
    settings than their model's recorded ones are marked in every output
    (:attr:`BenchmarkResult.warnings`).

    Episodes run as the rows of batched worlds (:mod:`.batch`; ``batch``), with the
    numbers of running each alone. Ctrl-C stops the run cleanly (pool: at once;
    in-process: at the next decision, dropping the running chunk) and raises
    :class:`BenchmarkInterrupted`; the finished episodes stay journalled in ``out``. With ``spawn`` a script calling this must guard
    it with ``if __name__ == "__main__":``.
    """
    if isinstance(policies, (str, bytes)) or not isinstance(policies, (list, tuple)):
        policies = [policies]
    if not policies:
        raise ValueError("Give at least one policy, e.g. 'baseline'.")
    policies = [s for spec in policies for s in expand_spec(spec)]
    names = resolve_variants(variants)
    episodes = _check_int("episodes", episodes, 1)
    workers = _check_int("workers", (os.cpu_count() or 1) if workers is None else workers, 1)
    batch = None if batch is None else _check_int("batch", batch, 1)
    safety = parse_safety(safety)
    render = _check_int("render", render, 0)
    if render and out is None:
        raise ValueError("render needs an output directory (out=...).")
    if resume and out is None:
        raise ValueError("resume needs the output directory of the run to continue (out=...).")
    for name, tol in (("shape_tol", shape_tol), ("orientation_tol", orientation_tol)):
        if isinstance(tol, bool) or not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
            raise ValueError(f"{name} must be a positive number, got {tol!r}.")
    from .ray_backend import check_backend

    check_backend(backend, address)
    # A local run with workers keeps one pool from here to its plots: started before any policy is
    # loaded in this process (so it can fork), it checks the policy files, runs the episodes and
    # draws the plots.
    with shared_pool(workers) if _wants_pool(backend, workers) else contextlib.nullcontext():
        start = _check_int("start", start, 0)
        if start + episodes > MAX_SPLIT_EPISODES:
            raise ValueError(f"start + episodes = {start + episodes} goes past split episode {MAX_SPLIT_EPISODES} "
                             "(each episode's seeds are derived one by one; the standard split is 0-49).")
        sets = sets_to_overrides(settings or {})
        if out is not None:
            check_out_dir(out, create=False)  # (created below, once everything else was checked)
        recorded = [recorded_settings(spec) for spec in policies]
        rows = plan_rows(list(policies), _unique_labels(policies), recorded, sets)
        labels = _unique_labels([r.label + ("+cbf" if safety is not None else "") for r in rows],
                                name_of=_safe_label)
        ref_spec = policies[reference_spec_index(list(policies), recorded)]
        overrides: dict[tuple[str, str], dict] = {}
        for row, label in zip(rows, labels):
            row.label = label
            for v in names:
                overrides[(label, v)] = merge_overrides(row.group, horizon_overrides(v, horizon, row.group))
        # The reference row of each settings group: the reference policy's row with the same overrides.
        ref_of = {}
        for row in rows:
            for v in names:
                key = canonical(overrides[(row.label, v)])
                if row.spec is ref_spec:
                    ref_of.setdefault((key, v), row.label)
        # Fail fast, before any episode, on a bad spec, bad settings or a model that does not fit a
        # variant: a model file or zoo entry is loaded by this run's pool when it has one (started
        # first, so it forks, and this process never imports torch for it); anything else here
        # (policy objects, registered names: a spawned process would not know a name registered here).
        configs, checks, here = {}, [], []
        for row in rows:
            for v in names:
                try:
                    cfg = make_config(v, **overrides[(row.label, v)])
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"Policy {row.label!r} on {v}: its settings "
                                     f"{overrides[(row.label, v)]!r} do not make a config ({exc}).") from None
                configs[(row.label, v)] = cfg
                if isinstance(row.spec, str) and _is_model_file(row.spec):
                    checks.append((row.spec, v, overrides[(row.label, v)], bool(trust_pickle)))
                else:
                    here.append((row.spec, cfg))
        own_pool = _wants_pool(backend, workers) and _serves(workers)
        pool = _shared_pool_instance(mp_context) if own_pool and checks else None
        pids = worker_pids(pool) if pool is not None else set()
        pending = pool.map_async(_check_spec, checks, chunksize=1) if pool is not None else None
        for spec, cfg in here:
            load_policy(spec if isinstance(spec, str) else copy.deepcopy(spec), cfg, seed=0,
                        trust_pickle=trust_pickle)
        if pending is not None:
            try:
                wait(pending, pool, pids)
            except WorkerDied:
                _drop_shared_pool(pool)
                raise
        else:
            for check in checks:
                _check_spec(check)
        infos = {row.label: {v: row_info(row, v, overrides[(row.label, v)], start, episodes,
                                         ref_of.get((canonical(overrides[(row.label, v)]), v)))
                             for v in names} for row in rows}
        max_cycles = {v: infos[rows[0].label][v]["max_cycles"] for v in names}
        run = {"version": VERSION, "policies": [_spec_identity(s, lab) for s, lab in
                                                zip(policies, _unique_labels(policies))],
               "rows": [row.label for row in rows], "variants": names, "max_cycles": max_cycles,
               "overrides": {f"{lab}/{v}": o for (lab, v), o in overrides.items()}, "start": start,
               "shape_tol": float(shape_tol), "orientation_tol": float(orientation_tol),
               "configs": {f"{lab}/{v}": config_digest(cfg) for (lab, v), cfg in configs.items()},
               "safety": safety}
        # The output directory only now, once everything above was checked: a refused run creates none.
        out_dir = check_out_dir(out) if out is not None else None
        with OutLock(out_dir) if out_dir is not None else contextlib.nullcontext():  # one run per folder
            journal = Journal(out_dir, run) if out_dir is not None else None
            done = journal.start(resume) if journal is not None else {}
            tasks = []
            for row in rows:
                for v in names:
                    split = make_split(v, start + episodes)
                    for k in range(start, start + episodes):
                        traj = None
                        if out_dir is not None:
                            traj = str(inside(out_dir, out_dir / "trajectories" / row.label / v / f"episode_{k:04d}.npz"))
                        tasks.append(Task(row.spec, row.label, v, overrides[(row.label, v)], k, int(split.seeds[k]),
                                          int(split.policy_seeds[k]), float(shape_tol), float(orientation_tol),
                                          traj, keep_trajectories, bool(trust_pickle), safety))

            def finished(t: Task):
                e = done.get((t.label, t.variant, t.index))
                ok = e is not None and e.seed == t.seed and (t.traj_path is None or os.path.isfile(t.traj_path))
                return e if ok and not t.keep_trajectory else None

            results = {i: finished(t) for i, t in enumerate(tasks)}
            pending = [i for i, r in results.items() if r is None]
            record = journal.record if journal is not None else None
            try:
                todo = [tasks[i] for i in pending]
                if backend == "ray":
                    from .ray_backend import MAX_BATCH, run_tasks_ray

                    fresh = run_tasks_ray(todo, run_chunk, workers, address, _progress(len(todo), progress),
                                          on_result=record, max_batch=batch or MAX_BATCH)
                else:
                    fresh = run_tasks(todo, workers, progress, mp_context, on_result=record, batch=batch)
            except BenchmarkInterrupted as exc:
                n_done = len(tasks) - len(pending) + exc.done
                where = f"; they are journalled in {str(out_dir)!r}: run the same command with --resume to finish" \
                    if out_dir is not None else " (pass out=... to keep finished episodes)"
                raise BenchmarkInterrupted(f"Interrupted: {n_done} of {len(tasks)} episodes finished{where}.",
                                           n_done, len(tasks)) from None
            for i, r in zip(pending, fresh):
                results[i] = r
            settings = {
                "package_versions": package_versions(),
                "episodes": int(episodes), "start": start, "horizon": horizon, "set": sets,
                "max_cycles": max_cycles, "rows": infos,
                "shape_tol": float(shape_tol), "orientation_tol": float(orientation_tol),
                "version": VERSION, "policy_specs": [s if isinstance(s, str) else repr(s) for s in policies],
                "workers": int(workers), "backend": backend, "safety": safety,
            }
            result = BenchmarkResult([results[i] for i in range(len(tasks))], [row.label for row in rows], names,
                                     settings)
            if out_dir is not None:
                result.save(out_dir, render=render, pool=_SHARED.get("pool") if own_pool else None)
            return result


def _safe_label(text: str) -> str:
    """A row label as a file-name part: letters, digits and ``. _ : + # = - @ ,`` kept."""
    return re.sub(r"[^A-Za-z0-9._:+#=@,-]", "_", text).lstrip("._") or "policy"


def _unique_labels(policies, name_of=policy_label) -> list[str]:
    labels: list[str] = []
    for spec in policies:
        base = name_of(spec)
        label, i = base, 2
        while label in labels:
            label, i = f"{base}#{i}", i + 1
        labels.append(label)
    return labels


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, unit="episode", desc="benchmark", dynamic_ncols=True)


class _DeferredInterrupt:
    """While active (main thread only): the first SIGINT only sets ``hit``; a second one raises."""

    def __init__(self):
        self.hit = False
        self._old = None

    def _handler(self, signum, frame):
        if self.hit:
            raise KeyboardInterrupt
        self.hit = True

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def run_tasks(tasks: list[Task], workers: int = 1, progress: bool = False, mp_context: str | None = None,
              on_result=None, batch: int | None = None) -> list[EpisodeResult]:
    """Run ``tasks`` and return their results in task order.

    The tasks run in chunks (:func:`make_chunks`), each as one batched world
    (:func:`run_chunk`). ``workers == 1`` runs them in this process, else in a pool
    of that many processes (the costliest chunks first). ``on_result(result)`` is called in this
    process for each episode as its chunk completes (the journal): in task order in-process, in
    the order the chunks end in a pool. Ctrl-C raises
    :class:`BenchmarkInterrupted` with ``done`` results delivered: a pool stops
    at once, an in-process run at the running chunk's next decision, dropping that
    chunk (a KeyboardInterrupt inside the compiled kernels could not be raised cleanly).
    """
    bar = _progress(len(tasks), progress)
    chunks = make_chunks(tasks, workers, batch)
    done: dict[int, list[EpisodeResult]] = {}  # chunk index -> its results (chunks are slices of tasks)

    def deliver(i: int, chunk_results: list[EpisodeResult]) -> None:
        for r in chunk_results:
            if on_result is not None:
                on_result(r)
            if bar is not None:
                bar.update(1)
        done[i] = chunk_results

    try:
        with _DeferredInterrupt() as stop:
            if workers == 1 or len(chunks) <= 1:
                for i, c in enumerate(chunks):
                    if stop.hit:
                        break
                    try:  # Ctrl-C drops the running chunk at the next decision
                        deliver(i, run_chunk(c, should_stop=lambda: stop.hit))
                    except Abandoned:
                        break
            else:
                _run_pool(chunks, workers, mp_context, deliver, stop)
    finally:
        if bar is not None:
            bar.close()
    n_done = sum(map(len, done.values()))
    if n_done < len(tasks):
        raise BenchmarkInterrupted(f"Interrupted: {n_done} of {len(tasks)} episodes finished.", n_done, len(tasks))
    return [r for i in range(len(chunks)) for r in done[i]]


_SHARED: dict = {}  # the pool of an active shared_pool(): {"workers": n, "pool": Pool or None}


@contextlib.contextmanager
def shared_pool(workers: int):
    """Benchmarks run inside share one worker pool of ``workers`` processes (started on first
    use, closed on exit), instead of starting one each: what the leaderboard does for its entries."""
    if _SHARED:
        yield
        return
    _SHARED.update(workers=int(workers), pool=None)
    try:
        yield
    finally:
        pool = _SHARED.get("pool")
        _SHARED.clear()
        if pool is not None:
            pool.terminate()
            pool.join()


def _wants_pool(backend: str, workers: int) -> bool:
    """Whether a run keeps a pool of local worker processes (the local backend with workers > 1)."""
    return backend == "local" and workers > 1


def _serves(workers: int) -> bool:
    """Whether the active :func:`shared_pool` is of ``workers`` processes (a run of another size
    starts its own, or runs in-process)."""
    return bool(_SHARED) and _SHARED.get("workers") == workers


def _is_model_file(spec: str) -> bool:
    """Whether a spec string names a zoo entry or a model file (loading it may import torch)."""
    return spec.startswith("zoo:") or spec.endswith(".zip") or "/" in spec or os.sep in spec


def _check_spec(check) -> None:
    """Load the policy of a spec string on a variant at some settings, and drop it: ValueError
    (or the loader's error) when it cannot act there. Runs in a pool's process or here."""
    spec, variant, overrides, trust_pickle = check
    with old_objects_frozen():  # the imports a model brings (torch) trigger full collections
        load_policy(spec, make_config(variant, **overrides), seed=0, trust_pickle=trust_pickle)


def _context(mp_context):
    import multiprocessing as mp

    if mp_context is None:
        # fork needs no import guard in user scripts; torch's thread pools are not fork-safe.
        forkable = "fork" in mp.get_all_start_methods() and "torch" not in sys.modules
        mp_context = "fork" if forkable else "spawn"
    return mp.get_context(mp_context)


def _drop_shared_pool(pool) -> None:
    """Stop the active :func:`shared_pool`'s ``pool`` (interrupted or broken: not used again); the
    next run in it starts another."""
    pool.terminate()
    pool.join()
    _SHARED["pool"] = None


def _shared_pool_instance(mp_context):
    """The pool of the active :func:`shared_pool`, started on first use."""
    if _SHARED["pool"] is None:
        _SHARED["pool"] = _context(mp_context).Pool(_SHARED["workers"], initializer=_init_worker)
    return _SHARED["pool"]


def _run_indexed(job: tuple[int, list[Task]]) -> tuple[int, list[EpisodeResult]]:
    """``(i, run_chunk(chunk))`` for ``(i, chunk)``: a pool's worker entry point that says which
    chunk it ran."""
    i, chunk = job
    return i, run_chunk(chunk)


def chunk_cost(chunk: list[Task], cfg=None) -> float:
    """A rough relative cost of running ``chunk`` as one batch: its decisions times (a fixed part
    per decision, the Python around the kernels, plus one growing with rows x robots x (robots +
    obstacles)). Only the order in which a pool takes the chunks depends on it. ``cfg``: the
    chunk's config, if already made."""
    if cfg is None:
        cfg = make_config(chunk[0].variant, **chunk[0].overrides)
    n = cfg.n_agents
    return float(cfg.max_cycles) * (1.0 + len(chunk) * n * (n + len(cfg.obstacles) + 4) / 256.0)


def _run_pool(chunks, workers, mp_context, deliver, stop) -> None:
    """``chunks`` run by a pool, the costliest first (:func:`chunk_cost`: a long chunk taken last
    would leave the other workers idle), each delivered as it completes."""
    shared = _serves(workers)
    pool = _shared_pool_instance(mp_context) if shared else _context(mp_context).Pool(
        min(workers, len(chunks)), initializer=_init_worker)
    # One config per variant and settings (a per-episode run has hundreds of chunks).
    keys = [(c[0].variant, canonical(c[0].overrides)) for c in chunks]
    configs = {k: make_config(c[0].variant, **c[0].overrides) for k, c in dict(zip(keys, chunks)).items()}
    order = sorted(range(len(chunks)), key=lambda i: -chunk_cost(chunks[i], configs[keys[i]]))
    pids, broken = worker_pids(pool), True
    try:
        it = pool.imap_unordered(_run_indexed, [(i, chunks[i]) for i in order], chunksize=1)
        for _ in range(len(chunks)):
            got = wait(it, pool, pids, stop)
            if got is None:
                return
            deliver(*got)
        if not shared:
            pool.close()
        broken = False
    finally:
        if shared and (stop.hit or broken):
            _drop_shared_pool(pool)
        elif not shared:
            pool.terminate()
            pool.join()
