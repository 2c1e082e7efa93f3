#!/usr/bin/env python3
"""How a run's training episodes ended, per block of iterations, from its progress.csv.

    python tools/endings.py runs/gpu/chair-sd-rm-open-s0 runs/gpu/chair-sd-rl-open-s0 --block 10
    python tools/endings.py RUN... --block 10 --json endings.json

For each run and each block of ``--block`` iterations: the episodes that ended in it, the share of
them that ended by each reason (the trainer's, `PROGRESS_REASONS`; an episode ends for one reason,
the first that applies), the mean episode length and the mean training tracking
score. This is the table behind "which endings dominate early in training" (`docs/results.md`).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from robotmover.train.checkpoint import PROGRESS_REASONS as REASONS
from robotmover.train.checkpoint import CheckpointError, Run


def read_rows(run: pathlib.Path) -> list[dict[str, float]]:
    """progress.csv's rows as floats, read as the trainer reads them (a torn last row dropped)."""
    if run.name == "progress.csv" and not run.is_dir():
        run = run.parent
    folder = Run(run)
    if not folder.progress.is_file():
        raise SystemExit(f"endings: no progress.csv in {run}")
    try:
        rows = folder.read_progress()
    except CheckpointError as exc:
        raise SystemExit(f"endings: {exc}") from None
    if not rows:
        raise SystemExit(f"endings: {folder.progress} has no rows yet")
    missing = [c for c in ("iteration", "episodes", *(f"ended_{r}" for r in REASONS)) if c not in rows[0]]
    if missing:
        raise SystemExit(f"endings: {folder.progress} lacks the columns {', '.join(missing)} (a progress.csv of robotmover train?)")
    return rows


def blocks(rows: list[dict[str, float]], size: int) -> list[dict]:
    out = []
    for lo in range(0, len(rows), size):
        chunk = rows[lo:lo + size]
        episodes = sum(r["episodes"] for r in chunk)
        share = {reason: (sum(r[f"ended_{reason}"] for r in chunk) / episodes if episodes else float("nan"))
                 for reason in REASONS}
        out.append({"first": int(chunk[0]["iteration"]), "last": int(chunk[-1]["iteration"]),
                    "episodes": int(episodes), "share": share,
                    "episode_length_s": sum(r["episode_length_s"] for r in chunk) / len(chunk),
                    "tracking_score": sum(r["tracking_score"] for r in chunk) / len(chunk)})
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=pathlib.Path, help="run folders (or progress.csv files)")
    p.add_argument("--block", type=int, default=10, help="iterations per block")
    p.add_argument("--json", type=pathlib.Path, default=None, help="also write the table here")
    args = p.parse_args(argv)
    if args.block < 1:
        p.error(f"--block must be at least 1, got {args.block}")
    table = {}
    for run in args.runs:
        table[str(run)] = rows = blocks(read_rows(run), args.block)
        print(run)
        print(f"  {'iterations':>11} {'episodes':>8} " + " ".join(f"{r:>9}" for r in REASONS) + "  length  track")
        for b in rows:
            print(f"  {b['first']:>5}-{b['last']:<5} {b['episodes']:>8} "
                  + " ".join(f"{b['share'][r]:>9.2f}" for r in REASONS)
                  + f"  {b['episode_length_s']:5.1f}s {b['tracking_score']:.3f}")
    if args.json is not None:
        args.json.write_text(json.dumps({"block": args.block, "runs": table}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
