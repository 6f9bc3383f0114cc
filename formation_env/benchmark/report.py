"""Benchmark output: Markdown and CSV tables, per-episode JSON, plots, trajectories and replays.

``write_all(result, out)`` writes

| file | contents |
|---|---|
| ``summary.md`` | headline table (variant × policy), the settings of every row (decision interval, horizon, split, episodes, settings, trained at, held out, compared with), warnings for rows at unequal settings and, per variant, every metric with its 95 % CI and the ratio to the reference row at the same settings |
| ``summary.csv`` | one row per (policy, variant, metric): mean, std, ci_low, ci_high, n, ratio, and the row's settings columns |
| ``episodes.json`` | the settings (``rows``: per row and variant), and every episode's metrics and settings (NaN written as null) |
| ``plots/<metric>.png`` | a bar chart per metric: variants on x, one bar per policy, 95 % CI whiskers |
| ``plots/curves_<variant>.png`` | errors over time: mean per policy, 10-90 % band over episodes |
| ``trajectories/<policy>/<variant>/episode_<k>.npz`` | the episode's arrays (see :func:`save_trajectory`) |
| ``gifs/<policy>_<variant>_<k>.gif`` | replays of the first ``render`` episodes |
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .._atomic import atomic_write, atomic_write_text
from .._gc import old_objects_frozen
from ..core import FormationWorld
from ..registration import make_config
from ..rendering import Renderer, save_animation
from .episode import ARRIVAL_TOL, CURVES, METRIC_UNITS, METRICS

HEADLINE = ("success", "final_shape_error", "mean_distance_error", "settling_time",
            "agent_collisions", "obstacle_collisions", "min_clearance", "control_effort", "return",
            "invalid_actions")


# ------------------------------------------------------------ trajectories
def save_trajectory(path, episode, overrides: dict | None = None) -> str:
    """Write ``episode.trajectory`` plus what is needed to rebuild its config (npz, atomically)."""
    meta = {"variant": episode.variant, "policy": episode.policy, "index": episode.index,
            "seed": str(episode.seed), "overrides": overrides or {}}
    arrays = dict(episode.trajectory, meta=np.array(json.dumps(meta)))
    # Stored, not deflated: the float32 tracks shrink by about 12 % under zlib, which costs ~25 times
    # the writing (30 ms against 1.2 ms for a 6-robot, 60 s episode).
    return str(atomic_write(path, lambda tmp: np.savez(tmp, **arrays)))


def load_trajectory(path) -> tuple[dict, dict]:
    """(meta, arrays) of a saved episode."""
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        arrays = {k: z[k] for k in z.files if k != "meta"}
    return meta, arrays


def replay_episode(path, out_path, n_frames: int = 60, fps: int = 20) -> str:
    """Render a saved episode (npz) to a GIF/MP4 with :class:`formation_env.rendering.Renderer`.

    The world is rebuilt from the variant's config and the saved obstacles,
    failures and poses; about ``n_frames`` frames evenly spaced in time.
    """
    meta, a = load_trajectory(path)
    cfg = make_config(meta["variant"], **meta["overrides"])
    world = FormationWorld(cfg, 1, seed=0)
    world.reset()
    world.set_state(parts=a["parts"][None], part_mask=a["part_mask"][None],
                    appear_step=a["appear_step"][None], fail_step=a["fail_step"][None])
    pose = a["pose"].astype(float)
    renderer = Renderer(cfg)
    every = max(1, len(pose) // max(1, n_frames))
    frames = []
    for t in range(len(pose)):
        if "robots" in a:  # re-assigned slots: each slot's failure step is its robot's
            world.set_state(fail_step=a["fail_step"][a["robots"][t]][None])
        world.set_state(pose=pose[t][None], steps=[t * cfg.substeps])
        if t == 0:
            renderer.reset(world)
        else:
            renderer.record(world)
        if t % every == 0 or t == len(pose) - 1:
            frames.append(renderer.draw(world))
    renderer.close()
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    return save_animation(frames, str(out_path), fps)


# ------------------------------------------------------------------ tables
def fmt(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if x == 0:
        return "0"
    if abs(x) >= 1000 or abs(x) < 1e-3:
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def _cell(s: dict) -> str:
    if s["n"] == 0:
        return "—"
    return f"{fmt(s['mean'])} [{fmt(s['ci_low'])}, {fmt(s['ci_high'])}]"


def markdown_report(result) -> str:
    """The Markdown tables of a :class:`~formation_env.benchmark.api.BenchmarkResult`."""
    st = result.settings
    lines = [
        "# Benchmark results",
        "",
        f"{st['episodes']} episodes per variant (the first of each variant's split, version "
        f"v{st['version']}); success: final shape error ≤ {st['shape_tol']} m"
        f" (and orientation error ≤ {math.degrees(st['orientation_tol']):.3g}° when θ_ref is set),"
        f" with a goal the leader within {ARRIVAL_TOL} m of it at the end,"
        " no collision, stayed in the arena. Cells: mean [95 % bootstrap CI].",
        "",
        "## Headline",
        "",
        "| variant | policy | " + " | ".join(HEADLINE) + " |",
        "|---|---|" + "---|" * len(HEADLINE),
    ]
    marked = {(p, v) for p, v, _ in result.warnings}
    for v in result.variants:
        for p in result.policies:
            s = result.summary[(p, v)]
            name = f"{p} ⚠" if (p, v) in marked else p
            lines.append(f"| {v} | {name} | " + " | ".join(_cell(s[m]) for m in HEADLINE) + " |")
    lines += _settings_section(result)
    invalid = getattr(result, "invalid", [])
    if invalid:
        lines += ["", "## Invalid actions", "",
                  "These episodes were stopped at a non-finite (NaN or ±inf) action and count as failures "
                  "(`invalid_actions`: robots with such an action).", "",
                  "| policy | variant | episodes stopped | of | episode indices |", "|---|---|---|---|---|"]
        for p in result.policies:
            for v in result.variants:
                idx = [i for (q, w, i, _) in invalid if q == p and w == v]
                if idx:
                    n = result.summary[(p, v)]["invalid_actions"]["n"]
                    lines.append(f"| {p} | {v} | {len(idx)} | {n} | {', '.join(map(str, idx))} |")
    multi = len(result.policies) > 1
    for v in result.variants:
        lines += ["", f"## {v}", ""]
        head = "| metric | unit | " + " | ".join(result.policies)
        sep = "|---|---|" + "---|" * len(result.policies)
        if multi:
            others = [p for p in result.policies if result.reference_of(p, v) != p]
            head += " | " + " | ".join(f"{p} / {result.reference_of(p, v) or '(none)'}" for p in others)
            sep += "---|" * len(others)
        lines += [head + " |", sep]
        for m in result.metric_names:
            row = f"| {m} | {METRIC_UNITS[m]} | " + " | ".join(
                _cell(result.summary[(p, v)][m]) + f" ± {fmt(result.summary[(p, v)][m]['std'], 2)} sd"
                if result.summary[(p, v)][m]["n"] else "—" for p in result.policies)
            if multi:
                row += " | " + " | ".join(fmt(result.ratio_to_reference(p, v, m), 3) for p in others)
            lines.append(row + " |")
    return "\n".join(lines) + "\n"


ROW_COLUMNS = ("decision_dt", "max_cycles", "horizon_s", "split", "episodes", "settings", "trained_at",
               "settings_match", "held_out", "compared_with", "warnings")


def row_columns(result, policy: str, variant: str) -> dict:
    """The settings columns of a row (what :func:`~.settings.row_info` states), as text."""
    r = result.row(policy, variant)
    if not r:
        return {c: "" for c in ROW_COLUMNS}
    tr = r.get("trained")
    trained = "—" if tr is None else f"{tr.get('variant') or '?'}, " + (
        ", ".join(f"{k}={v}" for k, v in sorted((tr.get("overrides") or {}).items())) or "the variant's settings")
    if tr is not None and tr.get("selected_on"):
        a, b = tr["selected_on"]
        trained += f"; selected on episodes {a}-{b - 1}"
    flag = {None: "", True: "yes", False: "no"}
    return {"decision_dt": f"{r['decision_dt']:g}", "max_cycles": str(r["max_cycles"]),
            "horizon_s": f"{r['horizon_s']:g}", "split": r["split"],
            "episodes": f"{r['episodes'][0]}-{r['episodes'][1]}", "settings": r["settings"],
            "trained_at": trained, "settings_match": flag[r["settings_match"]], "held_out": flag[r["held_out"]],
            "compared_with": r["reference"] or "(none)", "warnings": "; ".join(r["warnings"])}


def _settings_section(result) -> list[str]:
    lines = ["", "## Settings per row", "",
             "| policy | variant | decision interval [s] | horizon [decisions] | horizon [s] | split | episodes "
             "| settings | trained at | held out | compared with |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for v in result.variants:
        for p in result.policies:
            c = row_columns(result, p, v)
            lines.append(f"| {p} | {v} | {c['decision_dt']} | {c['max_cycles']} | {c['horizon_s']} | {c['split']} "
                         f"| {c['episodes']} | {c['settings']} | {c['trained_at']} | {c['held_out'] or '—'} "
                         f"| {c['compared_with']} |")
    warnings = result.warnings
    if warnings:
        lines += ["", "## ⚠ Unequal settings", "",
                  "These rows are not scored at their model's recorded settings, or not on held-out episodes, "
                  "or have no reference at the same settings; read their numbers and ratios with that in mind.", ""]
        lines += [f"- {p} on {v}: {w}" for p, v, w in warnings]
    return lines


def write_csv(result, path) -> str:
    atomic_write(path, lambda tmp: _write_csv(result, tmp))
    return str(path)


def _write_csv(result, path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "variant", "metric", "unit", "mean", "std", "ci_low", "ci_high", "n",
                    "ratio_to_reference", *ROW_COLUMNS])
        for v in result.variants:
            for p in result.policies:
                cols = list(row_columns(result, p, v).values())
                for m in result.metric_names:
                    s = result.summary[(p, v)][m]
                    w.writerow([p, v, m, METRIC_UNITS[m], s["mean"], s["std"], s["ci_low"], s["ci_high"],
                                s["n"], result.ratio_to_reference(p, v, m), *cols])


def clean_json(x):
    if isinstance(x, float):
        return None if not math.isfinite(x) else x
    if isinstance(x, dict):
        return {str(k): clean_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean_json(v) for v in x]
    if isinstance(x, np.generic):
        return clean_json(x.item())
    return x


def episodes_json(result) -> dict:
    return clean_json({
        "settings": result.settings,
        "policies": result.policies,
        "variants": result.variants,
        "metric_units": METRIC_UNITS,
        "episodes": [
            {"policy": e.policy, "variant": e.variant, "index": e.index, "seed": str(e.seed),
             "settings": result.row(e.policy, e.variant).get("overrides"), "metrics": e.metrics,
             "trajectory": f"trajectories/{e.policy}/{e.variant}/episode_{e.index:04d}.npz"}
            for e in result.episodes
        ],
    })


# ------------------------------------------------------------------- plots
def _margins(fig, left: float, right: float, bottom: float, top: float, wspace: float = 0.2) -> None:
    """Fixed margins [in] around the axes (``tight_layout`` would draw every figure twice)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h, wspace=wspace)


def _bar_jobs(result, out_dir: Path) -> list[tuple]:
    """One job per metric with any value: what :func:`draw_figure` needs to draw its bars."""
    jobs = []
    V, P = result.variants, result.policies
    for m in METRICS:
        if all(result.summary[(p, v)][m]["n"] == 0 for p in P for v in V):
            continue
        means, errs = [], []
        for p in P:
            s = [result.summary[(p, v)][m] for v in V]
            mean = np.array([q["mean"] for q in s])
            means.append(mean)
            errs.append(np.array([[q["mean"] - q["ci_low"] for q in s], [q["ci_high"] - q["mean"] for q in s]]))
        jobs.append(("bars", str(out_dir / f"{m}.png"), m, list(V), list(P), means, errs))
    return jobs


def _curve_jobs(result, out_dir: Path) -> list[tuple]:
    """One job per variant with a finite curve: the time axes, means and 10-90 % bands to draw."""
    jobs = []
    units = {"distance_error": "m", "shape_error": "m", "orientation_error": "rad", "tracking_error": "m"}
    for v in result.variants:
        eps = [e for e in result.episodes if e.variant == v]
        names = [c for c in CURVES if any(np.isfinite(e.curves[c]).any() for e in eps)]
        if not names:
            continue
        panels = []
        for c in names:
            lines = []
            for p in result.policies:
                mine = [e for e in eps if e.policy == p]
                if not mine:
                    continue
                Y = np.stack([e.curves[c] for e in mine]).astype(float)
                ok = np.isfinite(Y).any(0)
                if not ok.any():
                    continue
                t = np.arange(Y.shape[1]) * mine[0].curve_stride * result_dt(result, v, p)
                # Every kept column has a finite value, so these raise no all-NaN warnings.
                lo, hi = nan_percentiles(Y[:, ok], (10, 90))
                lines.append((p, t[ok], np.nanmean(Y[:, ok], 0), lo, hi))
            panels.append((c, units[c], lines))
        jobs.append(("curves", str(out_dir / f"curves_{v}.png"), v, panels))
    return jobs


def draw_figure(job: tuple) -> str:
    """Draw one job of :func:`_bar_jobs` or :func:`_curve_jobs` to its PNG; returns the path
    (a pure function of the job: the benchmark's worker processes draw them side by side)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    kind, path = job[0], job[1]
    if kind == "bars":
        _, _, m, V, P, means, errs = job
        x = np.arange(len(V))
        width = 0.8 / len(P)
        fig = Figure(figsize=(max(5.0, 0.9 * len(V) + 2), 3.6), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        for i, (p, mean, err) in enumerate(zip(P, means, errs)):
            ax.bar(x + (i - (len(P) - 1) / 2) * width, np.nan_to_num(mean), width,
                   yerr=np.nan_to_num(err), capsize=2, label=p)
        ax.set_xticks(x, V, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(f"{m} [{METRIC_UNITS[m]}]")
        ax.grid(True, axis="y", alpha=0.3)
        if len(P) > 1:
            ax.legend(fontsize=8)
        _margins(fig, left=0.75, right=0.15, bottom=1.25, top=0.15)
    else:
        _, _, v, panels = job
        fig = Figure(figsize=(4.0 * len(panels), 3.2), dpi=100)
        FigureCanvasAgg(fig)
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for ax, (c, unit, lines) in zip(axes, panels):
            for p, t, mean, lo, hi in lines:
                (line,) = ax.plot(t, mean, lw=1.2, label=p)
                ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
            ax.set_title(c.replace("_", " "), fontsize=9)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(unit)
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.suptitle(v, fontsize=10)
        _margins(fig, left=0.6, right=0.15, bottom=0.5, top=0.55, wspace=0.3)
    fig.savefig(path)
    return path


def _draw_frozen(job: tuple) -> str:
    """:func:`draw_figure` with the objects alive before it out of the collector's passes
    (:func:`~formation_env._gc.old_objects_frozen`: a figure's thousands of artists trigger
    full collections that would walk every object of a process that has imported torch)."""
    with old_objects_frozen():
        return draw_figure(job)


def _draw_all(jobs: list[tuple], pool=None) -> list[str]:
    """The jobs drawn in this process, or by ``pool`` (a ``multiprocessing`` pool) side by side."""
    if pool is not None and len(jobs) > 1:
        from .pools import wait, worker_pids

        pids = worker_pids(pool)
        return wait(pool.map_async(_draw_frozen, jobs, chunksize=1), pool, pids)
    return [_draw_frozen(j) for j in jobs]


def plot_bars(result, out_dir, pool=None) -> list[str]:
    """One grouped bar chart per metric (mean, 95 % CI whiskers)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return _draw_all(_bar_jobs(result, out_dir), pool)


def nan_percentiles(Y: np.ndarray, qs) -> np.ndarray:
    """``np.nanpercentile(Y, qs, axis=0)`` (linear interpolation) for ``Y`` (E, T) whose every
    column has a value that is not NaN, from one sort (numpy's takes a Python loop over the columns
    as soon as one holds a NaN: about 0.1 s per curve of 50 one-minute episodes)."""
    S = np.sort(Y, axis=0)  # NaN last
    cols = np.arange(S.shape[1])
    top = (~np.isnan(S)).sum(0) - 1  # index of each column's largest value that is not NaN
    out = []
    with np.errstate(invalid="ignore"):  # inf - inf where a column holds ±inf: NaN, as numpy gives
        for q in qs:
            pos = top * (q / 100.0)
            lo = np.floor(pos).astype(np.intp)
            hi = np.minimum(lo + 1, top)
            a, b, t = S[lo, cols], S[hi, cols], pos - lo
            out.append(np.where(t >= 0.5, b - (b - a) * (1 - t), a + (b - a) * t))  # numpy's _lerp
    return np.array(out)


def plot_curves(result, out_dir, pool=None) -> list[str]:
    """Per variant, the errors over time: mean per policy and the 10-90 % band over episodes."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return _draw_all(_curve_jobs(result, out_dir), pool)


def result_dt(result, variant: str, policy: str) -> float:
    """The decision interval [s] of a row (the variant's own when the row states none)."""
    row = result.row(policy, variant)
    return float(row["decision_dt"]) if row else make_config(variant).decision_dt


def write_all(result, out, render: int = 0, pool=None) -> dict:
    """Write every output file under ``out``; returns {kind: path or list of paths}. ``pool``
    (a ``multiprocessing`` pool, e.g. the benchmark's workers) draws the plots side by side."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    atomic_write_text(out / "summary.md", markdown_report(result))
    paths["markdown"] = str(out / "summary.md")
    paths["csv"] = write_csv(result, out / "summary.csv")
    atomic_write_text(out / "episodes.json", json.dumps(episodes_json(result), indent=1))
    paths["json"] = str(out / "episodes.json")
    (out / "plots").mkdir(parents=True, exist_ok=True)
    bars, curves = _bar_jobs(result, out / "plots"), _curve_jobs(result, out / "plots")
    # One map, the costlier curve figures first: the two kinds share the pool's processes.
    drawn = _draw_all(curves + bars, pool)
    paths["curves"], paths["bars"] = drawn[:len(curves)], drawn[len(curves):]
    gifs = []
    for p in result.policies:
        for v in result.variants:
            first = int(result.settings.get("start", 0))
            for k in range(first, first + min(int(render), result.settings["episodes"])):
                npz = out / "trajectories" / p / v / f"episode_{k:04d}.npz"
                if npz.is_file():
                    gifs.append(replay_episode(npz, out / "gifs" / f"{p}_{v}_{k}.gif"))
    paths["gifs"] = gifs
    return paths
