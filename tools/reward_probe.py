#!/usr/bin/env python3
"""Where RobotMover's imitation reward goes: err_obj against each chain segment's error, per agent.

    python tools/reward_probe.py                                   # chair, held-out clips, CPU
    python tools/reward_probe.py --object table --agents scripted,zero --steps 200
    python tools/reward_probe.py --set reward.chain_weights=0.6,0.4,0.3,0.2,0.1 --json out.json

Plays the full-knowledge scripted tracker and the zero agent (``robotmover.agents``) on the held-out
clips and prints, per agent, the mean per-step terms: ``track`` = exp(-err_obj) (RL's reward),
``imitation`` = exp(-err_c) gated by contact (RobotMover's), err_obj, and the chain part
``sum_i alpha_i ||q_h,i - q_r,i||`` split by segment (object side first). A chain part that is the
same for every controller is a constant factor exp(-chain) on RobotMover's reward: it does not move
the optimum, but it shrinks the task reward against the regularizers (docs/results.md section 2).
"""

from __future__ import annotations

import argparse
import json


def probe(obj: str = "chair", agents=("scripted", "zero"), *, worlds: int = 6, steps: int = 150,
          device: str = "cpu", sets=(), seed: int = 1000) -> dict:
    import numpy as np
    import torch

    from robotmover.agents import make_agent
    from robotmover.config import EnvConfig, override
    from robotmover.env import MoveEnv
    from robotmover.kernels.reward import TERMS

    env = MoveEnv(override(EnvConfig(object=obj, num_envs=worlds, device=device, seed=seed), list(sets)))
    clips = np.asarray(env.bank.split("eval"))
    clips = np.resize(clips, worlds)  # one held-out clip per world, repeated if there are fewer clips
    alpha = np.asarray(env.config.reward.chain_weights, dtype=np.float64)
    out = {"object": obj, "clips": clips.tolist(), "steps": steps, "chain_weights": alpha.tolist(), "agents": {}}
    for name in agents:
        agent = make_agent(name, env)
        env.start_episodes(clips, 0)
        env.clear_episode_stats()
        obs = env.get_observations()
        terms, seg = [], []
        with torch.inference_mode():
            for _ in range(steps):
                obs, _, _, _ = env.step(agent(obs))
                terms.append(env.rewards.terms.numpy().astype(np.float64))
                h = env.reference.frame.dirs.numpy().astype(np.float64)  # [W, n_h, 3]
                r = env.chain.chains.dirs.numpy()[:, 0].astype(np.float64)  # robot 0: [W, n_r, 3]
                n = min(h.shape[1], r.shape[1], len(alpha))
                seg.append(alpha[:n] * np.linalg.norm(h[:, :n] - r[:, :n], axis=-1))
        terms, seg = np.asarray(terms), np.asarray(seg)  # [T, W, terms], [T, W, n]
        track = terms[..., TERMS.index("track")]
        err_obj = -np.log(np.maximum(track, 1e-300))
        out["agents"][name] = {
            "track": float(track.mean()),
            "imitation": float(terms[..., TERMS.index("imitation")].mean()),
            "err_obj": float(err_obj.mean()),
            "chain": float(seg.sum(-1).mean()),
            "chain_by_segment": seg.mean((0, 1)).tolist(),
            "chain_std_over_steps": float(seg.sum(-1).std()),
        }
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--object", default="chair")
    p.add_argument("--agents", default="scripted,zero", help="comma-separated: scripted, zero, random")
    p.add_argument("--worlds", type=int, default=6)
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--device", default="cpu")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override")
    p.add_argument("--json", default=None, help="also write the results here")
    a = p.parse_args(argv)
    res = probe(a.object, tuple(a.agents.split(",")), worlds=a.worlds, steps=a.steps, device=a.device, sets=a.set)
    print(f"{'agent':<10} {'track':>7} {'imitation':>9} {'err_obj':>8} {'chain':>7}  chain by segment (object side first)")
    for name, r in res["agents"].items():
        segs = " ".join(f"{s:.3f}" for s in r["chain_by_segment"])
        print(f"{name:<10} {r['track']:7.3f} {r['imitation']:9.3f} {r['err_obj']:8.3f} {r['chain']:7.3f}  {segs}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
