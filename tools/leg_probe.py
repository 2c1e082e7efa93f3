#!/usr/bin/env python3
"""Bare MuJoCo-Warp substep time of SD worlds for three models of the legs, in one run.

    python tools/leg_probe.py --device cpu --worlds 32
    python tools/leg_probe.py --device cuda:0 --worlds 4096 --steps 20

The models (chair SD, kinematic base, the chair standing in front of the robot, nothing of ours
around the solver):

* ``jointed``: 12 PD-held leg hinges (the SD model before 2026-12-18);
* ``welded``: the legs welded at home (``EnvConfig.weld_legs``, the SD default): 12 fewer DOFs;
* ``collapsed``: welded, and the leg bodies merged into the base (Newton's
  ``collapse_fixed_joints``): 12 fewer bodies as well. The environment does not build this one
  (its keypoints and contact tables name the leg bodies); this probe says whether it would pay.

Each model steps through the environment's physics stage (``kernels.physics.Physics``: the default
solver settings, capacities sized from the scene, overflows counted) and is timed as
``tools/bench.py`` times bare physics (a CUDA graph on a GPU, the median of the blocks). Prints each
model's bodies, DOFs, time per control step and per substep, and its time over the welded model's. On a
CPU the time includes Warp's per-launch host overhead, which no model changes; on a GPU the solver
step is captured in a CUDA graph (as the environment runs it), so the GPU's ratios are the ones that
count.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

MODELS = {"jointed": (False, False), "welded": (True, False), "collapsed": (True, True)}


def _model(worlds: int, weld: bool, collapse: bool, device: str):
    import newton

    from robotmover.scenes.builder import WorldSpec, build_template

    template, *_ = build_template(WorldSpec(object="chair", object_pose=(0.75, 0.0, 0.0), kinematic_base=True,
                                            weld_legs=weld))
    if collapse:
        template.collapse_fixed_joints()
    main = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(main)
    main.replicate(template, worlds)
    return main.finalize(device=device)


def _bench():
    """tools/bench.py, whose graph capture and block timing this probe shares."""
    here = str(pathlib.Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    import bench

    return bench


def probe(worlds: int = 32, *, steps: int = 4, repeats: int = 3, warmup: int = 2, device: str = "cpu",
          models=tuple(MODELS)) -> list[dict]:
    """Each model's bare physics through the environment's own physics stage (``Physics``: the
    default solver settings and capacities, overflows counted), ``steps`` control steps a block."""
    import warp as wp

    from robotmover.config import EnvConfig
    from robotmover.kernels.physics import Physics

    bench, cfg = _bench(), EnvConfig()
    rows = []
    for name in models:
        model = _model(worlds, *MODELS[name], device)
        phys = Physics(model, cfg.solver, worlds, cfg.control_dt, device)
        for _ in range(warmup):
            phys.launch()
        cuda = wp.get_device(device).is_cuda
        step = bench._captured(phys.launch, device, wp.get_stream(device) if cuda else None)
        step_s = bench._time_blocks(step, device, steps, repeats) / steps
        rows.append({"model": name, "worlds": worlds, "bodies_per_world": model.body_count // worlds,
                     "dofs_per_world": model.joint_dof_count // worlds, "step_ms": 1e3 * step_s,
                     "substep_ms": 1e3 * step_s / phys.substeps,
                     "capacity_overflows": int(phys.overflow_count.numpy()[0]), "graph": cuda})
    ref = next((r["step_ms"] for r in rows if r["model"] == "welded"), rows[0]["step_ms"])
    for r in rows:
        r["time_over_welded"] = r["step_ms"] / ref
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--worlds", type=int, default=32)
    p.add_argument("--steps", type=int, default=4, help="control steps (of 10 substeps) per timed block")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--warmup", type=int, default=2, help="control steps before timing")
    p.add_argument("--models", default=",".join(MODELS), help=f"comma list of {', '.join(MODELS)}")
    p.add_argument("--out", default=None, help="write the rows as JSON here")
    args = p.parse_args(argv)
    models = [m for m in args.models.split(",") if m]
    unknown = sorted(set(models) - set(MODELS))
    if unknown or not models:
        p.error(f"unknown model(s) {unknown}; choose from {', '.join(MODELS)}")
    if args.worlds < 1 or args.steps < 1 or args.repeats < 1:
        p.error("--worlds, --steps and --repeats must be >= 1")
    from robotmover.runtime import init_warp

    device = init_warp(args.device)
    rows = probe(args.worlds, steps=args.steps, repeats=args.repeats, warmup=args.warmup, device=device,
                 models=models)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"device": device, "rows": rows}, f, indent=2)
    print(f"{'model':<10} {'worlds':>7} {'bodies':>7} {'dofs':>5} {'ms/step':>9} {'ms/substep':>11} "
          f"{'time/welded':>12} {'overflows':>10}")
    for r in rows:
        print(f"{r['model']:<10} {r['worlds']:>7} {r['bodies_per_world']:>7} {r['dofs_per_world']:>5} "
              f"{r['step_ms']:>9.3f} {r['substep_ms']:>11.3f} {r['time_over_welded']:>12.3f} "
              f"{r['capacity_overflows']:>10}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
