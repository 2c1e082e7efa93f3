#!/usr/bin/env python3
"""Time rsl-rl's PPO update against `ppo.device_update` (train/ppo_device.py) on the trainer's sizes.

Both algorithms are built from `runner_config` (the trainer's networks, 5 epochs x 4 minibatches by
default), start from the same weights, and update on the same random rollout (4096 worlds x 24 steps
of the chair's observation sizes by default). Reported: each update's median wall time over
`--repeats` updates (the device synchronized before and after each), their ratio, and how far one
update of each moves the weights apart (fused Adam on CUDA rounds differently from rsl-rl's foreach
Adam; on the CPU both are the single-tensor Adam).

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
    from robotmover.train.ppo_device import DevicePPO

    dev = torch.device(a.device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        ap.error(f"--device {a.device}: no CUDA device here (use --device cpu)")
    gen = torch.Generator(device=dev).manual_seed(0)

    def obs():
        return TensorDict({"policy": torch.randn(a.envs, a.obs, device=dev, generator=gen),
                           "critic": torch.randn(a.envs, a.critic_obs, device=dev, generator=gen)},
                          batch_size=[a.envs], device=dev)

    def build(device_update):
        """As the trainer's runner builds it: construct_algorithm on the runner_config (which picks the class)."""
        ppo = PPOConfig(num_mini_batches=a.mini_batches, num_learning_epochs=a.epochs, num_steps_per_env=a.steps,
                        device_update=device_update)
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

    ref, new = build(False), build(True)
    assert isinstance(new, DevicePPO) and not isinstance(ref, DevicePPO)
    p_start = params(ref)
    rollout = fill(ref)
    # one update of each from the same state: how far apart they end
    ref.storage, new.storage = copy.deepcopy(rollout), copy.deepcopy(rollout)
    torch.manual_seed(1)
    ref.update()
    torch.manual_seed(1)
    new.update()
    p_ref, p_new = params(ref), params(new)
    diff = float((p_new - p_ref).abs().max())
    moved = float((p_ref - p_start).abs().max())
    lr_ref, lr_new = float(ref.learning_rate), float(new.learning_rate)

    times = {}
    for label, alg in (("rsl_rl", ref), ("device_update", new)):
        t = []
        for _ in range(a.repeats + 1):
            alg.storage = copy.deepcopy(rollout)
            sync()
            t0 = time.perf_counter()
            alg.update()
            sync()
            t.append(time.perf_counter() - t0)
        times[label] = statistics.median(t[1:])
    name = torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu"
    out = {"device": name, "torch": torch.__version__, "envs": a.envs, "steps": a.steps,
           "optimizer_steps_per_update": a.epochs * a.mini_batches, "repeats": a.repeats,
           "update_s": times, "ratio": times["rsl_rl"] / times["device_update"],
           "max_weight_difference_after_one_update": diff, "max_weight_change_of_one_update": moved,
           "learning_rate_after_one_update": {"rsl_rl": lr_ref, "device_update": lr_new}}
    print(f"{name}, {a.envs} worlds x {a.steps} steps, {a.epochs} x {a.mini_batches} optimizer steps per update")
    print(f"  update, median of {a.repeats}: rsl-rl {times['rsl_rl'] * 1e3:.1f} ms, device_update "
          f"{times['device_update'] * 1e3:.1f} ms (ratio {out['ratio']:.2f})")
    print(f"  after one update from the same state: weights differ by <= {diff:.2e} (the update moves them "
          f"by up to {moved:.2e}); learning rate {lr_ref:.6g} vs {lr_new:.6g}")
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
