"""A short rollout's numbers, frozen: the same physics, rewards and observations after a refactor.

``tests/data/golden_rollout.npz`` holds, for an SD and an FD env (3 worlds, seeded random actions,
a masked reset half-way), every step's critic observation (the policy's is its first columns),
reward, done, time-out flag and reward terms, and the last step's body poses and chains. The
arrays (and the episode statistics of ``extras["log"]``, in key order) were written by this file (``python tests/test_rollout_golden.py --write``) before the
environment was split into stages (issue 14), and the split kept them bit for bit on the machine
that wrote them. Rewrite the file only for a change that is *meant* to change the numbers (physics,
rewards, observations), and say so in the commit.

The tolerance allows for another CPU's float rounding (fused multiply-adds), not for a changed
formula: a changed reward or observation is off by far more than 1e-4 within a few steps.

The SD case keeps the legs jointed (``weld_legs=False``, the SD model the file was written with);
``sdw`` is SD with the legs welded (the SD default since 2026-12-18), added to the file then
without touching the other two cases' arrays.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import torch

from robotmover.config import EnvConfig, TerminationConfig
from robotmover.env import MoveEnv

GOLDEN = pathlib.Path(__file__).resolve().parent / "data" / "golden_rollout.npz"
# extras["log"] keys added after the file was written: left out of its key-ordered rows (they would shift
# every later column), and tested where they were added (contact_lost_share: tests/test_setup.py,
# tests/test_env.py, tests/test_train.py)
LOG_KEYS_ADDED = frozenset({"Metrics/contact_lost_share"})
# A low object-tilt limit makes some worlds end (tipped) and reset inside the step.
CASES = {"sd": dict(steps=14, amplitude=1.0, seed=5, object_tilt_max=0.06, weld_legs=False),
         "fd": dict(steps=10, amplitude=0.5, seed=6, object_tilt_max=0.9, weld_legs=None),
         "sdw": dict(steps=14, amplitude=1.0, seed=5, object_tilt_max=0.06, weld_legs=True)}


def rollout(name: str) -> dict[str, np.ndarray]:
    case = CASES[name]
    termination = TerminationConfig(object_tilt_max=case["object_tilt_max"])
    env = MoveEnv(EnvConfig(mode=name[:2], num_envs=3, device="cpu", seed=case["seed"], termination=termination,
                            weld_legs=case["weld_legs"]))
    rng = np.random.default_rng(case["seed"])
    rows = {k: [] for k in ("critic", "reward", "done", "time_out", "terms", "log")}
    for step in range(case["steps"]):
        if step == case["steps"] // 2:
            env.reset(np.array([True, False, True]))
        a = rng.uniform(-case["amplitude"], case["amplitude"], (env.num_envs, env.num_actions))
        obs, rew, done, extras = env.step(torch.as_tensor(a, dtype=torch.float32))
        rows["critic"].append(obs["critic"].numpy().copy())
        rows["reward"].append(rew.numpy().copy())
        rows["done"].append(done.numpy().copy())
        rows["time_out"].append(extras["time_outs"].numpy().copy())
        rows["terms"].append(env.snapshot()["terms"])
        keys = [k for k in sorted(extras["log"]) if k not in LOG_KEYS_ADDED]
        rows["log"].append(np.array([float(extras["log"][k]) for k in keys]))
    snap = env.snapshot()
    out = {k: np.stack(v) for k, v in rows.items()}
    out.update(body_q=snap["body_q"], robot_nodes=snap["robot_nodes"], ref_nodes=snap["ref_nodes"],
               clip=snap["clip"], frame=snap["frame"])
    return {f"{name}/{k}": v for k, v in out.items()}


def test_a_short_rollout_gives_the_frozen_numbers():
    want = np.load(GOLDEN)
    got = {k: v for name in CASES for k, v in rollout(name).items()}
    assert set(got) == set(want.files)
    for key, value in got.items():
        np.testing.assert_allclose(value, want[key], rtol=1e-4, atol=1e-4, err_msg=key)


if __name__ == "__main__":
    if sys.argv[1:2] != ["--write"] or not set(sys.argv[2:]) <= set(CASES):
        sys.exit(f"usage: python tests/test_rollout_golden.py --write [CASE ...]  (cases: {', '.join(CASES)}; "
                 "default all; named cases are rewritten, the others' arrays kept)")
    from robotmover.runtime import init_warp

    init_warp("cpu")
    names = sys.argv[2:] or list(CASES)
    kept = {k: v for k, v in np.load(GOLDEN).items() if k.split("/")[0] not in names} if GOLDEN.exists() else {}
    np.savez_compressed(GOLDEN, **kept, **{k: v for name in names for k, v in rollout(name).items()})
    print(f"wrote {GOLDEN}: {', '.join(names)} (kept: {', '.join(sorted({k.split('/')[0] for k in kept})) or 'none'})")
