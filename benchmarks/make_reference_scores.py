"""Regenerate ``benchmarks/reference_scores.json`` (and ``.md``): the baseline on every variant's split.

    python benchmarks/make_reference_scores.py                 # the standard split (50 episodes)
    python benchmarks/make_reference_scores.py --episodes 10   # a quicker, smaller prefix of it
    python benchmarks/make_reference_scores.py --variants HugeSwarm --episodes 10 --merge
                                                   # one variant's rows, the others kept

Takes about (episodes × 12 variants × 3 s) / workers of CPU time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from formation_env.benchmark.reference import default_path, make_reference, reference_table  # noqa: E402
from formation_env.benchmark.splits import SPLIT_SIZE  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=SPLIT_SIZE)
    p.add_argument("--variants", default="all")
    p.add_argument("--workers", type=int, default=None, help="default: os.cpu_count()")
    p.add_argument("--out", default=str(default_path()))
    p.add_argument("--merge", action="store_true",
                   help="keep the other variants' rows of the existing file")
    args = p.parse_args(argv)
    t = time.perf_counter()
    data = make_reference(args.out, episodes=args.episodes, variants=args.variants,
                          workers=args.workers, merge=args.merge)
    print(reference_table(data))
    print(f"\nwrote {args.out} in {time.perf_counter() - t:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
