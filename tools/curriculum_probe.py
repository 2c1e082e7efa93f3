#!/usr/bin/env python3
"""Which clips ``reset.clip_curriculum`` would draw more often for a given policy.

    python tools/curriculum_probe.py --checkpoint docs/results/h100-2026-12-22-9min/chair-sd-rm-of-arm01-9m-n250-s0/policy.pt
    python tools/curriculum_probe.py --checkpoint P --share 0.5 --worlds 32 --steps 720 --json curriculum-probe.json

Plays ``checkpoint``'s deterministic policy (the Gaussian's mean) in ``--worlds`` worlds drawn as in
training (its env config and training clips, random start frames, resets as they come) with
``reset.clip_curriculum=--share``, and calls the curriculum's update every ``--update-every`` steps
(the trainer does it once per PPO iteration: ``ppo.num_steps_per_env`` steps). Prints, per clip kind
(``robotmover.demos.kinds``), the static pool's share, the curriculum pool's share after the last
update, and the mean running score of the kind's clips that finished an episode. Training adds
exploration noise, so a training run's scores are lower; the ranking of the kinds is what this shows.
"""

from __future__ import annotations

import argparse


def probe(checkpoint, *, share: float = 0.5, worlds: int = 32, steps: int = 720, update_every: int = 24,
          device: str = "cpu", seed: int = 2000, demos: str | None = None) -> dict:
    import dataclasses

    import torch

    from robotmover.demos.kinds import bank_kinds
    from robotmover.env import MoveEnv
    from robotmover.train.checkpoint import env_config_of, load_checkpoint, policy_for

    if not 0.0 < share <= 1.0:
        raise ValueError(f"--share must be in (0, 1], got {share}")
    if update_every < 1 or steps < update_every:
        raise ValueError(f"--update-every ({update_every}) must be >= 1 and at most --steps ({steps})")
    data = load_checkpoint(checkpoint)
    base = env_config_of(data)
    changes = {"num_envs": worlds, "seed": seed, "device": device,
               "reset": dataclasses.replace(base.reset, clip_curriculum=share)}
    if demos is not None:
        changes["demos"] = demos
    env = MoveEnv(dataclasses.replace(base, **changes))
    try:
        actor = policy_for(env, data)
        cur = env.clip_curriculum
        obs = env.get_observations()
        with torch.inference_mode():
            for t in range(steps):
                obs, _, _, _ = env.step(actor(obs))
                if (t + 1) % update_every == 0:
                    env.update_clip_curriculum()
        kinds = bank_kinds(env.bank)
        summary = cur.summary(kinds)
    finally:
        env.close()
    return {"checkpoint": str(checkpoint), "method": base.method, "demos": demos or base.demos, "share": share,
            "worlds": worlds, "steps": steps, "update_every": update_every, "seed": seed,
            "episodes": int(sum(k["episodes"] for k in summary["kinds"].values())), "kinds": summary["kinds"],
            "clips": summary["clips"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--share", type=float, default=0.5, help="reset.clip_curriculum of the probe")
    p.add_argument("--worlds", type=int, default=32)
    p.add_argument("--steps", type=int, default=720)
    p.add_argument("--update-every", type=int, default=24, help="steps between updates (ppo.num_steps_per_env)")
    p.add_argument("--demos", default=None, help="another demonstration set (default: the checkpoint's)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=2000)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    out = probe(a.checkpoint, share=a.share, worlds=a.worlds, steps=a.steps, update_every=a.update_every,
                device=a.device, seed=a.seed, demos=a.demos)
    print(f"{out['method']} on {out['demos']}: {out['episodes']} episodes, share {out['share']}")
    print(f"{'kind':<24} {'clips':>5} {'episodes':>8} {'mean score':>10} {'static':>7} {'pool':>7}")
    for kind, k in sorted(out["kinds"].items(), key=lambda kv: -kv[1]["pool_share"]):
        score = "-" if k["mean_score"] is None else f"{k['mean_score']:.3f}"
        print(f"{kind:<24} {k['clips']:>5} {k['episodes']:>8} {score:>10} {k['static_share']:>7.3f} {k['pool_share']:>7.3f}")
    if a.json:
        from robotmover.files import write_json

        write_json(a.json, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
