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


def _read_json(path: Path) -> dict:
    """A JSON object from ``path`` (ValueError naming the file otherwise)."""
    try:
        value = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot be read ({exc}).") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg}).") from None
    if not isinstance(value, dict):
        raise ValueError(f"{path}: must hold a JSON object {{...}}, got {type(value).__name__}.")
    return value


def _read_run(run: Path, model: str) -> dict:
    """Everything ``add`` copies, read and checked before anything is written (ValueError naming the file)."""
    import yaml

    from ..variants import VARIANTS

    src = run / f"{model}.zip"
    for p in (src, src.with_suffix(".json"), run / "config.yaml"):
        if not p.is_file():
            raise ValueError(f"{str(run)!r} is not a finished formation-train run: {p.name} is missing.")
    try:
        with zipfile.ZipFile(src) as z:
            bad = z.testzip()
            names = set(z.namelist())
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"{src}: not a readable zip ({exc}); copy the run again.") from None
    if bad is not None:
        raise ValueError(f"{src}: member {bad} is corrupt; copy the run again.")
    if "policy.pth" not in names:
        raise ValueError(f"{src}: has no policy.pth (not an SB3 model).")
    side = _read_json(src.with_suffix(".json"))
    settings = side.get("settings")
    if not isinstance(settings, dict) or not settings.get("variant"):
        raise ValueError(f"{src.with_suffix('.json')}: records no settings.variant; retrain with this version "
                         "of formation-train so the zoo knows the settings the model was made at.")
    variant = settings["variant"]
    if not isinstance(variant, str) or variant not in VARIANTS:
        raise ValueError(f"{src.with_suffix('.json')}: settings.variant {variant!r} is not a registered "
                         f"variant (one of {list(VARIANTS)}).")
    if not isinstance(settings.get("overrides", {}), dict):
        raise ValueError(f"{src.with_suffix('.json')}: settings.overrides must be an object.")
    try:
        recipe = yaml.safe_load((run / "config.yaml").read_text())
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" (line {where.line + 1})" if where is not None else ""
        raise ValueError(f"{run / 'config.yaml'}: not valid YAML{at}.") from None
    if not isinstance(recipe, dict):
        raise ValueError(f"{run / 'config.yaml'}: must be a YAML mapping of recipe keys.")
    seed = recipe.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise ValueError(f"{run / 'config.yaml'}: seed must be an integer in [0, 2**32), got {seed!r}.")
    evals = []
    path = run / "evaluations.jsonl"
    if path.is_file():
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                e = json.loads(line)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path} line {n}: not valid JSON ({exc.msg}).") from None
            if not isinstance(e, dict) or "timesteps" not in e or not isinstance(e.get("eval"), dict):
                raise ValueError(f"{path} line {n}: an evaluation needs 'timesteps' and an 'eval' object.")
            evals.append(e)
    best = _read_json(run / "best.json") if (run / "best.json").is_file() else None
    return {"src": src, "side": side, "variant": variant, "overrides": settings.get("overrides", {}),
            "recipe": recipe, "seed": seed, "evals": evals, "best": best}


def add(run_dir, entry: str, model: str = "best_model", seed: str | None = None, dest=None,
        replace: bool = False) -> Path:
    """Copy a finished ``formation-train`` run into the zoo; returns the seed folder.

    ``model`` is ``best_model`` (what the run's evaluation selected) or
    ``final_model``; ``seed`` defaults to ``seed<recipe seed>``. The zip is
    written without the optimizer state (inference needs only the weights).

    All or nothing: every file of the run is read and checked, and the model is
    loaded for its variant as the benchmark will, before the seed folder appears;
    it is written into a staging folder beside it and renamed into place, so a
    failure (a corrupt file, a full disk) leaves the zoo as it was. An existing
    seed is refused unless ``replace``. Nothing is written outside the zoo root.
    """
    run = Path(run_dir)
    if model not in ("best_model", "final_model"):
        raise ValueError(f"model must be 'best_model' or 'final_model', got {model!r}.")
    if not isinstance(entry, str) or not _NAME.match(entry):
        raise ValueError(f"entry name {entry!r} may use letters, digits and '_.+-' only.")
    got = _read_run(run, model)
    seed = seed or f"seed{got['seed']}"
    if not isinstance(seed, str) or not _NAME.match(seed):
        raise ValueError(f"seed folder name {seed!r} may use letters, digits and '_.+-' only.")
    base = (Path(dest) if dest is not None else root()).resolve()
    out = base / got["variant"] / entry / seed
    if out.resolve().parent.parent.parent != base:  # (the names above cannot leave it; belt and braces)
        raise ValueError(f"{out} is outside the zoo {base}.")
    if out.exists() and not replace:
        raise ValueError(f"zoo:{got['variant']}/{entry}/{seed} exists already in {base}; pass --replace "
                         "(replace=True) to overwrite it.")
    import tempfile

    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{seed}.staging-", dir=out.parent))
    try:
        with zipfile.ZipFile(got["src"]) as zin, \
                zipfile.ZipFile(stage / "model.zip", "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                if item.filename != "policy.optimizer.pth":
                    zout.writestr(item, zin.read(item.filename))
        side = got["side"]
        (stage / "model.json").write_text(json.dumps(side, indent=2) + "\n")
        shutil.copyfile(run / "config.yaml", stage / "recipe.yaml")
        if (run / "versions.json").is_file():
            shutil.copyfile(run / "versions.json", stage / "versions.json")
        evals, recipe = got["evals"], got["recipe"]
        info = {"model": model, "run": run.name, **(side.get("training") or {}),
                "total_timesteps": recipe.get("total_timesteps"), "best": got["best"],
                "final_wall_time_s": (evals[-1].get("wall_time_s") if evals else None),
                "evaluations": [{"timesteps": e["timesteps"], "wall_time_s": e.get("wall_time_s"),
                                 "eval": e["eval"], "admissible": e.get("admissible")} for e in evals]}
        (stage / "training.json").write_text(json.dumps(info, indent=1, allow_nan=True) + "\n")
        _check_loads(stage / "model.zip", got["src"], got["variant"], got["overrides"])
        old = None
        if out.exists():  # replace: the old seed steps aside, the new one takes its name
            old = out.with_name(f".{seed}.replaced-{os.getpid()}")
            os.replace(out, old)
        os.replace(stage, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return out


def _check_loads(path: Path, src: Path, variant: str, overrides: dict) -> None:
    """The staged model as the benchmark loads it (weights only), for its variant at its settings."""
    from ..benchmark.policies import load_sb3_policy
    from ..variants import make_config

    try:
        config = make_config(variant, **overrides)
        load_sb3_policy(path, config, trust_pickle=False)
    except ValueError as exc:
        raise ValueError(f"{src}: the model does not load for {variant} as the benchmark loads it: "
                         f"{exc}") from None


__all__ = ["Entry", "add", "entries", "expand", "find", "label", "load", "model_path", "root"]
