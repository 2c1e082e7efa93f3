"""reset.clip_curriculum: the per-clip tally kernel against a float64 reference, the pool's
proportions, the running scores, and an env and a training run whose pool follows their episodes."""

from __future__ import annotations

import json

import numpy as np
import pytest
import warp as wp

from robotmover.config import EnvConfig, ResetConfig, TerminationConfig
from robotmover.curriculum import POOL_FACTOR, SCORE_RATE, SHORTFALL_MIN, ClipCurriculum, curriculum_pool
from robotmover.errors import ConfigError
from robotmover.kernels.episode import Episode, TerminationParams, tally_clip_scores


def test_the_tally_adds_each_finished_episodes_score_to_its_clip():
    rng = np.random.default_rng()
    W, C = int(rng.integers(40, 80)), int(rng.integers(3, 9))
    ep = Episode(W, 2, wp.array(np.full(C, 100, dtype=np.int32), dtype=wp.int32, device="cpu"),
                 TerminationParams(), 0.05, "cpu")
    ended = rng.random(W) < 0.6
    clips = rng.integers(0, C, W)
    track = rng.random(W)
    ep.ep.reset.assign(ended)
    ep.ep.clip.assign(clips.astype(np.int32))
    ep.stats.track.assign(track.astype(np.float32))
    sums = wp.array(rng.random(C).astype(np.float32), dtype=float, device="cpu")  # adds to what is there
    before = sums.numpy().astype(np.float64)
    counts = wp.zeros(C, dtype=wp.int32, device="cpu")
    wp.launch(tally_clip_scores, dim=W, device="cpu", inputs=[ep.ep, ep.stats], outputs=[sums, counts])
    want_sum = before + np.bincount(clips[ended], weights=track[ended], minlength=C)
    np.testing.assert_allclose(sums.numpy(), want_sum, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(counts.numpy(), np.bincount(clips[ended], minlength=C))


def test_the_pool_mixes_the_static_pool_with_shortfall_weights():
    rng = np.random.default_rng()
    C = int(rng.integers(5, 12))
    n = rng.integers(0, 4, C)
    n[0] = max(n[0], 1)
    d = rng.random(C)
    size = POOL_FACTOR * int(n.sum())
    # share 0: exactly the static proportions
    np.testing.assert_array_equal(np.bincount(curriculum_pool(n, d, 0.0, size), minlength=C), POOL_FACTOR * n)
    for share in (0.3, 1.0):
        pool = curriculum_pool(n, d, share, size)
        assert len(pool) == size and pool.dtype == np.int32
        got = np.bincount(pool, minlength=C)
        want = size * ((1 - share) * n / n.sum() + share * n * d / (n * d).sum())
        assert np.all(np.abs(got - want) < 1.0 + 1e-9), (got, want)  # largest remainder: within one slot
        assert np.all(got[n == 0] == 0), "a clip outside the split never enters"
        if share < 1:
            assert np.all(got[n > 0] > 0), "no clip of the split is left out"
    with pytest.raises(ValueError, match="share"):
        curriculum_pool(n, d, 1.5, size)
    with pytest.raises(ValueError, match="equal 1-d"):
        curriculum_pool(n, d[:-1], 0.5, size)
    with pytest.raises(ValueError, match="finite"):
        curriculum_pool(n, np.full(C, np.nan), 0.5, size)


def test_running_scores_start_at_the_first_mean_then_move_by_the_rate():
    rng = np.random.default_rng()
    static = np.array([0, 0, 1, 2, 2, 2, 4])  # clip 3 three times (clip_repeat), clip 5 outside the split
    cur = ClipCurriculum(static, 6, 1.0, "cpu")
    assert len(cur.pool) == POOL_FACTOR * len(static)
    np.testing.assert_array_equal(np.bincount(cur.pool, minlength=6), POOL_FACTOR * np.bincount(static, minlength=6))
    pool_array = wp.array(cur.pool, dtype=wp.int32, device="cpu")
    ptr = pool_array.ptr
    first = rng.random(6)
    counts = np.array([2, 0, 3, 1, 0, 0])
    cur.score_sum.assign((first * counts).astype(np.float32))
    cur.episode_count.assign(counts.astype(np.int32))
    pool = cur.update(pool_array)
    seen = counts > 0
    np.testing.assert_allclose(cur.scores[seen], first[seen], rtol=1e-5)
    assert np.all(np.isnan(cur.scores[~seen]))
    assert cur.score_sum.numpy().sum() == 0 and cur.episode_count.numpy().sum() == 0, "tallies zeroed"
    assert pool_array.ptr == ptr, "written in place (a captured graph keeps its array)"
    np.testing.assert_array_equal(pool_array.numpy(), pool)
    d = np.maximum(1 - first, SHORTFALL_MIN)
    d = np.where(seen, d, d[seen].mean())  # unseen clips (1 and 4) count with the seen ones' mean shortfall
    want = len(pool) * np.bincount(static, minlength=6) * d / (np.bincount(static, minlength=6) * d).sum()
    assert np.all(np.abs(np.bincount(pool, minlength=6) - want) < 1.0 + 1e-9)
    second = rng.random(6)
    cur.score_sum.assign((second * counts).astype(np.float32))
    cur.episode_count.assign(counts.astype(np.int32))
    cur.update(pool_array)
    np.testing.assert_allclose(cur.scores[seen], first[seen] + SCORE_RATE * (second[seen] - first[seen]), rtol=1e-5)
    np.testing.assert_array_equal(cur.episodes, 2 * counts)
    with pytest.raises(ValueError, match="slots"):
        cur.update(wp.zeros(3, dtype=wp.int32, device="cpu"))


def test_clip_curriculum_refuses_values_outside_zero_to_one():
    for bad in (-0.1, 1.5):
        with pytest.raises(ConfigError, match="clip_curriculum"):
            ResetConfig(clip_curriculum=bad)


def test_an_env_with_a_curriculum_tallies_its_episodes_and_redraws_its_pool(device, monkeypatch):
    """Short episodes so that some end; the tallies count every ended episode once, on its clip, with
    the score the episode statistics hold; the reset's own array takes the new pool, and the episodes
    that start after it draw from it (on a GPU: through the captured step, whose warm-up counts nothing)."""
    from robotmover.env import MoveEnv
    import torch

    W = 4 if device == "cpu" else 64
    cfg = EnvConfig(device=device, num_envs=W, reset=ResetConfig(clip_curriculum=0.5),
                    termination=TerminationConfig(episode_length_s=0.3))
    env = MoveEnv(cfg)
    zero = torch.zeros(W, env.num_actions, device=env.torch_device)

    def play(steps):
        ended, scores, started = [], [], []
        for _ in range(steps):
            clips_before = env.episode.ep.clip.numpy().copy()
            env.step(zero)
            done = env.episode.ep.done.numpy() > 0
            ended += clips_before[done].tolist()
            scores += env.episode.stats.track.numpy()[done].tolist()
            started += env.episode.ep.clip.numpy()[done].tolist()
        return ended, scores, started

    try:
        cur = env.clip_curriculum
        static = env.bank.split("train")
        assert len(env.clip_pool_ids) == POOL_FACTOR * len(static)
        assert set(env.clip_pool_ids.tolist()) == set(static.tolist())
        ended_clips, ended_scores, _ = play(12)
        assert len(ended_clips) >= W, "0.3 s episodes end within 12 steps"
        want_counts = np.bincount(ended_clips, minlength=env.clip_count)
        np.testing.assert_array_equal(cur.episode_count.numpy(), want_counts)
        np.testing.assert_allclose(cur.score_sum.numpy(),
                                   np.bincount(ended_clips, weights=ended_scores, minlength=env.clip_count), atol=1e-5)
        assert env.diagnostics()["episodes"] == len(ended_clips)
        pool = env.update_clip_curriculum()
        np.testing.assert_array_equal(env.resets.clip_pool.numpy(), pool)
        assert np.isfinite(cur.scores[want_counts > 0]).all() and np.isnan(cur.scores[want_counts == 0]).all()
        summary = cur.summary(["k"] * env.clip_count)
        assert summary["kinds"]["k"]["pool_share"] == pytest.approx(1.0)
        assert sum(c["episodes"] for c in summary["clips"].values()) == len(ended_clips)
        assert set(play(12)[2]) <= set(pool.tolist())
        # the reset reads the rewritten array (a captured graph too): a pool of one clip starts only that clip
        import robotmover.curriculum as curriculum

        only = int(static[-1])
        monkeypatch.setattr(curriculum, "curriculum_pool", lambda n, d, share, size: np.full(size, only, np.int32))
        env.update_clip_curriculum()
        started = play(12)[2]
        assert len(started) >= W and set(started) == {only}
    finally:
        env.close()
    if device == "cpu":
        env = MoveEnv(EnvConfig(device="cpu", num_envs=2))
        try:
            assert env.clip_curriculum is None and env.update_clip_curriculum() is None
        finally:
            env.close()


def test_training_with_a_curriculum_writes_its_pool_shares(tmp_path):
    from robotmover.train.config import PPOConfig, TrainConfig
    from robotmover.train.runner import train

    env = EnvConfig(device="cpu", num_envs=4, reset=ResetConfig(clip_curriculum=0.5),
                    termination=TerminationConfig(episode_length_s=0.5))
    ppo = PPOConfig(num_steps_per_env=12, hidden_dims=(32, 32), num_learning_epochs=1, num_mini_batches=1)
    cfg = TrainConfig(env=env, ppo=ppo, iterations=2, run_dir=str(tmp_path / "run"), eval_clips=2,
                      rollout_seconds=0.5)
    run = train(cfg, log=lambda line: None, evaluate_at_end=False)
    summary = json.loads((run.dir / "curriculum.json").read_text())
    rows = run.read_progress()
    assert summary["iteration"] == 1 and summary["share"] == 0.5
    assert sum(c["episodes"] for c in summary["clips"].values()) == sum(r["episodes"] for r in rows) > 0
    assert sum(k["pool_share"] for k in summary["kinds"].values()) == pytest.approx(1.0)
    assert sum(k["static_share"] for k in summary["kinds"].values()) == pytest.approx(1.0)
