#!/usr/bin/env python3
"""Time rsl-rl's PPO update against `ppo.device_update` and `ppo.capture_update` (train/ppo_device.py)
on the trainer's sizes.

The three algorithms are built from `runner_config` (the trainer's networks, 5 epochs x 4 minibatches
by default), start from the same weights, and update on the same random rollout (4096 worlds x 24
steps of the chair's observation sizes by default). Reported: each update's median wall time over
`--repeats` updates (the device synchronized before and after each), the ratios to rsl-rl's, and how
far one update of each moves the weights from rsl-rl's (fused Adam on CUDA rounds differently from
rsl-rl's foreach Adam; on the CPU all are the single-tensor Adam). The captured update's first update
warms up, captures its graph and replays it (`graph_captured` says whether it did: on the CPU it runs
the same step eagerly), so its one-update comparison covers the replays too.

    python tools/ppo_update_bench.py --device cuda:0 --json $OUT/ppo-update.json
    python tools/ppo_update_bench.py --device cpu --envs 64 --repeats 3      # a smoke run here
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import pathlib
import statistics
import sys
import time
from types import SimpleNamespace

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--envs", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=24, help="rollout length per iteration")
    ap.add_argument("--obs", type=int, default=47, help="actor observation size (the chair's, SD)")
    ap.add_argument("--critic-obs", type=int, default=61)
    ap.add_argument("--actions", type=int, default=13)
    ap.add_argument("--mini-batches", type=int, default=4)
    ap.add_argument("--epochs", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=20, help="timed updates of each (after one warm-up)")
    ap.add_argument("--json", help="also write the result here")
    a = ap.parse_args(argv)
    for name in ("envs", "steps", "obs", "critic_obs", "actions", "mini_batches", "epochs", "repeats"):
        if getattr(a, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")

    import torch
    from rsl_rl.algorithms import PPO
    from tensordict import TensorDict

    from robotmover.train.config import PPOConfig, runner_config
    from robotmover.train.ppo_device import CapturedPPO, DevicePPO

    dev = torch.device(a.device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        ap.error(f"--device {a.device}: no CUDA device here (use --device cpu)")
    gen = torch.Generator(device=dev).manual_seed(0)

    def obs():
        return TensorDict({"policy": torch.randn(a.envs, a.obs, device=dev, generator=gen),
                           "critic": torch.randn(a.envs, a.critic_obs, device=dev, generator=gen)},
                          batch_size=[a.envs], device=dev)

    def build(kind):
        """As the trainer's runner builds it: construct_algorithm on the runner_config (which picks the class)."""
        ppo = PPOConfig(num_mini_batches=a.mini_batches, num_learning_epochs=a.epochs, num_steps_per_env=a.steps,
                        device_update=kind == "device_update", capture_update=kind == "capture_update")
        torch.manual_seed(0)
        with contextlib.redirect_stdout(io.StringIO()):  # it prints both networks
            return PPO.construct_algorithm(obs(), SimpleNamespace(num_envs=a.envs, num_actions=a.actions),
                                           {**runner_config(ppo), "multi_gpu": None}, str(dev))

    def fill(alg):
        with torch.inference_mode():
            for _ in range(a.steps):
                o = obs()
                alg.act(o)
                alg.process_env_step(o, torch.randn(a.envs, device=dev, generator=gen),
                                     (torch.rand(a.envs, device=dev, generator=gen) < 0.02).long(), {})
            alg.compute_returns(obs())
        return alg.storage  # each update below gets its own copy

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)

    def params(alg):
        return torch.cat([p.detach().flatten() for p in list(alg.actor.parameters()) + list(alg.critic.parameters())])

    algs = {k: build(k) for k in ("rsl_rl", "device_update", "capture_update")}
    assert type(algs["device_update"]) is DevicePPO and type(algs["capture_update"]) is CapturedPPO
    assert not isinstance(algs["rsl_rl"], DevicePPO)
    ref = algs["rsl_rl"]
    p_start = params(ref)
    rollout = fill(ref)
    # one update of each from the same state: how far apart they end
    capture_error = None
    for label, alg in list(algs.items()):
        alg.storage = copy.deepcopy(rollout)
        torch.manual_seed(1)
        try:
            alg.update()
        except Exception as e:  # noqa: BLE001 - a failed capture is this tool's finding; the others are still timed
            if label != "capture_update":
                raise
            capture_error = f"{type(e).__name__}: {str(e).splitlines()[0]}"
            print(f"capture_update failed: {capture_error}", file=sys.stderr)
            del algs[label]
    p_ref = params(ref)
    diffs = {k: float((params(alg) - p_ref).abs().max()) for k, alg in algs.items() if k != "rsl_rl"}
    diffs.setdefault("capture_update", float("nan"))
    moved = float((p_ref - p_start).abs().max())
    lrs = {k: float(alg.learning_rate) for k, alg in algs.items()}
    captured = "capture_update" in algs and algs["capture_update"]._graph is not None

    times = {}
    for label, alg in algs.items():
        t = []
        for _ in range(a.repeats + 1):
            alg.storage = copy.deepcopy(rollout)
            sync()
            t0 = time.perf_counter()
            alg.update()
            sync()
            t.append(time.perf_counter() - t0)
        times[label] = statistics.median(t[1:])
    times.setdefault("capture_update", float("nan"))
    lrs.setdefault("capture_update", float("nan"))
    name = torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu"
    out = {"device": name, "torch": torch.__version__, "envs": a.envs, "steps": a.steps,
           "optimizer_steps_per_update": a.epochs * a.mini_batches, "repeats": a.repeats,
           "update_s": times, "ratio": times["rsl_rl"] / times["device_update"],
           "ratio_captured": times["rsl_rl"] / times["capture_update"], "graph_captured": captured,
           "capture_error": capture_error,
           "max_weight_difference_after_one_update": diffs["device_update"],
           "max_weight_difference_after_one_update_captured": diffs["capture_update"],
           "max_weight_change_of_one_update": moved, "learning_rate_after_one_update": lrs}
    print(f"{name}, {a.envs} worlds x {a.steps} steps, {a.epochs} x {a.mini_batches} optimizer steps per update")
    print(f"  update, median of {a.repeats}: rsl-rl {times['rsl_rl'] * 1e3:.1f} ms, device_update "
          f"{times['device_update'] * 1e3:.1f} ms (ratio {out['ratio']:.2f}), capture_update "
          f"{times['capture_update'] * 1e3:.1f} ms (ratio {out['ratio_captured']:.2f}; graph captured: {captured})")
    print(f"  after one update from the same state: weights differ from rsl-rl's by <= {diffs['device_update']:.2e} "
          f"(device_update) and {diffs['capture_update']:.2e} (capture_update); the update moves them by up to "
          f"{moved:.2e}; learning rate {lrs['rsl_rl']:.6g} / {lrs['device_update']:.6g} / {lrs['capture_update']:.6g}")
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
