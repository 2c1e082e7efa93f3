#!/usr/bin/env python3
"""What the SD action bounds forbid: how often a controller's actions sit at the clip, per component.

    python tools/action_probe.py --checkpoint docs/results/h100-2026-12-15/chair-sd-rm/policy.pt
    python tools/action_probe.py --agent scripted --clips 10 --seeds 2 --json scripted.json

Plays a trained policy (deterministic actor) or a scripted agent (``robotmover.agents``) on the
held-out clips, one world per (clip, seed) as ``robotmover eval`` does, and records the actions the
controller asked for *before* the env clips them to ``[-action.clip, action.clip]`` and scales them
(``ActionConfig.sd_scale``: base velocity, one offset per arm joint from the grasp pose at reset,
the gripper's squeeze). Only steps of each world's first episode count. Per action column it prints
the mean and 95th percentile of |a| and the share of steps at or beyond the clip: a column that a
controller drives against the bound often is one whose limit forbids what it wants; a column that
stays far inside it is not what holds the policy back.
"""

from __future__ import annotations

import argparse
import json


def probe(checkpoint=None, agent=None, *, clips: int = 10, seeds: int = 1, device: str = "cpu",
          seed: int = 1000, steps: int | None = None) -> dict:
    import numpy as np

    from robotmover.env import MoveEnv
    from robotmover.train.checkpoint import env_config_of, load_checkpoint, policy_for
    from robotmover.train.evaluate import eval_worlds, first_episodes

    if (checkpoint is None) == (agent is None):
        raise ValueError("action_probe needs --checkpoint or --agent (one of them)")
    changes = dict(num_envs=clips * seeds, seed=seed, device=device)
    data = load_checkpoint(checkpoint) if checkpoint is not None else None
    cfg = env_config_of(data, **changes)
    if cfg.mode != "sd":
        raise ValueError(f"action_probe reads the SD action layout; this policy was trained in {cfg.mode!r}")
    env = MoveEnv(cfg)
    try:
        if env.robot_count != 1:
            raise ValueError("action_probe reads one robot's SD action; these worlds hold two (chain=per_robot)")
        # a checkpoint's actor, an agent's name, or a callable that makes a policy for the env
        policy = agent(env) if callable(agent) else policy_for(env, data, agent, seed=seed)
        clip_ids = eval_worlds(env.bank, clips, seeds)
        bound = float(cfg.action.clip)
        scale = np.asarray(cfg.action.scale("sd"), dtype=np.float64)
        names = _column_names(env.num_actions)
        acts = []
        for a, _, live in first_episodes(env, policy, clip_ids, steps=steps, desc="actions"):
            raw = a.detach().cpu().numpy().astype(np.float64)
            acts.append(np.where(live[:, None], raw, np.nan))
        a = np.asarray(acts)  # [T, W, A], NaN after a world's first episode
        mag = np.abs(a)
        at_bound = np.where(np.isnan(a), np.nan, (mag >= bound * (1 - 1e-6)).astype(np.float64))
        cols = []
        for j, name in enumerate(names):
            m = mag[..., j][~np.isnan(mag[..., j])]
            cols.append({"column": name, "scale": float(scale[j]),
                         "mean_abs": float(m.mean()) if m.size else float("nan"),
                         "p95_abs": float(np.percentile(m, 95)) if m.size else float("nan"),
                         "at_bound": float(np.nanmean(at_bound[..., j])) if m.size else float("nan")})
        return {"checkpoint": None if checkpoint is None else str(checkpoint),
                "agent": getattr(agent, "__name__", agent),
                "object": cfg.object, "method": cfg.method, "clips": clips, "seeds": seeds, "bound": bound,
                "steps_counted": int(np.sum(~np.isnan(a[..., 0]))), "columns": cols}
    finally:
        env.close()


def _column_names(n: int) -> list[str]:
    """SD action columns of one robot: the base twist, one per arm joint, the gripper last (Spot: 6 + 6 + 1)."""
    base = ["base_vx", "base_vy", "base_vz", "base_wx", "base_wy", "base_wz"]
    return base + [f"arm{j}" for j in range(n - len(base) - 1)] + ["gripper"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", help="checkpoint file or run folder (an SD policy)")
    src.add_argument("--agent", help="a scripted agent: zero, scripted, random, teleop_root, teleop_root_arm")
    p.add_argument("--clips", type=int, default=10)
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--steps", type=int, default=None, help="at most this many control steps (default: the clips)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None, help="also write the result here")
    args = p.parse_args(argv)
    if args.clips < 1 or args.seeds < 1:
        p.error("--clips and --seeds must be at least 1")
    from robotmover.runtime import init_warp

    device = init_warp(args.device)
    r = probe(args.checkpoint, args.agent, clips=args.clips, seeds=args.seeds, device=device, steps=args.steps)
    print(f"{r['checkpoint'] or r['agent']}: {r['object']}, {r['steps_counted']} world-steps, bound |a| = {r['bound']}")
    print(f"{'column':<9} {'scale':>7} {'mean|a|':>8} {'p95|a|':>8} {'at bound':>9}")
    for c in r["columns"]:
        print(f"{c['column']:<9} {c['scale']:>7.4g} {c['mean_abs']:>8.3f} {c['p95_abs']:>8.3f} {c['at_bound']:>8.1%}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(r, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
