"""Nothing lost in training: atomic checkpoints, the latest one found again, versions saved.

| function | does |
|---|---|
| :func:`atomic_write` | write a file through a temporary one and ``os.replace`` |
| :class:`AtomicCheckpointCallback` | SB3 callback: ``checkpoints/model_<n>_steps.zip`` (+ VecNormalize statistics as JSON) written atomically, then ``checkpoints/latest.json`` |
| :func:`newest_intact_checkpoint` | the newest checkpoint that is intact (zip CRCs, entries, statistics), and the damaged newer ones |
| :func:`save_model` | a model plus its benchmark sidecar |
| :func:`save_best`, :func:`read_best` | ``best.json``: the metric of ``best_model.zip``, tied to it by its sha256 |

A crash (or kill) in the middle of a write leaves at worst a stray
``*.tmp*`` file: the previous checkpoint and ``latest.json`` stay intact,
because a file only gets its final name once it is complete. A file damaged
otherwise (truncated or emptied by a full disk or a copy) is detected and a
``--resume last`` falls back to the newest intact checkpoint. The statistics
are JSON, not a pickle, so resuming loads nothing that can run code.
"""

from __future__ import annotations

import hashlib
import json
import re
import time
import zipfile
from pathlib import Path

import numpy as np

from formation_env._atomic import atomic_write, atomic_write_text
from formation_env._versions import package_versions

_STEP_RE = re.compile(r"model_(\d+)_steps\.zip$")
VECNORM_FORMAT = "formation-env/vecnormalize-1"


def save_model_atomic(model, path: str | Path) -> Path:
    """``model.save`` to ``path`` (a ``.zip``) atomically."""
    return atomic_write(Path(path).with_suffix(".zip"), model.save)


def sidecar(recipe, model=None, wall_time_s: float | None = None) -> dict:
    """What the benchmark reads next to a model (``<model>.json``; only keys it accepts).

    ``policy_kwargs`` let the benchmark rebuild the network and load the weights
    without unpickling anything. ``settings`` records the variant and every env
    override the model was trained at (``train_overrides``: the recipe's
    ``env_overrides``) and evaluated / selected at (``overrides``: its
    ``eval_overrides``, ``{}`` for the standard split settings), and the split
    episodes that selected it (``selected_on``: [first, last + 1]); a residual
    model's ``baseline`` is the recipe's (its base controller's kwargs; left out
    when empty, the paper's controller). The benchmark
    evaluates the model at ``overrides`` by default. ``training`` has the
    env-steps done (``model.num_timesteps``) when ``model`` is given, and the
    training's wall time so far [s] when ``wall_time_s`` is.
    """
    side = {"algorithm": recipe.algo.upper(), "residual": bool(recipe.residual),
            "policy_kwargs": recipe.policy_kwargs()}
    if recipe.residual:
        side["residual_scale"] = float(recipe.residual_scale)
        if recipe.baseline:
            side["baseline"] = dict(recipe.baseline)
    if recipe.safety is not None:
        side["safety"] = dict(recipe.safety)
    if recipe.smoothing:
        side["smoothing"] = float(recipe.smoothing)
    side["settings"] = {"variant": recipe.variant, "overrides": dict(recipe.eval_overrides or {}),
                        "train_overrides": dict(recipe.env_overrides),
                        "selected_on": [0, int(recipe.eval_episodes)]}
    if model is not None:
        side["training"] = {"timesteps": int(model.num_timesteps)}
        if wall_time_s is not None:
            side["training"]["wall_time_s"] = round(float(wall_time_s), 1)
    return side


def save_model(model, path: str | Path, recipe, wall_time_s: float | None = None) -> Path:
    """``model`` as ``path`` (.zip) plus its sidecar ``.json`` (see :func:`sidecar`), both atomically."""
    path = Path(path)
    zip_path = save_model_atomic(model, path)
    atomic_write_text(path.with_suffix(".json"), json.dumps(sidecar(recipe, model, wall_time_s), indent=2))
    return zip_path


def write_versions(run_dir: str | Path) -> Path:
    """``versions.json``: the packages that made this run."""
    return atomic_write_text(Path(run_dir) / "versions.json", json.dumps(package_versions(), indent=1))


def checkpoints_newest_first(run_dir: str | Path) -> list[Path]:
    """The run's ``checkpoints/model_<n>_steps.zip``, highest step first."""
    ck = Path(run_dir) / "checkpoints"
    found = sorted(((int(m.group(1)), p) for p in ck.glob("model_*_steps.zip") if (m := _STEP_RE.search(p.name))),
                   reverse=True)
    return [p for _, p in found]


def vecnormalize_path(checkpoint: str | Path, suffix: str = ".json") -> Path:
    """The VecNormalize statistics saved beside a checkpoint (``.json``; ``.pkl``: SB3's pickle, older runs)."""
    ckpt = Path(checkpoint)
    return ckpt.with_name(ckpt.stem.replace("model_", "model_vecnormalize_", 1) + suffix)


def _zip_problem(path: Path) -> str | None:
    if not path.is_file():
        return "missing"
    if path.stat().st_size == 0:
        return "empty file"
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            if bad is not None:
                return f"entry {bad!r} is corrupt"
            names = set(zf.namelist())
            if not {"data", "policy.pth"} <= names:
                return "not an SB3 model (no data / policy.pth)"
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        return f"unreadable ({exc})"
    if not isinstance(data, dict) or not isinstance(data.get("num_timesteps"), int):
        return "no step count in its data"
    return None


def vecnormalize_state(vn) -> dict:
    """A VecNormalize's statistics as plain JSON (what a resume needs; nothing to unpickle)."""
    def rms(r):
        return None if r is None else {"mean": np.asarray(r.mean).tolist(), "var": np.asarray(r.var).tolist(),
                                       "count": float(r.count)}

    obs = vars(vn).get("obs_rms")  # absent with norm_obs=False (getattr would ask the wrapped env)
    obs = None if isinstance(obs, dict) else obs
    return {"format": VECNORM_FORMAT, "ret_rms": rms(vn.ret_rms), "obs_rms": rms(obs),
            "clip_obs": float(vn.clip_obs), "clip_reward": float(vn.clip_reward), "gamma": float(vn.gamma),
            "epsilon": float(vn.epsilon), "norm_obs": bool(vn.norm_obs), "norm_reward": bool(vn.norm_reward)}


def apply_vecnormalize_state(vn, state: dict) -> None:
    """Set ``vn``'s statistics from :func:`vecnormalize_state` output."""
    for key in ("ret_rms", "obs_rms"):
        r, saved = vars(vn).get(key), state.get(key)
        if r is None or saved is None or isinstance(r, dict):
            continue
        r.mean = np.asarray(saved["mean"], np.float64)
        r.var = np.asarray(saved["var"], np.float64)
        r.count = float(saved["count"])
    for key in ("clip_obs", "clip_reward", "gamma", "epsilon"):
        setattr(vn, key, float(state[key]))


def _stats_problem(ckpt: Path, trust_pickle: bool) -> str | None:
    js, pkl = vecnormalize_path(ckpt), vecnormalize_path(ckpt, ".pkl")
    if js.is_file():
        try:
            state = json.loads(js.read_text())
            if state.get("format") != VECNORM_FORMAT or not isinstance(state.get("ret_rms"), dict):
                return f"{js.name} is not a VecNormalize statistics file"
        except (ValueError, UnicodeDecodeError) as exc:
            return f"{js.name} is damaged ({exc})"
        return None
    if pkl.is_file():
        raw = pkl.read_bytes()
        if not raw or not raw.endswith(b"."):  # a complete pickle ends with its STOP opcode
            return f"{pkl.name} is truncated"
        return None if trust_pickle else f"only the pickle {pkl.name} (loading it needs --trust-pickle)"
    return f"no VecNormalize statistics ({js.name})"


def checkpoint_problem(ckpt: str | Path, needs_stats: bool = False, trust_pickle: bool = False) -> str | None:
    """Why ``ckpt`` (and, if ``needs_stats``, its VecNormalize statistics) cannot be resumed from; None if intact."""
    ckpt = Path(ckpt)
    problem = _zip_problem(ckpt)
    if problem is None and needs_stats:
        problem = _stats_problem(ckpt, trust_pickle)
    return problem


def newest_intact_checkpoint(run_dir: str | Path, needs_stats: bool = False,
                             trust_pickle: bool = False) -> tuple[Path | None, list[tuple[Path, str]]]:
    """(the newest checkpoint that is intact, [(newer damaged checkpoint, why)])."""
    skipped = []
    for p in checkpoints_newest_first(run_dir):
        problem = checkpoint_problem(p, needs_stats, trust_pickle)
        if problem is None:
            return p, skipped
        skipped.append((p, problem))
    return None, skipped


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest intact checkpoint (model zip) of a run, or None."""
    return newest_intact_checkpoint(run_dir)[0]


def save_vecnormalize(vn, path: str | Path) -> Path:
    return atomic_write_text(path, json.dumps(vecnormalize_state(vn)))


def make_checkpoint_callback(save_freq: int, save_path: str | Path, save_vecnormalize_stats: bool = True,
                             wall_offset: float = 0.0):
    """An SB3 callback that checkpoints every ``save_freq`` calls (env steps of the VecEnv);
    ``latest.json`` names the newest with its env-steps and the run's wall time then [s]
    (``wall_offset``: the wall time before a resume)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class AtomicCheckpointCallback(BaseCallback):
        """Like SB3's ``CheckpointCallback``, but every file is written atomically (stats as JSON)."""

        def __init__(self):
            super().__init__()
            self.save_freq = int(save_freq)
            self.save_path = Path(save_path)

        def _on_training_start(self) -> None:
            self._t0 = time.time() - float(wall_offset)

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                self.save()
            return True

        def save(self) -> Path:
            name = f"model_{self.num_timesteps}_steps.zip"
            path = save_model_atomic(self.model, self.save_path / name)
            vn = self.model.get_vec_normalize_env()
            if save_vecnormalize_stats and vn is not None:
                save_vecnormalize(vn, vecnormalize_path(path))
            wall = round(time.time() - getattr(self, "_t0", time.time()), 1)
            atomic_write_text(self.save_path / "latest.json", json.dumps(
                {"model": name, "num_timesteps": int(self.num_timesteps), "wall_time_s": wall}))
            return path

    return AtomicCheckpointCallback()


# ------------------------------------------------------------------ the best model
def file_sha256(path: str | Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def save_best(out: str | Path, metric: str, value: float, timesteps: int,
              tiebreak: tuple[str, float] | None = None) -> Path:
    """``best.json`` beside ``best_model.zip``: its metric (and the tie-break metric's name and
    value, if any), and the zip's hash (so a stale record is noticed)."""
    out = Path(out)
    rec = {"metric": metric, "value": float(value), "timesteps": int(timesteps)}
    if tiebreak is not None:
        rec["tiebreak"], rec["tiebreak_value"] = tiebreak[0], float(tiebreak[1])
    rec["sha256"] = file_sha256(out / "best_model.zip")
    return atomic_write_text(out / "best.json", json.dumps(rec))


def read_best(out: str | Path, metric: str, tiebreak: str | None = None):
    """The persisted metric of ``best_model.zip``, or None if missing, stale (another zip) or
    another metric. With ``tiebreak`` (a metric name): ``(value, tiebreak value)``, or None
    if the record has no such tie-break."""
    out = Path(out)
    try:
        rec = json.loads((out / "best.json").read_text())
        ok = rec["metric"] == metric and rec["sha256"] == file_sha256(out / "best_model.zip")
        if not ok:
            return None
        if tiebreak is None:
            return float(rec["value"])
        return (float(rec["value"]), float(rec["tiebreak_value"])) if rec.get("tiebreak") == tiebreak else None
    except (OSError, ValueError, KeyError, TypeError):
        return None
