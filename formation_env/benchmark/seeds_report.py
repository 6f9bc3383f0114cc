"""Reports across training seeds with ``rliable``: IQM, stratified-bootstrap CIs, P(improvement), profiles.

One learned entry is several training seeds, each scored by the benchmark on
the same split episodes. :func:`seeds_report` takes, per policy label, a score
matrix of shape ``(n_runs, n_episodes)`` (row = a training seed, column = an
episode of the split; a scripted baseline is one run) and computes with
`rliable <https://github.com/google-research/rliable>`_ (Agarwal et al. 2021,
"Deep RL at the edge of the statistical precipice"):

| quantity | what | rliable |
|---|---|---|
| IQM | interquartile mean of all runs x episodes (the mean of the middle 50 %) | ``metrics.aggregate_iqm`` |
| 95 % CI of the IQM | stratified bootstrap (see below) | ``library.get_interval_estimates`` |
| P(improvement) | P(X better than the baseline) on an episode, averaged over the episodes (Mann-Whitney U / (n_x n_y), ties count ½), with its 95 % CI | ``metrics.probability_of_improvement`` |
| performance profile | fraction of runs x episodes scoring better than τ, for τ over the score range, with 95 % bands | ``library.create_performance_profile`` |

**Strata.** rliable's stratified bootstrap resamples the runs (training seeds)
within each stratum; here the strata are the split's episodes, so every
resample keeps the episode mix. With ``episode_bootstrap=True`` (the default)
the episodes are resampled as well (rliable's ``task_bootstrap``): the split's
episodes are a sample of the variant's episode distribution, and a scripted
baseline (one run) then gets a CI too. The probability of improvement is
bootstrapped over runs only (rliable's independent stratified bootstrap).

**Direction.** For metrics where lower is better (errors, collisions, effort,
times) "better" means lower: P(improvement) is P(X < baseline) and the profile
counts scores below τ. :data:`HIGHER_IS_BETTER` lists the others.

**Determinism.** rliable 1.2 draws its bootstrap indices from numpy's *global*
generator (it ignores ``random_state``), so each call here seeds that generator
with ``seed`` for its duration and restores its previous state afterwards: the
same scores and seed give the same report, bit for bit, and the caller's global
stream is left as it was (not thread-safe). The resamples are drawn as rliable
draws them, in its order, and their statistics computed for all of them at once
(:func:`interval_estimates`): rliable's numbers, bit for bit, without its
per-resample call (about 0.5 ms each, 1 ms more for scipy's trimmed mean).

**Input from the benchmark.** :func:`load_runs` reads the ``episodes.json`` of
several benchmark runs (one per training seed) into the matrices and checks
that they are comparable: the same variant, the same split episodes (index and
reset seed) and the same baseline scores (the deterministic controller scores
the same at the same settings; different numbers mean the runs were evaluated
at different settings, which is refused).

rliable is an optional dependency (the ``report`` extra:
``pip install 'formation-env[report]'``); this module imports without it.

Command line::

    python -m formation_env.benchmark.seeds_report --metric success --variant Tracking \\
        --run ppo=bench/seed0/episodes.json,bench/seed1/episodes.json,bench/seed2/episodes.json \\
        --out reports/tracking
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .episode import METRIC_UNITS

#: Metrics where a larger value is better; every other metric of the benchmark is an error or a cost.
HIGHER_IS_BETTER = frozenset({"success", "min_interagent_distance", "min_clearance", "return"})
REPS = 2000  # bootstrap resamples
CONFIDENCE = 0.95
SEED = 0
N_TAUS = 101  # thresholds of a performance profile
EXTRA_HINT = "pip install 'formation-env[report]'"
AGGREGATES = {"iqm": "IQM", "mean": "mean"}  # rliable's aggregate_iqm / aggregate_mean


def _rliable():
    try:
        from rliable import library, metrics
    except ImportError as exc:
        raise ImportError(f"The multi-seed report needs the rliable package: {EXTRA_HINT}.") from exc
    return library, metrics


@contextlib.contextmanager
def _seeded_global_numpy(seed: int):
    """Seed numpy's global generator for the block (rliable draws from it), then restore it."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(saved)


def score_matrix(values, label: str = "scores", metric: str = "score") -> np.ndarray:
    """``values`` as a finite float (n_runs, n_episodes) matrix; ``ValueError`` naming what is wrong."""
    try:
        x = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{label!r}: scores must be a rectangular list of runs x episodes of numbers "
                         f"({exc}).") from exc
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise ValueError(f"{label!r}: scores must have shape (n_runs, n_episodes) with at least one of "
                         f"each, got shape {x.shape}.")
    bad = ~np.isfinite(x)
    if bad.any():
        runs, eps = np.nonzero(bad)
        where = ", ".join(f"run {r} episode {e}" for r, e in list(zip(runs, eps))[:5])
        raise ValueError(f"{label!r}: {metric} is NaN or infinite in {int(bad.sum())} place(s) ({where}); "
                         "NaN means the metric does not apply or never happened (e.g. settling_time of an "
                         "episode that never settled): choose a metric defined for every episode.")
    return x


@dataclass
class SeedsReport:
    """The aggregates of :func:`seeds_report` (estimates in the metric's units).

    | attribute | meaning |
    |---|---|
    | metric, higher_is_better | the scored metric and its direction |
    | labels, baseline | policy labels in order; the label P(improvement) refers to (or None) |
    | n_runs, n_episodes | {label: int} |
    | iqm, iqm_ci | {label: float}, {label: (low, high)} |
    | improvement, improvement_ci | {label: P(label better than baseline)}, {label: (low, high)} (not for the baseline) |
    | taus, profiles, profile_ci | (T,) thresholds; {label: (T,)} fraction better than τ; {label: (2, T)} |
    | reps, seed, episode_bootstrap, confidence | how the bootstrap was drawn |
    | notes | lines printed under the table (e.g. the settings of the runs) |
    """

    metric: str
    higher_is_better: bool
    labels: list
    baseline: str | None
    n_runs: dict
    n_episodes: dict
    iqm: dict
    iqm_ci: dict
    improvement: dict
    improvement_ci: dict
    taus: np.ndarray
    profiles: dict
    profile_ci: dict
    reps: int
    seed: int
    episode_bootstrap: bool
    confidence: float
    notes: list = field(default_factory=list)
    aggregate: str = "iqm"

    @property
    def aggregate_name(self) -> str:
        return AGGREGATES[self.aggregate]

    def markdown(self) -> str:
        unit = METRIC_UNITS.get(self.metric, "")
        better = "higher" if self.higher_is_better else "lower"
        pct = f"{100 * self.confidence:g} %"
        lines = [
            f"# {self.metric} across training seeds",
            "",
            f"Metric `{self.metric}`" + (f" [{unit}]" if unit else "") + f", {better} is better. "
            + ("IQM = interquartile mean over runs x episodes" if self.aggregate == "iqm"
               else "mean over runs x episodes") + f"; {pct} CIs from {self.reps} stratified-bootstrap "
            f"resamples (seed {self.seed}; runs resampled per episode"
            + ("; episodes resampled too" if self.episode_bootstrap else "") + ") with rliable.",
            "",
        ]
        head = ["policy", "runs", "episodes", self.aggregate_name, f"{pct} CI"]
        if self.baseline is not None:
            head += [f"P(better than {self.baseline})", f"{pct} CI"]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        for lab in self.labels:
            lo, hi = self.iqm_ci[lab]
            row = [lab, str(self.n_runs[lab]), str(self.n_episodes[lab]), _fmt(self.iqm[lab]),
                   f"[{_fmt(lo)}, {_fmt(hi)}]"]
            if self.baseline is not None:
                if lab in self.improvement:
                    plo, phi = self.improvement_ci[lab]
                    row += [_fmt(self.improvement[lab], 3), f"[{_fmt(plo, 3)}, {_fmt(phi, 3)}]"]
                else:
                    row += ["(reference)", ""]
            lines.append("| " + " | ".join(row) + " |")
        if self.notes:
            lines += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(lines) + "\n"

    def plot(self, path: str | Path) -> str:
        """A PNG: IQM with its CI per policy (left), performance profiles with bands (right)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 4.2))
        FigureCanvasAgg(fig)
        ax_iqm, ax_prof = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.6]})
        colors = {lab: f"C{k % 10}" for k, lab in enumerate(self.labels)}
        y = np.arange(len(self.labels))
        for k, lab in enumerate(self.labels):
            lo, hi = self.iqm_ci[lab]
            ax_iqm.plot([lo, hi], [k, k], color=colors[lab], lw=6, alpha=0.5, solid_capstyle="butt")
            ax_iqm.plot([self.iqm[lab]], [k], "|", color="k", ms=14, mew=2)
        ax_iqm.set_yticks(y, self.labels)
        ax_iqm.invert_yaxis()
        unit = METRIC_UNITS.get(self.metric, "")
        ax_iqm.set_xlabel(f"{self.aggregate_name} of {self.metric}" + (f" [{unit}]" if unit else ""))
        ax_iqm.set_title(f"{self.aggregate_name}, {100 * self.confidence:g} % CI")
        for lab in self.labels:
            ax_prof.plot(self.taus, self.profiles[lab], color=colors[lab], lw=2, label=lab)
            lo, hi = self.profile_ci[lab]
            ax_prof.fill_between(self.taus, lo, hi, color=colors[lab], alpha=0.15)
        rel = ">" if self.higher_is_better else "<"
        ax_prof.set_xlabel(f"τ ({self.metric})")
        ax_prof.set_ylabel(f"fraction of runs x episodes with score {rel} τ")
        ax_prof.set_ylim(-0.02, 1.02)
        ax_prof.set_title("performance profile")
        ax_prof.legend(loc="best", fontsize="small")
        fig.tight_layout()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
        return str(path)

    def to_dict(self) -> dict:
        return {
            "metric": self.metric, "aggregate": self.aggregate, "higher_is_better": self.higher_is_better,
            "labels": self.labels,
            "baseline": self.baseline, "n_runs": self.n_runs, "n_episodes": self.n_episodes,
            "iqm": self.iqm, "iqm_ci": {k: list(v) for k, v in self.iqm_ci.items()},
            "improvement": self.improvement,
            "improvement_ci": {k: list(v) for k, v in self.improvement_ci.items()},
            "reps": self.reps, "seed": self.seed, "episode_bootstrap": self.episode_bootstrap,
            "confidence": self.confidence, "notes": self.notes,
        }

    def save(self, out_dir: str | Path) -> dict:
        """``seeds_report.md``, ``seeds_report.json`` and ``performance_profile.png`` under ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "seeds_report.md").write_text(self.markdown())
        (out / "seeds_report.json").write_text(json.dumps(self.to_dict(), indent=1))
        png = self.plot(out / "performance_profile.png")
        return {"markdown": str(out / "seeds_report.md"), "json": str(out / "seeds_report.json"),
                "plot": png}


def _fmt(x: float, digits: int = 4) -> str:
    if not math.isfinite(x):
        return "n/a"
    return f"{x:.{digits}g}"


def seeds_report(scores: Mapping[str, object], metric: str = "success", *, baseline: str | None = "baseline",
                 higher_is_better: bool | None = None, reps: int = REPS, seed: int = SEED,
                 episode_bootstrap: bool = True, taus=None, confidence: float = CONFIDENCE,
                 notes: Sequence[str] = (), aggregate: str = "iqm", profiles: bool = True) -> SeedsReport:
    """Aggregate ``scores`` ({label: (n_runs, n_episodes)}) across runs (see the module docs).

    | argument | meaning |
    |---|---|
    | scores | per label, a matrix of runs x episodes (a list of lists or an array; a 1-D list is one run) |
    | metric | the benchmark metric the scores are of (names the direction and unit) |
    | baseline | the label P(improvement) refers to (None: no P(improvement)) |
    | higher_is_better | override the direction (default: ``metric in HIGHER_IS_BETTER``) |
    | reps, seed | bootstrap resamples, seed of the bootstrap |
    | episode_bootstrap | resample the episodes too (rliable's ``task_bootstrap``) |
    | taus | thresholds of the profiles (default: 101 points over the scores' range) |
    | aggregate | ``"iqm"`` (default) or ``"mean"`` (e.g. for 0/1 success, whose IQM is 0 or 1): the estimate in ``iqm`` / ``iqm_ci`` |
    | profiles | compute the performance profiles (False: ``profiles`` and ``profile_ci`` empty; they are drawn last, so nothing else changes) |

    Every label must have the same number of episodes (the same split episodes,
    in the same order: column k of every matrix is the same episode).
    """
    library, metrics = _rliable()
    if aggregate not in AGGREGATES:
        raise ValueError(f"aggregate must be one of {sorted(AGGREGATES)}, got {aggregate!r}.")
    if not isinstance(scores, Mapping) or not scores:
        raise ValueError("scores must be a non-empty mapping {label: runs x episodes}.")
    if isinstance(reps, bool) or not isinstance(reps, (int, np.integer)) or reps < 10:
        raise ValueError(f"reps (bootstrap resamples) must be an integer >= 10, got {reps!r}.")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**32:
        raise ValueError(f"seed must be an integer in [0, 2**32), got {seed!r}.")
    if not (isinstance(confidence, float) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be a float in (0, 1), e.g. 0.95, got {confidence!r}.")
    mats = {str(k): score_matrix(v, str(k), metric) for k, v in scores.items()}
    widths = {k: m.shape[1] for k, m in mats.items()}
    if len(set(widths.values())) != 1:
        raise ValueError(f"Every label needs the same episodes (columns); got episodes per label {widths}.")
    if baseline is not None and baseline not in mats:
        raise ValueError(f"baseline {baseline!r} is not among the labels {list(mats)}; pass baseline=None "
                         "for no probability of improvement, or name one of them.")
    hib = metric in HIGHER_IS_BETTER if higher_is_better is None else bool(higher_is_better)
    sign = 1.0 if hib else -1.0  # rliable's P(improvement) and profiles count "greater"
    if taus is None:
        allx = np.concatenate([m.ravel() for m in mats.values()])
        lo, hi = float(allx.min()), float(allx.max())
        taus = np.linspace(lo, hi, N_TAUS) if hi > lo else np.array([lo - 0.5, lo, lo + 0.5])
    taus = np.asarray(taus, dtype=float)
    if taus.ndim != 1 or taus.size < 2 or not np.all(np.isfinite(taus)):
        raise ValueError("taus must be a 1-D list of at least 2 finite thresholds.")

    aggregate_fn = {"iqm": metrics.aggregate_iqm, "mean": metrics.aggregate_mean}[aggregate]

    def iqm(x):
        return np.array([aggregate_fn(x)])

    def profile(x, t):  # x in the metric's own units
        return _profile_batch(np.asarray(x, float)[None], t, hib)[0]

    if _RLIABLE_LOOP:  # rliable's own bootstrap loop (the tests compare it with the vectorised one)
        def estimates(scores, func, batch, task_bootstrap):
            if func is None:
                return library.create_performance_profile(
                    scores, taus, custom_profile_func=profile, task_bootstrap=task_bootstrap, reps=int(reps),
                    confidence_interval_size=confidence)
            return library.get_interval_estimates(scores, func, reps=int(reps), task_bootstrap=task_bootstrap,
                                                  confidence_interval_size=confidence)
    else:
        def estimates(scores, func, batch, task_bootstrap):
            if func is None:
                func = lambda x: profile(x, taus)  # noqa: E731
            return interval_estimates(scores, func, batch, int(reps), confidence, task_bootstrap)

    with _seeded_global_numpy(int(seed)):
        point, ci = estimates(mats, iqm, _BATCH_AGGREGATES[aggregate], episode_bootstrap)
        improvement, improvement_ci = {}, {}
        if baseline is not None:
            pairs = {k: [sign * m, sign * mats[baseline]] for k, m in mats.items() if k != baseline}
            if pairs:
                # The resamples use probability_of_improvement's formula vectorised (scipy's
                # mannwhitneyu costs ~3 ms per episode and resample); the point estimate is
                # rliable's own, and the tests check the two agree.
                _, p_ci = estimates(pairs, _poi, _poi_batch, False)
                improvement = {k: float(metrics.probability_of_improvement(*pairs[k])) for k in pairs}
                improvement_ci = {k: (float(v[0, 0]), float(v[1, 0])) for k, v in p_ci.items()}
        prof, profile_ci = (estimates(mats, None, lambda x: _profile_batch(x, taus, hib), episode_bootstrap)
                            if profiles else ({}, {}))
    return SeedsReport(
        metric=metric, higher_is_better=hib, labels=list(mats), baseline=baseline,
        n_runs={k: int(m.shape[0]) for k, m in mats.items()}, n_episodes=widths,
        iqm={k: float(v[0]) for k, v in point.items()},
        iqm_ci={k: (float(v[0, 0]), float(v[1, 0])) for k, v in ci.items()},
        improvement=improvement, improvement_ci=improvement_ci, taus=taus,
        profiles={k: np.asarray(v, float) for k, v in prof.items()},
        profile_ci={k: np.asarray(v, float) for k, v in profile_ci.items()},
        reps=int(reps), seed=int(seed), episode_bootstrap=bool(episode_bootstrap),
        confidence=confidence, notes=list(notes), aggregate=aggregate)


_RLIABLE_LOOP = False  # True: rliable's per-resample loop instead of interval_estimates (the same numbers)


def interval_estimates(scores: Mapping, func, batch, reps: int, confidence: float, task_bootstrap: bool):
    """rliable's ``get_interval_estimates(scores, func, method="percentile")``, the same numbers
    from the same draws of numpy's global generator, with the resamples' statistic vectorised.

    rliable (through ``arch``) draws, per resample, the runs of every episode
    (``np.random.choice(n_runs, (n_runs, n_episodes))``, then the episodes with
    ``task_bootstrap``) for a matrix, or each matrix's runs in turn for a list of matrices,
    and calls ``func`` on each resample (~0.5 ms of overhead each). Here the draws are made in
    that order, the resamples stacked, and ``batch`` (the stacked resamples → (reps, k))
    computes ``func`` of all of them at once. Returns ({key: func(scores)}, {key: (2, k)
    lower and upper percentiles}).
    """
    alpha = (1.0 - confidence) / 2
    pct = list(np.array([100 * p for p in np.array([[alpha, 1.0 - alpha]])])[0])
    point, ci = {}, {}
    for key, x in scores.items():
        arrays = [x] if isinstance(x, np.ndarray) else list(x)
        point[key] = func(x) if isinstance(x, np.ndarray) else func(*x)
        picks = [np.empty((reps,) + a.shape, np.intp) for a in arrays]
        task = np.empty((reps, 1, arrays[0].shape[1]), np.intp)
        grid = np.arange(arrays[0].shape[1])[None]  # the strata: every episode in place
        for r in range(reps):
            for a, p in zip(arrays, picks):
                p[r] = np.random.choice(a.shape[0], a.shape, replace=True)
            if task_bootstrap and isinstance(x, np.ndarray):
                task[r] = np.random.choice(arrays[0].shape[1], (1, arrays[0].shape[1]), replace=True)
            else:
                task[r] = grid
        stacked = [a[p, task] for a, p in zip(arrays, picks)]
        values = np.asarray(batch(*stacked), float).reshape(reps, -1)
        lower, upper = np.zeros(values.shape[1]), np.zeros(values.shape[1])
        for i in range(values.shape[1]):
            lower[i], upper[i] = np.percentile(values[:, i], pct)
        ci[key] = np.vstack((lower, upper))
    return point, ci


def _iqm_batch(x: np.ndarray) -> np.ndarray:
    """(reps,) rliable's ``aggregate_iqm`` (scipy's ``trim_mean(·, 0.25, axis=None)``) of each
    resample ``x`` (reps, n_runs, E): the same partition and mean, row by row."""
    flat = x.reshape(x.shape[0], -1)
    n = flat.shape[1]
    lo = int(0.25 * n)
    hi = n - lo
    return np.mean(np.partition(flat, (lo, hi - 1), -1)[:, lo:hi], axis=-1)


def _mean_batch(x: np.ndarray) -> np.ndarray:
    """(reps,) rliable's ``aggregate_mean`` (the mean over episodes of the mean over runs) of each resample."""
    return np.mean(np.mean(x, axis=1), axis=-1)


_BATCH_AGGREGATES = {"iqm": _iqm_batch, "mean": _mean_batch}


def _poi_batch(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(reps,) :func:`_poi` of each resample pair ``x`` (reps, n_x, E), ``y`` (reps, n_y, E)."""
    gt = (x[:, :, None, :] > y[:, None, :, :]).mean((1, 2))
    eq = (x[:, :, None, :] == y[:, None, :, :]).mean((1, 2))
    return np.mean(gt + 0.5 * eq, axis=-1)


def _profile_batch(x: np.ndarray, taus: np.ndarray, hib: bool) -> np.ndarray:
    """(reps, len(taus)) the profile of each resample: the share of runs × episodes beyond each τ."""
    flat = np.asarray(x, float).reshape(x.shape[0], -1, 1)
    return ((flat > taus) if hib else (flat < taus)).mean(1)


def _poi(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(1,) rliable's ``probability_of_improvement(x, y)``: per episode U / (n_x n_y), ties ½, averaged.

    ``x`` (n_x, E), ``y`` (n_y, E); the Mann-Whitney U of x over y counts the pairs
    with x > y plus half the ties, which is what scipy's midranks give.
    """
    return np.array([float(_poi_batch(x[None], y[None])[0])])


# ------------------------------------------------------------- benchmark files
def _read_episodes(path: str | Path) -> dict:
    p = Path(path)
    if p.is_dir():
        p = p / "episodes.json"
    if not p.is_file():
        raise ValueError(f"{str(p)!r} does not exist; pass a benchmark run's episodes.json (or its directory).")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{str(p)!r} is not valid JSON: {exc}.") from exc
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise ValueError(f"{str(p)!r} is not a benchmark episodes.json (no 'episodes' list).")
    data["_path"] = str(p)
    return data


def _pick(data: dict, variant: str | None, policy: str | None, reference: str) -> tuple[str, str]:
    variants = data.get("variants") or sorted({e["variant"] for e in data["episodes"]})
    if variant is None:
        if len(variants) != 1:
            raise ValueError(f"{data['_path']} holds variants {variants}; choose one with variant=/--variant.")
        variant = variants[0]
    elif variant not in variants:
        raise ValueError(f"{data['_path']} has no episodes of variant {variant!r} (it has {variants}).")
    policies = data.get("policies") or sorted({e["policy"] for e in data["episodes"]})
    if policy is None:
        learned = [p for p in policies if p != reference]
        if len(learned) != 1:
            raise ValueError(f"{data['_path']} holds policies {policies}; name the one to report with "
                             "policy=/LABEL=PATH:POLICY.")
        policy = learned[0]
    elif policy not in policies:
        raise ValueError(f"{data['_path']} has no policy {policy!r} (it has {policies}).")
    return variant, policy


def _episodes_of(data: dict, policy: str, variant: str, metric: str) -> tuple[list, list]:
    eps = sorted((e for e in data["episodes"] if e["policy"] == policy and e["variant"] == variant),
                 key=lambda e: e["index"])
    if not eps:
        raise ValueError(f"{data['_path']}: no episodes of policy {policy!r} on {variant!r}.")
    if metric not in eps[0]["metrics"]:
        raise ValueError(f"{data['_path']}: unknown metric {metric!r}; metrics are {sorted(eps[0]['metrics'])}.")
    ids = [(int(e["index"]), str(e["seed"])) for e in eps]
    vals = [math.nan if e["metrics"][metric] is None else float(e["metrics"][metric]) for e in eps]
    return ids, vals


def load_runs(runs: Mapping[str, Sequence], metric: str, *, variant: str | None = None,
              baseline: str = "baseline") -> tuple[dict, list]:
    """({label: (n_runs, n_episodes)}, notes) from benchmark ``episodes.json`` files, one per training seed.

    ``runs`` maps a label to its files (or run directories); an entry may be
    ``(path, policy)`` to name the policy inside the file (default: the one
    policy that is not ``baseline``). The baseline's episodes of the first file
    become the ``baseline`` row (one run). Refused (``ValueError``): files of
    different episodes, or whose baseline scores differ (evaluated at different
    settings), or without a baseline.
    """
    if not isinstance(runs, Mapping) or not runs:
        raise ValueError("runs must be a non-empty mapping {label: [episodes.json, ...]}.")
    if baseline in runs:
        raise ValueError(f"{baseline!r} is taken from the files' baseline episodes; give the runs other labels.")
    out: dict[str, list] = {}
    ref_ids = ref_base = ref_path = None
    settings_notes: list[str] = []
    for label, entries in runs.items():
        if isinstance(entries, (str, Path)):
            entries = [entries]
        rows = []
        for entry in entries:
            path, policy = (entry if isinstance(entry, (tuple, list)) else (entry, None))
            data = _read_episodes(path)
            v, pol = _pick(data, variant, policy, baseline)
            variant = v
            ids, vals = _episodes_of(data, pol, v, metric)
            try:
                base_ids, base_vals = _episodes_of(data, baseline, v, metric)
            except ValueError as exc:
                raise ValueError(f"{data['_path']} has no {baseline!r} episodes on {v!r}; benchmark each "
                                 f"model together with the baseline (--policy baseline).") from exc
            if base_ids != ids:
                raise ValueError(f"{data['_path']}: {pol!r} and {baseline!r} ran different episodes.")
            if ref_ids is None:
                ref_ids, ref_base, ref_path = ids, base_vals, data["_path"]
                st = data.get("settings") or {}
                mc = (st.get("max_cycles") or {}).get(v)
                settings_notes.append(f"variant {v}, {len(ids)} split episodes (indices {ids[0][0]}-"
                                      f"{ids[-1][0]}), max_cycles {mc}, horizon {st.get('horizon')}; "
                                      f"baseline episodes from {ref_path}")
            elif ids != ref_ids:
                raise ValueError(f"{data['_path']} ran other episodes than {ref_path} (index, seed); "
                                 "benchmark every run with the same --episodes.")
            elif not np.array_equal(np.array(base_vals), np.array(ref_base), equal_nan=True):
                raise ValueError(f"The baseline's {metric} differs between {ref_path} and {data['_path']}: "
                                 "the runs were evaluated at different settings; re-run them at the same "
                                 "settings before comparing.")
            rows.append(vals)
        out[str(label)] = rows
    return {baseline: [ref_base], **out}, settings_notes  # the reference first in tables


# ------------------------------------------------------------------ command
def _parse_run(text: str) -> tuple[str, list]:
    if "=" not in text:
        raise ValueError(f"--run expects LABEL=PATH[,PATH...] (PATH may end with :POLICY), got {text!r}.")
    label, _, rest = text.partition("=")
    entries = []
    for item in filter(None, rest.split(",")):
        path, sep, policy = item.rpartition(":")
        entries.append((path, policy) if sep and not Path(item).exists() else item)
    if not label or not entries:
        raise ValueError(f"--run expects LABEL=PATH[,PATH...], got {text!r}.")
    return label, entries


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m formation_env.benchmark.seeds_report",
        description="Report a metric across training seeds (IQM, bootstrap CIs, P(improvement), profiles).")
    parser.add_argument("--run", action="append", required=True, metavar="LABEL=PATH[,PATH...]",
                        help="one benchmark episodes.json (or run dir) per training seed; repeatable")
    parser.add_argument("--metric", default="success", help="benchmark metric (default: success)")
    parser.add_argument("--variant", help="variant, if the files hold several")
    parser.add_argument("--reps", type=int, default=REPS, help=f"bootstrap resamples (default {REPS})")
    parser.add_argument("--seed", type=int, default=SEED, help="bootstrap seed (default 0)")
    parser.add_argument("--no-episode-bootstrap", action="store_true",
                        help="resample only the runs, not the episodes")
    parser.add_argument("--out", default="seeds_report", help="output directory")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    args = parser.parse_args(argv)
    try:
        runs = dict(_parse_run(r) for r in args.run)
        scores, notes = load_runs(runs, args.metric, variant=args.variant)
        rep = seeds_report(scores, args.metric, reps=args.reps, seed=args.seed,
                           episode_bootstrap=not args.no_episode_bootstrap, notes=notes)
        paths = rep.save(args.out)
    except (ValueError, ImportError) as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(rep.markdown())
    print(f"wrote {paths['markdown']}, {paths['json']}, {paths['plot']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
