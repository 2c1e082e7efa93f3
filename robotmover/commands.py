"""Driving a policy by target velocities: command segments, their planned paths, a start bank, a driver.

The paper's hardware metrics, the heuristic planner and the trash-cart cookbook all drive the
policy with an object target velocity ``(vx, vy, yaw rate)`` in the object-plane frame
(``MoveEnv.set_command``) instead of a reference clip. This module holds what they share:

- :class:`Segment`: a constant target velocity held for some seconds; :func:`planned_path`
  integrates a sequence of them from a start pose (the "planned trajectory" whose endpoint the
  controllability metrics compare against).
- :func:`command_bank`: a reference bank of *start placements* (one clip each, long enough for
  the command run): the object straight ahead of the robot with the grasp at the reset reach, the
  default contact pose, or perturbed around it (IC-ROB). A commanded episode never looks at the
  reference's motion, but the env places each episode from its clip's first frame and ends it at
  the clip's end, and the demonstration clips are 6-12 s long and start the object where the
  demonstrator stood, which a 1.8 m cart does not fit (see docs/metrics.md).
- :func:`drive`: step an env with a policy while a command function sets each world's target
  velocity, recording every world's object pose until its first episode ends.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

__all__ = [
    "DriveResult",
    "Placement",
    "Segment",
    "command_bank",
    "command_env",
    "command_env_config",
    "drive",
    "object_poses",
    "planned_path",
    "reason_names",
    "schedule",
]


@dataclasses.dataclass(frozen=True)
class Segment:
    """A constant object target velocity ``(vx, vy, yaw rate)`` [m/s, m/s, rad/s] (object-plane
    frame) held for ``seconds``."""

    velocity: tuple[float, float, float]
    seconds: float

    def __post_init__(self):
        v = tuple(float(x) for x in self.velocity)
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise ValueError(f"a segment's velocity is (vx, vy, yaw rate), 3 finite numbers; got {self.velocity!r}")
        if not (math.isfinite(self.seconds) and self.seconds > 0.0):
            raise ValueError(f"a segment lasts a positive number of seconds, got {self.seconds!r}")
        object.__setattr__(self, "velocity", v)
        object.__setattr__(self, "seconds", float(self.seconds))


def schedule(segments: Sequence[Segment], dt: float) -> np.ndarray:
    """The command at every control step of ``segments``, [steps, 3] (each segment rounded to whole steps)."""
    rows = [np.tile(np.asarray(s.velocity, dtype=np.float64), (max(1, int(round(s.seconds / dt))), 1))
            for s in segments]
    return np.concatenate(rows) if rows else np.zeros((0, 3))


def planned_path(commands: np.ndarray, start, dt: float) -> np.ndarray:
    """Integrate per-step commands [steps, 3] from ``start`` = (x, y, heading): poses [steps + 1, 3].

    Each step holds its velocity for ``dt`` and is integrated exactly (an arc of the object-plane
    frame), which is what a perfect tracker of the command would do: the target is expressed in
    the object's current plane frame, so the object moves on the arc the command describes.
    """
    poses = np.zeros((len(commands) + 1, 3))
    poses[0] = start
    for k, (vx, vy, wz) in enumerate(np.asarray(commands, dtype=np.float64)):
        x, y, psi = poses[k]
        a = wz * dt
        if abs(a) < 1e-9:
            dx, dy = vx * dt, vy * dt
        else:  # exact SE(2) exponential: body-frame displacement along the arc
            s, c = math.sin(a), 1.0 - math.cos(a)
            dx = (vx * s - vy * c) / wz
            dy = (vx * c + vy * s) / wz
        cp, sp = math.cos(psi), math.sin(psi)
        poses[k + 1] = (x + cp * dx - sp * dy, y + sp * dx + cp * dy, psi + a)
    return poses


@dataclasses.dataclass(frozen=True)
class Placement:
    """Where an episode starts the object relative to the default contact pose.

    ``lateral`` [m] moves the grasp sideways (robot frame y) before the env retargets it to the
    reset reach, so the robot ends up holding the object from an angle; ``yaw`` [rad] turns the
    object about its vertical axis through the grasp. Both (0, 0): the default, the object
    straight ahead with its grasp at the reach distance. The hold on the object is the designed
    grasp in every placement (the reset IK closes the gripper on the same grasp point with the
    same orientation relative to the object); what changes is the arm configuration and where the
    robot stands relative to the object.
    """

    name: str
    lateral: float = 0.0
    yaw: float = 0.0


# the grasp is put this far ahead of the base before the env's retargeting to the reach distance:
# anywhere in front of the shoulder gives the same start (the retargeting keeps only the direction)
_AHEAD = 1.2


def command_bank(object_name: str, seconds: float, placements: Sequence[Placement] = (Placement("default"),),
                 *, dt: float = 0.05):
    """A :class:`~robotmover.demos.processing.ReferenceBank` of start placements for commanded episodes.

    One clip per placement, ``seconds`` (+ 2 s) of a still object: frame 0 places the object
    (see :class:`Placement`) and a demonstrator of the category's first default clip behind it
    (only the reward and the drawn human chain use that person; a commanded policy sees neither).
    Build the env with ``MoveEnv(cfg, bank=command_bank(...))`` and a time limit above
    ``seconds`` (:func:`command_env_config`).
    """
    from robotmover.demos import default_reference_bank
    from robotmover.geometry import chain_dirs_from_nodes, quat_from_yaw, quat_rotate, rotate_z
    from robotmover.demos.processing import BANK_FRAME_FIELDS, ReferenceBank
    from robotmover.scenes.objects import get_object

    spec = get_object(object_name)
    if not (math.isfinite(seconds) and seconds > 0.0):
        raise ValueError(f"a command bank needs a positive duration, got {seconds!r} s")
    if not placements or len({p.name for p in placements}) != len(placements):
        raise ValueError("a command bank needs placements with distinct names")
    category = "chair" if spec.category == "cart" else spec.category
    template = default_reference_bank(category, seed=0)
    g = int(template.clip_start[0])
    # the template's first frame, moved so that its demonstrator stands at the origin facing +x
    pel, psi = template.pelvis_pos[g].astype(np.float64), float(template.pelvis_heading[g])

    def to_local(points):
        p = np.asarray(points, dtype=np.float64).copy()
        p[..., :2] -= pel[:2]
        return rotate_z(p, -psi)

    frames = int(math.ceil((seconds + 2.0) / dt)) + 1
    grasp = np.asarray(spec.grasp.pos, dtype=np.float64)
    fields: dict[str, list] = {f: [] for f in BANK_FRAME_FIELDS}
    for p in placements:
        quat = quat_from_yaw(p.yaw)
        grasp_w = np.array([_AHEAD, p.lateral, grasp[2]])
        pos = grasp_w - quat_rotate(quat, grasp)
        pos[2] = 0.0  # the object frame's origin is on the floor
        nodes = to_local(template.chain_nodes[g])
        nodes[0] = pos
        arm_nodes = to_local(template.arm_chain_nodes[g])
        arm_nodes[:, 0] = pos
        one = {
            "obj_pos": pos, "obj_quat": quat, "obj_heading": p.yaw, "obj_lin_vel": np.zeros(3),
            "obj_ang_vel": np.zeros(3), "target_vel": np.zeros(3), "chain_nodes": nodes,
            "chain_dirs": chain_dirs_from_nodes(nodes, p.yaw), "hand_pos": to_local(template.hand_pos[g]),
            "contact": template.contact[g], "pelvis_pos": to_local(template.pelvis_pos[g]), "pelvis_heading": 0.0,
            "ig_agent_kp": to_local(template.ig_agent_kp[g]), "arm_chain_nodes": arm_nodes,
            "arm_chain_dirs": chain_dirs_from_nodes(arm_nodes, p.yaw), "arm_contact": template.arm_contact[g],
        }
        for f, tail in BANK_FRAME_FIELDS.items():
            fields[f].append(np.broadcast_to(np.asarray(one[f], dtype=np.float32).reshape(tail), (frames, *tail)))
    n = len(placements)
    bank = ReferenceBank(
        clip_start=(np.arange(n) * frames).astype(np.int32), clip_length=np.full(n, frames, dtype=np.int32),
        clip_names=[f"command_{p.name}" for p in placements], clip_object_names=[spec.name] * n, category=category,
        object_name=spec.name, dt=dt, two_arm=template.two_arm,
        ig_scale=np.full(n, template.ig_scale[0], dtype=np.float32),
        active_arm=np.full(n, template.active_arm[0], dtype=np.int32),
        two_arm_style=np.full(n, template.two_arm_style[0], dtype=np.int32),
        **{f: np.ascontiguousarray(np.concatenate(v), dtype=np.float32) for f, v in fields.items()})
    bank.validate()
    return bank


def command_env_config(base, *, seconds: float, num_envs: int, placement_noise: bool = False, **changes):
    """``base`` (an EnvConfig) made for commanded episodes of up to ``seconds``: the time limit above
    it, and, unless ``placement_noise``, no placement or base-height noise (every trial starts from
    the same contact pose; mass and friction are still drawn per world as in training)."""
    term = dataclasses.replace(base.termination, episode_length_s=float(seconds) + 1.0)
    reset = base.reset if placement_noise else dataclasses.replace(base.reset, pos_noise=0.0, yaw_noise=0.0,
                                                                   height_noise=0.0)
    return dataclasses.replace(base, num_envs=num_envs, termination=term, reset=reset, **changes)


def reason_names(mask: int) -> list[str]:
    """The termination reasons in a ``MoveEnv.reason`` bit mask (``REASON_BITS``); [] for 0."""
    from robotmover.kernels.episode import REASON_BITS

    return [name for name, bit in REASON_BITS.items() if int(mask) & bit]


def command_env(base, *, seconds: float, num_envs: int, placements: Sequence[Placement] = (Placement("default"),),
                placement_noise: bool = False, **changes):
    """A MoveEnv for commanded episodes of up to ``seconds``: ``base`` made so by
    :func:`command_env_config` (``changes``, e.g. ``object=``, applied) on a :func:`command_bank` of
    ``placements`` (clip k starts from placement k)."""
    from robotmover.env import MoveEnv

    cfg = command_env_config(base, seconds=seconds, num_envs=num_envs, placement_noise=placement_noise, **changes)
    # the env wants clips longer than an episode's minimum (ResetConfig.min_episode_s)
    length = max(float(seconds), cfg.reset.min_episode_s)
    return MoveEnv(cfg, bank=command_bank(cfg.object, length, placements, dt=cfg.control_dt))


def object_poses(env) -> np.ndarray:
    """Every world's object (x, y, heading) [m, m, rad], numpy [num_envs, 3] (a host read)."""
    from robotmover.geometry import yaw_from_quat

    q = env.state0.body_q.numpy().reshape(env.num_envs, env.index.body_count, 7)[:, env.index.object.body]
    return np.concatenate([q[:, :2], yaw_from_quat(q[:, 3:])[:, None]], axis=1)


@dataclasses.dataclass
class DriveResult:
    """What :func:`drive` recorded, world by world, until each world's first episode ended."""

    poses: np.ndarray
    """Object (x, y, heading) [steps + 1, num_envs, 3]; NaN after the world's episode ended (the
    heading is unwrapped along time, so it counts whole turns)."""
    commands: np.ndarray
    """The command each world was given at each step, [steps, num_envs, 3]."""
    alive_steps: np.ndarray
    """Steps each world's first episode lasted within the drive, int [num_envs] (= steps if it lasted)."""
    reason: np.ndarray
    """REASON_BITS of the end of each world's first episode; 0 while it lasted the whole drive."""
    max_tilt: np.ndarray
    """Largest object tilt from upright while it lasted [rad], [num_envs]."""
    start_body_q: np.ndarray
    """Every body's pose at the start, [num_envs, bodies per world, 7] (the episodes' initial state)."""
    dt: float

    @property
    def completed(self) -> np.ndarray:
        """Worlds whose first episode lasted the whole drive, bool [num_envs]."""
        return self.reason == 0

    def end_poses(self) -> np.ndarray:
        """Each world's last recorded pose [num_envs, 3] (at its end, or when its episode ended)."""
        idx = self.alive_steps
        return self.poses[idx, np.arange(self.poses.shape[1])]


def drive(env, policy: Callable, steps: int, command: Callable[[int, np.ndarray], np.ndarray | None], *,
          clips=0, on_frame: Callable[[int], None] | None = None, stop: Callable[[int, np.ndarray], bool] | None = None,
          stop_when_all_ended: bool = True, start: bool = True) -> DriveResult:
    """Start one episode per world on ``clips`` and step ``policy`` for ``steps`` control steps.

    Before each step ``command(step, poses)`` gives each world's target velocity ([num_envs, 3] in
    the object-plane frame; ``poses`` are the current object poses, [num_envs, 3]), or None to keep
    the last one; the policy acts on it in that same step (a changed command is observed at once). A world's recording stops when its first episode ends (the env then restarts it,
    which is ignored). ``on_frame(step)`` is called after the start and after each step while world
    0 lives (e.g. to add a USD frame). Stops early once every world has ended unless told otherwise,
    or when ``stop(step, poses)`` says so (then the arrays end at that step). ``start=False`` goes on
    from the env's current episodes instead of starting new ones (``clips`` is then ignored).
    """
    import torch

    from robotmover.progress import progress

    W = env.num_envs
    if start:
        env.start_episodes(np.broadcast_to(np.asarray(clips), (W,)), 0)
    poses = np.full((steps + 1, W, 3), np.nan)
    cmds = np.zeros((steps, W, 3))
    alive_steps = np.full(W, steps, dtype=np.int64)
    reason = np.zeros(W, dtype=np.int64)
    max_tilt = np.zeros(W)
    live = np.ones(W, dtype=bool)
    poses[0] = object_poses(env)
    start_body_q = env.state0.body_q.numpy().reshape(W, env.index.body_count, 7).copy()
    current = np.zeros((W, 3))
    env.set_command(current)
    obs = env.reset(np.zeros(W, dtype=bool))
    if on_frame is not None:
        on_frame(0)
    with torch.inference_mode():
        for k in progress(range(steps), desc=f"drive {W} worlds", unit="step"):
            if stop is not None and stop(k, poses[k]):
                alive_steps = np.minimum(alive_steps, k)
                poses, cmds = poses[:k + 1], cmds[:k]
                break
            new = command(k, poses[k])
            if new is not None:
                new = np.broadcast_to(np.asarray(new, dtype=np.float64), (W, 3))
                if not np.array_equal(new, current):
                    current = np.array(new)
                    env.set_command(current)
                    # observe again (resetting no world) so this very step's policy input holds the new command
                    obs = env.reset(np.zeros(W, dtype=bool))
            cmds[k] = current
            obs, _, done, _ = env.step(policy(obs))
            d = done.cpu().numpy() > 0
            ended = d & live
            if ended.any():
                alive_steps[ended] = k
                reason[ended] = _reason_bits(env)[ended]
            live &= ~d
            now = object_poses(env)
            poses[k + 1, live] = now[live]
            poses[k + 1, live, 2] = poses[k, live, 2] + _wrap(now[live, 2] - poses[k, live, 2])
            if live.any():
                max_tilt[live] = np.maximum(max_tilt[live], env.object_tilt()[live])
            if on_frame is not None and live[0]:
                on_frame(k + 1)
            if stop_when_all_ended and not live.any():
                break
    return DriveResult(poses=poses, commands=cmds, alive_steps=alive_steps, reason=reason, max_tilt=max_tilt,
                       start_body_q=start_body_q, dt=env.dt)


def _reason_bits(env) -> np.ndarray:
    """Each world's termination bits of the step just taken (REASON_BITS), numpy [num_envs]."""
    return env.episode.ep.reason.numpy()


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
