"""EnvConfig.critic_chain on CPU: the critic sees the reference chain's segment directions after the
default critic's columns, the policy and the default columns are unchanged, and PPO trains on it."""

from __future__ import annotations

import numpy as np
import torch

from robotmover.config import EnvConfig
from robotmover.env import MoveEnv
from robotmover.kernels.obs import critic_dim


def _rollout(env, steps=4):
    rng = np.random.default_rng(7)
    out = []
    for _ in range(steps):
        a = torch.as_tensor(rng.uniform(-0.3, 0.3, (env.num_envs, env.num_actions)), dtype=torch.float32)
        obs, _, _, _ = env.step(a)
        out.append({k: obs[k].clone() for k in ("policy", "critic")})
    return out


def test_critic_sees_the_reference_chain_and_nothing_else_changes(tmp_path):
    plain = MoveEnv(EnvConfig(num_envs=3, device="cpu"))
    env = MoveEnv(EnvConfig(num_envs=3, device="cpu", critic_chain=True))
    S = env.bank.chain_dirs.shape[1]
    assert S >= 3
    assert env.get_observations()["critic"].shape == (3, critic_dim(18, S)) == (3, 61 + 3 * S)
    assert plain.get_observations()["critic"].shape == (3, 61)
    for a, b in zip(_rollout(plain), _rollout(env), strict=True):
        torch.testing.assert_close(b["policy"], a["policy"])
        torch.testing.assert_close(b["critic"][:, :61], a["critic"])
    # the extra columns: the bank's chain directions at each world's (clip, frame), float64 reference
    ep = env.episode.ep
    clip, frame = ep.clip.numpy(), ep.frame.numpy()
    start, length = np.asarray(env.bank.clip_start), np.asarray(env.bank.clip_length)
    g = start[clip] + np.minimum(frame, length[clip] - 1)
    want = np.asarray(env.bank.chain_dirs, dtype=np.float64)[g].reshape(3, 3 * S)
    got = env.get_observations()["critic"][:, 61:].numpy().astype(np.float64)
    np.testing.assert_allclose(got, want, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(got.reshape(3, S, 3), axis=2), 1.0, atol=1e-5)


def test_ppo_trains_with_the_chain_critic(tmp_path):
    from robotmover.train.config import PPOConfig, TrainConfig
    from robotmover.train.runner import train

    ppo = PPOConfig(num_steps_per_env=4, hidden_dims=(32, 32), num_learning_epochs=1, num_mini_batches=1,
                    save_interval=1)
    cfg = TrainConfig(env=EnvConfig(num_envs=2, device="cpu", critic_chain=True), ppo=ppo, iterations=1,
                      eval_clips=2, rollout_seconds=0.5, run_dir=str(tmp_path / "run"))
    run = train(cfg)
    ckpt = torch.load(run.dir / "checkpoints" / "latest.pt", weights_only=False, map_location="cpu")
    S = MoveEnv(EnvConfig(num_envs=1, device="cpu")).bank.chain_dirs.shape[1]
    assert ckpt["critic_state_dict"]["obs_normalizer._mean"].shape == (1, 61 + 3 * S)
    assert ckpt["actor_state_dict"]["obs_normalizer._mean"].shape == (1, 47)
