#!/usr/bin/env python3
"""Tracking scores of `robotmover eval` JSON files split by the synthetic clips' motion mode.

    python tools/score_by_mode.py docs/results/h100-2026-12-21/chair-sd-*-4096-s0/eval-seed1.json
    python tools/score_by_mode.py EVAL.json... --key tilt --json by-mode.json

An evaluation's clips come from the bank it names (`demos` in the JSON: a named set such as
`chair-seed1`, or a file; without it the default set of the JSON's object). The generator records
each clip's `motion_mode` (forward, backward, lateral, turn, forward_turn, backward_turn,
lateral_turn, mixed) in its demonstration's `meta`; `--key` picks another meta field (a numeric one
such as `tilt_max_deg` is cut into tertiles over the clips scored). Each table cell is the mean
tracking score of that evaluation's episodes on clips of that group, with the episode count; every
episode is in exactly one group. Clips without the field (OMOMO's) are refused by name.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np


def demo_file(ev: dict) -> pathlib.Path:
    """The demonstration file an evaluation's clips came from."""
    from robotmover.demos.storage import default_demo_file, demo_file_of, named_demo_file, named_set
    from robotmover.scenes.objects import get_object

    demos = ev.get("demos")
    if demos is None:
        category = get_object(ev.get("object", "chair")).category
        return default_demo_file("chair" if category == "cart" else category)
    path = demo_file_of(demos)
    if not path.exists() and named_set(path.stem):
        # evaluations of 2026-12-16/21 recorded the file `demos generate --seed 1` wrote under the ignored
        # scratch/; its arrays are those of the default set of that name (checked 2026-12-21), not its path
        print(f"score_by_mode: {path} is not here: using the default set {path.stem} in its place", file=sys.stderr)
        return named_demo_file(path.stem)
    return path


def clip_values(path: pathlib.Path, key: str) -> dict[str, object]:
    """``{clip name: meta[key]}`` of a demonstration file."""
    from robotmover.demos import load_demos

    out = {}
    for demo in load_demos(path).demos:
        if key not in (demo.meta or {}):
            raise SystemExit(f"score_by_mode: clip {demo.name} of {path} has no meta[{key!r}] (not a synthetic clip?)")
        out[demo.name] = demo.meta[key]
    return out


def groups(ev: dict, key: str) -> dict[str, list[float]]:
    """The evaluation's episode scores grouped by the clips' ``meta[key]``."""
    values = clip_values(demo_file(ev), key)
    episodes = ev["episodes_detail"]
    missing = sorted({e["clip"] for e in episodes} - set(values))
    if missing:
        raise SystemExit(f"score_by_mode: clips {missing[:3]} are not in the evaluation's demonstrations")
    raw = [values[e["clip"]] for e in episodes]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw):
        edges = np.quantile(np.asarray(raw, dtype=np.float64), [1 / 3, 2 / 3])
        names = [f"{key} <= {edges[0]:.3g}", f"{key} <= {edges[1]:.3g}", f"{key} > {edges[1]:.3g}"]
        labels = [names[int(np.searchsorted(edges, v, side="left"))] for v in raw]
    else:
        labels = [str(v) for v in raw]
    out: dict[str, list[float]] = {}
    for label, e in zip(labels, episodes):
        out.setdefault(label, []).append(float(e["score"]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("evals", nargs="+", type=pathlib.Path, help="eval.json files of `robotmover eval`")
    ap.add_argument("--key", default="motion_mode", help="the clips' meta field to group by (default motion_mode)")
    ap.add_argument("--json", type=pathlib.Path, default=None, help="also write the table here")
    args = ap.parse_args(argv)
    table = {}
    for path in args.evals:
        if not path.is_file():
            raise SystemExit(f"score_by_mode: no such file: {path}")
        table[str(path)] = {g: {"mean": float(np.mean(s)), "episodes": len(s)}
                            for g, s in groups(json.loads(path.read_text()), args.key).items()}
    labels = sorted({g for t in table.values() for g in t})
    names = [pathlib.Path(p).parent.name for p in table]  # the run or agent folder
    if len(set(names)) < len(names):
        names = [f"{n}/{pathlib.Path(p).stem}" for n, p in zip(names, table)]
    width = max(14, *(len(n) + 2 for n in names))
    print(f"{args.key:<24}" + "".join(f"{n:>{width}}" for n in names))
    for g in labels:
        cells = [f"{t[g]['mean']:.3f} ({t[g]['episodes']})" if g in t else "-" for t in table.values()]
        print(f"{g:<24}" + "".join(f"{c:>{width}}" for c in cells))
    if args.json is not None:
        args.json.write_text(json.dumps({"key": args.key, "table": table}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
