"""Multi-seed sweeps: one run per seed, serially or as Ray tasks, and a report across seeds.

    formation-train ppo_oriented_aggregation --seeds 0-4 --out runs/oa_sweep
    formation-train ppo_oriented_aggregation --seeds 0-4 --backend ray --address HEAD:6379

| file | content |
|---|---|
| ``<out>/seed_<s>/`` | a complete run directory of :func:`training.train.train` for seed ``s`` |
| ``<out>/seed_<s>/sweep_result.json`` | written last: the seed's final evaluation (the run is done) |
| ``<out>/sweep.json`` | every seed's result plus mean / std / min / max of each metric over seeds |
| ``<out>/sweep.md`` | the same as a table |

**Resumable.** Running the same command again skips every seed whose ``sweep_result.json``
exists, continues a seed that left checkpoints from its newest one (``--resume last``) and starts
the others. **Ray**: each seed is one task of one CPU (``torch_threads`` of the recipe), re-run
from its checkpoints if its worker or node dies; the run directories must be on a file system
every node sees (one machine, or a shared mount). A seed that ran without interruption is
bit-identical to the serial run of that seed (same recipe, same seed, single-threaded CPU torch);
a resumed one continues from its checkpoint, as ``--resume last`` does.

The final evaluation scores ``final_model.zip`` on the first ``eval_episodes`` episodes of the
variant's split at the recipe's ``eval_overrides``, with the metrics of
:data:`training.evaluate.REPORTED`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .recipe import MAX_SEED, Recipe

RESULT_FILE = "sweep_result.json"


MAX_SWEEP = 10_000  # runs in one sweep: more is a typo, not a plan


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` → [0, 1, 2, 3, 4]; ``"0,3,7"``, ``"0-2,9"`` too (ValueError otherwise)."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            rng = range(int(lo), int(hi) + 1) if sep else range(int(part), int(part) + 1)
        except ValueError:
            raise ValueError(f"--seeds must look like 0-4 or 0,3,7 (integers >= 0), got {text!r}.") from None
        if not rng or rng.start < 0:
            raise ValueError(f"--seeds range {part!r} is empty or negative; write LOW-HIGH with 0 <= LOW <= HIGH.")
        if rng.stop - 1 > MAX_SEED:
            raise ValueError(f"--seeds {part!r} goes past the largest seed, {MAX_SEED}.")
        if len(seeds) + len(rng) > MAX_SWEEP:
            raise ValueError(f"--seeds {text!r} asks for more than {MAX_SWEEP} runs; a sweep is one run "
                             "per seed, so give a few seeds (e.g. 0-4).")
        known = set(seeds)
        seeds += [s for s in rng if s not in known]
    return seeds


def seed_dir(out: str | Path, seed: int) -> Path:
    return Path(out) / f"seed_{seed}"


def run_seed(recipe: Recipe, seed: int, out: str | Path, progress_bar: bool = False) -> dict:
    """Train (or finish, or skip) ``recipe`` at ``seed`` in ``out/seed_<seed>``; its result dict."""
    from .persist import atomic_write_text, latest_checkpoint
    from .train import train

    run = seed_dir(out, seed)
    done = run / RESULT_FILE
    if done.is_file():
        return json.loads(done.read_text())
    recipe = recipe.replace(seed=int(seed))
    resume = "last" if run.is_dir() and latest_checkpoint(run) is not None else None
    final = train(recipe, run, resume=resume, progress_bar=progress_bar)
    result = {"seed": int(seed), "run_dir": str(run), "final_model": str(final),
              "resumed": resume is not None, "metrics": final_scores(recipe, final)}
    atomic_write_text(done, json.dumps(result, indent=2))
    return result


def final_scores(recipe: Recipe, model_path: str | Path) -> dict[str, float]:
    """:func:`training.evaluate.evaluate` of a saved model of ``recipe`` (as the eval callback scores it)."""
    from .evaluate import _load, evaluate, recipe_policy

    config = recipe.eval_config()
    policy = recipe_policy(_load(str(model_path), config), config, recipe)
    return evaluate(policy, config, recipe.eval_episodes)


def _run_seed_task(recipe_dict: dict, seed: int, out: str) -> dict:
    """The Ray task: one seed (imports inside, so a fresh worker process needs nothing more)."""
    import torch

    from .recipe import recipe_from_dict

    recipe = recipe_from_dict(recipe_dict)
    torch.set_num_threads(recipe.torch_threads)
    return run_seed(recipe, seed, out)


def sweep(recipe: Recipe, seeds: list[int], out: str | Path, backend: str = "local",
          address: str | None = None, workers: int | None = None, progress_bar: bool = False) -> dict:
    """Run every seed (see the module docs) and write the combined report; returns ``sweep.json``'s dict.

    ``workers``: seeds trained at once on Ray (default: all).
    """
    from formation_env.benchmark.ray_backend import BackendError, check_backend

    check_backend(backend, address)
    if not seeds:
        raise ValueError("No seeds given; e.g. --seeds 0-4.")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if backend == "local":
        results = [run_seed(recipe, s, out, progress_bar) for s in seeds]
    else:
        from formation_env.benchmark.ray_backend import connect, import_ray

        ray = import_ray()
        n = len(seeds) if workers is None else int(workers)
        started = connect(address, n)
        try:
            task = ray.remote(num_cpus=1, max_retries=3)(_run_seed_task)
            pending = list(seeds)
            in_flight: dict = {}
            by_seed: dict = {}
            while pending or in_flight:
                while pending and len(in_flight) < n:
                    s = pending.pop(0)
                    in_flight[task.remote(recipe.to_dict(), s, str(out.resolve()))] = s
                done, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in done:
                    s = in_flight.pop(ref)
                    try:
                        by_seed[s] = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:
                        cause = getattr(exc, "cause", None)
                        raise (cause if isinstance(cause, Exception) else exc) from None
                    except ray.exceptions.RayError as exc:
                        raise BackendError(f"Seed {s} failed on the cluster: {type(exc).__name__}: {exc}") from None
            results = [by_seed[s] for s in seeds]
        finally:
            if started:
                ray.shutdown()
    return write_report(recipe, results, out)


def write_report(recipe: Recipe, results: list[dict], out: Path) -> dict:
    """``sweep.json`` and ``sweep.md`` in ``out`` from the seeds' results."""
    from .persist import atomic_write_text

    names = list(results[0]["metrics"]) if results else []
    stats = {}
    for m in names:
        v = np.array([r["metrics"][m] for r in results], float)
        ok = v[~np.isnan(v)]
        stats[m] = ({"mean": float(ok.mean()), "std": float(ok.std(ddof=1)) if len(ok) > 1 else 0.0,
                     "min": float(ok.min()), "max": float(ok.max()), "n": int(len(ok))}
                    if len(ok) else {"mean": math.nan, "std": math.nan, "min": math.nan,
                                     "max": math.nan, "n": 0})
    report = {"variant": recipe.variant, "algo": recipe.algo, "total_timesteps": recipe.total_timesteps,
              "eval_episodes": recipe.eval_episodes, "seeds": [r["seed"] for r in results],
              "results": results, "across_seeds": stats}
    atomic_write_text(out / "sweep.json", json.dumps(report, indent=2))
    lines = [f"# Sweep: {recipe.algo.upper()} on {recipe.variant}, {recipe.total_timesteps} steps, "
             f"{len(results)} seeds", "",
             f"Final model on the first {recipe.eval_episodes} split episodes (eval settings).", "",
             "| seed | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    lines += [f"| {r['seed']} | " + " | ".join(f"{r['metrics'][m]:.4g}" for m in names) + " |" for r in results]
    lines.append("| mean ± sd | " + " | ".join(f"{stats[m]['mean']:.4g} ± {stats[m]['std']:.2g}" for m in names) + " |")
    atomic_write_text(out / "sweep.md", "\n".join(lines) + "\n")
    return report


def cli_sweep(recipe: Recipe, args, out: Path) -> int:
    """``formation-train RECIPE --seeds S [--backend ray] [--address A]``; ``ValueError`` (one line
    and exit status 2 through ``training.cli``) for bad input, Ray missing or a cluster out of reach."""
    if args.seeds is None:
        raise ValueError("--backend/--address are for sweeps; add --seeds, e.g. --seeds 0-4.")
    if args.resume is not None or args.seed is not None:
        raise ValueError("--seeds resumes by itself and sets each run's seed; drop --resume/--seed.")
    seeds = parse_seeds(args.seeds)
    report = sweep(recipe, seeds, out, backend=args.backend, address=args.address, progress_bar=False)
    print((out / "sweep.md").read_text(), end="")
    print(f"wrote {out / 'sweep.json'} ({len(report['seeds'])} seeds)")
    return 0
