"""The model zoo: trained models shipped with the package, every training seed of each entry.

A zoo entry is one recipe trained with several seeds; each seed is a folder

    formation_env/zoo/models/<Variant>/<entry>/seed<k>/
        model.zip       the SB3 model (weights; loaded safely, nothing unpickled)
        model.json      its sidecar: network, residual mode, recorded settings (see formation_env.benchmark.sb3)
        recipe.yaml     the recipe that made it (formation-train recipe.yaml --seed k retrains it)
        versions.json   the packages it was trained with
        training.json   env-steps, wall time, the machine, the evaluations that selected it

| spec | policy |
|---|---|
| ``zoo:<Variant>/<entry>/seed<k>`` | that seed's model (``--policy`` of ``formation-env benchmark``) |
| ``zoo:<Variant>/<entry>`` | every seed of the entry: the benchmark expands it into one row per seed |

``formation-env zoo list`` lists the entries; ``formation-env zoo leaderboard``
scores every entry against the baseline on held-out split episodes
(:mod:`.leaderboard`); ``formation-env zoo add RUN --entry NAME`` copies a
finished ``formation-train`` run into the zoo. ``FORMATION_ENV_ZOO`` names
another zoo folder (same layout) instead of the shipped one.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path

SHIPPED = Path(__file__).parent / "models"
_NAME = re.compile(r"^[A-Za-z0-9_+-][A-Za-z0-9_.+-]*$")  # no path tricks: never starts with a dot


def root() -> Path:
    """The zoo folder: ``$FORMATION_ENV_ZOO`` if set, else the shipped one."""
    env = os.environ.get("FORMATION_ENV_ZOO")
    return Path(env) if env else SHIPPED


@dataclass(frozen=True)
class Entry:
    """One zoo entry: a recipe on a variant, trained with ``seeds``."""

    variant: str
    name: str
    seeds: tuple[str, ...]

    @property
    def spec(self) -> str:
        return f"zoo:{self.variant}/{self.name}"

    def seed_specs(self) -> list[str]:
        return [f"{self.spec}/{s}" for s in self.seeds]

    def folder(self, seed: str) -> Path:
        return root() / self.variant / self.name / seed

    def training(self) -> list[dict]:
        """Each seed's ``training.json`` ({} where missing)."""
        out = []
        for s in self.seeds:
            p = self.folder(s) / "training.json"
            out.append(json.loads(p.read_text()) if p.is_file() else {})
        return out


def entries(variant: str | None = None) -> list[Entry]:
    """Every entry of the zoo (of ``variant`` only, if given), sorted by variant and name."""
    base = root()
    if not base.is_dir():
        return []
    out = []
    for vdir in sorted(p for p in base.iterdir() if p.is_dir()):
        if variant is not None and vdir.name != variant:
            continue
        for edir in sorted(p for p in vdir.iterdir() if p.is_dir()):
            seeds = tuple(sorted((p.name for p in edir.iterdir() if (p / "model.zip").is_file()),
                                 key=_seed_order))
            if seeds:
                out.append(Entry(vdir.name, edir.name, seeds))
    return out


def _seed_order(name: str):
    m = re.search(r"(\d+)$", name)
    return (int(m.group(1)) if m else 1 << 60, name)


def _parts(rest: str) -> list[str]:
    parts = [p for p in rest.strip().strip("/").split("/")]
    if not 2 <= len(parts) <= 3 or not all(_NAME.match(p) for p in parts):
        raise ValueError(f"A zoo spec is zoo:<Variant>/<entry> or zoo:<Variant>/<entry>/seed<k> (letters, digits, "
                         f"'_.+-'), got 'zoo:{rest}'. See `formation-env zoo list`.")
    return parts


def find(rest: str) -> tuple[Entry, str | None]:
    """(entry, seed or None) of ``<Variant>/<entry>[/<seed>]``; ValueError naming what exists otherwise."""
    parts = _parts(rest)
    variant, name = parts[0], parts[1]
    found = [e for e in entries(variant) if e.name == name]
    if not found:
        have = ", ".join(e.spec for e in entries()) or "none"
        raise ValueError(f"No zoo entry 'zoo:{variant}/{name}' in {root()}; the zoo has: {have}.")
    entry = found[0]
    seed = parts[2] if len(parts) == 3 else None
    if seed is not None and seed not in entry.seeds:
        raise ValueError(f"zoo:{variant}/{name} has no seed {seed!r}; its seeds are {list(entry.seeds)}.")
    return entry, seed


def model_path(rest: str) -> Path:
    """The ``model.zip`` of ``<Variant>/<entry>/<seed>``."""
    entry, seed = find(rest)
    if seed is None:
        raise ValueError(f"zoo:{rest} is an entry of {len(entry.seeds)} seeds; name one "
                         f"(zoo:{entry.variant}/{entry.name}/{entry.seeds[0]}) or give the entry to the "
                         "benchmark, which scores every seed.")
    return entry.folder(seed) / "model.zip"


def expand(spec):
    """``zoo:<Variant>/<entry>`` → one spec per seed; any other spec → [spec]."""
    if isinstance(spec, str) and spec.startswith("zoo:"):
        entry, seed = find(spec[4:])
        return [spec] if seed is not None else entry.seed_specs()
    return [spec]


def load(rest: str, config):
    """The policy of ``zoo:<rest>`` for ``config`` (the prefix loader of the benchmark; weights only, always)."""
    from ..benchmark.policies import load_sb3_policy

    return load_sb3_policy(model_path(rest), config, trust_pickle=False)


def label(spec: str) -> str:
    """``zoo:Tracking/residual_safe/seed0`` → ``residual_safe.seed0``."""
    parts = _parts(spec[4:])
    return ".".join(parts[1:])


def add(run_dir, entry: str, model: str = "best_model", seed: str | None = None, dest=None) -> Path:
    """Copy a finished ``formation-train`` run into the zoo; returns the seed folder.

    ``model`` is ``best_model`` (what the run's evaluation selected) or
    ``final_model``; ``seed`` defaults to ``seed<recipe seed>``. The zip is
    written without the optimizer state (inference needs only the weights).
    """
    run = Path(run_dir)
    src = run / f"{model}.zip"
    for p in (src, src.with_suffix(".json"), run / "config.yaml"):
        if not p.is_file():
            raise ValueError(f"{str(run)!r} is not a finished formation-train run: {p.name} is missing.")
    if not _NAME.match(entry):
        raise ValueError(f"entry name {entry!r} may use letters, digits and '_.+-' only.")
    side = json.loads(src.with_suffix(".json").read_text())
    variant = (side.get("settings") or {}).get("variant")
    if not variant:
        raise ValueError(f"{src.with_suffix('.json')} records no settings; retrain with this version of "
                         "formation-train so the zoo knows the settings the model was made at.")
    import yaml

    recipe = yaml.safe_load((run / "config.yaml").read_text())
    seed = seed or f"seed{recipe.get('seed', 0)}"
    out = (Path(dest) if dest is not None else root()) / variant / entry / seed
    out.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out / "model.zip", "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename != "policy.optimizer.pth":
                zout.writestr(item, zin.read(item.filename))
    (out / "model.json").write_text(json.dumps(side, indent=2) + "\n")
    shutil.copyfile(run / "config.yaml", out / "recipe.yaml")
    if (run / "versions.json").is_file():
        shutil.copyfile(run / "versions.json", out / "versions.json")
    evals = []
    if (run / "evaluations.jsonl").is_file():
        evals = [json.loads(line) for line in (run / "evaluations.jsonl").read_text().splitlines() if line.strip()]
    best = json.loads((run / "best.json").read_text()) if (run / "best.json").is_file() else None
    info = {"model": model, "run": run.name, **(side.get("training") or {}),
            "total_timesteps": recipe.get("total_timesteps"), "best": best,
            "final_wall_time_s": (evals[-1].get("wall_time_s") if evals else None),
            "evaluations": [{"timesteps": e["timesteps"], "wall_time_s": e.get("wall_time_s"),
                             "eval": e["eval"], "admissible": e.get("admissible")} for e in evals]}
    (out / "training.json").write_text(json.dumps(info, indent=1, allow_nan=True) + "\n")
    return out


__all__ = ["Entry", "add", "entries", "expand", "find", "label", "load", "model_path", "root"]
