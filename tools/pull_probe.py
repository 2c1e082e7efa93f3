#!/usr/bin/env python3
"""What a controller does per motion mode: base speed and squeeze asked, contact kept, object lag, endings.

    python tools/pull_probe.py --checkpoint docs/results/h100-2026-12-21/chair-sd-rm-open-s0/policy.pt
    python tools/pull_probe.py --agent scripted --demos chair-seed1 --modes backward,forward --clips 6 --json p.json

Plays a trained policy (deterministic actor) or a scripted agent on the first ``--clips`` clips of each
named motion mode (the generator records each clip's mode in its ``meta``; `docs/demos.md`) of a
demonstration set (default `chair-seed1`, 50 clips no default run trained on), one world per (clip,
seed), each world's first episode only, as `robotmover eval` does. Per mode it reports, over the live
steps:

- ``vx``: the base's forward speed the controller asked for (m/s: the raw action's first column times
  its SD scale, before the env clips it to the bound);
- ``squeeze``: the raw gripper action (the last column; positive squeezes harder than the reset's hold);
- ``contact``: the share of steps with the gripper on the object, and the mean gripper force (N);
- ``lag``: the object's horizontal distance from its reference position (m), at every step before the
  episode's last (whose state is already the next episode's reset);
- ``ended_by``: how the episodes ended (time_out, tipped, dropped, ...), and their mean length in steps.

Built for one question (`docs/results.md`, "The paper's start"): why the open-start policies fail the
backward clips. The SD layout only (base twist, arm offsets, gripper last); one robot per world.
"""

from __future__ import annotations

import argparse


def probe(checkpoint=None, agent=None, *, demos: str = "chair-seed1", modes=("backward", "forward"),
          clips: int = 6, seeds: int = 1, device: str = "cpu", seed: int = 1000, steps: int | None = None) -> dict:
    import numpy as np

    from robotmover.demos import demo_file_of, load_demos
    from robotmover.env import MoveEnv
    from robotmover.kernels.episode import REASON_BITS
    from robotmover.train.checkpoint import env_config_of, load_checkpoint, policy_for
    from robotmover.train.evaluate import first_episodes

    if (checkpoint is None) == (agent is None):
        raise ValueError("pull_probe needs --checkpoint or --agent (one of them)")
    if clips < 1 or seeds < 1:
        raise ValueError(f"pull_probe needs clips >= 1 and seeds >= 1, got {clips} and {seeds}")
    if not modes:
        raise ValueError("pull_probe needs at least one motion mode")
    # each clip's mode, from the set's own metadata (the env's reference bank does not keep it)
    clip_mode = {d.name: (d.meta or {}).get("motion_mode")
                 for d in load_demos(demo_file_of(demos)).demos}
    have = sorted({m for m in clip_mode.values() if m})
    if not have:
        raise ValueError(f"pull_probe: the clips of {demos} record no motion_mode (not a synthetic set?)")
    unknown = [m for m in modes if m not in have]
    if unknown:
        raise ValueError(f"pull_probe: no clip of {demos} has motion mode {', '.join(unknown)}; "
                         f"its modes are {', '.join(have)}")
    order = list(clip_mode)  # the file's clip order, which the env's bank keeps
    picked = {m: [i for i, n in enumerate(order) if clip_mode[n] == m][:clips] for m in modes}
    ids = np.tile(np.concatenate([picked[m] for m in modes]), seeds).astype(np.int64)
    labels = np.tile(np.concatenate([[m] * len(picked[m]) for m in modes]), seeds)
    data = load_checkpoint(checkpoint) if checkpoint is not None else None
    changes = dict(num_envs=len(ids), seed=seed, device=device, demos=demos)
    cfg = env_config_of(data, **changes)
    if cfg.mode != "sd":
        raise ValueError(f"pull_probe reads the SD action layout; this controller runs in {cfg.mode!r}")
    env = MoveEnv(cfg)
    try:
        if env.robot_count != 1:
            raise ValueError("pull_probe reads one robot's SD action; these worlds hold two")
        if list(env.bank.clip_names) != order:
            raise RuntimeError("pull_probe: the env's bank does not keep the file's clip order")
        policy = agent(env) if callable(agent) else policy_for(env, data, agent, seed=seed)
        W, ob = len(ids), env.index.object.body
        vx_scale = float(cfg.action.scale("sd")[0])
        series = {k: [] for k in ("vx", "squeeze", "contact", "force", "lag")}
        length, reason = np.zeros(W, dtype=np.int64), np.zeros(W, dtype=np.int64)
        for a, done, live in first_episodes(env, policy, ids, steps=steps, desc="pull probe"):
            s = env.snapshot()
            raw = a.detach().cpu().numpy().astype(np.float64)
            last = live & done  # this step ended the first episode: the state is already the next reset
            series["vx"].append(np.where(live, raw[:, 0] * vx_scale, np.nan))
            series["squeeze"].append(np.where(live, raw[:, -1], np.nan))
            series["contact"].append(np.where(live, s["gripper_contact"].astype(np.float64), np.nan))
            f = np.asarray(s["gripper_force"], dtype=np.float64).reshape(W, -1)[:, 0]
            series["force"].append(np.where(live, f, np.nan))
            lag = np.linalg.norm(s["body_q"][:, ob, :2] - s["ref_obj_pos"][:, :2], axis=1)
            series["lag"].append(np.where(live & ~last, lag, np.nan))
            length += live
            if last.any():
                reason[last] = env.episode.ep.reason.numpy()[last]
        arr = {k: np.asarray(v) for k, v in series.items()}
        out_modes = {}
        for m in modes:
            cols = labels == m
            row = {"episodes": int(cols.sum()), "steps_mean": float(length[cols].mean())}
            for k, v in arr.items():
                x = v[:, cols]
                row[k] = float(np.nanmean(x)) if np.isfinite(x).any() else float("nan")
            row["ended_by"] = {name: int(np.sum((reason[cols] & bit) != 0)) for name, bit in REASON_BITS.items()
                               if np.any((reason[cols] & bit) != 0)}
            out_modes[m] = row
        return {"checkpoint": None if checkpoint is None else str(checkpoint),
                "agent": getattr(agent, "__name__", agent), "object": cfg.object, "demos": demos,
                "start": cfg.reset.start, "clips": clips, "seeds": seeds, "modes": out_modes}
    finally:
        env.close()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", help="checkpoint file or run folder (an SD policy)")
    src.add_argument("--agent", help="a scripted agent: zero, scripted, random, teleop_root, teleop_root_arm")
    p.add_argument("--demos", default="chair-seed1", help="a synthetic set (name or .npz) whose clips record their mode")
    p.add_argument("--modes", default="backward,forward", help="motion modes, comma-separated")
    p.add_argument("--clips", type=int, default=6, help="clips per mode (the first of each mode)")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--steps", type=int, default=None, help="at most this many control steps (default: the clips)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None, help="also write the result here")
    args = p.parse_args(argv)
    from robotmover.files import write_json
    from robotmover.runtime import init_warp

    device = init_warp(args.device)
    modes = tuple(m for m in args.modes.split(",") if m)
    try:
        r = probe(args.checkpoint, args.agent, demos=args.demos, modes=modes, clips=args.clips, seeds=args.seeds,
                  device=device, steps=args.steps)
    except ValueError as e:
        p.error(str(e))
    print(f"{r['checkpoint'] or r['agent']}: {r['object']}, {r['demos']}, start {r['start']!r}")
    print(f"{'mode':<14} {'episodes':>8} {'steps':>6} {'vx m/s':>7} {'squeeze':>8} {'contact':>8} {'force N':>8} "
          f"{'lag m':>6}  ended by")
    for m, row in r["modes"].items():
        print(f"{m:<14} {row['episodes']:>8} {row['steps_mean']:>6.0f} {row['vx']:>+7.3f} {row['squeeze']:>+8.2f} "
              f"{row['contact']:>8.2f} {row['force']:>8.0f} {row['lag']:>6.2f}  {row['ended_by']}")
    if args.json:
        write_json(args.json, r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
