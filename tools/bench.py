#!/usr/bin/env python3
"""Benchmark the environment step against bare physics, by stage, and check graph == eager.

    python tools/bench.py --device cuda:0 --worlds 256,1024,4096,16384 --modes sd,fd --out bench.json
    python tools/bench.py --device cpu --worlds 2 --steps 3 --repeats 1      # the CI-sized run

For every (mode, worlds):
  * ``full``: the whole environment step (actions, substeps, contact, chain, reward, terminations,
    resets, observations), as the trainer calls it (CUDA graph on GPU);
  * ``bare``: the same model stepping the same substeps with nothing of ours around it (the floor);
  * ``stages``: each part of the step captured as its own graph and replayed alone;
  * peak device memory per world (CUDA: the drop in free memory while the env is built and run).
Timing: warm-up first (compilation and lazy allocation), then ``--repeats`` timed blocks of
``--steps`` steps each, synchronized, median reported. Figures are env-steps/s (worlds x steps /
seconds). With ``--check-graph`` a captured and an eager env with the same seed take the same
random actions and their observations are compared.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time


def _sync(device):
    import warp as wp

    wp.synchronize_device(device)


def _time_blocks(fn, device, steps, repeats):
    times = []
    for _ in range(repeats):
        _sync(device)
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        _sync(device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _captured(fn, device, stream):
    """A replay function for ``fn`` captured as a CUDA graph (eager on CPU)."""
    import warp as wp

    if not device.startswith("cuda"):
        return fn
    with wp.ScopedStream(stream):
        fn()
        with wp.ScopedCapture(device=device, stream=stream) as cap:
            fn()
    graph = cap.graph
    return lambda: wp.capture_launch(graph, stream=stream)


def _free_memory(device):
    if not device.startswith("cuda"):
        return None
    import torch

    torch.cuda.synchronize()
    return torch.cuda.mem_get_info(device)[0]


def parse_variant(text: str) -> tuple[str, list[str]]:
    """``NAME:KEY=VALUE[,KEY=VALUE...]`` -> (NAME, [KEY=VALUE, ...]): a set of EnvConfig overrides
    benchmarked beside the plain configuration in the same run."""
    name, sep, sets = text.partition(":")
    items = [s for s in sets.split(",") if s]
    if not sep or not name or not items or any("=" not in s for s in items):
        raise SystemExit(f"--variant {text!r}: expected NAME:KEY=VALUE[,KEY=VALUE...]")
    return name, items


def bench_case(mode, worlds, args, variant=("", ())):
    import torch

    from robotmover.config import EnvConfig, override
    from robotmover.env import MoveEnv

    device = args.device
    free0 = _free_memory(device)
    cfg = override(EnvConfig(num_envs=worlds, device=device, mode=mode, object=args.object),
                   [*args.set, *variant[1]])
    t0 = time.perf_counter()
    env = MoveEnv(cfg)
    build_s = time.perf_counter() - t0
    gen = torch.Generator(device="cpu").manual_seed(0)
    actions = (torch.rand(worlds, env.num_actions, generator=gen) - 0.5).to(env.torch_device)

    def full():
        env.step(actions)

    for _ in range(args.warmup):
        full()
    full_s = _time_blocks(full, device, args.steps, args.repeats)
    free1 = _free_memory(device)
    iters = env.physics.iteration_stats()  # the warm-up and timed full steps (random actions)

    # the floor: the same solver, the same substeps, nothing else
    phys = env.physics

    def bare():
        for _ in range(phys.substeps):
            phys.solver.step(phys.state0, phys.state1, phys.control, phys.contacts, phys.sim_dt)
            phys.state0, phys.state1 = phys.state1, phys.state0
        if phys.substeps % 2:
            phys.state0, phys.state1 = phys.state1, phys.state0

    stream = env._stream
    bare_fn = _captured(bare, device, stream)
    bare_s = _time_blocks(bare_fn, device, args.steps, args.repeats)

    stages = {}
    if not args.no_stages:
        reset_mask = env.episode.ep.reset
        reset_mask.fill_(False)  # resets timed as they cost when no world is done...
        parts = {  # the phases of MoveEnv._device_step
            "action+physics": env._simulate,
            "contact+chain+lookup": env._sense,
            "reward+termination": env._score,
            "reset": env._reset_masked,
            "observation": lambda: env._observe(0),
        }
        for name, fn in parts.items():
            reset_mask.fill_(False)
            replay = _captured(fn, device, stream)
            stages[name] = _time_blocks(replay, device, args.steps, args.repeats) / args.steps
        reset_mask.fill_(True)  # ... and when every world is
        replay = _captured(env._reset_masked, device, stream)
        stages["reset (all worlds)"] = _time_blocks(replay, device, args.steps, args.repeats) / args.steps
        env.reset()
    diag = env.diagnostics()
    row = {
        "mode": mode, "variant": variant[0], "worlds": worlds, "build_s": build_s,
        "full_steps_per_s": worlds * args.steps / full_s, "bare_steps_per_s": worlds * args.steps / bare_s,
        "full_ms": 1e3 * full_s / args.steps, "bare_ms": 1e3 * bare_s / args.steps,
        "ratio_full_over_bare_time": full_s / bare_s,
        "stages_ms": {k: 1e3 * v for k, v in stages.items()},
        "overflow_steps": diag["overflow_steps"], "solver_limit_steps": diag["solver_limit_steps"],
        "solver_iterations_mean": iters["world_mean"], "solver_iterations_substep_max_mean": iters["substep_max_mean"],
        "nconmax": env.nconmax, "njmax": env.njmax,
        "graph": env._graph is not None,
    }
    if free0 is not None:
        row["device_mem_per_world_kb"] = (free0 - free1) / worlds / 1024
    env.close()
    return row


def bench_training(mode, worlds, args):
    """End-to-end PPO throughput (collection + update) and the update's share, a few iterations."""
    import torch

    from robotmover.config import EnvConfig, override
    from robotmover.env import MoveEnv
    from robotmover.train.config import PPOConfig
    from robotmover.train.runner import make_runner

    import tempfile

    env = MoveEnv(override(EnvConfig(num_envs=worlds, device=args.device, mode=mode, object=args.object), args.set))
    ppo = PPOConfig()
    per_it: dict[int, dict[str, float]] = {}

    def sink(tag, value, step):  # rsl-rl's per-iteration timings, through the trainer's log writer
        if tag in ("Perf/collection_time", "Perf/learning_time"):
            per_it.setdefault(step, {})[tag] = value

    with tempfile.TemporaryDirectory() as log_dir:
        runner = make_runner(env, ppo, log_dir=log_dir, device=str(env.torch_device), sink=sink)
        runner.learn(num_learning_iterations=args.train_iterations)
        runner.logger.stop_logging_writer()
    times = [(v["Perf/collection_time"], v["Perf/learning_time"]) for _, v in sorted(per_it.items())]
    steady = times[1:] or times  # the first iteration includes warm-up
    collect = statistics.median(t[0] for t in steady)
    learn = statistics.median(t[1] for t in steady)
    steps = worlds * ppo.num_steps_per_env
    if env.is_cuda:
        torch.cuda.synchronize()
    row = {"mode": mode, "worlds": worlds, "iterations": len(times), "collect_s": collect, "update_s": learn,
           "train_steps_per_s": steps / (collect + learn), "collect_steps_per_s": steps / collect,
           "update_share": learn / (collect + learn)}
    env.close()
    return row


class HostReads:
    """Counts the calls that read device memory on the host (a synchronization on a GPU), by call site,
    while active: Warp's ``array.numpy`` / ``list`` and ``synchronize*``, torch's ``Tensor.item``,
    ``cpu``, ``numpy``, ``tolist``, ``nonzero`` and ``__bool__`` (``if tensor:``). Each is tagged
    ``rollout`` when it happens inside the PPO rollout's per-step work (the policy's ``act``, the
    env's ``step``, rsl-rl's ``check_nan``, ``process_env_step`` of the algorithm and the logger),
    else ``update/log``. On a CPU these calls are cheap, but they are the calls a GPU run makes; a
    read of a tensor that lives on the host even in a GPU run (torch's optimizer step counters) is
    counted too, and boolean-mask indexing (also a synchronization) is not seen."""

    ROLLOUT = {("act", "rsl_rl"), ("process_env_step", "rsl_rl"), ("check_nan", "rsl_rl"), ("step", "robotmover")}

    def __init__(self):
        import collections

        self.sites = collections.Counter()
        self._saved = []

    def _phase(self, frame) -> str:
        while frame is not None:
            name, path = frame.f_code.co_name, frame.f_code.co_filename
            if any(name == fn and pkg in path for fn, pkg in self.ROLLOUT):
                return "rollout"
            frame = frame.f_back
        return "update/log"

    def _wrap(self, owner, name):
        import sys

        original = getattr(owner, name)
        counter = self

        def counted(*a, **k):
            f = sys._getframe(1)
            site = f"{name} at {'/'.join(f.f_code.co_filename.split('/')[-2:])}:{f.f_lineno}"
            counter.sites[(counter._phase(f), site)] += 1
            return original(*a, **k)

        self._saved.append((owner, name, original))
        setattr(owner, name, counted)

    def __enter__(self):
        import torch
        import warp as wp

        for name in ("numpy", "list"):
            self._wrap(wp.array, name)
        for name in ("synchronize", "synchronize_device", "synchronize_stream"):
            self._wrap(wp, name)
        for name in ("item", "cpu", "numpy", "tolist", "nonzero", "__bool__"):
            self._wrap(torch.Tensor, name)
        return self

    def __exit__(self, *exc):
        for owner, name, original in reversed(self._saved):
            setattr(owner, name, original)
        self._saved.clear()

    def total(self, phase: str | None = None) -> int:
        return sum(n for (p, _), n in self.sites.items() if phase is None or p == phase)

    def by_site(self, phase: str, per: float = 1.0) -> dict[str, float]:
        return {site: n / per for (p, site), n in self.sites.most_common() if p == phase}


def count_host_reads(mode, worlds, args):
    """Host reads per env.step (after warm-up) and per PPO iteration (collection and update)."""
    import tempfile

    import torch

    from robotmover.config import EnvConfig, override
    from robotmover.env import MoveEnv
    from robotmover.train.config import PPOConfig
    from robotmover.train.runner import make_runner

    env = MoveEnv(override(EnvConfig(num_envs=worlds, device=args.device, mode=mode, object=args.object), args.set))
    actions = torch.zeros(worlds, env.num_actions, device=env.torch_device)
    for _ in range(args.warmup):
        env.step(actions)
    with HostReads() as step_reads:
        for _ in range(args.steps):
            env.step(actions)
    ppo = PPOConfig(device_update=args.device_update, capture_update=args.capture_update)
    with tempfile.TemporaryDirectory() as log_dir:
        runner = make_runner(env, ppo, log_dir=log_dir, device=str(env.torch_device), sink=lambda *a: None)
        runner.learn(num_learning_iterations=1)  # warm-up iteration
        with HostReads() as it_reads:
            runner.learn(num_learning_iterations=2)  # = iterations below
        runner.logger.stop_logging_writer()
    env.close()
    iterations = 2
    return {"mode": mode, "worlds": worlds, "steps": args.steps, "steps_per_iteration": ppo.num_steps_per_env,
            "device_update": ppo.device_update, "capture_update": ppo.capture_update,
            "env_step": step_reads.total() / args.steps,
            "rollout_per_step": it_reads.total("rollout") / (iterations * ppo.num_steps_per_env),
            "update_log_per_iteration": it_reads.total("update/log") / iterations,
            "rollout_sites_per_step": it_reads.by_site("rollout", iterations * ppo.num_steps_per_env),
            "update_log_sites_per_iteration": it_reads.by_site("update/log", iterations)}


def check_graph(mode, worlds, args):
    """Captured and eager envs, same seed and actions: the largest observation difference, beside that of
    two eager envs (the device's own run-to-run spread: float atomics in contact and constraint
    assembly sum in a varying order on a GPU, and contact dynamics amplify it step by step)."""
    import numpy as np
    import torch

    from robotmover.config import EnvConfig, override
    from robotmover.env import MoveEnv

    envs = [MoveEnv(override(EnvConfig(num_envs=worlds, device=args.device, mode=mode, object=args.object,
                                       cuda_graph=g), args.set))
            for g in (True, False, False)]
    gen = torch.Generator(device="cpu").manual_seed(1)
    per_step, eager_per_step = [], []
    start = [e.get_observations()["critic"].cpu().numpy() for e in envs]
    for _ in range(args.steps):
        a = (torch.rand(worlds, envs[0].num_actions, generator=gen) - 0.5).to(envs[0].torch_device)
        outs = [e.step(a)[0]["critic"].cpu().numpy() for e in envs]
        per_step.append(float(np.abs(outs[0] - outs[1]).max()))
        eager_per_step.append(float(np.abs(outs[2] - outs[1]).max()))
    return {"mode": mode, "worlds": worlds, "steps": args.steps, "start_abs_obs_diff": float(np.abs(start[0] - start[1]).max()),
            "max_abs_obs_diff_per_step": per_step, "max_abs_obs_diff": max(per_step),
            "eager_vs_eager_per_step": eager_per_step, "eager_vs_eager_max": max(eager_per_step),
            "graph_captured": envs[0]._graph is not None}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--worlds", default="256,1024,4096")
    p.add_argument("--modes", default="sd,fd")
    p.add_argument("--object", default="chair")
    p.add_argument("--steps", type=int, default=20, help="steps per timed block")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--no-stages", action="store_true")
    p.add_argument("--check-graph", action="store_true")
    p.add_argument("--device-update", action="store_true",
                   help="with --count-host-reads: train with ppo.device_update (train/ppo_device.py)")
    p.add_argument("--capture-update", action="store_true",
                   help="with --count-host-reads: train with ppo.capture_update (train/ppo_device.py; on the CPU its "
                        "step runs eagerly, so the count shows what a capture would meet)")
    p.add_argument("--count-host-reads", action="store_true",
                   help="count host reads (GPU synchronizations) per env step and per PPO iteration")
    p.add_argument("--train-iterations", type=int, default=0,
                   help="also measure PPO training throughput over this many iterations (at the largest size)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override")
    p.add_argument("--variant", action="append", default=[], metavar="NAME:KEY=VALUE[,...]",
                   help="also bench every mode and size with these EnvConfig overrides, in the same run "
                        "(e.g. jointed-legs:weld_legs=false); the table gives each variant's time over the plain one's")
    p.add_argument("--out", default=None, help="write the results as JSON here")
    args = p.parse_args(argv)
    from robotmover.runtime import init_warp

    args.device = init_warp(args.device)
    card = _card(args.device)
    rows, checks, training, reads = [], [], [], []
    sizes = [int(x) for x in args.worlds.split(",")]
    variants = [("", ()), *(parse_variant(v) for v in args.variant)]
    for mode in args.modes.split(","):
        if args.check_graph:
            checks.append(check_graph(mode, min(64, sizes[0]), args))
        if args.count_host_reads:
            reads.append(count_host_reads(mode, sizes[0], args))
        for w in sizes:
            for variant in variants:
                rows.append(bench_case(mode, w, args, variant))
                print(json.dumps(rows[-1]), flush=True)
        if args.train_iterations:
            training.append(bench_training(mode, max(sizes), args))
            print(json.dumps(training[-1]), flush=True)
    result = {"device": args.device, "card": card, "rows": rows, "graph_checks": checks, "training": training,
              "host_reads": reads}
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2)
    print(f"\n{card}")
    print(f"{'mode':<4} {'variant':<14} {'worlds':>7} {'full steps/s':>13} {'bare steps/s':>13} {'full/bare time':>15} "
          f"{'mem/world':>10} {'full/plain time':>16} {'iters (slowest)':>16}")
    plain = {(r["mode"], r["worlds"]): r for r in rows if not r["variant"]}
    for r in rows:
        mem = f"{r['device_mem_per_world_kb']:.0f} KB" if "device_mem_per_world_kb" in r else "-"
        rel = r["full_ms"] / plain[(r["mode"], r["worlds"])]["full_ms"]
        print(f"{r['mode']:<4} {r['variant'] or '-':<14} {r['worlds']:>7} {r['full_steps_per_s']:>13,.0f} "
              f"{r['bare_steps_per_s']:>13,.0f} {r['ratio_full_over_bare_time']:>15.2f} {mem:>10} {rel:>16.2f} "
              f"{r['solver_iterations_mean']:>7.2f} ({r['solver_iterations_substep_max_mean']:.2f})")
    for r in rows:
        if r["stages_ms"]:
            print(f"stages {r['mode']} {r['variant'] or '-'} {r['worlds']}: " + ", ".join(f"{k} {v:.3f} ms" for k, v in r["stages_ms"].items()))
    for t in training:
        print(f"training {t['mode']} {t['worlds']} worlds: {t['train_steps_per_s']:,.0f} env-steps/s end to end, "
              f"collection {t['collect_steps_per_s']:,.0f}/s, update {t['update_share']:.0%} of the time")
    for c in checks:
        print(f"graph vs eager {c['mode']} {c['worlds']} worlds: start {c['start_abs_obs_diff']:.1e}, per step "
              + ", ".join(f"{d:.1e}" for d in c["max_abs_obs_diff_per_step"]) + f" (captured: {c['graph_captured']})")
        print(f"eager vs eager {c['mode']} {c['worlds']} worlds: per step "
              + ", ".join(f"{d:.1e}" for d in c["eager_vs_eager_per_step"]))
    for r in reads:
        print(f"host reads {r['mode']} {r['worlds']} worlds: env.step {r['env_step']:g} per step; PPO rollout "
              f"{r['rollout_per_step']:g} per step; update and logging {r['update_log_per_iteration']:g} per "
              f"iteration ({r['steps_per_iteration']} steps)")
        for site, n in r["rollout_sites_per_step"].items():
            print(f"  rollout, per step: {n:g} x {site}")
        for site, n in list(r["update_log_sites_per_iteration"].items())[:8]:
            print(f"  update/log, per iteration: {n:g} x {site}")
    return 0


def _card(device) -> str:
    if device.startswith("cuda"):
        import torch

        return torch.cuda.get_device_name(device)
    import platform

    return f"CPU ({platform.processor() or platform.machine()})"


if __name__ == "__main__":
    sys.exit(main())
