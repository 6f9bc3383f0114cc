"""MAPPO vs IPPO (BenchMARL) on OrientedAggregation at a fixed budget, scored by our benchmark (a measurement script).

Trains BenchMARL MAPPO and IPPO for the same number of frames, several seeds each, one run at
a time (each a ``python -m formation_env.integrations.benchmarl ... --export DIR`` process on one
thread), exports every final actor (``benchmarl:DIR``), then scores them, the paper's baseline
and any other models given with ``--compare`` (e.g. the SB3 MAPPO/IPPO runs) in ONE
``formation-env benchmark`` call on the same held-out split episodes, at the settings the
actors record. Reported, with rliable (:mod:`formation_env.benchmark.seeds_report`): IQM over
runs x episodes and its 95 % stratified-bootstrap CI of ``final_distance_error``,
``agent_collisions`` and ``control_effort``; the mean of ``success``; and per run the wall time,
frames/s, the CPU share the run got (child CPU time / wall) and the host's load average.

| setting | value (the SB3 recipes ``ppo_oriented_aggregation.yaml`` / ``mappo_oriented_aggregation.yaml`` where BenchMARL has the knob) |
|---|---|
| env | OrientedAggregation, ``substeps`` 10 (0.1 s decisions), ``max_cycles`` 250 (25 s) |
| batch | 32 envs x 64 steps = 2048 frames per update; minibatches of 512 frames (3072 robot samples); 20 passes over the batch per update (BenchMARL's minibatch_iters: 20 epochs, 80 optimizer steps) |
| PPO | lr 3e-4, gamma 0.98, GAE lambda 0.95, clip 0.2, entropy 0 |
| networks | actor and critic MLP 128 x 128, tanh; one actor shared by the robots; initial std 0.6 (``biased_softplus_0.6``, the recipe's ``log_std_init`` -0.5) |
| MAPPO / IPPO | BenchMARL's: MAPPO's critic reads the world's ``state()``, IPPO's each robot's observation |

A *frame* is one step of one world (all 6 robots act: 6 robot-decisions; SB3's ``timesteps``
count robot-decisions). Finished runs are kept: a re-run with the same ``--out`` and
``--frames`` skips them. ``--stop-at HH:MM`` (UTC) starts no run that cannot end by then
(from the measured frames/s) and stops a running one at that time.

    python benchmarks/marl_algorithms.py --probe 4096 --probe-only        # frames/s of this machine
    python benchmarks/marl_algorithms.py --frames 65536 --seeds 0-2 --out runs/marl_algorithms \\
        --compare "SB3 IPPO=/work/runs/ippo_oa/seed_0/best_model.zip,..." --compare "SB3 MAPPO=..."

Needs the ``benchmarl`` and ``report`` extras (BenchMARL, TorchRL, rliable; SB3 for ``.zip`` models).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

VARIANT = "OrientedAggregation"
ALGORITHMS = ("mappo", "ippo")
NAMES = {"mappo": "BenchMARL MAPPO", "ippo": "BenchMARL IPPO"}
OVERRIDES = {"substeps": 10, "max_cycles": 250}
RECIPE = {"n-envs": 32, "frames-per-batch": 2048, "minibatch": 512, "minibatch-iters": 20, "lr": 3e-4,
          "gamma": 0.98, "lmbda": 0.95, "num-cells": "128,128", "scale-mapping": "biased_softplus_0.6"}
METRICS = ("final_distance_error", "agent_collisions", "control_effort", "success")


def train_command(algorithm: str, seed: int, frames: int, export: Path, logs: Path) -> list[str]:
    cmd = [sys.executable, "-m", "formation_env.integrations.benchmarl", "--algorithm", algorithm,
           "--variant", VARIANT, "--frames", str(frames), "--seed", str(seed),
           "--max-cycles", str(OVERRIDES["max_cycles"]), "--out", str(logs), "--export", str(export)]
    for k, v in OVERRIDES.items():
        if k != "max_cycles":
            cmd += ["--set", f"{k}={v}"]
    for k, v in RECIPE.items():
        cmd += [f"--{k}", str(v)]
    return cmd


def child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def train(algorithm: str, seed: int, frames: int, folder: Path, logs: Path, timeout: float | None) -> dict:
    """One training process; its summary + wall, CPU share and load. Raises TimeoutError when stopped."""
    logs.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
               OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg")
    load0, cpu0, t0 = os.getloadavg()[0], child_cpu(), time.perf_counter()
    started = dt.datetime.now(dt.timezone.utc).strftime("%H:%M:%S")
    with open(logs / f"{folder.name}.log", "w") as log:
        proc = subprocess.Popen(train_command(algorithm, seed, frames, folder, logs), stdout=subprocess.PIPE,
                                stderr=log, text=True, env=env, cwd=ROOT)
        try:
            out, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()  # our own child, by its handle
            proc.communicate()
            raise TimeoutError(f"{folder.name} stopped at the --stop-at time") from None
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{folder.name} failed (exit {proc.returncode}); see {logs / (folder.name + '.log')}")
    summary = json.loads(out.strip().splitlines()[-1])
    return {**summary, "process_wall_s": wall, "cpu_share": (child_cpu() - cpu0) / wall,
            "load_start": load0, "load_end": os.getloadavg()[0], "started_utc": started}


def exported_frames(folder: Path) -> int | None:
    try:
        return int(json.loads((folder / "actor.json").read_text())["training"]["frames"])
    except (OSError, KeyError, ValueError, TypeError):
        return None


def seconds_until(hhmm: str | None) -> float | None:
    if hhmm is None:
        return None
    now = dt.datetime.now(dt.timezone.utc)
    h, m = (int(x) for x in hhmm.split(":"))
    end = now.replace(hour=h, minute=m, second=0, microsecond=0)
    if end < now - dt.timedelta(hours=12):
        end += dt.timedelta(days=1)
    return (end - now).total_seconds()


def score(groups: dict[str, list[str]], episodes: int, start: int, out: Path, workers: int) -> dict:
    """One benchmark of the baseline + every group's specs; rliable aggregates per group and metric."""
    from formation_env.benchmark import benchmark
    from formation_env.benchmark.seeds_report import seeds_report

    specs = [s for g in groups.values() for s in g]
    t0 = time.perf_counter()
    res = benchmark(["baseline", *specs], variants=VARIANT, episodes=episodes, start=start, workers=workers,
                    out=out, progress=False)
    seconds = time.perf_counter() - t0
    if len(res.policies) != 1 + len(specs):
        raise RuntimeError(f"expected one row per policy, got {res.policies} (do the models record other settings?)")
    labels = dict(zip(["baseline", *specs], res.policies))
    eps = {lab: [e for e in res.episodes if e.policy == lab] for lab in res.policies}
    rows = {"baseline": [labels["baseline"]], **{g: [labels[s] for s in ss] for g, ss in groups.items()}}
    table = {}
    for m in METRICS:
        mats = {g: [[e.metrics[m] for e in eps[lab]] for lab in labs] for g, labs in rows.items()}
        rep = seeds_report(mats, m, baseline="baseline", aggregate="mean" if m == "success" else "iqm")
        table[m] = {g: {"estimate": rep.iqm[g], "ci": list(rep.iqm_ci[g]),
                        "per_run_mean": [sum(r) / len(r) for r in mats[g]]} for g in rows}
        table[m]["aggregate"] = rep.aggregate_name
    row = res.row(labels["baseline"], VARIANT)
    return {"table": table, "runs": {g: len(v) for g, v in rows.items()}, "episodes": [start, start + episodes - 1],
            "settings": row["settings"], "decision_dt": row["decision_dt"], "max_cycles": row["max_cycles"],
            "warnings": [w for _, _, w in res.warnings], "seconds": seconds, "labels": labels, "workers": workers}


def markdown(scores: dict, runs: list[dict], frames: int, header: str) -> str:
    def fmt(x):
        return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"

    t = scores["table"]
    a, b = scores["episodes"]
    lines = [header, "",
             f"{VARIANT} at {scores['settings']} ({scores['decision_dt']:g} s decisions, {scores['max_cycles']} "
             f"decisions), split episodes {a}-{b}; IQM over runs x episodes with 95 % stratified-bootstrap CIs "
             "(rliable; success: the mean). BenchMARL runs: "
             f"{frames} frames each ({frames * 6} robot-decisions), the final actor.", "",
             "| policy | runs | " + " | ".join(METRICS) + " |", "|---|---|" + "---|" * len(METRICS)]
    for g, n in scores["runs"].items():
        cells = [f"{fmt(t[m][g]['estimate'])} [{fmt(t[m][g]['ci'][0])}, {fmt(t[m][g]['ci'][1])}]" for m in METRICS]
        lines.append(f"| {g} | {n} | " + " | ".join(cells) + " |")
    if runs:
        lines += ["", "| run | frames | wall [s] | frames/s | CPU share | load average (start → end) | started (UTC) |",
                  "|---|---|---|---|---|---|---|"]
        for r in runs:
            lines.append(f"| {r['name']} | {r['frames']} | {r['seconds']:.0f} | {r['frames_per_s']:.0f} | "
                         f"{r['cpu_share']:.2f} | {r['load_start']:.2f} → {r['load_end']:.2f} | {r['started_utc']} |")
    if scores["warnings"]:
        lines += [""] + [f"- warning: {w}" for w in scores["warnings"]]
    lines.append(f"\nScoring: {scores['seconds']:.0f} s ({scores['workers']} worker(s)); load average "
                 f"{os.getloadavg()[0]:.2f} at the end.")
    return "\n".join(lines) + "\n"


def parse_compare(texts: list[str]) -> dict[str, list[str]]:
    out = {}
    for text in texts:
        label, sep, specs = text.partition("=")
        if not sep or not label.strip() or not specs.strip():
            raise ValueError(f"--compare expects LABEL=SPEC[,SPEC...], got {text!r}.")
        out[label.strip()] = [s.strip() for s in specs.split(",") if s.strip()]
    return out


def main() -> int:
    from training.sweep import parse_seeds

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=65536, help="frames per run (multiple of 2048)")
    p.add_argument("--seeds", default="0-2")
    p.add_argument("--algorithms", default="mappo,ippo")
    p.add_argument("--episodes", type=int, default=50, help="split episodes scored per run")
    p.add_argument("--start", type=int, default=10, help="first split episode scored (at least every "
                   "compared model's selected_on end, so the episodes are held out)")
    p.add_argument("--compare", action="append", default=[], metavar="LABEL=SPEC[,SPEC...]",
                   help="other policies scored beside them, one group per label (e.g. SB3 runs' best_model.zip)")
    p.add_argument("--out", default="runs/marl_algorithms")
    p.add_argument("--probe", type=int, default=0, help="first a run of this many frames, to measure frames/s")
    p.add_argument("--probe-only", action="store_true")
    p.add_argument("--stop-at", default=None, metavar="HH:MM", help="UTC time by which training must end")
    p.add_argument("--skip-training", action="store_true", help="score the runs already exported in --out")
    p.add_argument("--workers", type=int, default=1, help="benchmark workers")
    args = p.parse_args()
    algorithms = [a.strip() for a in args.algorithms.split(",") if a.strip()]
    if not set(algorithms) <= set(ALGORITHMS) or args.frames % RECIPE["frames-per-batch"]:
        p.error(f"--algorithms from {ALGORITHMS}; --frames a multiple of {RECIPE['frames-per-batch']}.")
    seeds, compare = parse_seeds(args.seeds), parse_compare(args.compare)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import benchmarl
    import torchrl

    header = (f"# BenchMARL MAPPO vs IPPO ({platform.machine()}, {os.cpu_count()} CPUs, python "
              f"{platform.python_version()}, benchmarl {benchmarl.__version__}, torchrl {torchrl.__version__}; "
              f"load average {os.getloadavg()[0]:.2f} at start, {dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M} UTC)")
    print(header, flush=True)
    runs_file = out / "runs.json"
    runs = json.loads(runs_file.read_text()) if runs_file.is_file() else []
    rate = None
    if args.probe:
        r = train("mappo", 99, args.probe, out / "probe", out / "logs", None)
        rate = r["frames_per_s"]
        print(f"probe: {r['frames']} frames in {r['seconds']:.1f} s = {rate:.0f} frames/s (CPU share "
              f"{r['cpu_share']:.2f}, load {r['load_start']:.2f} → {r['load_end']:.2f}); one run of "
              f"{args.frames} frames ≈ {args.frames / rate / 60:.1f} min, {len(seeds) * len(algorithms)} runs ≈ "
              f"{len(seeds) * len(algorithms) * (args.frames / rate + r['process_wall_s'] - r['seconds']) / 60:.0f} min",
              flush=True)
        if args.probe_only:
            return 0
    stopped = []
    if not args.skip_training:
        for seed in seeds:  # seed-major, so a change in the host's load hits both algorithms
            for algo in algorithms:
                folder = out / f"{algo}_seed{seed}"
                if exported_frames(folder) == args.frames:
                    print(f"{folder.name}: exported already, kept", flush=True)
                    continue
                left = seconds_until(args.stop_at)
                need = args.frames / rate if rate else 0.0
                if left is not None and need >= left:
                    print(f"{folder.name}: not started ({need:.0f} s needed, {max(left, 0):.0f} s left before "
                          f"{args.stop_at} UTC)", flush=True)
                    stopped.append(folder.name)
                    continue
                try:
                    r = train(algo, seed, args.frames, folder, out / "logs", left)
                except TimeoutError as exc:
                    print(str(exc), flush=True)
                    stopped.append(folder.name)
                    continue
                rate = r["frames_per_s"]
                runs = [x for x in runs if x.get("name") != folder.name] + [{**r, "name": folder.name}]
                runs_file.write_text(json.dumps(runs, indent=2))
                print(f"{folder.name}: {r['frames']} frames, {r['seconds']:.0f} s, {r['frames_per_s']:.0f} frames/s, "
                      f"CPU share {r['cpu_share']:.2f}, load {r['load_start']:.2f} → {r['load_end']:.2f}", flush=True)
    groups = {}
    for algo in algorithms:
        done = [out / f"{algo}_seed{s}" for s in seeds if exported_frames(out / f"{algo}_seed{s}") == args.frames]
        if done:
            groups[NAMES[algo]] = [f"benchmarl:{f}" for f in done]
    groups.update(compare)
    if not groups:
        print("nothing to score", file=sys.stderr)
        return 1
    scores = score(groups, args.episodes, args.start, out / "benchmark", args.workers)
    order = {f"{a}_seed{s}": i for i, (s, a) in enumerate((s, a) for s in seeds for a in algorithms)}
    runs = sorted([r for r in runs if r.get("name") in order and r.get("frames") == args.frames],
                  key=lambda r: order[r["name"]])
    text = markdown(scores, runs, args.frames, header)
    if stopped:
        text += f"\nNot finished (stopped or not started before --stop-at): {', '.join(stopped)}.\n"
    (out / "marl_algorithms.md").write_text(text)
    (out / "marl_algorithms.json").write_text(json.dumps({"scores": scores, "runs": runs, "frames": args.frames,
                                                          "recipe": RECIPE, "overrides": OVERRIDES,
                                                          "stopped": stopped}, indent=2, default=float))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
