#!/usr/bin/env python3
"""Score run folders on the held-out and the unseen clips, as docs/results.md's tables do.

    python tools/score_runs.py docs/results/h200-2026-12-25/chair-sd-*  docs/results/h200-2026-12-25/chair-sd-*/best
    python tools/score_runs.py RUN --jobs 1 --only unseen

Each folder holds a policy (`policy.pt`, slimmed by tools/slim_checkpoint.py, or a run folder's
`checkpoints/latest.pt`). Beside it this writes the two files `robotmover compare` reads:

- `eval.json`: `robotmover eval --demos <object>-n50 --clips 10 --seeds 5`, the 10 clips that every
  `<object>-n<count>` set holds out of training, 5 reset-noise seeds each (50 episodes);
- `eval-seed1.json`: `robotmover eval --demos <object>-seed1 --split all --clips 50 --seeds 2`, 50
  clips of another generator seed, none of them trained on (100 episodes).

Each evaluation runs `robotmover eval` in its own process (the documented command, nothing else), and
``--jobs`` of them side by side: on the 2-core CPU machine 2 jobs take ~3.5 minutes per folder and set
(2026-12-25). `<object>` is the run's (a chair, table or stick policy; another object needs
`--heldout` and `--unseen`). A folder's files are replaced only when its evaluation finished.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

CATEGORIES = ("chair", "table", "stick")  # the one-arm sets named <category>-n<count> / <category>-seed<seed>


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="run folders, each with policy.pt (or checkpoints/latest.pt)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="evaluations side by side")
    p.add_argument("--only", choices=("heldout", "unseen"), help="score one of the two sets only")
    p.add_argument("--heldout", help="held-out set (default <object>-n50), scored on its held-out split")
    p.add_argument("--heldout-clips", type=int, default=10)
    p.add_argument("--heldout-seeds", type=int, default=5)
    p.add_argument("--unseen", help="unseen set (default <object>-seed1), scored on all its clips")
    p.add_argument("--unseen-clips", type=int, default=50)
    p.add_argument("--unseen-seeds", type=int, default=2)
    p.add_argument("--device", default="cpu")
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error("--jobs must be >= 1")
    for name in ("heldout_clips", "heldout_seeds", "unseen_clips", "unseen_seeds"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    return args


def policy_of(run: pathlib.Path) -> pathlib.Path:
    """The policy a folder's scores are of: its slim policy.pt, else the run's latest checkpoint."""
    from robotmover.train.checkpoint import Run

    for path in (run / "policy.pt", Run(run).latest):
        if path.is_file():
            return path
    raise FileNotFoundError(f"{run} holds no policy.pt or checkpoints/latest.pt: nothing to score")


def object_of(policy: pathlib.Path) -> str:
    from robotmover.train.checkpoint import env_config_of, load_checkpoint

    return env_config_of(load_checkpoint(policy)).object


def jobs_for(args) -> list[dict]:
    """Every evaluation to run, checked before any starts: one bad folder stops them all, not the last one."""
    sets = [  # (file written, the set given, the default set's suffix to the object, split, clips, seeds)
        ("heldout", "eval.json", args.heldout, "-n50", "eval", args.heldout_clips, args.heldout_seeds),
        ("unseen", "eval-seed1.json", args.unseen, "-seed1", "all", args.unseen_clips, args.unseen_seeds),
    ]
    jobs = []
    for r in args.runs:
        run = pathlib.Path(r)
        policy = policy_of(run)
        obj = object_of(policy)
        for kind, out_name, given, suffix, split, clips, seeds in sets:
            if args.only not in (None, kind):
                continue
            if given is None and obj not in CATEGORIES:
                raise ValueError(f"{run} is a {obj} policy, which has no <object>-n50 / <object>-seed1 sets: "
                                 "give --heldout and --unseen (a named set or a .npz)")
            jobs.append(dict(run=run, policy=policy, out=run / out_name, demos=given or f"{obj}{suffix}",
                             split=split, clips=clips, seeds=seeds))
    return jobs


def command(job, out_dir, device) -> list[str]:
    return [sys.executable, "-m", "robotmover.cli", "eval", "--checkpoint", str(job["policy"]), "--device", device,
            "--demos", job["demos"], "--split", job["split"], "--clips", str(job["clips"]), "--seeds",
            str(job["seeds"]), "--out", str(out_dir)]


def run_job(job, device) -> dict:
    with tempfile.TemporaryDirectory(prefix="score-") as tmp:
        done = subprocess.run(command(job, tmp, device), capture_output=True, text=True)
        if done.returncode != 0:
            tail = "\n".join((done.stdout + done.stderr).strip().splitlines()[-5:])
            raise RuntimeError(f"robotmover eval failed for {job['policy']} on {job['demos']}:\n{tail}")
        written = sorted(pathlib.Path(tmp).glob("eval*.json"))
        if len(written) != 1:
            raise RuntimeError(f"robotmover eval wrote {[w.name for w in written]} for {job['policy']}, not one file")
        summary = json.loads(written[0].read_text())
        shutil.copyfile(written[0], job["out"])
    return summary


def main(argv=None) -> int:
    args = _parse(argv)
    try:
        jobs = jobs_for(args)
    except (FileNotFoundError, ValueError) as e:
        print(f"score_runs: {e}", file=sys.stderr)
        return 2
    failed = 0
    with cf.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = {pool.submit(run_job, job, args.device): job for job in jobs}
        for fut in cf.as_completed(futures):
            job = futures[fut]
            try:
                s = fut.result()
            except RuntimeError as e:
                print(f"score_runs: {e}", file=sys.stderr)
                failed += 1
                continue
            print(f"{job['out']}: {s['tracking_score_mean']:.3f} +- {s['tracking_score_std']:.3f} "
                  f"({s['demos']}, {s['split']}, {s['clips']} x {s['seeds']})", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
