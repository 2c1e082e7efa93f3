"""Evaluation (tracking score over reference clips x seeds), policy playback and USD rollouts.

The tracking score of an episode is the paper's ``v_track = 1/T sum_t exp(-|x_ho,xy - x_ro,xy|)``
(xy position and heading), with T the clip's full length from the start frame: an episode that
ends early (object dropped, tipped, collision) scores zero for the rest of its clip, so failing
never raises the score. Each world's own first episode is scored (a world that ended early starts
another episode, which is ignored). Evaluation uses the clips held out of training by default.
"""

from __future__ import annotations

import pathlib

import numpy as np

from robotmover.kernels.episode import REASON_BITS

from .checkpoint import env_config_of, load_checkpoint, policy_for

__all__ = ["evaluate", "first_episodes", "load_policy", "run_episodes", "write_rollout"]


def load_policy(checkpoint, env):
    """The trained actor of ``checkpoint`` as a deterministic inference policy for ``env`` (no runner built)."""
    data = load_checkpoint(checkpoint)
    return policy_for(env, data), data


def eval_clips(bank, clips: int, seed: int = 0, split: str = "eval") -> np.ndarray:
    """The reference clips an evaluation uses: ``clips`` of the ``split`` (the held-out clips by
    default, :meth:`ReferenceBank.split`) in a fixed shuffled order; when the split has fewer, every
    clip is used and the order repeats."""
    pool = bank.split(split)
    order = pool[np.random.default_rng(seed).permutation(len(pool))]
    return np.resize(order, clips)


def eval_worlds(bank, clips: int, seeds: int, split: str = "eval") -> np.ndarray:
    """The clip of each world of an evaluation of ``clips`` clips x ``seeds`` noise seeds: world
    ``s * clips + k`` plays clip ``k`` of :func:`eval_clips` under noise seed ``s`` (the layout
    :func:`summarize`'s per-seed means and the paired comparison rely on)."""
    return np.tile(eval_clips(bank, clips, split=split), seeds)


def first_episodes(env, policy, clip: np.ndarray, *, steps: int | None = None, desc: str | None = None):
    """Start one episode per world on ``clip`` (frame 0) and play ``policy`` until every world's
    *first* episode has ended (or for at most ``steps`` control steps); yield, after each step,
    ``(action, done, live)``: the policy's action (before the env clips it), the env's done flags
    (numpy bool) and ``live``, the worlds whose first episode was still running during this step
    (numpy bool; a world whose episode ends early is reset by the env and starts another, random
    episode, which ``live`` excludes). The env's buffers hold the state after the step.

    Raises:
        RuntimeError: with ``steps`` None, a world's first episode outlasted its clip (cannot happen:
            every episode times out at its clip's end).
    """
    import torch

    from robotmover.progress import progress

    env.start_episodes(clip, 0)
    env.clear_episode_stats()
    horizon = int(np.minimum(env.bank.clip_length[clip] - 1, env.max_episode_length).max()) + 1
    if steps is not None:
        horizon = min(horizon, steps)
    live = np.ones(env.num_envs, dtype=bool)
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in progress(range(horizon), desc=desc or f"eval {env.num_envs} episodes", unit="step"):
            action = policy(obs)
            obs, _, done, _ = env.step(action)
            d = done.cpu().numpy() > 0
            yield action, d, live.copy()
            live &= ~d
            if not live.any():
                return
    if steps is None:
        raise RuntimeError(f"{int(live.sum())} evaluation episodes did not end within their clips")


def run_episodes(env, policy, clip: np.ndarray, on_step=None) -> dict:
    """Play each world's first episode on ``clip`` (:func:`first_episodes`) and return each world's
    own first-episode statistics, recorded at the step it ends. ``on_step(action, done, live)``, when
    given, sees each step as :func:`first_episodes` yields it.

    Returns numpy arrays over worlds: ``score`` (the paper's tracking score over the clip's full
    horizon), ``score_alive`` (mean per-step score while it lasted), ``steps``, ``horizon`` and
    ``reason`` (REASON_BITS), plus ``max_tilt`` [rad] of the object during the episode.
    """
    W = env.num_envs
    out = {k: np.full(W, np.nan) for k in ("score", "score_alive", "steps", "horizon", "max_tilt")}
    out["reason"] = np.zeros(W, dtype=np.int64)
    max_tilt = np.zeros(W)
    for a, d, live in first_episodes(env, policy, clip):
        if on_step is not None:
            on_step(a, d, live)
        new = d & live
        if new.any():
            last = env.episode.stats
            for key, arr in (("score", last.track), ("score_alive", last.track_alive),
                             ("steps", last.length), ("horizon", last.horizon)):
                out[key][new] = arr.numpy()[new]
            out["reason"][new] = env.episode.ep.reason.numpy()[new]
        going = live & ~d
        max_tilt[going] = np.maximum(max_tilt[going], env.object_tilt()[going])
    out["max_tilt"] = max_tilt
    return out


def summarize(stats: dict, env, clip: np.ndarray, *, clips: int, seeds: int, **header) -> dict:
    """The evaluation summary (JSON-ready) of :func:`run_episodes`' statistics."""
    scores = stats["score"].astype(np.float64)
    reasons = stats["reason"]
    names = [env.bank.clip_names[c] for c in clip]
    ended = {name: int(np.sum((reasons & bit) != 0)) for name, bit in REASON_BITS.items()}
    return {
        **header,
        "clips": clips, "seeds": seeds, "episodes": int(len(scores)),
        "distinct_clips": len(set(names)),  # < clips: the split has fewer, each seed repeats some (eval_clips)
        "tracking_score_mean": float(np.mean(scores)), "tracking_score_std": float(np.std(scores)),
        "per_seed_mean": [float(np.mean(scores[s * clips:(s + 1) * clips])) for s in range(seeds)],
        "success_rate": float(np.mean(reasons == REASON_BITS["time_out"])),
        "ended_by": ended,
        "max_tilt_deg_mean": float(np.degrees(stats["max_tilt"]).mean()),
        "episodes_detail": [
            {"clip": n, "seed": int(i // clips), "score": float(s), "score_alive": float(a), "steps": int(le),
             "clip_steps": int(h), "ended_by": [k for k, b in REASON_BITS.items() if r & b],
             "max_tilt_deg": round(float(np.degrees(t)), 2)}
            for i, (n, s, a, le, h, r, t) in enumerate(zip(names, scores, stats["score_alive"], stats["steps"],
                                                           stats["horizon"], reasons, stats["max_tilt"]))],
        "device": env.wp_device,
        # the physics of these episodes (steps after a world's first episode included): capacity
        # overflows and MuJoCo's solver iterations (kernels.physics.Physics.iteration_stats)
        "physics": {k: v for k, v in env.diagnostics().items()
                    if k in ("overflow_steps", "solver_limit_steps", "solver_iterations")},
    }


def evaluate(checkpoint=None, *, agent: str | None = None, env_config=None, clips: int = 10, seeds: int = 5,
             device: str | None = None, seed: int = 1000, object_name: str | None = None,
             split: str = "eval", demos: str | None = None, env_overrides=()) -> dict:
    """Tracking score of a policy on ``clips`` reference clips x ``seeds`` noise seeds, all at once.

    The policy is ``checkpoint``'s actor, or a scripted ``agent`` (``zero``, ``scripted``,
    ``random``; :mod:`robotmover.agents`) in ``env_config`` (default: the default EnvConfig). Each
    (clip, seed) pair is one world: the same clip with independently drawn initial noise, mass and
    friction; each world's first episode is scored (:func:`run_episodes`). ``split`` picks the
    clips: the held-out ``eval`` clips (default), the ``train`` clips or ``all``. ``demos`` scores on
    another demonstration file (``EnvConfig.demos``: a .npz or a named set) in place of the one the
    checkpoint trained on, e.g. clips of another generator seed, none of them trained on (with
    ``split="all"``). ``env_overrides`` (``KEY=VALUE`` strings, :func:`robotmover.config.override`)
    change a checkpoint's env for a perturbed evaluation (e.g. ``action.base_accel=2``); the policy must
    still fit the env's observation and action, and the keys that the other arguments set are refused.
    Returns a summary dict (mean/std tracking score, per-episode scores, how the episodes ended; the
    overrides under ``env_overrides``).
    """
    from robotmover.env import MoveEnv

    if (checkpoint is None) == (agent is None):
        raise ValueError("evaluate needs a checkpoint or an agent (one of them)")
    changes = dict(num_envs=clips * seeds, seed=seed)
    if device is not None:
        changes["device"] = device
    if object_name is not None:
        changes["object"] = object_name
    if demos is not None:
        changes["demos"] = str(demos)
    data = load_checkpoint(checkpoint) if checkpoint is not None else None
    cfg = env_config_of(data, fallback=env_config, **changes)
    overrides = [str(x) for x in env_overrides]
    if overrides:
        from robotmover.config import override
        from robotmover.errors import ConfigError

        if data is None:
            raise ValueError("evaluate: env_overrides perturb a checkpoint's env; an agent's goes in env_config")
        own = [x for x in overrides if x.split("=", 1)[0].strip() in ("num_envs", "seed", "device", "object", "demos")]
        if own:
            raise ConfigError(f"evaluate: {', '.join(own)}: the evaluation sets these itself (--clips/--seeds, "
                              "--device, --object, --demos)")
        cfg = override(cfg, overrides)
    env = MoveEnv(cfg)
    try:
        policy = policy_for(env, data, agent, seed=seed)
        header = {"checkpoint": str(checkpoint), "iteration": int(data["iteration"])} if data is not None \
            else {"agent": agent}
        if overrides:
            header["env_overrides"] = overrides
        clip = eval_worlds(env.bank, clips, seeds, split)
        stats = run_episodes(env, policy, clip)
        return summarize(stats, env, clip, clips=clips, seeds=seeds, **header, object=cfg.object, mode=cfg.mode,
                         method=cfg.method if agent is None else agent, split=split,
                         **({"demos": str(demos)} if demos is not None else {}))
    finally:
        env.close()


def write_rollout(checkpoint, out, *, seconds: float = 8.0, device: str | None = None, demo: str | None = None,
                  target_velocity=None, object_name: str | None = None, stop_at_done: bool = True) -> pathlib.Path:
    """Play ``checkpoint``'s policy in one world and write a time-sampled USD rollout.

    The stage animates robot and object and draws both Interaction Chains: ``human`` (the
    reference, aligned onto the world) and ``robot`` (hidden while the robot has no contact).
    ``demo`` picks the reference clip by name; ``target_velocity`` = (vx, vy, yaw rate) drives the
    policy by a command instead of the clip. ``stop_at_done``: end the rollout with the first
    episode (else start again and go on). :func:`robotmover.train.play.play` does the work and
    also writes videos.
    """
    from .play import play

    result = play(checkpoint, seconds=seconds, device=device, demo=demo, target_velocity=target_velocity,
                  object_name=object_name, usd=out, on_done="stop" if stop_at_done else "reset", log=None)
    return result.files["usd"]
