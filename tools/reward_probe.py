#!/usr/bin/env python3
"""Where RobotMover's imitation reward goes: err_obj against each chain segment's error, per agent.

    python tools/reward_probe.py                                   # chair, held-out clips, CPU
    python tools/reward_probe.py --object table --agents scripted,zero --steps 200
    python tools/reward_probe.py --set reward.chain_weights=0.6,0.4,0.3,0.2,0.1 --json out.json
    python tools/reward_probe.py --checkpoint RUN/policy.pt --base-scales 1,1.25,1.5   # a policy, base sped up
    python tools/reward_probe.py --checkpoint RUN/policy.pt --base-scales 1 --noise 0.3   # under exploration noise

Plays the full-knowledge scripted tracker and the zero agent (``robotmover.agents``) on the held-out
clips and prints, per agent, the mean per-step terms: ``track`` = exp(-err_obj) (RL's reward),
``imitation`` = exp(-err_c) gated by contact (RobotMover's), err_obj, and the chain part
``sum_i alpha_i ||q_h,i - q_r,i||`` split by segment (object side first). A chain part that is the
same for every controller is a constant factor exp(-chain) on RobotMover's reward: it does not move
the optimum, but it shrinks the task reward against the regularizers (docs/results.md section 2).

With ``--checkpoint`` it plays a trained SD policy instead, once per ``--base-scales`` factor that
multiplies the policy's base-velocity actions (its arm and gripper actions unchanged), and prints
each method's per-step reward on the same steps (RobotMover's, RL's: their weights from
``RewardConfig.term_weights``) beside the tracking term: whether driving faster than the policy
does would raise the reward it was trained on, or only the score. It also reports the imitation
gate: the share of live steps without gripper contact (which pay imitation 0), the gate's flips per
episode, and each task term's per-step coefficient of variation (std / mean). ``--noise STD`` adds
Gaussian noise of that standard deviation to every action column (in the policy's units, before the
env's clip and scale; seeded), as PPO's rollouts do (rsl-rl's initial ``action_std`` is 0.3 here): what
exploration does to the grasp, and so to the imitation gate, that the noiseless policy does not show
(``tools/noise_probe.py`` does the same for a zero-mean policy, PPO's first iteration).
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


def _loss_runs(contact, drop_steps: int) -> dict:
    """Runs of consecutive live steps without gripper contact in ``contact`` [T, W] (1 / 0, NaN after a
    world's episode): how many, their median length [steps], and the share of the lost steps that were
    in runs of 1-2 steps (a flicker or a slip the grasp recovers from at once) and in runs of
    ``drop_steps`` or more (the ones that end an episode as dropped)."""
    import numpy as np

    runs = []
    for w in range(contact.shape[1]):
        n = 0
        for c in contact[:, w]:
            if c == 0:  # NaN (after the episode) is neither contact nor a loss
                n += 1
            elif n:
                runs.append(n)
                n = 0
        if n:
            runs.append(n)
    runs = np.asarray(runs, dtype=np.int64)
    lost = max(int(runs.sum()), 1)
    return {"count": int(runs.size), "median_steps": float(np.median(runs)) if runs.size else 0.0,
            "short_share": float(runs[runs <= 2].sum() / lost),
            "drop_length_share": float(runs[runs >= drop_steps].sum() / lost)}


BASE_COLUMNS = ("vx", "vy", "vz", "wx", "wy", "wz")
"""The SD action's base columns, in order (with base_frame='object', vx, vy and wz are the object's twist)."""


def scale_probe(checkpoint, scales=(1.0, 1.25, 1.5), *, clips: int = 10, device: str = "cpu",
                seed: int = 1000, methods=("robotmover", "rl"), columns=BASE_COLUMNS, noise: float = 0.0) -> dict:
    """Play ``checkpoint``'s SD policy on the ``clips`` first held-out clips with its base actions (the
    ``columns`` of BASE_COLUMNS named; default all six) x each of ``scales``; per scale the mean per-step
    reward terms over each world's first episode, each method's weighted reward on those steps, and how
    the episodes ended. ``noise`` > 0: Gaussian noise of that std on every action column, added after
    the base factor and before the env's clip and scale (the same draws at every factor: the generator
    restarts from ``seed``)."""
    import dataclasses

    import numpy as np
    import torch

    from robotmover.env import MoveEnv
    from robotmover.kernels.episode import REASON_BITS
    from robotmover.kernels.reward import TERMS
    from robotmover.train.checkpoint import env_config_of, load_checkpoint, policy_for
    from robotmover.train.evaluate import eval_clips, first_episodes

    unknown = [c for c in columns if c not in BASE_COLUMNS]
    if unknown or not columns:
        raise ValueError(f"base columns are {', '.join(BASE_COLUMNS)}; got {', '.join(unknown) or 'none'}")
    if not noise >= 0.0:
        raise ValueError(f"noise is an action standard deviation >= 0; got {noise}")
    idx = [BASE_COLUMNS.index(c) for c in columns]
    data = load_checkpoint(checkpoint)
    cfg = env_config_of(data, num_envs=clips, seed=seed, device=device)
    if cfg.mode != "sd":
        raise ValueError(f"--base-scales scales the SD base columns; this policy was trained in {cfg.mode!r}")
    weights = {m: dataclasses.replace(cfg.reward, method=m, method_weight=1.0).term_weights() for m in methods}
    env = MoveEnv(cfg)
    out = {"checkpoint": str(checkpoint), "trained_method": cfg.method, "clips": clips,
           "columns": list(columns), "noise": float(noise), "scales": {}}
    try:
        actor = policy_for(env, data)
        clip_ids = eval_clips(env.bank, clips)
        for k in scales:
            gen = torch.Generator(device="cpu").manual_seed(seed)

            def scaled(obs, k=k, gen=gen):
                a = actor(obs).clone()
                a[:, idx] *= k  # the chosen base twist columns of the SD action
                if noise > 0.0:
                    a += noise * torch.randn(a.shape, generator=gen).to(a.device)
                return a

            reason = np.zeros(clips, dtype=np.int64)
            terms, rewards, contact, sensed = [], [], [], []
            for _, d, live in first_episodes(env, scaled, clip_ids, desc=f"base x{k:g}"):
                t = env.rewards.terms.numpy().astype(np.float64)
                terms.append(np.where(live[:, None], t, np.nan))
                rewards.append(np.where(live, env.rewards.reward.numpy().astype(np.float64), np.nan))
                contact.append(np.where(live, env.gripper_contact.numpy() > 0, np.nan))
                # the step's sensed gripper force: the contact flag above is reset to 1 on the step whose
                # drop ends the episode, the force keeps what the step measured
                force = env.contact.sums.gripper_force.numpy()[:, 0]
                sensed.append(np.where(live, force > cfg.reward.force_min, np.nan))
                new = d & live
                reason[new] = env.episode.ep.reason.numpy()[new]
            terms = np.asarray(terms)  # [T, W, terms], NaN after a world's first episode
            mean = {name: float(np.nanmean(terms[..., i])) for i, name in enumerate(TERMS)}
            contact = np.asarray(contact)  # [T, W]: 1 gripper in contact (the imitation gate open), NaN after
            flips = np.nansum(np.abs(np.diff(contact, axis=0)), axis=0)
            out["scales"][str(k)] = {
                "terms": mean,
                "reward": {m: float(sum(w[name] * mean[name] for name in TERMS)) for m, w in weights.items()},
                "env_reward": float(np.nanmean(rewards)),  # what the env paid the trained method, as a check
                "steps": int(np.sum(~np.isnan(terms[..., 0]))),
                "ended_by": {n: int(np.sum((reason & b) != 0)) for n, b in REASON_BITS.items()},
                # the imitation term's gate: steps without gripper contact pay it 0, whatever the tracking
                "contact_lost_share": float(1.0 - np.nanmean(contact)),
                "gate_flips_per_episode": float(flips.mean()),
                # how long each loss of contact lasted: a slip the policy recovers from, or a drop
                "contact_loss_runs": _loss_runs(np.asarray(sensed), env.episode.params.drop_steps),
                # per-step noise of each task term (std / mean over every live world-step): the chain factor
                # and the gate add to imitation's what track does not have
                "cv": {name: float(np.nanstd(terms[..., TERMS.index(name)]) / max(mean[name], 1e-12))
                       for name in ("track", "imitation")},
            }
    finally:
        env.close()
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
    p.add_argument("--checkpoint", default=None, help="play this SD policy instead of the agents")
    p.add_argument("--base-scales", default="1,1.25,1.5", help="with --checkpoint: factors on its base actions")
    p.add_argument("--clips", type=int, default=10, help="with --checkpoint: held-out clips (one world each)")
    p.add_argument("--noise", type=float, default=0.0,
                   help="with --checkpoint: Gaussian noise of this std on every action (PPO's exploration)")
    p.add_argument("--base-columns", default=",".join(BASE_COLUMNS),
                   help=f"with --checkpoint: which base columns the factors scale ({','.join(BASE_COLUMNS)})")
    a = p.parse_args(argv)
    if a.checkpoint is not None:
        scales = tuple(float(x) for x in a.base_scales.split(","))
        if not scales or any(not (x >= 0) for x in scales):
            p.error("--base-scales takes non-negative factors, e.g. 1,1.25,1.5")
        try:
            res = scale_probe(a.checkpoint, scales, clips=a.clips, device=a.device, noise=a.noise,
                              columns=tuple(c.strip() for c in a.base_columns.split(",") if c.strip()))
        except ValueError as exc:
            p.error(str(exc))
        print(f"{res['checkpoint']} (trained: {res['trained_method']}), {res['clips']} held-out clips, "
              f"base columns scaled: {','.join(res['columns'])}, action noise std {res['noise']:g}")
        print(f"{'base x':>6} {'track':>7} {'imitation':>9} {'regularizers':>12} {'RM reward':>10} {'RL reward':>10} "
              f"{'no contact':>10} {'gate flips':>10} {'cv track':>8} {'cv imit.':>8}  losses (runs, median, "
              f"<=2 steps, drop-long)  ended")
        for k, r in res["scales"].items():
            t = r["terms"]
            reg = r["reward"]["robotmover"] - t["imitation"]  # the regularizers: the same in every method
            ends = {n: c for n, c in r["ended_by"].items() if c}
            lr = r["contact_loss_runs"]
            print(f"{float(k):6.2f} {t['track']:7.3f} {t['imitation']:9.3f} {reg:12.4f} "
                  f"{r['reward']['robotmover']:10.4f} {r['reward']['rl']:10.4f} {r['contact_lost_share']:10.1%} "
                  f"{r['gate_flips_per_episode']:10.1f} {r['cv']['track']:8.3f} {r['cv']['imitation']:8.3f}  "
                  f"{lr['count']}, {lr['median_steps']:g}, {lr['short_share']:.0%}, {lr['drop_length_share']:.0%}  {ends}")
        if a.json:
            with open(a.json, "w") as f:
                json.dump(res, f, indent=1)
        return 0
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
