#!/usr/bin/env python3
"""How much of each method's return the critic's observation can explain, with and without the
reference chain (``EnvConfig.critic_chain``).

    python tools/critic_probe.py --checkpoint docs/results/h200-2026-12-16/chair-sd-rm-s1/policy.pt
    python tools/critic_probe.py --checkpoint RUN --worlds 32 --steps 400 --json critic.json

Plays ``checkpoint``'s deterministic policy in ``--worlds`` worlds drawn as in training (its env
config, training clips, random start frames, resets as they come) for ``--steps`` control steps and
records the critic's observation with the reference chain's segment directions appended. Each step's
reward is split into terms, and each method's reward (RobotMover's and RL's, their weights from
``RewardConfig.term_weights``) turned into its discounted return ``G_t = r_t + gamma (1 - done_t)
G_{t+1}`` (gamma from the checkpoint; the last ``--horizon`` steps, whose returns are cut by the
rollout's end, are not fitted). A small MLP (the value function's shape, smaller) is fitted to each
step's reward and to each return from (a) the default critic observation and (b) that plus the
reference chain, both with the time left in the episode added (which no critic here observes, and
which alone decides much of a return that ends at the clip's end), on half of the worlds, and scored
on the other half: the held-out R^2 is the share of the target's variance a critic with those inputs
can predict. What (b) adds over (a) is what the paper's critic cannot see.
"""

from __future__ import annotations

import argparse
import json


def returns(rewards, dones, gamma: float):
    """Discounted returns [T, W] of rewards [T, W], cut at each done (the next episode is another's)."""
    import numpy as np

    g = np.zeros_like(rewards[0])
    out = np.zeros_like(rewards)
    for t in range(len(rewards) - 1, -1, -1):
        g = rewards[t] + gamma * (1.0 - dones[t]) * g
        out[t] = g
    return out


def fit_r2(x_train, y_train, x_test, y_test, *, seeds=(0, 1, 2), epochs: int = 400, hidden: int = 128) -> float:
    """Held-out R^2 of an MLP regression (mean over ``seeds``), features standardized on the train set."""
    import numpy as np
    import torch

    mu, sd = x_train.mean(0), x_train.std(0) + 1e-6
    ym, ys = y_train.mean(), y_train.std() + 1e-9
    xt = torch.as_tensor((x_train - mu) / sd, dtype=torch.float32)
    yt = torch.as_tensor((y_train - ym) / ys, dtype=torch.float32)
    xv = torch.as_tensor((x_test - mu) / sd, dtype=torch.float32)
    scores = []
    for s in seeds:
        torch.manual_seed(s)
        net = torch.nn.Sequential(torch.nn.Linear(xt.shape[1], hidden), torch.nn.ELU(), torch.nn.Linear(hidden, hidden),
                                  torch.nn.ELU(), torch.nn.Linear(hidden, 1))
        opt = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=1e-4)
        for _ in range(epochs):
            opt.zero_grad()
            loss = torch.nn.functional.mse_loss(net(xt).squeeze(-1), yt)
            loss.backward()
            opt.step()
        with torch.no_grad():
            pred = net(xv).squeeze(-1).numpy() * ys + ym
        scores.append(1.0 - float(np.mean((pred - y_test) ** 2)) / float(np.var(y_test)))
    return float(np.mean(scores))


def probe(checkpoint, *, worlds: int = 32, steps: int = 400, horizon: int = 150, device: str = "cpu",
          seed: int = 2000, methods=("robotmover", "rl"), epochs: int = 400) -> dict:
    import dataclasses

    import numpy as np
    import torch

    from robotmover.env import MoveEnv
    from robotmover.kernels.reward import TERMS
    from robotmover.train.checkpoint import config_from_dict, env_config_of, load_checkpoint, policy_for

    if steps <= horizon:
        raise ValueError(f"--steps ({steps}) must exceed --horizon ({horizon}): only steps before the last horizon are fitted")
    if worlds < 2:
        raise ValueError("--worlds must be >= 2 (half the worlds fit, the other half score)")
    data = load_checkpoint(checkpoint)
    gamma = config_from_dict(data["config"]).ppo.gamma
    cfg = env_config_of(data, num_envs=worlds, seed=seed, device=device, critic_chain=True)
    weights = {m: np.array([dataclasses.replace(cfg.reward, method=m, method_weight=1.0).term_weights()[n]
                            for n in TERMS]) for m in methods}
    env = MoveEnv(cfg)
    try:
        plain = env.observation.chain_first  # the default critic's width: the chain's columns follow
        actor = policy_for(env, data)  # the actor reads the policy group only: the critic's width does not matter
        obs = env.get_observations()
        crit, terms, done, left = [], [], [], []
        ep, clip_length = env.episode.ep, np.asarray(env.bank.clip_length)
        with torch.inference_mode():
            for _ in range(steps):
                crit.append(obs["critic"].numpy().astype(np.float64).copy())
                # time left in the episode [s]: to its clip's end or its time limit, whichever is first
                frame, length = ep.frame.numpy(), ep.length.numpy()
                left.append(env.dt * np.minimum(clip_length[ep.clip.numpy()] - 1 - frame,
                                                env.max_episode_length - length).astype(np.float64))
                obs, _, d, _ = env.step(actor(obs))
                terms.append(env.rewards.terms.numpy().astype(np.float64).copy())
                done.append(d.numpy().astype(np.float64).copy())
    finally:
        env.close()
    crit, terms, done = np.asarray(crit), np.asarray(terms), np.asarray(done)  # [T, W, ...]
    left = np.asarray(left)[..., None]
    keep = slice(0, steps - horizon)
    train_w, test_w = np.arange(0, worlds, 2), np.arange(1, worlds, 2)

    def rows(a, w):
        return a[keep][:, w].reshape(-1, *a.shape[2:])

    out = {"checkpoint": str(checkpoint), "trained_method": cfg.method, "worlds": worlds, "steps": steps,
           "horizon": horizon, "gamma": gamma, "chain_columns": int(crit.shape[2] - plain),
           "episodes_ended": int(done.sum()), "methods": {}}
    features = {"critic": np.concatenate([crit[..., :plain], left], -1), "critic_chain": np.concatenate([crit, left], -1)}
    for m, w in weights.items():
        r = terms @ w
        g = returns(r, done, gamma)
        res = {"return_mean": float(g[keep].mean()), "return_std": float(g[keep].std()),
               "reward_mean": float(r[keep].mean()), "reward_std": float(r[keep].std())}
        for name, x in features.items():
            for target, y in (("reward", r), ("return", g)):
                res[f"r2_{target}_{name}"] = fit_r2(rows(x, train_w), rows(y, train_w), rows(x, test_w), rows(y, test_w),
                                                    epochs=epochs)
        out["methods"][m] = res
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--worlds", type=int, default=32)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--horizon", type=int, default=150, help="last steps not fitted (their returns are cut)")
    p.add_argument("--epochs", type=int, default=400)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    try:
        res = probe(a.checkpoint, worlds=a.worlds, steps=a.steps, horizon=a.horizon, device=a.device, epochs=a.epochs)
    except ValueError as e:
        p.error(str(e))
    print(f"{res['checkpoint']} (trained: {res['trained_method']}), {res['worlds']} worlds x {res['steps']} steps, "
          f"gamma {res['gamma']}, {res['episodes_ended']} episodes ended")
    print(f"{'method':<11} {'reward':>7} {'R2 critic':>10} {'R2 +chain':>10} {'return':>7} {'R2 critic':>10} {'R2 +chain':>10}")
    for m, r in res["methods"].items():
        print(f"{m:<11} {r['reward_mean']:7.3f} {r['r2_reward_critic']:10.3f} {r['r2_reward_critic_chain']:10.3f} "
              f"{r['return_mean']:7.3f} {r['r2_return_critic']:10.3f} {r['r2_return_critic_chain']:10.3f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
