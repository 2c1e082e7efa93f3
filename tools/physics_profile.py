#!/usr/bin/env python3
"""Where a physics substep's time goes: MuJoCo-Warp's own stages, timed by its EventTracer.

    python tools/physics_profile.py --device cuda:0 --worlds 4096 --steps 20 --out profile.json
    python tools/physics_profile.py --device cpu --worlds 4 --steps 2      # host-timed, for the shape only

``tools/bench.py`` splits an environment step into the physics and our kernels; this splits the physics.
The environment (chair SD by default; ``--set`` overrides) runs ``--warm`` control steps with the zero
action so the grasp and the ground contacts exist, then one substep of its solver
(``SolverMuJoCo.step``: Newton's state conversions around MuJoCo-Warp's ``step``) is timed stage by
stage with MuJoCo-Warp's ``EventTracer`` (the events of its ``@event_scope`` functions: ``forward``,
``fwd_position``, ``collision``, ``make_constraint``, ``solve``, ...). On a GPU the substep is captured
in a CUDA graph, as the environment runs it, and every replay is timed on the card. On a CPU the same
tree is timed on the host (launches are synchronous there), which only says what the stages are, not
what they cost on a card. Prints the tree in ms per substep with each stage's share of the substep;
``newton`` is the whole ``SolverMuJoCo.step``, so ``newton`` minus ``step`` is Newton's own share.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import time


class _HostEvents:
    """Stands in for ``warp`` inside MuJoCo-Warp's tracer on a CPU: events that read the host clock."""

    class Event:
        def __init__(self, *args, **kwargs):
            self.t = None

    def __init__(self, real):
        self._real = real

    def __getattr__(self, name):
        return getattr(self._real, name)

    @staticmethod
    def record_event(event, *args, **kwargs):
        event.t = time.perf_counter()

    @staticmethod
    def get_event_elapsed_time(begin, end, *args, **kwargs):
        return 1e3 * (end.t - begin.t)


@contextlib.contextmanager
def _tracer(cuda: bool):
    from mujoco_warp._src import warp_util

    saved = warp_util.wp
    if not cuda:
        warp_util.wp = _HostEvents(saved)
    try:
        with warp_util.EventTracer() as tracer:
            yield tracer
    finally:
        warp_util.wp = saved


def _flatten(trace: dict, prefix: str = "") -> dict[str, float]:
    """{path: ms summed over the path's events} of one EventTracer trace."""
    out = {}
    for name, (events, sub) in trace.items():
        path = f"{prefix}/{name}" if prefix else name
        out[path] = float(sum(events))
        out.update(_flatten(sub, path))
    return out


def profile(worlds: int = 4, *, steps: int = 2, warm: int = 3, device: str = "cpu", overrides=()) -> dict:
    import torch
    import warp as wp
    from mujoco_warp._src import warp_util

    from robotmover.config import EnvConfig, override
    from robotmover.env import MoveEnv

    cfg = override(EnvConfig(num_envs=worlds, device=device), list(overrides))
    env = MoveEnv(cfg)
    cuda = str(env.wp_device).startswith("cuda")
    try:
        for _ in range(warm):
            env.step(torch.zeros(env.num_envs, env.num_actions, device=env.torch_device))
        phys = env.physics
        states = phys.state0, phys.state1  # the pair the env's own graph was captured on
        newton_step = warp_util.event_scope(phys.solver.step, "newton")

        def substep():
            newton_step(phys.state0, phys.state1, phys.control, phys.contacts, phys.sim_dt)
            phys.state0, phys.state1 = phys.state1, phys.state0

        per_step = []
        with _tracer(cuda) as tracer:
            if cuda:
                stream = env._stream
                with wp.ScopedStream(stream):
                    with wp.ScopedCapture(device=env.wp_device, stream=stream) as cap:
                        substep()
                for _ in range(steps):
                    wp.capture_launch(cap.graph, stream=stream)
                    wp.synchronize_device(env.wp_device)
                    per_step.append(_flatten(tracer.trace()))
            else:
                for _ in range(steps):
                    substep()
                total = _flatten(tracer.trace())
                per_step = [{k: v / steps for k, v in total.items()}]
        phys.state0, phys.state1 = states
        stages = {k: statistics.median(s[k] for s in per_step) for k in per_step[0]}
    finally:
        env.close()
    whole = stages.get("newton", float("nan"))
    rows = [{"stage": k, "ms": v, "share": v / whole if whole else float("nan")} for k, v in stages.items()]
    return {"device": str(device), "worlds": worlds, "steps": steps, "timing": "cuda events" if cuda else "host clock",
            "overrides": list(overrides), "substeps_per_control_step": cfg.solver.substeps,
            "substep_ms": whole, "stages": rows}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--steps", type=int, default=20, help="substeps timed (replays of the captured one on a GPU)")
    p.add_argument("--warm", type=int, default=3, help="control steps with the zero action before timing")
    p.add_argument("--depth", type=int, default=5, help="levels of the tree printed")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override")
    p.add_argument("--out", default=None, help="write the result as JSON here")
    args = p.parse_args(argv)
    if args.steps < 1 or args.worlds < 1:
        p.error("--steps and --worlds must be at least 1")
    from robotmover.runtime import init_warp

    device = init_warp(args.device)
    res = profile(args.worlds, steps=args.steps, warm=args.warm, device=device, overrides=args.set)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(res, f, indent=2)
    print(f"\n{res['worlds']} worlds, {res['timing']}: {res['substep_ms']:.3f} ms per substep "
          f"(x{res['substeps_per_control_step']} per control step)")
    for r in res["stages"]:
        depth = r["stage"].count("/")
        if depth < args.depth:
            print(f"{'  ' * depth}{r['stage'].rsplit('/', 1)[-1]:<{40 - 2 * depth}} {r['ms']:9.3f} ms {r['share']:7.1%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
