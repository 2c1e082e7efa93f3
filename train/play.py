"""Playing a policy: a USD rollout, a video (mp4 / gif), a live viewer, and why each episode ended.

:func:`play` runs any action source -- a checkpoint's trained actor, or a callable
``policy(obs) -> actions`` -- in one or a few worlds. An episode that ends (dropped, collision,
fallen, tipped, NaN, time-out) is reported with its reason; by default the world starts again
(on the same clip when one was chosen) and the rollout goes on, or with ``on_done="stop"`` the
rollout stops there and says so.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Callable

import numpy as np

from robotmover.kernels.episode import REASON_BITS

__all__ = ["ON_DONE", "PlayResult", "play", "reason_names"]

ON_DONE = ("reset", "stop")
"""What :func:`play` does when an episode ends: start again and go on, or stop."""


def reason_names(mask: int) -> list[str]:
    """The termination reasons of a ``MoveEnv.episode.ep.reason`` bit mask (``REASON_BITS``), e.g. ``['dropped']``."""
    names = [name for name, bit in REASON_BITS.items() if int(mask) & bit]
    return names or ["unknown"]


@dataclasses.dataclass
class PlayResult:
    steps: int
    """Control steps played."""
    seconds: float
    """Simulated time [s]."""
    endings: list[dict]
    """One per ended episode: ``{"t": s, "world": w, "steps": n, "reasons": [...]}``."""
    stopped_early: bool
    """True when ``on_done="stop"`` ended the rollout before ``seconds``."""
    files: dict[str, pathlib.Path]
    """What was written: ``usd``, ``video``, ``gif``, ``rrd``, by kind."""


def play(checkpoint=None, *, policy: Callable | None = None, agent: str | None = None, env_config=None,
         seconds: float = 8.0,
         device: str | None = None, demo: str | None = None, target_velocity=None, object_name: str | None = None,
         worlds: int = 1, usd=None, video=None, gif=None, viewer=None, on_done: str = "reset",
         width: int = 640, height: int = 480, log: Callable[[str], None] | None = print) -> PlayResult:
    """Run a policy in ``worlds`` worlds for ``seconds`` and write what was asked for.

    Args:
        checkpoint: A checkpoint file or run folder; its actor acts and its config builds the env.
        policy: Instead of (or beside) a checkpoint's actor, any callable ``obs -> actions``
            (a TensorDict with ``policy`` [worlds, 47] to a [worlds, num_actions] tensor).
        agent: Instead, a scripted agent by name (``zero``, ``scripted``, ``random``;
            :mod:`robotmover.agents`), built on the env.
        env_config: The EnvConfig when there is no checkpoint.
        demo: Reference clip name to follow (default: clip ``w`` in world ``w``).
        target_velocity: (vx, vy, yaw rate) in the object-plane frame [m/s, m/s, rad/s]; drives the
            policy by a command instead of the clip.
        worlds: How many worlds to run and draw (tiled in the video; the USD holds world 0).
        usd, video, gif: Output files (``.usda`` / ``.mp4`` / ``.gif``); None: not written.
        viewer: A live viewer (:mod:`robotmover.viewer`), fed every frame; None: none.
        on_done: ``"reset"`` (start the ended world again and go on) or ``"stop"``.
        log: Where the termination lines go (None: nowhere).

    Raises:
        ValueError: Bad arguments (unknown clip, on_done, no action source).
        robotmover.render.RenderUnavailable: A video was asked for and no GL backend works here.
    """
    import torch

    from robotmover.env import MoveEnv
    from robotmover.progress import progress

    from .checkpoint import env_config_of, load_checkpoint

    say = log or (lambda line: None)
    if on_done not in ON_DONE:
        raise ValueError(f"on_done must be one of {', '.join(ON_DONE)}, got {on_done!r}")
    if worlds < 1:
        raise ValueError(f"worlds must be at least 1, got {worlds}")
    for path, suffix in ((video, ".mp4"), (gif, ".gif")):  # fail before building anything
        if path is not None and pathlib.Path(path).suffix.lower() != suffix:
            raise ValueError(f"video file {path} must end in .mp4 or .gif ({suffix} here)")
    if checkpoint is None and ((policy is None and agent is None) or env_config is None):
        raise ValueError("play needs a checkpoint, or a policy or agent together with an env_config")
    data = load_checkpoint(checkpoint) if checkpoint is not None else None
    changes = dict(num_envs=worlds)
    if device is not None:
        changes["device"] = device
    if object_name is not None:
        changes["object"] = object_name
    base = env_config_of(data, fallback=env_config)
    if target_velocity is not None:  # a command can outlast any clip
        changes["termination"] = dataclasses.replace(base.termination, episode_length_s=seconds + 1)
    env = MoveEnv(dataclasses.replace(base, **changes))
    try:
        if policy is None:
            from .checkpoint import policy_for

            policy = policy_for(env, None if agent is not None else data, agent)
        if demo is not None:
            if demo not in env.bank.clip_names:
                raise ValueError(f"no reference clip named {demo!r}; the first ones are "
                                 f"{', '.join(env.bank.clip_names[:8])}")
            clips = np.full(worlds, env.bank.clip_names.index(demo))
        else:
            clips = np.arange(worlds) % env.clip_count
        env.start_episodes(clips, 0)
        if target_velocity is not None:
            env.set_command(list(target_velocity))
        return _run(env, policy, clips, seconds=seconds, usd=usd, video=video, gif=gif, viewer=viewer,
                    on_done=on_done, width=width, height=height, show_reference=target_velocity is None, say=say,
                    torch=torch, progress=progress)
    finally:
        env.close()


CHAIN_COLORS = {"human": (0.90, 0.10, 0.10), "human_left": (0.95, 0.50, 0.40), "human_right": (0.60, 0.05, 0.30),
                "robot": (0.10, 0.40, 0.95), "robot_1": (0.10, 0.75, 0.25)}
"""Rollout chain colours: the human chains in reds (the imitated one, then the left and right arms of
two-arm sets), the robots' in blue and green."""


def _run(env, policy, clips, *, seconds, usd, video, gif, viewer, on_done, width, height, show_reference, say,
         torch, progress) -> PlayResult:
    files: dict[str, pathlib.Path] = {}
    writer = renderer = None
    videos = []
    if usd is not None:
        from robotmover.usd import RolloutWriter

        writer = RolloutWriter(env.model, usd, world=0, fps=1.0 / env.dt, chain_colors=CHAIN_COLORS)
    if video is not None or gif is not None:
        from robotmover.render import RolloutRenderer, VideoWriter

        renderer = RolloutRenderer(env, worlds=range(env.num_envs), width=width, height=height,
                                   show_reference=show_reference)
        videos = [VideoWriter(p, fps=1.0 / env.dt) for p in (video, gif) if p is not None]
    if viewer is not None:
        viewer.start(env, show_reference=show_reference)
        if viewer.url:
            say(f"rerun web viewer at {viewer.url} (from another machine: ssh -L {viewer.web_port}:localhost:"
                f"{viewer.web_port} -L {viewer.grpc_port}:localhost:{viewer.grpc_port} HOST, then open that address)")

    def frame(t: float):
        if writer is not None:
            snap = env.snapshot()
            chains, valid = env.rollout_chains(snap, 0, show_reference=show_reference)
            writer.add_frame(snap["body_q"][0], chains=chains, chain_valid=valid)
        if renderer is not None:
            image = renderer.render()
            for v in videos:
                v.add(image)
        if viewer is not None:
            viewer.log(env, t)

    steps = int(round(seconds / env.dt))
    endings: list[dict] = []
    stopped = False
    done_steps = 0
    obs = env.get_observations()
    try:
        frame(0.0)
        with torch.inference_mode():
            for step in progress(range(steps), desc="play", unit="step"):
                obs, _, done, _ = env.step(policy(obs))
                done_steps = step + 1
                t = done_steps * env.dt
                ended = np.flatnonzero(done.detach().cpu().numpy() > 0)
                if len(ended):
                    reasons = env.episode.ep.reason.numpy()
                    lengths = env.episode.stats.length.numpy()
                    for w in ended:
                        names = reason_names(int(reasons[w]))
                        endings.append({"t": round(t, 3), "world": int(w), "steps": int(lengths[w]), "reasons": names})
                        what = "stopping" if on_done == "stop" else "starting again"
                        say(f"t {t:6.2f} s  world {w}: episode ended after {lengths[w] * env.dt:.2f} s "
                            f"({', '.join(names)}); {what}")
                    if on_done == "stop":  # no frame: the env has already restarted the ended world
                        stopped = done_steps < steps
                        break
                    # the env restarted these worlds on random clips: put them back on theirs
                    mask = np.zeros(env.num_envs, dtype=bool)
                    mask[ended] = True
                    obs = env.start_episodes(clips, 0, mask=mask)
                frame(t)
    finally:
        if renderer is not None:
            renderer.close()
        for v, kind in zip(videos, [k for k, p in (("video", video), ("gif", gif)) if p is not None]):
            if v.frames:
                files[kind] = v.close()
        if writer is not None:
            files["usd"] = writer.save()
        if viewer is not None:
            out = viewer.close()
            if out is not None:
                files["rrd"] = out
    return PlayResult(steps=done_steps, seconds=done_steps * env.dt, endings=endings, stopped_early=stopped,
                      files=files)
