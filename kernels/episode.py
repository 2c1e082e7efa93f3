"""Episodes: terminations and the NaN guard, episode statistics, the per-world episode state.

The termination reasons are spelled once, in :data:`REASONS`: reason ``i`` is bit ``1 << i`` of a
world's ``reason`` and slot ``i`` of ``reason_count``. :class:`Episode` is the stage: it owns every
world's clip, frame and episode counters, the done / time-out flags rsl-rl reads, the reset mask
the step's resets take, and the statistics of each world's last finished episode.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .state import WorldState, body_pose

__all__ = ["REASONS", "REASON_BITS", "Episode", "EpisodeStats", "Episodes", "TerminationParams", "advance_frames",
           "clear_masked", "finish_episodes", "tally_clip_scores", "terminations"]

REASONS = ("time_out", "dropped", "collision", "fallen", "tipped", "nan")
"""Why an episode ends, in bit order."""
REASON_BITS = {name: 1 << i for i, name in enumerate(REASONS)}
_TIME_OUT = wp.constant(REASONS.index("time_out"))
_DROPPED = wp.constant(REASONS.index("dropped"))
_COLLISION = wp.constant(REASONS.index("collision"))
_FALLEN = wp.constant(REASONS.index("fallen"))
_TIPPED = wp.constant(REASONS.index("tipped"))
_NAN = wp.constant(REASONS.index("nan"))
_EPISODES = wp.constant(len(REASONS))  # reason_count's last slot: every episode that ended


@wp.struct
class Episodes:
    """Each world's running episode and this step's outcome."""

    clip: wp.array[wp.int32]  # [world_count] reference clip
    frame: wp.array[wp.int32]  # [world_count] reference frame index
    length: wp.array[wp.int32]  # [world_count] control steps so far
    no_contact_steps: wp.array[wp.int32]  # [world_count] steps without gripper contact in a row
    lost_steps: wp.array[wp.int32]  # [world_count] steps without gripper contact this episode, in all
    done: wp.array[float]  # [world_count] 1.0: the episode ended this step
    time_out: wp.array[float]  # [world_count] 1.0: it ended by time (bootstrap the value)
    reason: wp.array[wp.int32]  # [world_count] REASON_BITS of this step
    reset: wp.array[wp.bool]  # [world_count] worlds the step's resets start again


@wp.struct
class EpisodeStats:
    """Each world's last finished episode (NaN until one finishes)."""

    sums: wp.array2d[float]  # [world_count, term_count] per second of the episode
    track: wp.array[float]  # [world_count] its tracking score (the paper's: over its full horizon)
    track_alive: wp.array[float]  # [world_count] its mean per-step score while it lasted
    contact_lost: wp.array[float]  # [world_count] share of its steps without gripper contact (the imitation gate shut)
    length: wp.array[float]  # [world_count] its length [steps]
    horizon: wp.array[float]  # [world_count] the steps it could have lasted [steps]


@wp.struct
class TerminationParams:
    max_episode_length: int  # [steps]
    drop_steps: int  # steps without gripper contact that end the episode
    end_on_collision: int
    collision_force_max: float  # [N]
    base_height_min: float  # [m]; negative disables (SD: the base cannot fall)
    base_tilt_max: float  # [rad]
    object_tilt_max: float  # [rad]


@wp.kernel(enable_backward=False)
def advance_frames(
    # output
    ep: Episodes,
):
    world = wp.tid()
    ep.frame[world] = ep.frame[world] + 1
    ep.length[world] = ep.length[world] + 1


@wp.func
def _end(bits: int, reason: int, reason_count: wp.array[wp.int32]) -> int:
    wp.atomic_add(reason_count, reason, 1)
    return bits | (1 << reason)


@wp.func
def _tilt(q: wp.quat) -> float:
    """Angle [rad] between the body's z axis and the world's."""
    up = wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
    return wp.acos(wp.clamp(up[2], -1.0, 1.0))


@wp.kernel(enable_backward=False)
def terminations(
    state: WorldState,
    gripper_contact: wp.array[wp.int32],  # [world_count] (several robots: every robot holds)
    collision_force: wp.array[float],  # [world_count] object vs non-gripper robot bodies [N] (several: the largest)
    clip_length: wp.array[wp.int32],  # [clip_count]
    robot_roots: wp.array[wp.int32],  # [robot_count] world-local root body of each robot (fallen: any of them)
    params: TerminationParams,
    # output
    reward: wp.array[float],  # zeroed in worlds whose state is not finite
    ep: Episodes,
    nan_count: wp.array[wp.int32],  # [1] worlds reset by the NaN guard so far
    reason_count: wp.array[wp.int32],  # [len(REASONS) + 1] episodes ended per reason so far, then all
):
    """Decide which worlds end their episode this step and why (launch dim world_count)."""
    world = wp.tid()
    bits = int(0)
    finite = wp.isfinite(reward[world])
    for i in range(state.coord_count):
        if not wp.isfinite(state.joint_q[world * state.coord_count + i]):
            finite = False
    for i in range(state.dof_count):
        if not wp.isfinite(state.joint_qd[world * state.dof_count + i]):
            finite = False
    if not finite:
        bits = _end(bits, _NAN, reason_count)
        reward[world] = 0.0
        wp.atomic_add(nan_count, 0, 1)
    else:
        if gripper_contact[world] != 0:
            ep.no_contact_steps[world] = 0
        else:
            ep.no_contact_steps[world] = ep.no_contact_steps[world] + 1
            ep.lost_steps[world] = ep.lost_steps[world] + 1
        if ep.no_contact_steps[world] >= params.drop_steps:
            bits = _end(bits, _DROPPED, reason_count)
        if params.end_on_collision != 0 and collision_force[world] > params.collision_force_max:
            bits = _end(bits, _COLLISION, reason_count)
        fallen = int(0)
        for r in range(robot_roots.shape[0]):  # any robot of the world
            Xb = body_pose(state, world, robot_roots[r])
            low = params.base_height_min > 0.0 and wp.transform_get_translation(Xb)[2] < params.base_height_min
            if _tilt(wp.transform_get_rotation(Xb)) > params.base_tilt_max or low:
                fallen = 1
        if fallen != 0:
            bits = _end(bits, _FALLEN, reason_count)
        if _tilt(wp.transform_get_rotation(body_pose(state, world, state.object_body))) > params.object_tilt_max:
            bits = _end(bits, _TIPPED, reason_count)
        c = ep.clip[world]
        if bits == 0 and (ep.length[world] >= params.max_episode_length or ep.frame[world] >= clip_length[c] - 1):
            bits = _end(bits, _TIME_OUT, reason_count)
    ep.reason[world] = bits
    if bits != 0:
        wp.atomic_add(reason_count, _EPISODES, 1)
    ep.done[world] = wp.where(bits != 0, 1.0, 0.0)
    ep.time_out[world] = wp.where(bits == (1 << _TIME_OUT), 1.0, 0.0)
    ep.reset[world] = bits != 0


@wp.kernel(enable_backward=False)
def finish_episodes(
    ep: Episodes,  # ``reset``: the worlds whose episode just ended; ``frame``: its last frame
    clip_length: wp.array[wp.int32],  # [clip_count]
    max_episode_length: int,  # [steps]
    dt: float,  # control period [s]
    episode_sums: wp.array2d[float],  # [world_count, term_count]
    track_sum: wp.array[float],  # [world_count]
    # output
    stats: EpisodeStats,
):
    """Record the finished episodes' statistics (launch dim world_count).

    The tracking score is the paper's ``1/T sum_t exp(-(|dxy| + |dpsi|))`` with ``T`` the episode's
    horizon: the steps from its start frame to its clip's end (or the time limit), so an episode
    that ends early scores zero for the steps it did not live, in training as in evaluation.
    """
    world = wp.tid()
    if not ep.reset[world]:
        return
    n = wp.max(ep.length[world], 1)
    start = ep.frame[world] - ep.length[world]
    horizon = wp.max(wp.min(clip_length[ep.clip[world]] - 1 - start, max_episode_length), n)
    for k in range(episode_sums.shape[1]):
        stats.sums[world, k] = episode_sums[world, k] / (float(n) * dt)
    stats.track[world] = track_sum[world] / float(horizon)
    stats.track_alive[world] = track_sum[world] / float(n)
    stats.contact_lost[world] = float(ep.lost_steps[world]) / float(n)
    stats.length[world] = float(n)
    stats.horizon[world] = float(horizon)


@wp.kernel(enable_backward=False)
def tally_clip_scores(
    ep: Episodes,  # ``reset``: the worlds whose episode just ended; ``clip``: its clip (not yet redrawn)
    stats: EpisodeStats,  # ``track``: those episodes' tracking scores (``finish_episodes``, just before)
    # output
    score_sum: wp.array[float],  # [clip_count] += each finished episode's tracking score
    episode_count: wp.array[wp.int32],  # [clip_count] += 1 per finished episode
):
    """Add each just-finished episode's tracking score to its clip's tally (launch dim world_count):
    what ``reset.clip_curriculum`` weighs the clips by. The host reads and zeroes the tallies once per
    training iteration (``robotmover.curriculum.ClipCurriculum.update``)."""
    world = wp.tid()
    if not ep.reset[world]:
        return
    c = ep.clip[world]
    wp.atomic_add(score_sum, c, stats.track[world])
    wp.atomic_add(episode_count, c, 1)


@wp.kernel(enable_backward=False)
def clear_masked(
    mask: wp.array[wp.bool],
    no_contact_start: int,  # the no-contact counter's start (negative: a grace before the first contact)
    contact_start: int,  # the contact flag's start: 1 when the gripper starts on the grasp
    # output
    ep: Episodes,
    track_sum: wp.array[float],
    episode_sums: wp.array2d[float],
    prev_actions: wp.array2d[float],
    actions: wp.array2d[float],
    gripper_contact: wp.array[wp.int32],
    base_twist: wp.array[wp.spatial_vector],  # SD: the base's current twist
):
    """Zero a reset world's episode counters and action history (launch dim world_count).

    With the grasped start the gripper starts closed on the grasp, so its contact flag starts at 1 until
    the first physics step measures it; the open start has no contact yet (``contact_start`` 0) and a
    grace before its first (``no_contact_start`` < 0: ``drop_steps - no_contact_start`` steps).
    """
    world = wp.tid()
    if not mask[world]:
        return
    ep.length[world] = 0
    ep.no_contact_steps[world] = no_contact_start
    ep.lost_steps[world] = 0
    track_sum[world] = 0.0
    for k in range(episode_sums.shape[1]):
        episode_sums[world, k] = 0.0
    for j in range(actions.shape[1]):
        prev_actions[world, j] = 0.0
        actions[world, j] = 0.0
    gripper_contact[world] = contact_start
    base_twist[world] = wp.spatial_vector()


class Episode:
    """The episode stage: per-world episode state, terminations, the last finished episodes' statistics.

    Args:
        world_count: worlds; ``term_count``: reward terms (the statistics keep one sum per term).
        clip_length: the bank's clip lengths on the device [clip_count].
        params: the termination limits; ``dt`` the control period [s].
    """

    def __init__(self, world_count: int, term_count: int, clip_length, params: TerminationParams, dt: float, device,
                 robot_roots=None):
        W = world_count
        z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        nan = lambda shape: wp.full(shape, float("nan"), dtype=float, device=device)  # noqa: E731
        self.ep = Episodes()
        for name in ("clip", "frame", "length", "no_contact_steps", "lost_steps", "reason"):
            setattr(self.ep, name, z(W, wp.int32))
        self.ep.done, self.ep.time_out, self.ep.reset = z(W), z(W), z(W, wp.bool)
        self.stats = EpisodeStats()
        self.stats.sums = nan((W, term_count))
        self.stats.track, self.stats.track_alive, self.stats.length, self.stats.horizon = nan(W), nan(W), nan(W), nan(W)
        self.stats.contact_lost = nan(W)
        self.reason_count = z(len(REASONS) + 1, wp.int32)  # per reason, then all episodes
        self.nan_count = z(1, wp.int32)
        self.clip_length, self.params, self.dt, self.device, self.world_count = clip_length, params, dt, device, W
        self.tally = None  # (score_sum, episode_count) [clip_count]: tally finished episodes per clip (a curriculum)
        # the robots whose fall ends an episode; None: the state's one robot (``WorldState.robot_root``)
        self.robot_roots = None if robot_roots is None else wp.array(
            np.asarray(robot_roots, dtype=np.int32), dtype=wp.int32, device=device)

    def advance(self):
        """One control step further into every world's clip."""
        wp.launch(advance_frames, dim=self.world_count, device=self.device, outputs=[self.ep])

    def launch(self, state: WorldState, gripper_contact, collision_force, reward, episode_sums, track_sum):
        """Terminations (and the NaN guard) of this step, then the finished episodes' statistics."""
        if self.robot_roots is None:
            self.robot_roots = wp.array(np.array([state.robot_root], dtype=np.int32), dtype=wp.int32,
                                        device=self.device)
        wp.launch(terminations, dim=self.world_count, device=self.device, inputs=[
            state, gripper_contact, collision_force, self.clip_length, self.robot_roots, self.params],
            outputs=[reward, self.ep, self.nan_count, self.reason_count])
        wp.launch(finish_episodes, dim=self.world_count, device=self.device, inputs=[
            self.ep, self.clip_length, self.params.max_episode_length, self.dt, episode_sums, track_sum],
            outputs=[self.stats])
        if self.tally is not None:
            wp.launch(tally_clip_scores, dim=self.world_count, device=self.device, inputs=[self.ep, self.stats],
                      outputs=list(self.tally))

    def clear_stats(self):
        """Forget the last finished episodes' statistics (NaN until a world finishes again)."""
        for a in (self.stats.sums, self.stats.track, self.stats.length, self.stats.track_alive, self.stats.horizon,
                  self.stats.contact_lost):
            a.fill_(float("nan"))
