"""Generate the documentation's variant pages and gallery from the registry.

    python docs/gen/pages.py          # writes docs/variants/<Name>.md and docs/variants/index.md
    python docs/gen/pages.py --check  # exit 1 if a committed page is stale (make test runs this)

Each page is made from the variant's frozen config: its id, picture, spaces (the
observation layout's field table), reward terms with this variant's weights, episode
end, main settings and version history. Nothing here is written by hand.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from formation_env.core import FormationWorld  # noqa: E402
from formation_env.core.rewards import REWARD_TERMS  # noqa: E402
from formation_env.variants import PAPER_VARIANTS, VARIANTS, env_id, make_config  # noqa: E402

OUT = ROOT / "docs" / "variants"

# What changed when, per variant (the id's version history). Every id is at v0: its
# trajectory, layout and metrics changed in place (no id was bumped), as dated here.
HISTORY_ALL = [
    "2026-12-24: sin, cos and atan2 computed the same way on every host (each split episode's "
    "numbers changed, mostly in the last digits, more where a contact came or went: NarrowGap's "
    "baseline success 0.02 → 0; the reference scores were regenerated).",
]
# Variants with a goal: what the benchmark calls a success changed (the env did not).
HISTORY_GOAL = [
    "2026-12-24: the benchmark's success also asks that the fleet arrived: the leader's final "
    "tracking error ≤ 0.5 m (a fleet stopped in formation before a wall was a success); the "
    "reference scores were regenerated.",
]
HISTORY = {
    "HugeSwarm": ["2026-12-15: horizon 120 s → 180 s (18000 decisions)."],
    "BlockedPath": [],
}
ADDED = {name: "2026-12-24" for name in ("UnlabelledAggregation", "UnlabelledSwarm", "UnlabelledLargeSwarm",
                                          "UnlabelledHugeSwarm")}


def _fmt(x) -> str:
    if isinstance(x, float):
        if math.isfinite(x) and x == int(x) and abs(x) < 1e6:
            return str(int(x)) if abs(x) >= 1 or x == 0 else f"{x:g}"
        return f"{x:.4g}"
    return str(x)


def variant_page(name: str) -> str:
    cfg = make_config(name)
    world = FormationWorld(cfg, 1)
    lay = world.layout
    factory = VARIANTS[name]
    doc = (factory.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
    image = OUT / f"{name}.png"
    lines = [f"# {name}", "", f"`{env_id(name)}`" + (" · one of the paper's experiments" if name in PAPER_VARIANTS else ""), ""]
    if doc:
        lines += [doc, ""]
    if image.is_file():
        lines += [f"![{name} after a full baseline rollout (seed 0)]({name}.png)", ""]
    lines += [
        "```python",
        "import formation_env, pettingzoo, gymnasium",
        f'env = pettingzoo.make("parallel", "{env_id(name)}")   # the ParallelEnv',
        f'genv = gymnasium.make("{env_id(name)}")               # joint observation and action',
        "```",
        "",
        "## Robots, time and episode end",
        "",
        "| setting | value |",
        "|---|---|",
        f"| robots N | {cfg.n_agents} ({cfg.dynamics}) |",
        f"| formation | {cfg.formation.name} ({'complete graph' if cfg.formation.complete else 'sparse rigid graph'}) |",
        f"| decision interval | {_fmt(cfg.decision_dt)} s ({cfg.substeps} × Δt = {_fmt(cfg.dt)} s) |",
        f"| horizon | {cfg.max_cycles} decisions ({_fmt(cfg.max_cycles * cfg.decision_dt)} s): truncated |",
        f"| terminated | a robot leaves the arena (±{_fmt(cfg.arena_half_size)} m){'; any contact' if cfg.terminate_on_collision else ''} |",
        f"| θ_ref | {'not controlled' if cfg.theta_ref is None else f'{cfg.theta_ref:.4g} rad'} |",
        f"| obstacles | {len(cfg.obstacles)} static" + (f", {cfg.random_obstacles} appearing at random" if cfg.random_obstacles else "") + " |",
        f"| goal | {type(cfg.trajectory).__name__ if cfg.trajectory is not None else 'none (no leader goal)'} |",
        f"| sensor noise, actuator noise, dropout | {_fmt(cfg.sensor_noise)} m, {_fmt(cfg.actuator_noise)}, {_fmt(cfg.dropout)} |",
        f"| observed robots | {'all others' if cfg.neighbours is None else f'the {cfg.neighbours} nearest'} |",
        "",
        "## Action space",
        "",
        "`Box(-1, 1, (2,), float32)` per robot: "
        + ("(v, ω) normalised by v_limit = " + f"{_fmt(cfg.v_limit)} m/s and ω_limit = {_fmt(cfg.omega_limit)} rad/s"
           if cfg.dynamics == "unicycle" else f"(vx, vy) normalised by v_limit = {_fmt(cfg.v_limit)} m/s")
        + f". The Gymnasium Env takes the joint action, `Box(-1, 1, ({2 * cfg.n_agents},))`.",
        "",
        "## Observation space",
        "",
        f"`Box((D,), float32)` per robot, D = {lay.size}; the Gymnasium Env concatenates the N robots' "
        f"({lay.size * cfg.n_agents} values).",
        "",
        lay.table(),
        "",
        "## Rewards",
        "",
        "Per robot, the weighted sum of the terms (each ≤ 0) at this variant's weights:",
        "",
        "| term | value | who | weight here |",
        "|---|---|---|---|",
    ]
    for t in REWARD_TERMS:
        active = t.active(cfg)
        w = getattr(cfg.rewards, t.name)
        lines.append(f"| {t.name} | {t.value} [{t.unit}] | {t.who} | {_fmt(float(w)) if active else '— (inactive)'} |")
    g = cfg.gains
    lines += [
        "",
        "## The paper's controller's gains",
        "",
        "| k_δ | k_α | k_g | k_o^L | k_o^F | δ_io [m] | k1, k2, k3 | v_max [m/s] |",
        "|---|---|---|---|---|---|---|---|",
        f"| {_fmt(g.k_delta)} | {_fmt(g.k_alpha)} | {_fmt(g.k_g)} | {_fmt(g.k_o_leader)} | {_fmt(g.k_o_follower)} | "
        f"{_fmt(g.delta_io)} | {_fmt(g.k1)}, {_fmt(g.k2)}, {_fmt(g.k3)} | {_fmt(g.v_max)} |",
        "",
        "Keyword arguments of `make` override any config field (e.g. `substeps=5`, "
        "`rewards={\"collision\": 20}`); see [the environment](../environment.md).",
        "",
        "## Version history",
        "",
        "* v0: initial release.",
    ]
    if name in ADDED:  # released with the current definitions
        lines[-1] = f"* v0: initial release ({ADDED[name]})."
    else:
        lines += [f"* v0, {h}" for h in HISTORY.get(name, []) + HISTORY_ALL
                  + (HISTORY_GOAL if cfg.trajectory is not None else [])]
    return "\n".join(lines) + "\n"


def gallery() -> str:
    lines = ["# Variants", "",
             "Every registered variant after a full baseline rollout (seed 0), as `render_mode=\"rgb_array\"` "
             "draws it: the leader filled black, the reference dashed, the ghost of the desired formation "
             "green, trails behind the robots (`formation-env render --out DIR` makes them again).", "",
             "| variant | N | robots | decisions | |", "|---|---|---|---|---|"]
    for name in VARIANTS:
        cfg = make_config(name)
        pic = f"![{name}]({name}.png){{ width=160 }}" if (OUT / f"{name}.png").is_file() else "(no picture)"
        lines.append(f"| [{name}]({name}.md) | {cfg.n_agents} | {cfg.dynamics} | {cfg.max_cycles} | {pic} |")
    return "\n".join(lines) + "\n"


ZOO = ROOT / "docs" / "entries"


def entry_page(entry) -> str:
    import yaml

    recipe = yaml.safe_load((entry.folder(entry.seeds[0]) / "recipe.yaml").read_text()) or {}
    side = json.loads((entry.folder(entry.seeds[0]) / "model.json").read_text())
    lines = [f"# {entry.variant} / {entry.name}", "", f"`{entry.spec}`: {len(entry.seeds)} training seeds, "
             f"{'residual over ' + ('its base ' + json.dumps(side.get('baseline') or {}) if side.get('baseline') else 'the paper' + chr(39) + 's controller') if side.get('residual') else 'trained from scratch'}.",
             "", f"Selected on `{recipe.get('best_metric', 'final_distance_error')}`"
             + (f" with constraints {json.dumps(recipe.get('best_constraints'))}" if recipe.get("best_constraints") else "")
             + f" at the settings `{json.dumps(side['settings']['overrides'])}` on split episodes "
             f"{side['settings'].get('selected_on')}; the [leaderboard](../zoo.md) scores it on the episodes after those.", ""]
    trained_on = side["settings"].get("variant")
    if trained_on and trained_on != entry.variant:
        lines += [f"Trained and selected on {trained_on} (the split episodes above are {trained_on}'s), scored "
                  f"here on {entry.variant} as it is, at its recorded settings; the curves are those of the "
                  f"{trained_on} run.", ""]
    if recipe.get("init_from"):
        lines += [f"Fine-tuned: every seed started from the weights of `{recipe['init_from']}` (the recipe's "
                  "`init_from`); the agent-steps below are this run's, on top of that model's.", ""]
    if (ZOO / f"{entry.variant}_{entry.name}.png").is_file():
        lines += [f"![learning curves]({entry.variant}_{entry.name}.png)", "",
                  "(`python -m formation_env.zoo.curves " + entry.spec + "` draws it.)", ""]
    lines += ["| seed | agent-steps trained | selected at | wall time [min] |", "|---|---|---|---|"]
    for seed, t in zip(entry.seeds, entry.training()):
        best = (t.get("best") or {}).get("timesteps")
        wall = t.get("final_wall_time_s")
        evals = t.get("evaluations") or []
        trained = evals[-1]["timesteps"] if evals else t.get("timesteps", "—")
        lines.append(f"| {seed} | {trained} | {best if best is not None else '—'} | "
                     f"{'—' if wall is None else f'{wall / 60:.1f}'} |")
    lines += ["", "The recipe: `" + entry.folder(entry.seeds[0]).relative_to(ROOT).as_posix() + "/recipe.yaml`."]
    return "\n".join(lines) + "\n"


def zoo_pages() -> dict[Path, str]:
    from formation_env import zoo

    zoo_entries = zoo.entries() if zoo.root() == zoo.SHIPPED else []
    out = {}
    index = ["# Zoo entries", "", "Every shipped entry, with its seeds and (where drawn) its learning curves.", "",
             "| entry | seeds |", "|---|---|"]
    for e in zoo_entries:
        out[ZOO / f"{e.variant}_{e.name}.md"] = entry_page(e)
        index.append(f"| [{e.spec}]({e.variant}_{e.name}.md) | {len(e.seeds)} |")
    out[ZOO / "index.md"] = "\n".join(index) + "\n"
    return out


def pages() -> dict[Path, str]:
    out = {OUT / "index.md": gallery()}
    for name in VARIANTS:
        out[OUT / f"{name}.md"] = variant_page(name)
    out.update(zoo_pages())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="fail if a committed page differs")
    args = ap.parse_args(argv)
    stale = []
    for path, text in pages().items():
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(str(path.relative_to(ROOT)))
        else:
            path.write_text(text)
    if stale:
        print("stale generated pages (run python docs/gen/pages.py): " + ", ".join(stale))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
