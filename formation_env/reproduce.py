"""The paper's eight experiments (Fig. 4a-7b) with the baseline: figures, GIF and a score table.

``formation-env reproduce --out results`` (the README's run command) writes,
per experiment, ``fig<id>_trajectories.png`` (paper style: every robot's
path, the final formation, the leader filled black, the reference dashed,
obstacles) and ``fig<id>_errors.png`` (distance, orientation and tracking
errors and the minimum clearance over time), then ``scores.md`` /
``scores.csv`` with the metrics of every seed and their targets, and
``fig7b.gif``.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .core import metrics, robot_model
from .registration import make_config

# experiment id → (variant, overrides, caption)
EXPERIMENTS: dict[str, tuple[str, dict, str]] = {
    "4a": ("Aggregation", {}, "material points, J_δ"),
    "4b": ("AggregationAnchored", {}, "material points, agent 1 held still"),
    "5a": ("OrientedAggregation", {"theta_ref": 0.0}, "k_δJ_δ + k_αJ_α, θ_ref = 0"),
    "5b": ("OrientedAggregation", {"theta_ref": math.pi / 2}, "k_δJ_δ + k_αJ_α, θ_ref = π/2"),
    "6a": ("Tracking", {}, "unicycles track a trajectory, k_α = 0"),
    "6b": ("OrientedTracking", {}, "tracking, θ_ref = 3π/4"),
    "7a": ("ObstacleTracking", {}, "tracking beside a Π obstacle, k_α = 0"),
    "7b": ("OrientedObstacleTracking", {}, "tracking beside a Π obstacle, θ_ref = −π/2"),
    # Not in the paper: what SPEC §5 predicts the method does badly.
    "x1": ("BlockedPath", {}, "not in the paper: a wall across the path"),
}
PAPER_EXPERIMENTS = [e for e in EXPERIMENTS if not e.startswith("x")]

DEFAULT_SEEDS = (0, 1, 2, 3, 4)
LAST_WINDOW = 5.0  # [s] the window of "steady state" figures

# Targets of the reproduction, scaled with the horizon in tests.
TARGETS = {
    "final_distance_error": 0.05,  # [m] every experiment
    "orientation_error_deg": 2.0,  # [deg] mean over the last 5 s, where θ_ref is set
    "tracking_rms": 0.3,  # [m] after the first quarter (6a, 6b)
}


@dataclass
class Rollout:
    """One episode of the baseline, recorded every integration step.

    | field | shape | unit |
    |---|---|---|
    | time | (T,) | s |
    | pose | (T, N, 3) | m, rad |
    | command | (T, N, 2) | m/s, rad/s |
    | goal | (T, 2) | m |
    | clearance | (T,) min robot-obstacle distance | m |
    """

    experiment: str
    seed: int
    config: object
    time: np.ndarray
    pose: np.ndarray
    command: np.ndarray
    goal: np.ndarray
    clearance: np.ndarray
    series: dict = field(default_factory=dict)


def run_episode(config, seed: int, policy=None) -> Rollout:
    """Run ``policy`` (default: the paper's controller) for one full episode of ``config``."""
    return run_episodes(config, [seed], policy)[0]


def run_episodes(config, seeds, policy=None) -> list[Rollout]:
    """:func:`run_episode` of each seed, the episodes stepped as the rows of one world
    (per-row generators: each row is the episode of its seed alone, bit for bit); ``policy``
    must act per row (``batch_rows``, as the paper's controller, the default, does)."""
    from baselines import PotentialFieldPolicy

    from .core import FormationWorld, relabel_policy

    seeds = [int(s) for s in seeds]
    B = len(seeds)
    world = FormationWorld(config, B, row_seeds=seeds)
    world.reset()
    policy = policy or PotentialFieldPolicy(config)
    if not getattr(policy, "batch_rows", False) and B > 1:
        raise ValueError("run_episodes needs a policy whose rows are separate episodes (batch_rows); "
                         "run one seed at a time with run_episode.")
    policy.reset()
    T, N = config.max_cycles, config.n_agents
    times, clear = np.empty((T + 1, B)), np.empty((T + 1, B))
    poses, cmds, goals = np.empty((T + 1, B, N, 3)), np.empty((T + 1, B, N, 2)), np.empty((T + 1, B, 2))
    ends, alive = np.full(B, T), np.ones(B, bool)

    def record(k):
        times[k], poses[k], cmds[k], goals[k] = world.time(), world.pose, world.command, world.goal()
        clear[k] = world.sense()["clearance"].min(-1)

    record(0)
    for t in range(1, T + 1):
        action = policy.act_batch(world.observe())
        res = world.step(np.where(alive[:, None, None], action, 0.0) if not alive.all() else action)
        if world.relabelled is not None:
            relabel_policy(policy, world.relabelled)
        record(t)
        ends[alive & res.terminated] = t
        alive &= ~res.terminated
        if not alive.any():
            break
    return [Rollout("", seeds[b], config, times[:ends[b] + 1, b].copy(), poses[:ends[b] + 1, b].copy(),
                    cmds[:ends[b] + 1, b].copy(), goals[:ends[b] + 1, b].copy(), clear[:ends[b] + 1, b].copy())
            for b in range(B)]


def error_series(r: Rollout) -> dict[str, np.ndarray]:
    """Errors over time of a rollout (each (T,))."""
    cfg = r.config
    p = r.pose[..., :2]
    f = cfg.formation
    out = {
        "distance_error": metrics.distance_error(p, f.distances),
        "shape_error": metrics.shape_error(p, f.coords),
        "min_interagent_distance": metrics.min_interagent_distance(p),
        "clearance": r.clearance,
        "max_abs_omega": np.abs(r.command[..., 1]).max(-1),
    }
    if cfg.theta_ref is not None:
        out["orientation_error"] = metrics.orientation_error(p, f.coords, cfg.theta_ref)
    if cfg.trajectory is not None:
        out["tracking_error"] = metrics.tracking_error(p, r.goal)
    return out


def summarize(r: Rollout) -> dict[str, float]:
    """The scalar scores of one rollout (units in the names' table of the README)."""
    cfg = r.config
    s = r.series or error_series(r)
    r.series = s
    dt = cfg.dt
    last = max(1, int(round(LAST_WINDOW / dt)))
    out = {
        "experiment": r.experiment,
        "seed": r.seed,
        "duration_s": float(r.time[-1]),
        "final_distance_error": float(s["distance_error"][-1]),
        "final_shape_error": float(s["shape_error"][-1]),
        "min_interagent_distance": float(s["min_interagent_distance"].min()),
        "steady_abs_omega": float(np.abs(r.command[-last:, :, 1]).mean()) if robot_model(cfg.dynamics).control == "kanayama" else float("nan"),
        "max_abs_omega": float(s["max_abs_omega"].max()) if robot_model(cfg.dynamics).control == "kanayama" else float("nan"),
        "orientation_error_deg": float("nan"),
        "tracking_rms": float("nan"),
        "min_clearance": float(s["clearance"].min()),
        "peak_distance_error_near_obstacle": float("nan"),
        "obstacle_collision": bool(s["clearance"].min() < cfg.robot_radius),
        "first_obstacle_contact_s": float("nan"),
    }
    touching = np.flatnonzero(s["clearance"] < cfg.robot_radius)
    if touching.size:
        out["first_obstacle_contact_s"] = float(r.time[touching[0]])
    if "orientation_error" in s:
        out["orientation_error_deg"] = float(np.degrees(s["orientation_error"][-last:].mean()))
    if "tracking_error" in s:
        q = len(s["tracking_error"]) // 4
        out["tracking_rms"] = float(np.sqrt(np.mean(s["tracking_error"][q:] ** 2)))
    if cfg.obstacles:
        near = s["clearance"] < cfg.gains.delta_io
        if near.any():
            out["peak_distance_error_near_obstacle"] = float(s["distance_error"][near].max())
    return out


def check_targets(row: dict, experiment: str, scale: float = 1.0) -> dict[str, bool]:
    """Which of the issue's targets a summary meets (``scale`` loosens them for short runs)."""
    if experiment not in PAPER_EXPERIMENTS:
        return {}
    ok = {"distance": row["final_distance_error"] <= TARGETS["final_distance_error"] * scale}
    if not math.isnan(row["orientation_error_deg"]):
        ok["orientation"] = row["orientation_error_deg"] <= TARGETS["orientation_error_deg"] * scale
    if experiment in ("6a", "6b"):
        ok["tracking"] = row["tracking_rms"] <= TARGETS["tracking_rms"] * scale
    if experiment in ("7a", "7b"):
        ok["no_obstacle_contact"] = not row["obstacle_collision"]
    return ok


# ----------------------------------------------------------------- figures
def _draw_obstacles(ax, cfg) -> None:
    for ob in cfg.obstacles:
        for line in ob.outline():
            ax.plot(line[:, 0], line[:, 1], color="0.2", lw=3, solid_capstyle="butt")


def plot_trajectories(r: Rollout, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = r.config
    fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=110)
    p = r.pose[..., :2]
    if cfg.trajectory is not None:
        ax.plot(r.goal[:, 0], r.goal[:, 1], "k--", lw=1.2, label="reference")
    _draw_obstacles(ax, cfg)
    for i in range(cfg.n_agents):
        ax.plot(p[:, i, 0], p[:, i, 1], lw=0.9, color="tab:blue" if i else "black", alpha=0.8)
    # The final formation: edges between desired neighbours (δ_ij ≤ the smallest δ · 1.01).
    d = cfg.formation.distances
    unit = d[d > 0].min() * 1.01
    fin = p[-1]
    for i in range(cfg.n_agents):
        for j in range(i + 1, cfg.n_agents):
            if d[i, j] <= unit:
                ax.plot(fin[[i, j], 0], fin[[i, j], 1], color="0.5", lw=0.8)
    ax.scatter(p[0, :, 0], p[0, :, 1], s=25, facecolors="none", edgecolors="0.4", label="start")
    ax.scatter(fin[1:, 0], fin[1:, 1], s=55, facecolors="white", edgecolors="black", zorder=4)
    ax.scatter(fin[:1, 0], fin[:1, 1], s=55, color="black", zorder=5, label="leader")
    ax.set_aspect("equal")
    # Fit the figure to the data so that tall and wide scenes both fill it.
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    ratio = float(np.clip((y1 - y0) / max(x1 - x0, 1e-9), 0.45, 2.2))
    if ratio > 1:
        fig.set_size_inches(1.5 + 5.0 / ratio, 6.4)
    else:
        fig.set_size_inches(6.4, 1.2 + 5.2 * ratio)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=7, frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_errors(r: Rollout, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = r.series or error_series(r)
    fig, axes = plt.subplots(4, 1, figsize=(6.4, 7.0), dpi=110, sharex=True)
    t = r.time
    axes[0].semilogy(t, np.maximum(s["distance_error"], 1e-5))
    axes[0].set_ylabel("distance err. [m]")
    if "orientation_error" in s:
        axes[1].semilogy(t, np.maximum(np.degrees(s["orientation_error"]), 1e-4))
    else:
        axes[1].text(0.5, 0.5, "θ_ref not set", transform=axes[1].transAxes, ha="center", va="center")
    axes[1].set_ylabel("orientation err. [°]")
    if "tracking_error" in s:
        axes[2].plot(t, s["tracking_error"])
    else:
        axes[2].text(0.5, 0.5, "no goal", transform=axes[2].transAxes, ha="center", va="center")
    axes[2].set_ylabel("leader tracking [m]")
    axes[3].plot(t, s["min_interagent_distance"], label="min robot-robot")
    if np.isfinite(s["clearance"]).any():
        axes[3].plot(t, s["clearance"], label="min robot-obstacle")
    axes[3].axhline(r.config.robot_radius, color="r", lw=0.8, ls=":", label="robot radius")
    axes[3].set_ylabel("distance [m]")
    axes[3].set_xlabel("time [s]")
    axes[3].legend(fontsize=7)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ------------------------------------------------------------------ tables
COLUMNS = [
    ("final_distance_error", "final dist. err. [m]", "{:.4f}"),
    ("orientation_error_deg", "orient. err. last 5 s [°]", "{:.2f}"),
    ("tracking_rms", "tracking RMS after 1/4 [m]", "{:.3f}"),
    ("min_clearance", "min clearance [m]", "{:.3f}"),
    ("peak_distance_error_near_obstacle", "peak dist. err. near obstacle [m]", "{:.3f}"),
    ("min_interagent_distance", "min robot-robot [m]", "{:.3f}"),
    ("steady_abs_omega", "mean abs(ω) last 5 s [rad/s]", "{:.2f}"),
    ("max_abs_omega", "max abs(ω) [rad/s]", "{:.1f}"),
    ("first_obstacle_contact_s", "first obstacle contact [s]", "{:.1f}"),
]


def _fmt(v, fmt):
    if isinstance(v, float) and (math.isnan(v) or math.isinf(v)):
        return "–" if math.isnan(v) else "∞"
    return fmt.format(v)


def write_tables(rows: list[dict], out: Path) -> tuple[Path, Path]:
    """``scores.csv`` (every seed) and ``scores.md`` (mean over seeds, worst seed, pass/fail)."""
    keys = list(rows[0].keys())
    csv_path = out / "scores.csv"
    with open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    lines = [
        "| exp. | variant | seeds | " + " | ".join(c[1] for c in COLUMNS) + " | targets met |",
        "|---" * (len(COLUMNS) + 4) + "|",
    ]
    for exp in dict.fromkeys(r["experiment"] for r in rows):
        rs = [r for r in rows if r["experiment"] == exp]
        cells = []
        for key, _, fmt in COLUMNS:
            vals = np.array([r[key] for r in rs], float)
            if np.all(np.isnan(vals)):
                cells.append("–")
            elif key.startswith("min"):
                cells.append(_fmt(float(np.nanmin(vals)), fmt) + " (min)")
            else:
                cells.append(f"{_fmt(float(np.nanmean(vals)), fmt)} (max {_fmt(float(np.nanmax(vals)), fmt)})")
        met = [all(check_targets(r, exp).values()) for r in rs]
        verdict = f"{sum(met)}/{len(met)}" if exp in PAPER_EXPERIMENTS else "n/a"
        lines.append(f"| {exp} | {rs[0]['variant']} | {len(rs)} | " + " | ".join(cells) + f" | {verdict} |")
    md_path = out / "scores.md"
    md_path.write_text(
        "Baseline (the paper's controller) on the paper's experiments: mean over seeds "
        "(worst seed in brackets).\n\n" + "\n".join(lines) + "\n"
    )
    return md_path, csv_path


def reproduce(out: str | Path = "results", n_seeds: int | None = None, horizon_scale: float = 1.0,
              experiments=None, gif: bool = True, verbose: bool = True) -> list[dict]:
    """Run the experiments and write figures, tables and the GIF into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = DEFAULT_SEEDS if n_seeds is None else tuple(range(n_seeds))
    chosen = list(EXPERIMENTS) if not experiments else list(experiments)
    unknown = [e for e in chosen if e not in EXPERIMENTS]
    if unknown:
        raise ValueError(f"Unknown experiment(s) {unknown}; choose from {list(EXPERIMENTS)}.")
    if not 0 < horizon_scale <= 1:
        raise ValueError(f"horizon_scale must be in (0, 1], got {horizon_scale}.")
    rows = []
    for exp in chosen:
        variant, overrides, caption = EXPERIMENTS[exp]
        cfg = make_config(variant, **overrides)
        if horizon_scale != 1.0:
            cfg = cfg.replace(max_cycles=max(10, int(cfg.max_cycles * horizon_scale)))
        for k, (seed, r) in enumerate(zip(seeds, run_episodes(cfg, seeds))):
            r.experiment = exp
            row = {"experiment": exp, "variant": variant, **summarize(r)}
            row.update({f"target_{k_}": v for k_, v in check_targets(row, exp).items()})
            rows.append(row)
            if k == 0:
                title = f"Fig. {exp} (seed {seed})\n{caption}"
                plot_trajectories(r, out / f"fig{exp}_trajectories.png", title)
                plot_errors(r, out / f"fig{exp}_errors.png", title)
            if verbose:
                print(f"[{exp}] seed {seed}: final distance error {row['final_distance_error']:.4f} m, "
                      f"orientation {row['orientation_error_deg']:.2f}°, tracking {row['tracking_rms']:.3f} m, "
                      f"min clearance {row['min_clearance']:.3f} m", flush=True)
    # The table holds only the columns every row has.
    common = [k for k in rows[0] if all(k in r for r in rows)]
    extra = sorted({k for r in rows for k in r} - set(common))
    for r in rows:
        for k in extra:
            r.setdefault(k, "")
    md, csv_path = write_tables(rows, out)
    from ._versions import package_versions

    (out / "scores.json").write_text(
        json.dumps({"package_versions": package_versions(), "rows": rows}, indent=1, default=float)
    )
    if gif and "7b" in chosen:
        from baselines import PotentialFieldPolicy

        from .envs import FormationParallelEnv
        from .rendering import record_episode

        variant, overrides, _ = EXPERIMENTS["7b"]
        cfg = make_config(variant, **overrides)
        if horizon_scale != 1.0:
            cfg = cfg.replace(max_cycles=max(10, int(cfg.max_cycles * horizon_scale)))
        env = FormationParallelEnv(cfg, render_mode="rgb_array")
        record_episode(env, PotentialFieldPolicy(cfg), str(out / "fig7b.gif"), seed=seeds[0],
                       every=max(1, cfg.max_cycles // 150), fps=15)
        env.close()
    if verbose:
        print(md.read_text())
        print(f"wrote {out}/")
    return rows
