#!/usr/bin/env python3
"""The adaptive learning rate inside PPO updates: the KL and the rate at every minibatch step.

    python tools/kl_probe.py --worlds 64 --iterations 3 --device cpu
    python tools/kl_probe.py --worlds 64 --iterations 3 --set ppo.desired_kl=0.02 --set env.reset.start=open

rsl-rl's adaptive schedule compares, before each minibatch step, the KL divergence between the
rollout's policy and the current one (accumulated over the update's earlier steps) with
``desired_kl``: above twice the target it divides the rate by 1.5, below half it multiplies it by 1.5.
progress.csv logs the rate after the last step (``learning_rate``), the mean rate of the steps
(``learning_rate_mean``) and the update's final KL (``policy_kl``); this prints the whole sequence,
one JSON line per iteration: ``kl`` (at each minibatch, before its step) and ``lr`` (the rate each
step then applied).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def probe(worlds: int, iterations: int, *, device: str = "cpu", sets=(), seed: int = 0) -> list[dict]:
    from robotmover.config import EnvConfig, override
    from robotmover.env import MoveEnv
    from robotmover.train.config import PPOConfig, TrainConfig
    from robotmover.train.runner import _seed_everything, make_runner

    cfg = override(TrainConfig(env=EnvConfig(num_envs=worlds, device=device, seed=seed), ppo=PPOConfig()), list(sets))
    _seed_everything(seed)
    env = MoveEnv(cfg.env)
    runner = make_runner(env, cfg.ppo, log_dir=tempfile.mkdtemp(prefix="kl_probe-"), device=str(env.torch_device))
    alg = runner.alg
    kls: list[float] = []
    get_kl = alg.actor.get_kl_divergence

    def recording_kl(old, new):
        out = get_kl(old, new)
        kls.append(float(out.mean()))
        return out

    alg.actor.get_kl_divergence = recording_kl
    update = alg.update
    rows: list[dict] = []
    started = [time.time()]
    out = sys.stdout

    def recording_update():
        kls.clear()
        result = update()
        watch = runner.update_watch.take()
        lrs = watch["lrs"]  # the rate each step applied (UpdateWatch records them)
        rows.append({"worlds": worlds, "iteration": len(rows), "schedule": cfg.ppo.schedule,
                     # UpdateWatch's own KL, after the last step, went through recording_kl too: cut it
                     "kl": kls[:len(lrs)], "lr": list(lrs),
                     "lr_logged": alg.learning_rate, "lr_mean": watch["lr_mean"], "policy_kl": watch["kl"],
                     "s": round(time.time() - started[0], 1)})
        print(json.dumps(rows[-1]), file=out, flush=True)
        started[0] = time.time()
        return result

    alg.update = recording_update
    with contextlib.redirect_stdout(sys.stderr):  # rsl-rl's iteration printout; the JSON lines stay on stdout
        runner.learn(num_learning_iterations=iterations)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=64)
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="TrainConfig override, e.g. ppo.desired_kl=0.02 or env.reset.start=open")
    p.add_argument("--json", default=None, help="also write the lines to this file")
    args = p.parse_args(argv)
    rows = probe(args.worlds, args.iterations, device=args.device, sets=args.set, seed=args.seed)
    if args.json:
        Path(args.json).write_text("".join(json.dumps(r) + "\n" for r in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
