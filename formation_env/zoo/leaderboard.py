"""The leaderboard: every zoo entry against the paper's controller, from the shipped models only.

For each entry the benchmark scores the baseline and every training seed of
the entry at the settings the models record, on split episodes none of them
was selected on (from the largest ``selected_on`` end of the entry's seeds,
``episodes`` of them). Per metric of :data:`METRICS`:

| column | how |
|---|---|
| baseline, entry | IQM over runs x episodes (``success``: the mean, the fraction of successful episodes; an IQM of 0/1 values is 0 or 1), with a 95 % stratified-bootstrap CI (rliable, :mod:`formation_env.benchmark.seeds_report`) |
| ratio | entry / baseline of those estimates |
| P(better) | probability that a seed of the entry beats the baseline on an episode, with its CI |
| base alone | for a residual entry whose base is not the paper's controller (its sidecars' ``baseline`` arguments, e.g. ``k_sep``): that base without the learned residual, scored on the same episodes at the same settings, and entry / base; "—" for entries over the paper's controller |
| best hand-made | the best of the hand-made controllers :data:`HANDMADE` (``detour_policy``, ``separated_policy``, ``swarm_policy``) on the same episodes at the same settings (IQM; success: mean), which one, and entry / it: every learned row's margin over the best controller written by hand |

Below each entry's rows come the rows of each hand-made controller on the entry's episodes at its
settings (its estimate and CI as above, its ratio to the baseline), so every learned row's margin over
each of them is read off the same table.

Nothing is retrained; the numbers depend only on the shipped files and the
split. ``formation-env zoo leaderboard --readme docs/zoo.md`` writes the table
between the ``<!-- zoo-leaderboard:start -->`` and ``<!-- zoo-leaderboard:end -->``
markers of the README.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from .._atomic import atomic_write_text
from . import Entry, entries

METRICS = ("success", "final_distance_error", "final_tracking_error", "mean_tracking_error", "agent_collisions",
           "obstacle_collisions", "control_effort")
#: The hand-made controllers every entry is also compared with (``--policy`` specs).
HANDMADE = {name: f"baselines.potential_field:{name}" for name in ("detour_policy", "separated_policy",
                                                                      "swarm_policy")}
START_MARK, END_MARK = "<!-- zoo-leaderboard:start -->", "<!-- zoo-leaderboard:end -->"


def held_out_start(entry: Entry) -> int:
    """The first split episode none of the entry's seeds was selected on."""
    from ..benchmark.policies import recorded_settings

    ends = [int((recorded_settings(s) or {}).get("selected_on", [0, 0])[1]) for s in entry.seed_specs()]
    return max(ends, default=0)


class EntryBase:
    """The base controller of a residual entry (its sidecars' ``baseline`` keyword arguments
    of :class:`~baselines.PotentialFieldPolicy`) as a benchmark policy factory; picklable,
    so the benchmark's worker processes can build it."""

    name = "base_alone"

    def __init__(self, kwargs: dict):
        self.kwargs = dict(kwargs)

    def __call__(self, config):
        from baselines import PotentialFieldPolicy

        return PotentialFieldPolicy(config, **self.kwargs)


def entry_base(entry: Entry) -> dict | None:
    """The ``baseline`` arguments the entry's residual models share, None when they have
    none (the paper's controller) or are not residual; ``ValueError`` if the seeds differ."""
    from ..benchmark.policies import model_file
    from ..benchmark.sb3 import read_sidecar

    def canonical(kwargs: dict) -> str:  # 30000 and 30000.0 are one base
        return json.dumps({k: float(v) if isinstance(v, (int, float)) and not isinstance(v, bool)
                           else v for k, v in kwargs.items()}, sort_keys=True)

    sides = [read_sidecar(model_file(s)) for s in entry.seed_specs()]
    bases = {canonical(side.get("baseline") or {}) for side in sides if side.get("residual")}
    if len(bases) > 1:
        raise ValueError(f"The seeds of zoo entry {entry.spec} have different residual bases: "
                         f"{sorted(bases)}; retrain them with one recipe.")
    base = json.loads(bases.pop()) if bases else {}
    return base or None


def score_entry(entry: Entry, episodes: int = 50, workers: int | None = None, progress: bool = False,
                reps: int = 2000) -> dict:
    """The leaderboard rows of one entry (see the module docs) as a dict."""
    from ..benchmark import benchmark
    from ..benchmark.seeds_report import seeds_report

    start = held_out_start(entry)
    specs = entry.seed_specs()
    base_kwargs = entry_base(entry)
    extra = [EntryBase(base_kwargs)] if base_kwargs else []
    res = benchmark(["baseline", *extra, *HANDMADE.values(), *specs], variants=entry.variant,
                    episodes=episodes, start=start, workers=workers, progress=progress)
    v = entry.variant
    def labelled(name):  # "name", or "name@<settings>"
        return [lab for lab in res.policies if lab == name or lab.startswith(name + "@")]

    base_labels = labelled(EntryBase.name)
    hand_labels = {name: labelled(spec)[0] for name, spec in HANDMADE.items() if labelled(spec)}
    seed_labels = [lab for lab in res.policies if lab != res.reference_of(lab, v) and lab not in base_labels
                   and lab not in hand_labels.values()]
    ref = res.reference_of(seed_labels[0], v)
    eps = {lab: [e for e in res.episodes if e.policy == lab] for lab in res.policies}
    row = res.row(seed_labels[0], v)
    out = {"variant": v, "entry": entry.name, "seeds": list(entry.seeds), "episodes": [start, start + episodes - 1],
           "split": row["split"], "settings": row["settings"], "decision_dt": row["decision_dt"],
           "max_cycles": row["max_cycles"], "warnings": [w for _, _, w in res.warnings], "metrics": {},
           "training": entry.training(), "base_alone": base_kwargs}
    for m in METRICS:
        base = np.array([[e.metrics[m] for e in eps[ref]]], float)
        runs = np.array([[e.metrics[m] for e in eps[lab]] for lab in seed_labels], float)
        if not (np.all(np.isfinite(base)) and np.all(np.isfinite(runs))):
            out["metrics"][m] = None  # e.g. no goal: no tracking error
            continue
        # 0/1 success: the mean (an IQM of 0/1 values is 0 or 1); the rest: the IQM.
        agg = "mean" if m == "success" else "iqm"
        rep = seeds_report({"baseline": base, "entry": runs}, m, reps=reps, aggregate=agg, profiles=False)

        def alone(vals, m=m, agg=agg):  # a controller's own estimate and CI: its draws come first, as beside the entry
            r = seeds_report({"baseline": vals}, m, reps=reps, aggregate=agg, baseline=None, profiles=False)
            return r.iqm["baseline"], list(r.iqm_ci["baseline"])

        b, x = rep.iqm["baseline"], rep.iqm["entry"]
        out["metrics"][m] = {
            "baseline": b, "baseline_ci": list(rep.iqm_ci["baseline"]), "entry": x,
            "entry_ci": list(rep.iqm_ci["entry"]), "ratio": _ratio(x, b),
            "p_better": rep.improvement.get("entry"), "p_better_ci": list(rep.improvement_ci.get("entry", ())),
            "per_seed": [float(r.mean()) for r in runs],
            "aggregate": rep.aggregate_name}
        hand = {}
        for name, lab in hand_labels.items():  # the hand-made controllers on the same episodes
            vals = np.array([[e.metrics[m] for e in eps[lab]]], float)
            if np.all(np.isfinite(vals)):
                hand[name] = alone(vals)
        if hand:
            pick = max if m == "success" else min
            best = pick(hand, key=lambda k: hand[k][0])
            h = hand[best][0]
            out["metrics"][m].update(handmade={k: list(v) for k, v in hand.items()}, best_handmade=best,
                                     best_handmade_value=h, best_handmade_ci=hand[best][1],
                                     ratio_to_handmade=_ratio(x, h))
        if base_labels:  # the entry's base without the residual, on the same episodes
            a, a_ci = alone(np.array([[e.metrics[m] for e in eps[base_labels[0]]]], float))
            out["metrics"][m].update(
                base_alone=a, base_alone_ci=a_ci,
                ratio_to_base=_ratio(x, a))
    return out


def leaderboard(variants=None, episodes: int = 50, workers: int | None = None, progress: bool = False,
                reps: int = 2000) -> list[dict]:
    """:func:`score_entry` of every zoo entry (of ``variants``, if given)."""
    from ..benchmark.api import shared_pool

    wanted = None if variants is None else set(variants)
    with shared_pool(workers or os.cpu_count() or 1):  # one pool for every entry's benchmark
        return [score_entry(e, episodes, workers or os.cpu_count() or 1, progress, reps) for e in entries()
                if wanted is None or e.variant in wanted]


def _ratio(x: float, ref: float) -> float | None:
    """x / ref, None (shown "—") when ref is 0 or not finite."""
    return x / ref if ref != 0 and math.isfinite(ref) else None


def _num(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{digits}g}"


def markdown(rows: list[dict]) -> str:
    """The leaderboard as Markdown: one table per variant and entry, then the settings and training cost."""
    lines = ["| variant | entry | metric | baseline | entry (seeds) | ratio | P(entry better) "
             "| base alone (ratio) | best hand-made (ratio) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for m in METRICS:
            c = r["metrics"].get(m)
            if c is None:
                continue
            agg = c["aggregate"]
            lines.append(
                f"| {r['variant']} | {r['entry']} | {m} ({agg}) | {_num(c['baseline'])} "
                f"[{_num(c['baseline_ci'][0])}, {_num(c['baseline_ci'][1])}] | {_num(c['entry'])} "
                f"[{_num(c['entry_ci'][0])}, {_num(c['entry_ci'][1])}] ({len(r['seeds'])}) | {_num(c['ratio'])} | "
                + (f"{_num(c['p_better'], 2)} [{_num(c['p_better_ci'][0], 2)}, {_num(c['p_better_ci'][1], 2)}]"
                   if c.get("p_better") is not None and c.get("p_better_ci") else "—")
                + (f" | {_num(c['base_alone'])} [{_num(c['base_alone_ci'][0])}, "
                   f"{_num(c['base_alone_ci'][1])}] ({_num(c['ratio_to_base'])}) |"
                   if "base_alone" in c else " | — |")
                + (f" {c['best_handmade'].removesuffix('_policy')}: {_num(c['best_handmade_value'])} "
                   f"[{_num(c['best_handmade_ci'][0])}, {_num(c['best_handmade_ci'][1])}] "
                   f"({_num(c['ratio_to_handmade'])}) |" if "best_handmade" in c else " — |"))
        lines += _handmade_rows(r)
    lines += ["", "| variant | entry | seeds | held-out split episodes | decision interval [s] | horizon [decisions] "
              "| settings | env-steps per run (of the selected model) | training wall time per run [min] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        runs = [(_last(t, "timesteps"), t.get("timesteps"), t.get("final_wall_time_s") or _last(t, "wall_time_s"))
                for t in r["training"]]
        steps_txt = ", ".join(f"{a / 1e6:.2g} M ({b / 1e6:.2g} M)" for a, b, _ in runs if a and b) or "—"
        wall_txt = ", ".join(f"{w / 60:.0f}" for *_, w in runs if w) or "—"
        lines.append(f"| {r['variant']} | {r['entry']} | {', '.join(r['seeds'])} | {r['split']} "
                     f"{r['episodes'][0]}-{r['episodes'][1]} | {r['decision_dt']:g} | {r['max_cycles']} "
                     f"| {r['settings']} | {steps_txt} | {wall_txt} |")
    warn = [(r["variant"], r["entry"], w) for r in rows for w in r["warnings"]]
    if warn:
        lines += [""] + [f"- ⚠ {v} / {e}: {w}" for v, e, w in warn]
    return "\n".join(lines) + "\n"


def _handmade_rows(r: dict) -> list[str]:
    """The rows of the hand-made controllers (:data:`HANDMADE`) on the episodes and at the settings of
    the entry ``r`` (its leaderboard row): each controller's estimate and CI per metric, and its ratio
    to the baseline's, below the entry's own rows."""
    lines = []
    for name in HANDMADE:
        for m in METRICS:
            c = r["metrics"].get(m)
            if c is None or name not in c.get("handmade", {}):
                continue
            h, (lo, hi) = c["handmade"][name]
            lines.append(f"| {r['variant']} | {name} (hand-made; {r['entry']}'s episodes) | {m} ({c['aggregate']}) "
                         f"| {_num(c['baseline'])} [{_num(c['baseline_ci'][0])}, {_num(c['baseline_ci'][1])}] "
                         f"| {_num(h)} [{_num(lo)}, {_num(hi)}] | {_num(_ratio(h, c['baseline']))} | — | — | — |")
    return lines


def _last(training: dict, key: str):
    """``key`` of the run's last evaluation (the whole run's env-steps or wall time), None if unknown."""
    evals = training.get("evaluations") or []
    return evals[-1].get(key) if evals else None


def _readme_block(path: Path) -> tuple[str, str, str]:
    """The README's text before, between and after the leaderboard markers (``ValueError`` if absent).

    A marker counts only on a line of its own (a sentence that quotes one is text), once
    each, the start before the end.
    """
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    at = {m: [k for k, line in enumerate(lines) if line.strip() == m] for m in (START_MARK, END_MARK)}
    if not at[START_MARK] or not at[END_MARK]:
        raise ValueError(f"{path} has no {START_MARK} … {END_MARK} markers (each on a line of its own) to "
                         "write the leaderboard between.")
    if len(at[START_MARK]) > 1 or len(at[END_MARK]) > 1:
        raise ValueError(f"{path} has the leaderboard markers more than once (lines "
                         f"{[k + 1 for k in at[START_MARK] + at[END_MARK]]}); keep one pair.")
    i, j = at[START_MARK][0], at[END_MARK][0]
    if j < i:
        raise ValueError(f"{path}: the leaderboard's end marker (line {j + 1}) comes before its start marker "
                         f"(line {i + 1}); put {START_MARK} first.")
    return "".join(lines[:i]), "".join(lines[i + 1:j]), "".join(lines[j + 1:])


def check_readme(readme, variants=None) -> None:
    """Raise the ``ValueError`` :func:`write_readme` would, before anything is scored."""
    _, old, _ = _readme_block(Path(readme))
    if variants is not None:
        merge_tables(old, markdown([]), variants)


def write_readme(readme, table: str, variants=None) -> None:
    """Replace the text between the README's leaderboard markers with ``table``.

    With ``variants`` (variant names: ``table`` scores only those), only their rows are
    replaced (:func:`merge_tables`) and the other variants' rows stay as they are.
    """
    path = Path(readme)
    head, old, tail = _readme_block(path)
    if variants is not None:
        table = merge_tables(old, table, variants)
    atomic_write_text(path, f"{head}{START_MARK}\n{table}{END_MARK}\n{tail}")  # all or nothing


def _names(variants) -> list[str]:
    return [variants] if isinstance(variants, str) else list(variants)


def _sections(table: str) -> tuple[list[str], list[list[str]], list[str]]:
    """The header lines, the rows of :func:`markdown`'s two tables and its warnings."""
    heads, tables, warnings = [], [], []
    for line in table.splitlines():
        if line.startswith("| variant |"):
            heads.append(line)
            tables.append([])
        elif line.startswith("|---"):
            continue
        elif line.startswith("| ") and tables:
            tables[-1].append(line)
        elif line.startswith("- ⚠ "):
            warnings.append(line)
    return heads, tables, warnings


def _row_variant(line: str) -> str:
    return line[2:].split(" | ", 1)[0] if line.startswith("| ") else line[4:].split(" / ", 1)[0]


def merge_tables(old: str, new: str, variants) -> str:
    """:func:`markdown`'s table ``old`` with the rows of ``variants`` replaced by those of ``new``.

    Each variant's new rows (and warnings) take the place of its old ones; a variant that
    had none is appended, and one of ``variants`` without new rows loses its old ones (its
    entries are gone). Every other variant's rows and warnings are kept where they were.
    ``old`` must be a table :func:`markdown` writes today (same headers), else ``ValueError``:
    regenerate the whole table instead.
    """
    wanted = set(_names(variants))
    head = markdown([]).splitlines()
    (old_heads, old_tables, old_warn), (_, new_tables, new_warn) = _sections(old), _sections(new)
    if old_heads != [head[0], head[3]] or len(new_tables) != 2:
        raise ValueError("The README's leaderboard is not a table this version writes; regenerate it "
                         "without --variants.")
    stray = {_row_variant(r) for t in new_tables for r in t} - wanted
    if stray:
        raise ValueError(f"The new table has rows of {sorted(stray)}, not among the variants {sorted(wanted)}.")

    def merged(old_rows, new_rows):
        by_variant: dict[str, list[str]] = {}
        for r in new_rows:
            by_variant.setdefault(_row_variant(r), []).append(r)
        out = []
        for r in old_rows:
            v = _row_variant(r)
            if v not in wanted:
                out.append(r)
            elif v in by_variant:
                out += by_variant.pop(v)  # at the variant's first old row
        return out + [r for rows in by_variant.values() for r in rows]

    t1, t2 = (merged(o, n) for o, n in zip(old_tables, new_tables))
    warn = merged(old_warn, new_warn)
    lines = head[:2] + t1 + [""] + head[3:5] + t2 + ([""] + warn if warn else [])
    return "\n".join(lines) + "\n"


def save(rows: list[dict], out) -> dict:
    """``leaderboard.md`` and ``leaderboard.json`` under ``out``."""
    from ..benchmark.report import clean_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "leaderboard.md").write_text(markdown(rows))
    (out / "leaderboard.json").write_text(json.dumps(clean_json(rows), indent=1))
    return {"markdown": str(out / "leaderboard.md"), "json": str(out / "leaderboard.json")}
