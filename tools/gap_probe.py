#!/usr/bin/env python3
"""Where a policy's tracking score goes: against the feed-forward tracker that sees what the policy sees.

    python tools/gap_probe.py --checkpoint docs/results/h200-2026-12-21/chair-sd-rm-n250-s0/policy.pt
    python tools/gap_probe.py --checkpoint RUN --demos chair-seed1 --split all --clips 50 --seeds 1 --json gap.json

The `feedforward` agent (`robotmover.agents`) is the scripted tracker without its feedback: it turns the
target velocity the policy observes into the base's twist through the rigid grasp's lever arm and holds
the arm at the grasp. It is the best a memoryless controller with the paper's observation does when the
grasp is rigid, so it marks how much of the gap to the full-knowledge ceiling the observation forbids and
how much is left to learning. Four rollouts on the same clips and noise (one world per (clip, seed),
each world's first episode, a fresh env per rollout as `robotmover eval` makes):

- ``feedforward``: the agent alone;
- ``policy``: the policy alone;
- ``policy_arm_ff_base``: the policy's arm and gripper, the feed-forward agent's base;
- ``policy_base_arm_held``: the policy's base and gripper, the arm held at the grasp (zero arm action).

Per rollout it also reports the tracking score's two errors per live step (``||dxy||`` [m] and ``|dpsi|``
[rad]; the position error also split along and across the reference chair's x axis), and every method's
per-step reward on its live steps, rebuilt from the same steps' terms with each method's weights
(``RewardConfig.term_weights``), and the task terms (``track``, ``imitation``, ``ee``, ...): whether the reward the policy was trained on pays the feed-forward tracker,
or the policy's arm under the feed-forward base, more than the policy itself (then PPO is short of its
own optimum) or less (then the reward and the tracking score disagree).

On the policy's own live steps it also compares its base command with the feed-forward agent's on the
same state, per column (forward vx, sideways vy [m/s], yaw rate wz [rad/s], after the env's clip and
scale): mean |command| of each, the least-squares slope of the policy's on the agent's (1: the same
gain; below 1: the policy under-drives that column), their correlation, the RMS difference and the mean
difference (bias). SD mode, one robot per world.
"""

from __future__ import annotations

import argparse

ROWS = ("feedforward", "policy", "policy_arm_ff_base", "policy_base_arm_held")
BASE_COLUMNS = (("vx", 0), ("vy", 1), ("wz", 5))


ERRORS = ("position_m", "heading_rad", "along_m", "across_m")
"""Per live step, the chair against the reference: ``||dxy||`` and ``|dpsi|`` (the tracking score is
``exp(-(||dxy|| + |dpsi|))``) and ``|dxy|`` split along and across the reference chair's own x axis (a
sideways push moves the chair across it)."""


def _pose_errors(snap: dict, object_body: int):
    """``[W, 4]`` float64 of :data:`ERRORS` from an ``env.snapshot()``."""
    import numpy as np

    from robotmover.geometry import wrap_angle, yaw_from_quat

    q = snap["body_q"][:, object_body].astype(np.float64)
    d = q[:, :2] - snap["ref_obj_pos"][:, :2].astype(np.float64)
    psi_h = yaw_from_quat(snap["ref_obj_quat"].astype(np.float64))
    dpsi = wrap_angle(yaw_from_quat(q[:, 3:7]) - psi_h)
    c, s = np.cos(psi_h), np.sin(psi_h)
    along, across = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    return np.stack([np.hypot(d[:, 0], d[:, 1]), np.abs(dpsi), np.abs(along), np.abs(across)], axis=1)


def _column_stats(p, s) -> dict:
    """Policy commands ``p`` against the feed-forward agent's ``s`` (1-d float64, same steps)."""
    import numpy as np

    dp, ds = p - p.mean(), s - s.mean()
    var = float(np.dot(ds, ds))
    return {"ff_mean_abs": float(np.abs(s).mean()), "policy_mean_abs": float(np.abs(p).mean()),
            "slope": float(np.dot(dp, ds) / var) if var > 0 else float("nan"),
            "corr": float(np.corrcoef(p, s)[0, 1]) if var > 0 and np.dot(dp, dp) > 0 else float("nan"),
            "rms_diff": float(np.sqrt(np.mean((p - s) ** 2))), "bias": float(np.mean(p - s))}


def probe(checkpoint, *, demos: str | None = None, split: str = "eval", clips: int = 10, seeds: int = 2,
          device: str = "cpu", seed: int = 1000, rows=ROWS, env_overrides=()) -> dict:
    import dataclasses

    import numpy as np
    import torch

    from robotmover.agents import make_agent
    from robotmover.config import METHODS, override
    from robotmover.env import MoveEnv
    from robotmover.kernels.reward import TERMS
    from robotmover.train.checkpoint import env_config_of, load_checkpoint, policy_for
    from robotmover.train.evaluate import eval_worlds, run_episodes, summarize

    if clips < 1 or seeds < 1:
        raise ValueError(f"gap_probe needs clips >= 1 and seeds >= 1, got {clips} and {seeds}")
    unknown = [r for r in rows if r not in ROWS]
    if unknown:
        raise ValueError(f"gap_probe: unknown rollout {', '.join(unknown)}; choose from {', '.join(ROWS)}")
    data = load_checkpoint(checkpoint)
    changes = dict(num_envs=clips * seeds, seed=seed, device=device)
    if demos is not None:
        changes["demos"] = str(demos)
    cfg = env_config_of(data, **changes)
    overrides = [str(x) for x in env_overrides]
    if overrides:  # e.g. a reward weight: the same rollouts (a policy's actions do not see the reward), other terms
        cfg = override(cfg, overrides)
    if cfg.mode != "sd":
        raise ValueError(f"gap_probe compares SD base commands; this policy was trained in {cfg.mode!r}")
    out = {"checkpoint": str(checkpoint), "object": cfg.object, "method": cfg.method, "demos": cfg.demos,
           "split": split, "clips": clips, "seeds": seeds, "base_frame": cfg.action.base_frame,
           "env_overrides": overrides, "rows": {}}
    weights = {m: dataclasses.replace(cfg.reward, method=m).term_weights() for m in METHODS}
    base_cols = [c for _, c in BASE_COLUMNS]
    for row in rows:
        env = MoveEnv(cfg)
        try:
            if env.robot_count != 1:
                raise ValueError("gap_probe reads one robot's SD action; these worlds hold two (chain=per_robot)")
            ff = make_agent("feedforward", env)
            policy = None if row == "feedforward" else policy_for(env, data)
            cols = env.robot.motor_action(cfg.mode)
            arm = [cols[m] for m in env.robot.arm_motors]
            scale = torch.as_tensor(cfg.action.scale("sd"), dtype=torch.float32, device=env.torch_device)
            bound = float(cfg.action.clip)
            pairs = []

            def mixed(obs):
                a = policy(obs).clone()
                if row == "policy_base_arm_held":
                    a[:, arm] = 0.0
                    return a
                s = ff(obs)  # the feed-forward agent on the same state
                if row == "policy":
                    pairs.append(((a.clamp(-bound, bound) * scale)[:, base_cols],
                                  (s.clamp(-bound, bound) * scale)[:, base_cols]))
                else:  # policy_arm_ff_base
                    a[:, base_cols] = s[:, base_cols]
                return a

            act = ff if row == "feedforward" else mixed

            clip = eval_worlds(env.bank, clips, seeds, split)
            lives, terms, paid, errors = [], [], [], []
            ob = env.index.object.body

            def on_step(a, d, live):
                lives.append(live)
                snap = env.snapshot()  # one host copy per step: the terms and the poses (one robot per world)
                terms.append(np.where(np.asarray(live)[:, None], snap["terms"].astype(np.float64), np.nan))
                paid.append(np.where(np.asarray(live), env.rewards.reward.numpy().astype(np.float64), np.nan))
                # the tracking score's two errors on this step (a step that ended the episode shows the
                # next reset's state, so it is left out)
                keep = np.asarray(live) & ~np.asarray(d)
                errors.append(np.where(keep[:, None], _pose_errors(snap, ob), np.nan))

            stats = run_episodes(env, act, clip, on_step=on_step)
            s = summarize(stats, env, clip, clips=clips, seeds=seeds)
            entry = {"tracking_score_mean": s["tracking_score_mean"], "tracking_score_std": s["tracking_score_std"],
                     "ended_by": {k: v for k, v in s["ended_by"].items() if v},
                     "episode_steps": int(np.sum(stats["steps"]))}
            mean = {name: float(np.nanmean(np.asarray(terms)[..., i])) for i, name in enumerate(TERMS)}
            entry["terms"] = mean  # per live step
            entry["reward"] = {m: float(sum(w[n] * mean[n] for n in TERMS)) for m, w in weights.items()}
            entry["env_reward"] = float(np.nanmean(paid))  # what the env paid the trained method: a check
            e = np.asarray(errors)  # [T, W, 4]
            entry["errors"] = {name: float(np.nanmean(e[..., i])) for i, name in enumerate(ERRORS)}
            if pairs:
                mask = np.asarray(lives[:len(pairs)])  # [T, W]
                P = torch.stack([p for p, _ in pairs]).cpu().numpy().astype(np.float64)[mask]
                S = torch.stack([q for _, q in pairs]).cpu().numpy().astype(np.float64)[mask]
                entry["steps_counted"] = int(mask.sum())
                entry["base_commands"] = {name: _column_stats(P[:, j], S[:, j])
                                          for j, (name, _) in enumerate(BASE_COLUMNS)}
            out["rows"][row] = entry
        finally:
            env.close()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True, help="checkpoint file or run folder (an SD policy)")
    p.add_argument("--demos", default=None, help="another demonstration set (name or .npz); default: the run's own")
    p.add_argument("--split", default="eval", choices=("eval", "train", "all"))
    p.add_argument("--clips", type=int, default=10)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--rows", default=",".join(ROWS), help=f"rollouts, comma-separated, of {', '.join(ROWS)}")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override an env config field, e.g. reward.w_pos=3.0: every reward is rebuilt from terms "
                        "computed under it (a policy's actions do not depend on the reward, so the rollouts stay)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None, help="also write the result here")
    args = p.parse_args(argv)
    from robotmover.files import write_json
    from robotmover.runtime import init_warp

    device = init_warp(args.device)
    try:
        r = probe(args.checkpoint, demos=args.demos, split=args.split, clips=args.clips, seeds=args.seeds,
                  device=device, rows=tuple(x for x in args.rows.split(",") if x), env_overrides=args.set)
    except ValueError as e:
        p.error(str(e))
    print(f"{r['checkpoint']}: {r['object']} {r['method']}, {r['demos']} ({r['split']}), "
          f"{r['clips']} clips x {r['seeds']} seeds")
    methods = list(next(iter(r["rows"].values()))["reward"]) if r["rows"] else []
    print(f"  {'rollout':<22} {'score':>14}  per-step reward: " + " ".join(f"{m:>10}" for m in methods)
          + "  ended")
    for name, row in r["rows"].items():
        print(f"  {name:<22} {row['tracking_score_mean']:.3f} ± {row['tracking_score_std']:.3f}                   "
              + " ".join(f"{row['reward'][m]:>10.4f}" for m in methods) + f"  {row['ended_by']}")
    print(f"  {'rollout':<22} per live step: " + " ".join(f"{e:>11}" for e in ERRORS))
    for name, row in r["rows"].items():
        print(f"  {name:<22}                " + " ".join(f"{row['errors'][e]:>11.4f}" for e in ERRORS))
    cmds = r["rows"].get("policy", {}).get("base_commands")
    if cmds:
        print(f"  {'base':<4} {'|ff|':>6} {'|policy|':>8} {'slope':>6} {'corr':>5} {'rms diff':>8} {'bias':>7}")
        for name, c in cmds.items():
            print(f"  {name:<4} {c['ff_mean_abs']:>6.3f} {c['policy_mean_abs']:>8.3f} {c['slope']:>6.2f} "
                  f"{c['corr']:>5.2f} {c['rms_diff']:>8.3f} {c['bias']:>+7.3f}")
    if args.json:
        write_json(args.json, r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
