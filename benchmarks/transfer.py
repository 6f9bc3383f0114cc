"""Transfer across N: trained runs scored at their training N and at N = 200.

A run of ``training/configs/residual_ds_swarm_transfer.yaml`` trains on
LargeSwarm's scene at ``n_agents: 24`` (its sidecar records the settings). This
script scores each run's model with the benchmark (:func:`formation_env.benchmark.benchmark`,
the numbers ``formation-env benchmark`` gives) twice, without retraining:

| settings | rows |
|---|---|
| the model's recorded ones (training N, decisions of 0.05 s, 1200 decisions) | each model, ``swarm_policy`` (the residual's base) |
| the same with ``n_agents`` = ``--n`` (200: LargeSwarm's own team) | the same |

on the split episodes after those that selected the model (``--start``,
default: the sidecar's ``selected_on`` end, so held out), ``--episodes`` of them
(default 10, to keep N = 200 affordable). Reported per row:

| column | meaning |
|---|---|
| final distance error [m] | the benchmark's ``final_distance_error``: mean over the graph's edges of abs(d_ij − δ_ij) at the episode's end, averaged over episodes |
| collisions / robot | the benchmark's ``agent_collisions`` (contact onsets between robot pairs per episode) / N |
| ratio | value at N = ``--n`` / value at the training N |

The issue's target for a learned policy: distance-error ratio ≤ 2 and its
collisions per robot at N = 200 no higher than at its training N.

    python benchmarks/transfer.py runs/xfer_s0 runs/xfer_s1 runs/xfer_s2 --json results/transfer.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

BASE = "baselines.potential_field:swarm_policy"


def run_model(run: str | Path, model: str = "best_model.zip") -> Path:
    """The model zip of a run directory (or a zip given directly)."""
    p = Path(run)
    path = p if p.suffix == ".zip" else p / model
    if not path.is_file():
        hint = (" (a run writes best_model.zip only for an evaluation that met its best_constraints; "
                "--model final_model.zip scores the last one)" if p.is_dir() and model == "best_model.zip" else "")
        raise ValueError(f"No model {str(path)!r}; pass a run directory of formation-train (with {model}) "
                         f"or a model zip{hint}.")
    return path


def recorded(path: Path) -> dict:
    """The settings a model's sidecar records (ValueError if it records none)."""
    from formation_env.benchmark.sb3 import read_sidecar

    st = read_sidecar(path).get("settings")
    if not isinstance(st, dict) or "variant" not in st:
        raise ValueError(f"{path} records no settings in its sidecar; train it with formation-train.")
    return st


def _scores(result, label: str, variant: str, n: int) -> dict:
    fde = result.value(label, variant, "final_distance_error")
    coll = result.value(label, variant, "agent_collisions")
    return {"final_distance_error": fde, "collisions_per_robot": coll / n, "agent_collisions": coll,
            "success": result.value(label, variant, "success"), "n_agents": n}


def transfer(runs: list, n: int = 200, episodes: int = 10, start: int | None = None,
             model: str = "best_model.zip") -> dict:
    """Score the runs' models and ``swarm_policy`` at the training N and at ``n`` (see the module docs)."""
    from formation_env.benchmark import benchmark
    from formation_env.registration import make_config

    if isinstance(n, bool) or not isinstance(n, int) or n < 4:
        raise ValueError(f"--n must be an integer >= 4 (the evaluation team size), got {n!r}.")
    paths = [run_model(r, model) for r in runs]
    if not paths:
        raise ValueError("Give at least one run directory or model zip.")
    sts = [recorded(p) for p in paths]
    if any(json.dumps(s.get("overrides"), sort_keys=True) != json.dumps(sts[0].get("overrides"), sort_keys=True)
           or s["variant"] != sts[0]["variant"] for s in sts):
        raise ValueError("The models record different settings; score runs of one recipe together.")
    variant, overrides = sts[0]["variant"], dict(sts[0].get("overrides") or {})
    n_train = make_config(variant, **overrides).n_agents
    if start is None:
        start = max(int((s.get("selected_on") or [0, 0])[1]) for s in sts)
    specs = [str(p) for p in paths] + [BASE]
    out = {"variant": variant, "overrides": overrides, "episodes": [start, start + episodes - 1],
           "n_train": n_train, "n_eval": n, "runs": [str(p) for p in paths], "rows": {}}
    for key, sets in (("train", {}), ("eval", {"n_agents": n})):
        t0 = time.perf_counter()
        res = benchmark(specs, variants=variant, episodes=episodes, start=start, workers=1, progress=False,
                        settings=sets)
        size = n_train if key == "train" else n
        cfg = make_config(variant, **{**overrides, **sets})
        out.setdefault("decision_dt", float(cfg.decision_dt))
        out.setdefault("max_cycles", int(cfg.max_cycles))
        out[f"wall_s_{key}"] = round(time.perf_counter() - t0, 1)
        labels = list(res.policies)  # row labels, in the order of specs
        for spec, label in zip(specs, labels):
            name = "swarm_policy" if spec == BASE else spec
            out["rows"].setdefault(name, {})[key] = _scores(res, label, variant, size)
    for row in out["rows"].values():
        row["ratio"] = {m: _ratio(row["eval"][m], row["train"][m])
                        for m in ("final_distance_error", "collisions_per_robot")}
        row["target_met"] = bool(row["ratio"]["final_distance_error"] <= 2.0
                                 and row["eval"]["collisions_per_robot"] <= row["train"]["collisions_per_robot"])
    return out


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else (math.nan if a > 0 or math.isnan(a) else 1.0)


def markdown(out: dict) -> str:
    """The table of :func:`transfer`'s result."""
    nt, ne = out["n_train"], out["n_eval"]
    a, b = out["episodes"]
    lines = [f"{out['variant']} scene, decisions every {out['decision_dt']:g} s, {out['max_cycles']} decisions, "
             f"split episodes {a}-{b} ({b - a + 1}), N = {nt} (training) and N = {ne}", "",
             f"| policy | final distance error N={nt} [m] | N={ne} [m] | ratio | collisions / robot N={nt} | "
             f"N={ne} | ratio | target met |",
             "|---|---|---|---|---|---|---|---|"]
    for name, row in out["rows"].items():
        t, e, r = row["train"], row["eval"], row["ratio"]
        lines.append(f"| {name} | {t['final_distance_error']:.4f} | {e['final_distance_error']:.4f} | "
                     f"{r['final_distance_error']:.2f} | {t['collisions_per_robot']:.3f} | "
                     f"{e['collisions_per_robot']:.3f} | {r['collisions_per_robot']:.2f} | "
                     f"{'yes' if row['target_met'] else 'no'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python benchmarks/transfer.py", description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="run directories of formation-train (or model zips)")
    p.add_argument("--model", default="best_model.zip", help="model file in each run (default best_model.zip)")
    p.add_argument("--n", type=int, default=200, help="evaluation team size (default 200, LargeSwarm's)")
    p.add_argument("--episodes", type=int, default=10, help="split episodes per row (default 10)")
    p.add_argument("--start", type=int, default=None,
                   help="first split episode (default: the end of the sidecars' selected_on, held out)")
    p.add_argument("--json", help="also write the result as JSON here")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    args = p.parse_args(argv)
    import torch

    from formation_env.cli import run_reporting_errors

    torch.set_num_threads(1)

    def run() -> int:
        out = transfer(args.runs, args.n, args.episodes, args.start, args.model)
        print(markdown(out))
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=2))
        return 0

    return run_reporting_errors("transfer", args.debug, run)


if __name__ == "__main__":
    raise SystemExit(main())
