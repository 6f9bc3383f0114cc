"""The benchmark's journal: every finished episode on disk as it completes, so a run can resume.

Under ``out/journal/``:

| file | contents |
|---|---|
| ``run.json`` | what the run is (policies, model file hashes, variants, horizons, tolerances, version) |
| ``<policy>/<variant>/episode_<k>.json`` | one finished episode: seed, metrics, error curves |

Each file is written atomically (a temporary file, then a rename), and an
episode's trajectory ``.npz`` is written before its journal entry, so after
a crash or a kill (``SIGKILL`` included) every journal entry is complete and
its trajectory is on disk. Numbers are stored as JSON's shortest round-trip
form of the float64 / float32 values (NaN as ``NaN``), so a resumed run
gives exactly the numbers of an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np

from .._atomic import atomic_write_text, remove_stray_temporaries
from .episode import METRICS, EpisodeResult

# Files and folders a benchmark writes under ``out`` (a fresh run removes the previous run's, by
# the names it gives them: a file of the user's own in plots/ or gifs/ stays).
OUTPUT_FILES = ("summary.md", "summary.csv", "episodes.json")
OUTPUT_DIRS = {"journal": "*.json", "trajectories": "episode_*.npz", "gifs": "*.gif", "plots": "*.png"}
_OURS = {"plots": re.compile(rf"^(curves_[A-Za-z0-9_]+|{'|'.join(METRICS)})\.png$"),
         "gifs": re.compile(r"^.+_[A-Za-z0-9_]+_\d+\.gif$")}
LOCK = ".benchmark.lock"


def check_out_dir(out, create: bool = True) -> Path:
    """``out`` as a Path of a directory that exists (created) and is writable; ValueError otherwise.

    ``create=False`` checks only what can be checked without creating it (a path, not a file).
    """
    if isinstance(out, bytes):
        out = out.decode()
    if not isinstance(out, (str, Path)):
        raise ValueError(f"out must be a directory path, got {type(out).__name__}.")
    if str(out).strip() == "":
        raise ValueError("out must be a directory path, got an empty string (use '.' for the current directory).")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"out {str(path)!r} is a file, not a directory; pass a directory for the results.")
    if not create:
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"Cannot create the output directory {str(path)!r}: {exc.strerror or exc}.") from exc
    probe = path / ".write_test.tmp"
    try:
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"The output directory {str(path)!r} is not writable: {exc.strerror or exc}.") from exc
    return path


def inside(out: Path, path: Path) -> Path:
    """``path``, after checking that it lies under ``out`` (no label or name escapes the folder)."""
    root = out.resolve()
    p = path.resolve()
    if root != p and root not in p.parents:
        raise ValueError(f"{str(path)!r} would be written outside the output directory {str(out)!r}.")
    return path


def clear_outputs(out: Path) -> None:
    """Remove the files a previous benchmark wrote under ``out`` (and nothing else)."""
    for name in OUTPUT_FILES:
        (out / name).unlink(missing_ok=True)
    for folder, pattern in OUTPUT_DIRS.items():
        d = out / folder
        if not d.is_dir():
            continue
        ours = _OURS.get(folder)
        for p in d.rglob(pattern):
            if p.is_file() and (ours is None or ours.match(p.name)):
                p.unlink()
        remove_stray_temporaries(d)
        for sub in sorted((q for q in d.rglob("*") if q.is_dir()), key=lambda q: -len(q.parts)):
            if not any(sub.iterdir()):
                sub.rmdir()
        if not any(d.iterdir()):
            shutil.rmtree(d)


def episode_to_json(e: EpisodeResult) -> str:
    return json.dumps({
        "policy": e.policy, "variant": e.variant, "index": e.index, "seed": str(e.seed),
        "metrics": e.metrics, "curve_stride": e.curve_stride,
        "curves": {k: [float(x) for x in v] for k, v in e.curves.items()},
    })


def episode_from_json(text: str) -> EpisodeResult:
    d = json.loads(text)
    curves = {k: np.asarray(v, np.float32) for k, v in d["curves"].items()}
    return EpisodeResult(d["policy"], d["variant"], int(d["index"]), int(d["seed"]),
                         {k: float(v) for k, v in d["metrics"].items()}, curves, int(d["curve_stride"]))


class Journal:
    """``out/journal``: the run's description and one entry per finished episode."""

    def __init__(self, out: Path, run: dict):
        self.out = Path(out)
        self.dir = self.out / "journal"
        self.run = json.loads(json.dumps(run))  # as it reads back from disk

    def entry_path(self, label: str, variant: str, index: int) -> Path:
        return inside(self.out, self.dir / label / variant / f"episode_{index:04d}.json")

    def start(self, resume: bool) -> dict:
        """Begin a fresh run (previous outputs removed) or resume one; returns the finished episodes.

        ``{(label, variant, index): EpisodeResult}``; a resume of a different run
        (other policies, model files, variants, horizons, tolerances or version) is refused.
        """
        marker = self.dir / "run.json"
        if not resume:
            clear_outputs(self.out)
            atomic_write_text(marker, json.dumps(self.run, indent=1))
            return {}
        if not marker.is_file():
            raise ValueError(f"Nothing to resume in {str(self.out)!r}: no journal/run.json there "
                             "(start the run without --resume).")
        try:
            old = json.loads(marker.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{marker} is damaged ({exc}); start the run again without --resume.") from exc
        diff = sorted(k for k in set(old) | set(self.run) if old.get(k) != self.run.get(k))
        if diff:
            details = "; ".join(f"{k}: {old.get(k)!r} before, {self.run.get(k)!r} now" for k in diff)
            raise ValueError(f"--resume: {str(self.out)!r} holds a different benchmark run ({details}); "
                             "rerun with the same settings, or without --resume to start afresh.")
        remove_stray_temporaries(self.out)
        done = {}
        for p in self.dir.rglob("episode_*.json"):
            try:
                e = episode_from_json(p.read_text())
            except (ValueError, KeyError, TypeError):
                continue  # not ours or unreadable: the episode runs again
            if any(m not in e.metrics for m in METRICS):
                continue  # an older version's entry, without a metric of today's: it runs again
            done[(e.policy, e.variant, e.index)] = e
        return done

    def record(self, e: EpisodeResult) -> None:
        atomic_write_text(self.entry_path(e.policy, e.variant, e.index), episode_to_json(e))


def config_digest(config) -> str:
    """sha256 of everything a config holds (fields, formation coordinates, obstacles, rewards):
    the journal pins each variant's full definition, not only its name."""
    def walk(x):
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            return [type(x).__name__, {f.name: walk(getattr(x, f.name)) for f in dataclasses.fields(x)}]
        if isinstance(x, np.ndarray):
            return ["ndarray", str(x.dtype), list(x.shape), hashlib.sha256(np.ascontiguousarray(x).tobytes()).hexdigest()]
        if isinstance(x, dict):
            return {str(k): walk(v) for k, v in sorted(x.items(), key=lambda kv: str(kv[0]))}
        if isinstance(x, (list, tuple)):
            return [walk(v) for v in x]
        if x is None or isinstance(x, (bool, int, float, str)):
            return repr(x)
        if isinstance(x, np.generic):
            return repr(x.item())
        state = getattr(x, "_values", None) or getattr(x, "__dict__", None)  # RewardWeights, plain objects
        return [type(x).__qualname__, walk(dict(state)) if state is not None else repr(x)]
    return hashlib.sha256(json.dumps(walk(config), sort_keys=True).encode()).hexdigest()


class OutLock:
    """``out/.benchmark.lock``: one benchmark writes into a folder at a time.

    Taken with O_EXCL; a lock whose process is gone (a killed run) is taken over.
    """

    def __init__(self, out: Path):
        self.path = Path(out) / LOCK
        self.held = False

    def __enter__(self):
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pid = _lock_owner(self.path)
                if pid is not None and pid != os.getpid() and _alive(pid):
                    raise ValueError(f"Another benchmark (process {pid}) is writing into {str(self.path.parent)!r}; "
                                     "wait for it or choose another --out.") from None
                self.path.unlink(missing_ok=True)  # a stale lock of a run that died
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(str(os.getpid()))
            self.held = True
            return self
        raise ValueError(f"Could not lock {str(self.path)!r}; remove it if no benchmark runs there.")

    def __exit__(self, *exc):
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False
        return False


def _lock_owner(path: Path) -> int | None:
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
