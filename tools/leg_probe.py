#!/usr/bin/env python3
"""Bare MuJoCo-Warp substep time of SD worlds for three models of the legs, in one run.

    python tools/leg_probe.py --device cpu --worlds 32
    python tools/leg_probe.py --device cuda:0 --worlds 4096 --steps 200

The models (chair SD, kinematic base, the chair standing in front of the robot, nothing of ours
around the solver):

* ``jointed``: 12 PD-held leg hinges (the SD model before 2026-12-18);
* ``welded``: the legs welded at home (``EnvConfig.weld_legs``, the SD default): 12 fewer DOFs;
* ``collapsed``: welded, and the leg bodies merged into the base (Newton's
  ``collapse_fixed_joints``): 12 fewer bodies as well. The environment does not build this one
  (its keypoints and contact tables name the leg bodies); this probe says whether it would pay.

Prints each model's bodies, DOFs and time per substep, and its time over the welded model's. On a
CPU the time includes Warp's per-launch host overhead, which no model changes; on a GPU the solver
step is captured in a CUDA graph (as the environment runs it), so the GPU's ratios are the ones that
count.
"""

from __future__ import annotations

import argparse
import json
import time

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


def probe(worlds: int = 32, *, steps: int = 40, repeats: int = 3, warmup: int = 20, device: str = "cpu",
          models=tuple(MODELS)) -> list[dict]:
    import newton
    import warp as wp

    from robotmover.config import SolverConfig

    sc = SolverConfig()
    rows = []
    for name in models:
        model = _model(worlds, *MODELS[name], device)
        solver = newton.solvers.SolverMuJoCo(model, njmax=450, nconmax=100, iterations=sc.iterations,
                                             ls_iterations=sc.ls_iterations, cone=sc.cone, integrator=sc.integrator,
                                             impratio=sc.impratio, enable_multiccd=sc.multiccd)
        solver.mjw_model.opt.warn_overflow = 0  # iteration limits are expected here; not the question
        s0, s1, ctl = model.state(), model.state(), model.control()
        contacts = newton.Contacts(solver.get_max_contact_count(), 0, device=device)
        dt = 1.0 / (20.0 * sc.substeps)
        pair = [s0, s1]

        def block(n):
            for _ in range(n):
                solver.step(pair[0], pair[1], ctl, contacts, dt)
                pair.reverse()

        block(warmup)
        graph = None
        if wp.get_device(device).is_cuda:
            if steps % 2:
                raise SystemExit("--steps must be even on a GPU (the captured block swaps the states back)")
            with wp.ScopedCapture(device=device) as cap:
                block(steps)
            graph = cap.graph
        times = []
        for _ in range(repeats):
            wp.synchronize_device(device)
            t = time.perf_counter()
            if graph is not None:
                wp.capture_launch(graph)
            else:
                block(steps)
            wp.synchronize_device(device)
            times.append((time.perf_counter() - t) / steps)
        rows.append({"model": name, "worlds": worlds, "bodies_per_world": model.body_count // worlds,
                     "dofs_per_world": model.joint_dof_count // worlds, "substep_ms": 1e3 * min(times),
                     "graph": graph is not None})
    ref = next((r["substep_ms"] for r in rows if r["model"] == "welded"), rows[0]["substep_ms"])
    for r in rows:
        r["time_over_welded"] = r["substep_ms"] / ref
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--worlds", type=int, default=32)
    p.add_argument("--steps", type=int, default=40, help="substeps per timed block")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--warmup", type=int, default=20)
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
    print(f"{'model':<10} {'worlds':>7} {'bodies':>7} {'dofs':>5} {'ms/substep':>11} {'time/welded':>12}")
    for r in rows:
        print(f"{r['model']:<10} {r['worlds']:>7} {r['bodies_per_world']:>7} {r['dofs_per_world']:>5} "
              f"{r['substep_ms']:>11.3f} {r['time_over_welded']:>12.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
