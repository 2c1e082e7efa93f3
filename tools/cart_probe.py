#!/usr/bin/env python3
"""Which half of a chair policy fails on the trash cart: its base or its arm.

    python tools/cart_probe.py --checkpoint docs/results/h100-2026-12-22/chair-sd-rlee-of-n250-s0/policy.pt
    python tools/cart_probe.py --checkpoint RUN --route route.json --rows policy,arm_held --json cart-probe.json

The paper drives the trash cart with its chair policy, unchanged (`robotmover cart`). This probe drives
the same route (default: the paper's) with the policy split against the `feedforward` agent, the tracker
that maps the observed target velocity through the rigid grasp's lever arm and holds the arm (it sees
what the policy sees; `robotmover.agents`):

- ``policy``: the policy alone (what `robotmover cart --checkpoint` does);
- ``arm_held``: the policy's base and gripper, the arm held at the grasp (zero arm action);
- ``ff_base``: the policy's arm and gripper, the feed-forward agent's planar base (vx, vy, yaw rate);
- ``feedforward``: the agent alone.

Each row is a fresh one-world session of `robotmover.cart.run_route`; the report per row is the route's
(completed, seconds driven, planned and driven length, mean / max distance off the planned path, how it
ended). SD policies only.
"""

from __future__ import annotations

import argparse

ROWS = ("policy", "arm_held", "ff_base", "feedforward")
BASE_COLUMNS = (0, 1, 5)  # the SD action's planar base columns: vx, vy, yaw rate
KEYS = ("completed", "seconds", "planned_length_m", "actual_length_m", "cross_track_mean_m", "cross_track_max_m",
        "ended_by")


def mix(row: str, a, s, arm):
    """The action of rollout ``row`` from the policy's action ``a`` and the feed-forward agent's ``s`` (torch,
    [worlds, actions]; ``arm``: the arm's action columns). ``a`` is not modified."""
    a = a.clone()
    if row == "arm_held":
        a[:, arm] = 0.0
    elif row == "ff_base":
        a[:, list(BASE_COLUMNS)] = s[:, list(BASE_COLUMNS)]
    elif row != "policy":
        raise ValueError(f"cart_probe: no policy action in rollout {row!r}")
    return a


def probe(checkpoint, *, route=None, rows=ROWS, device: str = "cpu") -> dict:
    import dataclasses

    from robotmover.agents import make_agent
    from robotmover.cart import paper_route, run_route
    from robotmover.train.checkpoint import env_config_of, load_checkpoint, policy_for

    unknown = [r for r in rows if r not in ROWS]
    if unknown or not rows:
        raise ValueError(f"cart_probe: unknown or no rollout {', '.join(unknown)}; choose from {', '.join(ROWS)}")
    data = load_checkpoint(checkpoint)
    cfg = dataclasses.replace(env_config_of(data), device=device)
    if cfg.mode != "sd":
        raise ValueError(f"cart_probe splits the SD action into base and arm; this policy was trained in {cfg.mode!r}")
    route = route if route is not None else paper_route()
    out = {"checkpoint": str(checkpoint), "object": route.object, "method": cfg.method,
           "base_frame": cfg.action.base_frame, "route": [list(s) for s in route.steps], "rows": {}}
    for row in rows:
        def factory(env, row=row):
            ff = make_agent("feedforward", env)
            if row == "feedforward":
                return ff
            policy = policy_for(env, data)
            cols = env.robot.motor_action(cfg.mode)
            arm = [cols[m] for m in env.robot.arm_motors]

            return lambda obs: mix(row, policy(obs), ff(obs), arm)

        report = run_route(route, factory, cfg, log=None)
        out["rows"][row] = {k: report[k] for k in KEYS if k in report}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True, help="checkpoint file or run folder of an SD chair policy")
    p.add_argument("--route", default=None,
                   help="a route file (JSON, as `robotmover cart --route`); default: the paper's")
    p.add_argument("--rows", default=",".join(ROWS), help=f"rollouts, comma-separated, of {', '.join(ROWS)}")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None, help="also write the result here")
    args = p.parse_args(argv)
    from robotmover.cart import load_route
    from robotmover.errors import ConfigError
    from robotmover.files import write_json
    from robotmover.runtime import init_warp

    device = init_warp(args.device)
    try:
        route = load_route(args.route) if args.route else None
        r = probe(args.checkpoint, route=route, rows=tuple(x for x in args.rows.split(",") if x), device=device)
    except (ValueError, ConfigError) as e:
        p.error(str(e))
    print(f"{r['checkpoint']}: {r['method']} ({r['base_frame']} frame) on the {r['object']}, route {r['route']}")
    print(f"  {'rollout':<12} {'done':>5} {'driven':>7} {'planned':>8} {'driven m':>9} {'off mean':>9} "
          f"{'off max':>8}  ended")
    for name, x in r["rows"].items():
        print(f"  {name:<12} {str(x['completed']):>5} {x['seconds']:>6.1f}s {x.get('planned_length_m', 0):>8.2f} "
              f"{x.get('actual_length_m', 0):>9.2f} {x.get('cross_track_mean_m', float('nan')):>9.3f} "
              f"{x.get('cross_track_max_m', float('nan')):>8.3f}  {', '.join(x['ended_by']) or '-'}")
    if args.json:
        write_json(args.json, r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
