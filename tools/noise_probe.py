#!/usr/bin/env python3
"""How exploration noise alone ends episodes: a zero-mean policy plus Gaussian action noise.

    python tools/noise_probe.py --std 0.3 --worlds 16 --steps 200 --device cpu
    python tools/noise_probe.py --std 0.5 --dims 6,7,8,9,10,11          # noise on the arm only
    python tools/noise_probe.py --std 0.6 --set action.sd_scale=1,0.8,0.1,0.2,0.2,1,0.3,0.3,0.3,0.3,0.3,0.3,0.3
    python tools/noise_probe.py --std 0.3 0.15 --set object=coffee_table --set demos=two-arm-symmetric \
        --set chain=per_robot --set action.base_frame=object                  # two robots, one object twist

Prints how the episodes ended (per termination reason), their mean length and the mean reward per
step: what PPO's first iterations see at a given initial action noise (``ppo.init_noise_std``).
"""

from __future__ import annotations

import argparse
import json


def probe(std: float, *, worlds: int = 16, steps: int = 200, device: str = "cpu", dims=None, sets=(),
          seed: int = 3) -> dict:
    import numpy as np
    import torch

    from robotmover.config import EnvConfig, override
    from robotmover.env import MoveEnv

    env = MoveEnv(override(EnvConfig(num_envs=worlds, device=device, seed=seed), list(sets)))
    gen = torch.Generator(device="cpu").manual_seed(0)
    mask = torch.ones(env.num_actions)
    if dims:
        mask = torch.zeros(env.num_actions)
        mask[list(dims)] = 1.0
    before = env.diagnostics()
    rewards = []
    lengths = []
    for _ in range(steps):
        a = std * torch.randn(env.num_envs, env.num_actions, generator=gen) * mask
        _, r, done, _ = env.step(a.to(env.torch_device))
        rewards.append(float(r.mean()))
        d = done.cpu().numpy() > 0
        if d.any():
            lengths += env.episode.stats.length.numpy()[d].tolist()
    after = env.diagnostics()
    ended = {k: after["terminations"][k] - before["terminations"][k] for k in after["terminations"]}
    return {"std": std, "dims": list(dims) if dims else "all", "sets": list(sets), "seed": seed,
            "episodes": after["episodes"] - before["episodes"], "ended_by": ended,
            "mean_length_s": float(np.mean(lengths)) * env.dt if lengths else float("nan"),
            "reward_per_step": float(np.mean(rewards))}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--std", type=float, nargs="+", default=[0.3])
    p.add_argument("--worlds", type=int, default=16)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--device", default="cpu")
    p.add_argument("--dims", default=None, help="comma-separated action indices that get noise (default: all)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override")
    p.add_argument("--seed", type=int, default=3, help="the env's seed (clips, reset noise); the action noise's is fixed")
    args = p.parse_args(argv)
    dims = [int(x) for x in args.dims.split(",")] if args.dims else None
    for std in args.std:
        print(json.dumps(probe(std, worlds=args.worlds, steps=args.steps, device=args.device, dims=dims,
                               sets=args.set, seed=args.seed)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
