"""Reference scores of the baseline on every variant's split (``benchmarks/reference_scores.json``).

Regenerate with one command (from the repository root)::

    python benchmarks/make_reference_scores.py            # or: formation-env benchmark --reference

The JSON holds, per variant, the aggregate of every metric and each
episode's metrics, at the variant's full horizon. ``tests/benchmark``
re-runs a few of these episodes and compares them to a tight tolerance, so a
change in the env's or the baseline's behaviour is noticed; after an
intended change, regenerate the file and commit it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from .api import benchmark
from .episode import METRIC_UNITS
from .report import clean_json, fmt
from .splits import SPLIT_SIZE

REFERENCE_TABLE = ("success", "final_shape_error", "mean_distance_error", "settling_time",
                   "mean_tracking_error", "agent_collisions", "obstacle_collisions", "min_clearance",
                   "control_effort")
COMMAND = "python benchmarks/make_reference_scores.py"


def default_path() -> Path:
    return Path(__file__).resolve().parents[2] / "benchmarks" / "reference_scores.json"


def make_reference(path=None, episodes: int = SPLIT_SIZE, variants="all", workers=None,
                   progress: bool = True, merge: bool = False) -> dict:
    """Run the baseline on the first ``episodes`` of each variant's split and write the JSON.

    With ``merge`` the other variants' rows of the existing file are kept (in registration
    order) and only ``variants`` are run again; a variant whose episode count differs from
    the file's ``episodes_per_variant`` records its own (``episodes`` of its row), e.g. the
    10 episodes of ``HugeSwarm``.
    """
    from ..variants import VARIANTS

    path = Path(path) if path is not None else default_path()
    old = load_reference(path) if merge else None
    res = benchmark("baseline", variants=variants, episodes=episodes, workers=workers,
                    progress=progress)
    data = {
        "description": "Scores of the paper's controller ('baseline') on the evaluation split of "
                       "every variant, full horizon. Regenerate with the command below.",
        "command": COMMAND,
        "version": res.settings["version"],
        "package_versions": res.settings["package_versions"],
        "episodes_per_variant": int(episodes),
        "split_size": SPLIT_SIZE,
        "shape_tol": res.settings["shape_tol"],
        "orientation_tol": res.settings["orientation_tol"],
        "metric_units": METRIC_UNITS,
        "variants": {},
    }
    for v in res.variants:
        data["variants"][v] = {
            "max_cycles": res.settings["max_cycles"][v],
            "summary": res.summary[("baseline", v)],
            "episodes": [{"index": e.index, "seed": str(e.seed), "metrics": e.metrics}
                         for e in res.episodes if e.variant == v],
        }
    data = clean_json(data)
    if old is not None:
        for row in data["variants"].values():
            if int(episodes) != old["episodes_per_variant"]:
                row["episodes_per_variant"] = int(episodes)
        rows = {**old["variants"], **data["variants"]}
        data = {**old, "variants": {v: rows[v] for v in VARIANTS if v in rows}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1) + "\n")
    path.with_suffix(".md").write_text(reference_table(data) + "\n")
    return data


def load_reference(path=None) -> dict:
    path = Path(path) if path is not None else default_path()
    if not path.is_file():
        raise ValueError(f"No reference scores at {path}; create them with `{COMMAND}`.")
    return json.loads(path.read_text())


def reference_table(data: dict) -> str:
    """The README table: one row per variant, mean [95 % CI] of the headline metrics."""
    def cell(s):
        if s["n"] == 0 or s["mean"] is None:
            return "—"
        return f"{fmt(s['mean'], 3)} [{fmt(s['ci_low'], 3)}, {fmt(s['ci_high'], 3)}]"

    units = data["metric_units"]
    own = [f"{v} {d['episodes_per_variant']}" for v, d in data["variants"].items()
           if "episodes_per_variant" in d]
    fewer = f" (but: {', '.join(own)})" if own else ""
    lines = [
        f"Baseline (the paper's controller) on the first {data['episodes_per_variant']} episodes of each "
        f"variant's split{fewer} (v{data['version']}), full horizon; mean [95 % bootstrap CI]. "
        f"Regenerate: `{data['command']}`.",
        "",
        "| variant | " + " | ".join(f"{m} [{units[m]}]" for m in REFERENCE_TABLE) + " |",
        "|---|" + "---|" * len(REFERENCE_TABLE),
    ]
    for v, d in data["variants"].items():
        lines.append(f"| {v} | " + " | ".join(cell(d["summary"][m]) for m in REFERENCE_TABLE) + " |")
    return "\n".join(lines)


def compare_with_reference(results, data: dict, rtol: float = 0.0, atol: float = 0.0) -> list[str]:
    """Mismatches between re-run episodes (EpisodeResults of the baseline) and the stored ones.

    Exact by default: the step, the baseline and the metrics give the same bits on every
    x86-64 host (the docs' benchmark page says what is promised), and JSON keeps every
    float64 exactly.
    """
    problems = []
    for e in results:
        stored = data["variants"].get(e.variant)
        if stored is None:
            problems.append(f"{e.variant}: not in the reference file")
            continue
        eps = {x["index"]: x for x in stored["episodes"]}
        if e.index not in eps:
            problems.append(f"{e.variant} episode {e.index}: not in the reference file")
            continue
        ref = eps[e.index]
        if ref["seed"] != str(e.seed):
            problems.append(f"{e.variant} episode {e.index}: seed {e.seed} != stored {ref['seed']}")
        for m, v in e.metrics.items():
            if m not in ref["metrics"]:
                continue  # a metric added after the file was made (e.g. invalid_actions)
            r = ref["metrics"].get(m)
            r = math.nan if r is None else float(r)
            if math.isnan(v) and math.isnan(r):
                continue
            if math.isnan(v) or math.isnan(r) or abs(v - r) > atol + rtol * abs(r):
                problems.append(f"{e.variant} episode {e.index}: {m} = {v!r}, stored {r!r}")
    return problems
