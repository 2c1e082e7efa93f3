#!/usr/bin/env python3
"""Tracking score by the kind of motion a clip asks for: where a policy loses its score.

    python tools/clip_kinds.py --demos chair-seed1 rm=RUN/eval-seed1.json rlee=OTHER/eval-seed1.json
    python tools/clip_kinds.py --demos chair-n50 RUN/eval.json ... --json kinds.json
    python tools/clip_kinds.py --demos chair-seed1 --subset sideways chair-seed1-sideways.npz   # a set of one kind

Each evaluation file is one `robotmover eval` result (its per-episode `episodes_detail`) on the
clips of ``--demos`` (the set it was scored on: `eval --demos X` scores X). A clip's kind is what
its target velocity (the policy's observation `[0:3]`, object frame) holds on average over the
clip (`robotmover.demos.kinds`): *forward* when mean |vx| >= 0.1 m/s, *sideways* when mean |vy| >
0.15 m/s, *turn* when mean |yaw rate| > 0.15 rad/s, joined with "+" (e.g. `forward+turn`; a clip
with none of them is `still`). Prints, per run, the mean score of the episodes of each kind (how
many episodes each kind has in the header).

``--subset KIND OUT.npz`` writes the clips of one kind as a demonstration file of their own (their
reference bank rebuilt from the same demonstrations and checked equal to the full set's, clip by
clip), for any tool that takes ``--demos`` (e.g. `tools/gap_probe.py --demos OUT.npz --split all`).
"""

from __future__ import annotations

import argparse
import collections
import json
import pathlib
import sys

import numpy as np

from robotmover.demos.kinds import FORWARD_MIN, SIDEWAYS_MIN, TURN_MIN, bank_kinds, clip_kind  # noqa: F401


def kinds_of(bank) -> dict[str, str]:
    """Clip name -> kind, for every clip of a ReferenceBank."""
    return dict(zip(bank.clip_names, bank_kinds(bank), strict=True))


def scores_by_kind(name: str, evaluation: dict, kinds: dict[str, str]) -> dict[str, list[float]]:
    """An evaluation's episode scores (read as the paired comparison reads them) grouped by their clip's kind."""
    from robotmover.train.paired import episode_scores

    try:
        episodes = episode_scores(name, evaluation)
    except ValueError as exc:
        raise SystemExit(f"clip_kinds: {exc}") from None
    out = collections.defaultdict(list)
    for (clip, _, _), score in episodes.items():
        if clip not in kinds:
            raise SystemExit(f"clip_kinds: clip {clip!r} is not in --demos (was it scored on another set?)")
        out[kinds[clip]].append(score)
    return dict(out)


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("evals", nargs="*", metavar="[LABEL=]EVAL.json", help="robotmover eval results")
    p.add_argument("--subset", nargs=2, metavar=("KIND", "OUT.npz"), help="write the clips of KIND as their own set")
    p.add_argument("--demos", required=True, help="the clip set they were scored on (a named set or a file)")
    p.add_argument("--json", metavar="FILE", help="also write the table as JSON")
    args = p.parse_args(argv)
    if not args.evals and not args.subset:
        p.error("give evaluation files, --subset, or both")
    return args


def write_subset(demos: str, kind: str, out: pathlib.Path) -> int:
    """The clips of ``demos`` of one kind as a demonstration file with its own bank; returns their count."""
    from robotmover.demos.processing import build_reference_bank
    from robotmover.demos.storage import demo_file_of, load_demos, save_demos

    full = load_demos(demo_file_of(demos))
    if full.bank is None:
        raise SystemExit(f"clip_kinds: {demos} holds no reference bank")
    kinds = kinds_of(full.bank)
    chosen = [d for d in full.demos if kinds[d.name] == kind]
    if not chosen:
        have = ", ".join(sorted(set(kinds.values())))
        raise SystemExit(f"clip_kinds: {demos} has no {kind!r} clip (its kinds: {have})")
    bank = build_reference_bank(chosen)
    for k, name in enumerate(bank.clip_names):  # the same reference as in the full set
        j = full.bank.clip_names.index(name)
        for field in ("target_vel", "obj_pos", "chain_nodes"):
            a, b = getattr(bank, field)[bank.clip_slice(k)], getattr(full.bank, field)[full.bank.clip_slice(j)]
            if a.shape != b.shape or not np.allclose(a, b, atol=1e-6):
                raise SystemExit(f"clip_kinds: the rebuilt reference of {name} differs from {demos}'s ({field})")
    save_demos(out, chosen, bank)
    return len(chosen)


def main(argv=None) -> int:
    args = _parse(argv)
    from robotmover.demos.storage import DemoFileError, demo_file_of, load_reference_bank

    try:
        kinds = kinds_of(load_reference_bank(demo_file_of(args.demos)))
    except (FileNotFoundError, DemoFileError) as exc:
        raise SystemExit(f"clip_kinds: --demos {args.demos}: {exc}") from None
    if args.subset:
        kind, out = args.subset
        print(f"wrote {write_subset(args.demos, kind, pathlib.Path(out))} {kind} clips of {args.demos} to {out}")
        if not args.evals:
            return 0
    table = {}
    for item in args.evals:
        label, _, path = item.rpartition("=") if "=" in item else ("", "", item)
        path = pathlib.Path(path)
        if not path.is_file():
            raise SystemExit(f"clip_kinds: no evaluation file {path}")
        table[label or path.parent.name] = scores_by_kind(str(path), json.loads(path.read_text()), kinds)
    order = sorted({k for d in table.values() for k in d})
    counts = {k: max(len(d.get(k, [])) for d in table.values()) for k in order}
    print("| run | " + " | ".join(f"{k} ({counts[k]} ep.)" for k in order) + " | all |")
    print("|---|" + "---:|" * (len(order) + 1))
    out = {}
    for label, d in table.items():
        means = {k: float(np.mean(d[k])) if d.get(k) else float("nan") for k in order}
        allv = [v for k in order for v in d.get(k, [])]
        out[label] = {"by_kind": means, "episodes": {k: len(d.get(k, [])) for k in order}, "all": float(np.mean(allv))}
        print(f"| {label} | " + " | ".join(f"{means[k]:.3f}" for k in order) + f" | {np.mean(allv):.3f} |")
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps({"demos": args.demos, "thresholds": {
            "forward_min": FORWARD_MIN, "sideways_min": SIDEWAYS_MIN, "turn_min": TURN_MIN}, "runs": out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
