#!/usr/bin/env python3
"""Solver budget against physics: throughput and the scripted checks for each substep/iteration setting.

    python tools/solver_sweep.py --device cpu --settings 10:10:10,5:10:10,5:5:5 --no-throughput   # physics only
    python tools/solver_sweep.py --device cuda:0 --settings 10:10:10,5:5:5 --worlds 4096 --out sweep.json
    python tools/solver_sweep.py --device cpu --settings 10:10:10 --variant cg:solver.solver=cg --no-throughput

A setting ``S:I:L`` is ``solver.substeps=S``, ``solver.iterations=I``, ``solver.ls_iterations=L``
(the 20 Hz control step is split into S substeps). For each setting:

* **physics** (any device): the scripted drag (hold the grasp, base backward at 0.25 m/s for 2.5 s:
  the chair's speed over the last 0.5 s, its largest tilt, whether every world kept contact), and the
  full-knowledge scripted tracker on held-out clips (``robotmover eval --agent scripted``: tracking
  score, tipped / dropped episodes) — the two checks the CPU tests make at the default setting
  (``test_scripted_drag_moves_the_chair_and_reward_follows_contact``,
  ``test_scripted_tracker_drags_the_chair_without_tipping_it_on_held_out_clips``);
* **throughput** (meaningful on a GPU): ``tools/bench.py``'s full and bare env-steps/s at ``--worlds``,
  with the solver's iteration-limit and capacity-overflow counts.

``--variant NAME:KEY=VALUE[,...]`` adds, for every setting, a row with those EnvConfig overrides too
(another solver, tolerance, cone...). Every physics row also reports the solver iterations the scripted
tracker's episodes took: the mean per world and substep, and the mean of each substep's slowest world,
which is what one captured GPU substep iterates (MuJoCo-Warp loops until its last world converges), so
the CPU predicts what a setting saves on the card before any GPU time is spent.

The table it prints is the sweep of ``docs/measurements.md`` ("Solver budget"). Settings that change the
physics are judged by the checks against the default ``10:10:10`` row of the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import pathlib
import sys


def parse_settings(text: str) -> list[tuple[int, int, int]]:
    out = []
    for item in text.split(","):
        parts = item.strip().split(":")
        if len(parts) != 3 or not all(p.isdigit() and int(p) > 0 for p in parts):
            raise ValueError(f"a setting is SUBSTEPS:ITERATIONS:LS_ITERATIONS of positive integers, got {item!r}")
        out.append(tuple(int(p) for p in parts))
    if not out:
        raise ValueError("--settings is empty")
    return out


def setting_overrides(setting, extra=()) -> list[str]:
    s, i, ls = setting
    return [f"solver.substeps={s}", f"solver.iterations={i}", f"solver.ls_iterations={ls}", *extra]


def drag_check(cfg, *, speed: float = 0.25, seconds: float = 2.5) -> dict:
    """Hold the grasp and move the SD base straight back at ``speed``: how the chair follows."""
    import numpy as np
    import torch

    from robotmover.env import MoveEnv

    cfg = dataclasses.replace(cfg, mode="sd")
    env = MoveEnv(cfg)
    try:
        body = env.index.object.body
        drag = torch.zeros(env.num_envs, env.num_actions, device=env.torch_device)
        drag[:, 0] = -speed / cfg.action.sd_scale[0]
        xs, tilt, contact, ended = [], 0.0, True, 0
        steps = int(round(seconds / env.dt))
        for _ in range(steps):
            _, _, done, _ = env.step(drag)
            ended += int(done.sum().item())
            snap = env.snapshot()
            xs.append(snap["body_q"][:, body, 0].astype(np.float64).copy())
            tilt = max(tilt, float(np.degrees(env.object_tilt()).max()))
            contact &= bool(np.all(snap["gripper_contact"] == 1))
        tail = max(1, int(round(0.5 / env.dt)))
        follow = (xs[-1] - xs[-1 - tail]) / (tail * env.dt)
        return {"substeps": env.substeps, "sim_dt": float(env.sim_dt),
                "chair_speed_mean": float(-follow.mean()), "chair_speed_min": float(-follow.max()),
                "commanded_speed": speed, "max_tilt_deg": tilt, "contact_held": contact, "episodes_ended": ended}
    finally:
        env.close()


def physics(setting, args, extra=()) -> dict:
    from robotmover.config import EnvConfig, override
    from robotmover.train.evaluate import evaluate

    base = override(EnvConfig(device=args.device, object=args.object, num_envs=args.drag_worlds, seed=7),
                    setting_overrides(setting, [*args.set, *extra]))
    out = {"drag": drag_check(base)}
    summary = evaluate(agent="scripted", env_config=base, clips=args.clips, seeds=args.seeds, device=args.device)
    out["scripted"] = {k: summary[k] for k in ("tracking_score_mean", "tracking_score_std", "ended_by",
                                                  "max_tilt_deg_mean", "episodes")}
    out["scripted"]["solver_iterations"] = summary["physics"]["solver_iterations"]
    return out


def _bench():
    """tools/bench.py, whose benchmark and --variant parsing this sweep shares (tools/ onto the path once)."""
    here = str(pathlib.Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    import bench

    return bench


def throughput(setting, args, extra=()) -> dict:
    bench_case = _bench().bench_case
    ns = argparse.Namespace(device=args.device, object=args.object, set=setting_overrides(setting, [*args.set, *extra]),
                            warmup=3, steps=args.steps, repeats=args.repeats, no_stages=True)
    row = bench_case("sd" if args.mode == "sd" else "fd", args.worlds, ns)
    return {k: row[k] for k in ("full_steps_per_s", "bare_steps_per_s", "ratio_full_over_bare_time",
                                "overflow_steps", "solver_limit_steps", "solver_iterations_mean",
                                "solver_iterations_substep_max_mean", "worlds")} | \
        ({"device_mem_per_world_kb": row["device_mem_per_world_kb"]} if "device_mem_per_world_kb" in row else {})


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--settings", default="10:10:10,5:10:10,5:5:5,4:4:4",
                   help="comma-separated SUBSTEPS:ITERATIONS:LS_ITERATIONS (default: %(default)s)")
    p.add_argument("--object", default="chair")
    p.add_argument("--mode", default="sd", choices=("sd", "fd"), help="mode of the throughput rows")
    p.add_argument("--worlds", type=int, default=4096, help="worlds of the throughput rows")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--clips", type=int, default=10, help="held-out clips of the scripted tracker")
    p.add_argument("--seeds", type=int, default=1, help="noise seeds per clip of the scripted tracker")
    p.add_argument("--drag-worlds", type=int, default=4)
    p.add_argument("--no-physics", action="store_true", help="throughput only")
    p.add_argument("--no-throughput", action="store_true", help="physics checks only (e.g. on a CPU)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override for all")
    p.add_argument("--variant", action="append", default=[], metavar="NAME:KEY=VALUE[,...]",
                   help="for every setting, also a row with these EnvConfig overrides (e.g. cg:solver.solver=cg)")
    p.add_argument("--out", default=None, help="write the results as JSON here")
    args = p.parse_args(argv)
    settings = parse_settings(args.settings)
    variants = [("", ()), *(_bench().parse_variant(v) for v in args.variant)]
    if args.no_physics and args.no_throughput:
        p.error("--no-physics and --no-throughput leave nothing to measure")
    from robotmover.runtime import init_warp

    args.device = init_warp(args.device)
    rows = []
    for setting, (name, extra) in itertools.product(settings, variants):
        row = {"setting": ":".join(map(str, setting)), "variant": name, "overrides": list(extra),
               "substeps": setting[0], "iterations": setting[1], "ls_iterations": setting[2]}
        if not args.no_physics:
            row.update(physics(setting, args, extra))
        if not args.no_throughput:
            row["throughput"] = throughput(setting, args, extra)
        rows.append(row)
        print(json.dumps(row), flush=True)
        if args.out:  # after every row: a call cut short keeps what it measured
            pathlib.Path(args.out).write_text(json.dumps({"device": args.device, "rows": rows}, indent=2))
    print(f"\n{'S:I:L':<9} {'variant':<12} {'drag m/s':>9} {'tilt':>6} {'held':>5} {'scripted':>9} {'tipped':>7} "
          f"{'dropped':>8} {'iters':>6} {'slowest':>8} {'full/s':>10} {'bare/s':>10} {'limit':>7}")
    for r in rows:
        d, s, t = r.get("drag", {}), r.get("scripted", {}), r.get("throughput", {})
        it = s.get("solver_iterations", {})
        print(f"{r['setting']:<9} {r['variant'] or '-':<12} {d.get('chair_speed_mean', float('nan')):9.3f} "
              f"{d.get('max_tilt_deg', float('nan')):6.1f} "
              f"{str(d.get('contact_held', '-')):>5} {s.get('tracking_score_mean', float('nan')):9.3f} "
              f"{s.get('ended_by', {}).get('tipped', '-'):>7} {s.get('ended_by', {}).get('dropped', '-'):>8} "
              f"{it.get('world_mean', float('nan')):6.2f} {it.get('substep_max_mean', float('nan')):8.2f} "
              f"{t.get('full_steps_per_s', float('nan')):10,.0f} {t.get('bare_steps_per_s', float('nan')):10,.0f} "
              f"{t.get('solver_limit_steps', '-'):>7}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
