"""``formation-env benchmark``: the command line of the benchmark (arguments parsed by :mod:`formation_env.cli`)."""

from __future__ import annotations

import sys

from .api import benchmark
from .reference import default_path, make_reference, reference_table
from .settings import parse_set
from .splits import SPLIT_SIZE


def parse_horizon(text):
    """The ``--horizon`` string: ``"600"`` → 600 decisions, ``"0.1"`` / ``"1.0"`` → a fraction."""
    if text is None:
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"--horizon must be an int or a fraction in (0, 1], got {text!r}.") from None


def cli_main(args) -> int:
    """Run the benchmark of the parsed ``args``; ValueError for bad input (the caller prints it)."""
    episodes = args.episodes if args.episodes is not None else SPLIT_SIZE
    if args.reference:
        data = make_reference(default_path(), episodes=episodes, workers=args.workers,
                              progress=not args.no_progress)
        print(reference_table(data))
        print(f"wrote {default_path()}")
        return 0
    result = benchmark(args.policy or ["baseline"], variants=args.variants, episodes=episodes,
                       horizon=parse_horizon(args.horizon), workers=args.workers, out=args.out,
                       render=args.render, progress=not args.no_progress, resume=args.resume,
                       trust_pickle=args.trust_pickle, backend=args.backend, address=args.address,
                       settings=[parse_set(text) for text in args.set], start=args.start,
                       batch=args.batch, safety=args.safety)
    print(result.markdown())
    for policy, variant, warning in result.warnings:
        print(f"warning: {policy} on {variant}: {warning}", file=sys.stderr)
    for policy, variant, index, robots in result.invalid:
        print(f"warning: {policy} returned a non-finite action on {variant} episode {index} "
              f"({robots} robot(s)); the episode was stopped there and counts as a failure.",
              file=sys.stderr)
    print(f"wrote {args.out}/summary.md, summary.csv, episodes.json, plots/, trajectories/, journal/")
    return 0
