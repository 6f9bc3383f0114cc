"""The ``formation-env`` command line.

| command | does |
|---|---|
| ``formation-env list`` | the registered ids |
| ``formation-env render --out DIR`` | one picture per variant (baseline rollout) |
| ``formation-env reproduce --out DIR`` | the paper's eight experiments: figures, GIF, score table |
| ``formation-env benchmark --policy P --variants V`` | score policies on the variants' evaluation splits |
| ``formation-env zoo list`` / ``zoo leaderboard`` / ``zoo add RUN --entry NAME`` | the shipped trained models, their leaderboard, adding a run |

A bad argument or input is reported in one line naming what is wrong (exit
status 2); ``--debug`` shows the traceback instead. Ctrl-C exits with 130.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

# Errors of the input (a file, a value, a spec): one line, exit status 2.
USER_ERRORS = (ValueError, OSError, LookupError, TypeError)


def run_reporting_errors(prog: str, debug: bool, command: Callable[[], int]) -> int:
    """``command()``, with errors as one line on stderr (exit 2; 1 for an unexpected one) unless ``debug``."""
    if debug:
        return command()
    try:
        return command()
    except KeyboardInterrupt as exc:
        msg = getattr(exc, "message", None) or "interrupted"
        print(f"{prog}: {msg}", file=sys.stderr)
        return 130
    except USER_ERRORS as exc:
        text = " ".join(str(exc).split()) or type(exc).__name__
        print(f"{prog}: error: {text}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug: still one line, with the way to see more
        text = " ".join(str(exc).split())
        print(f"{prog}: unexpected error {type(exc).__name__}: {text} (run with --debug for the traceback)",
              file=sys.stderr)
        return 1


def _count(low: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {v}")
        return v

    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="formation-env", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)
    debug = dict(action="store_true", default=argparse.SUPPRESS, help="show the traceback of an error")
    p = sub.add_parser("list", help="list the registered ids")
    p.add_argument("--debug", **debug)
    p = sub.add_parser("render", help="render each variant after a baseline rollout")
    p.add_argument("--out", default="results/variants")
    p.add_argument("--variants", nargs="*", default=None)
    p.add_argument("--seed", type=_count(0), default=0)
    p.add_argument("--steps", type=_count(1), default=None, help="decisions per rollout (default: full)")
    p.add_argument("--debug", **debug)
    p = sub.add_parser("reproduce", help="the paper's experiments with the baseline")
    p.add_argument("--out", default="results")
    p.add_argument("--seeds", type=_count(1), default=None, help="number of seeds (default: the default set)")
    p.add_argument("--horizon-scale", type=float, default=1.0, help="shorten runs, e.g. 0.1")
    p.add_argument("--experiments", nargs="*", default=None, help="e.g. 4a 7b")
    p.add_argument("--no-gif", action="store_true")
    p.add_argument("--debug", **debug)
    p = sub.add_parser("benchmark", help="score policies on the variants' fixed evaluation splits")
    p.add_argument("--policy", action="append", default=None,
                   help="baseline | zero | random | model.zip | zoo:<variant>/<entry>[/<seed>] | rllib:<dir> | "
                        "module:callable (repeatable; default baseline). module:callable imports and runs that code")
    p.add_argument("--variants", nargs="+", default=["paper"],
                   help="all | paper | names or ids (space- or comma-separated)")
    p.add_argument("--episodes", type=_count(1), default=None, help="episodes per variant (default: the split, 50)")
    p.add_argument("--start", type=_count(0), default=0,
                   help="first split episode (default 0); e.g. 10 to skip the episodes that selected a model")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="env setting on top of every row's, e.g. substeps=5 or rewards.collision=50 (value read "
                        "as JSON; repeatable). Models are scored at their recorded settings by default")
    p.add_argument("--horizon", default=None,
                   help="decisions per episode (int) or a fraction of the variant's (e.g. 0.1)")
    p.add_argument("--workers", type=_count(1), default=None, help="processes (default: os.cpu_count())")
    p.add_argument("--safety", default=None, metavar="cbf[:gamma=G,margin=M,lookahead=L,activation=A,slide=S]",
                   help="every policy through the CBF safety filter (baselines.SafetyFilter)")
    p.add_argument("--batch", type=_count(1), default=None,
                   help="episodes per batched world, at most (default: a policy row and variant's episodes "
                        "shared between the workers, within a memory budget; 1: one episode at a time)")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local processes, or Ray tasks (needs formation-env[ray]; --workers in flight)")
    p.add_argument("--address", default=None,
                   help="with --backend ray: a running cluster (host:port, auto, ray://...); default: a private local Ray")
    p.add_argument("--out", default="results/benchmark",
                   help="output directory (a fresh run replaces the benchmark files of an earlier one)")
    p.add_argument("--render", type=_count(0), default=0, help="GIFs of the first N episodes per policy and variant")
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted run journalled in --out (same settings)")
    p.add_argument("--trust-pickle", action="store_true",
                   help="load .zip models with SB3's full load, which runs the pickled code inside "
                        "(only for files you trust; default: weights only)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--reference", action="store_true",
                   help="regenerate benchmarks/reference_scores.json (baseline, all variants)")
    p.add_argument("--debug", **debug)
    p = sub.add_parser("zoo", help="the shipped trained models: list, leaderboard, add a run")
    p.add_argument("action", choices=["list", "leaderboard", "add"])
    p.add_argument("run", nargs="?", default=None, help="add: the formation-train run directory")
    p.add_argument("--entry", default=None, help="add: the entry's name, e.g. residual_safe")
    p.add_argument("--replace", action="store_true", help="add: overwrite a seed the zoo has already")
    p.add_argument("--model", choices=["best_model", "final_model"], default="best_model",
                   help="add: which model of the run (default: the one its evaluation selected)")
    p.add_argument("--variants", nargs="+", default=None,
                   help="leaderboard: only these variants (with --readme, only their rows are replaced)")
    p.add_argument("--episodes", type=_count(1), default=50, help="leaderboard: held-out episodes per entry")
    p.add_argument("--workers", type=_count(1), default=None, help="leaderboard: processes")
    p.add_argument("--out", default="results/zoo", help="leaderboard: output directory")
    p.add_argument("--readme", default=None, help="leaderboard: write the table between the markers of this Markdown file (docs/zoo.md)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--debug", **debug)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_reporting_errors("formation-env", args.debug, lambda: _run(args))


def _run(args) -> int:
    if args.command == "list":
        from .registration import ENV_IDS

        print("\n".join(ENV_IDS))
        return 0
    if args.command == "render":
        from .analysis import render_variants

        for path in render_variants(args.out, args.variants, seed=args.seed, steps=args.steps):
            print(path)
        return 0
    if args.command == "reproduce":
        from .reproduce import reproduce

        reproduce(args.out, n_seeds=args.seeds, horizon_scale=args.horizon_scale,
                  experiments=args.experiments, gif=not args.no_gif)
        return 0
    if args.command == "benchmark":
        from .benchmark.cli import cli_main

        return cli_main(args)
    if args.command == "zoo":
        return _zoo(args)
    return 1


def _zoo(args) -> int:
    from . import zoo

    if args.action == "list":
        rows = zoo.entries()
        if not rows:
            print(f"the zoo in {zoo.root()} is empty")
        for e in rows:
            print(f"{e.spec}  ({len(e.seeds)} seeds: {', '.join(e.seeds)})")
        return 0
    if args.action == "add":
        if not args.run or not args.entry:
            raise ValueError("zoo add needs the run directory and --entry NAME.")
        print(zoo.add(args.run, args.entry, model=args.model, replace=args.replace))
        return 0
    from .zoo.leaderboard import check_readme, leaderboard, markdown, save, write_readme

    if args.readme:  # a README that cannot take the table fails now, not after the scoring
        check_readme(args.readme, args.variants)
    rows = leaderboard(args.variants, episodes=args.episodes, workers=args.workers,
                       progress=not args.no_progress)
    if not rows:
        raise ValueError(f"No zoo entries to score in {zoo.root()}" +
                         (f" for {args.variants}" if args.variants else "") + ".")
    paths = save(rows, args.out)
    table = markdown(rows)
    print(table)
    if args.readme:
        write_readme(args.readme, table, variants=args.variants)
        scored = sorted({r["variant"] for r in rows})
        print(f"wrote the leaderboard into {args.readme}"
              + (f" (the rows of {', '.join(scored)}; the others kept)" if args.variants else ""))
    print(f"wrote {paths['markdown']}, {paths['json']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
