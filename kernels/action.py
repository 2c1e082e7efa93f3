"""Actions: policy outputs to PD targets and, in SD mode, the velocity-driven kinematic base.

An action row is laid out by the robot (``RobotLayout.action_motors``): SD (simplified dynamics)
starts with the base's body-frame twist (6 columns: linear then angular velocity) followed by one
target offset per arm motor and the gripper, the legs holding their pose; FD (full dynamics) has
one target offset per motor. Every action is clipped to ``[-clip, clip]`` and scaled per column;
a motor's target is ``nominal + scale * a`` (the nominal is each world's pose at its reset: home
legs, the arm's grasp configuration, a closed gripper), clamped to the joint limits. Counts come
from the arrays: ``actions.shape[1]`` columns, ``motor_action.shape[0]`` motors.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .geometry import heading_of, rotate_z

__all__ = ["ActionMap", "Actions", "KinematicBase", "ObjectFrameBases", "apply_actions", "integrate_kinematic_base",
           "object_frame_bases", "ramp_base_twist"]


@wp.struct
class ActionMap:
    """How an action row becomes targets (static)."""

    scale: wp.array[float]  # [action_count]
    motor_action: wp.array[wp.int32]  # [motor_count] column that offsets each motor's target, -1: none
    motor_coord: wp.array[wp.int32]  # [motor_count] world-local coordinate of each motor; -1: welded
    motor_lower: wp.array[float]  # [motor_count] joint limits [rad]
    motor_upper: wp.array[float]
    base_first: int  # first of the 6 base-twist columns (SD); -1: no base twist (FD)
    clip: float
    coord_count: int  # joint coordinates per world


@wp.kernel(enable_backward=False)
def apply_actions(
    actions: wp.array2d[float],  # [world_count, action_count] raw policy output
    amap: ActionMap,
    nominal: wp.array2d[float],  # [world_count, motor_count] targets for a zero action [rad]
    # output
    joint_target_q: wp.array[float],  # [world_count * coord_count]
    base_command: wp.array[wp.spatial_vector],  # [world_count] SD: (linear, angular), robot frame
    processed: wp.array2d[float],  # [world_count, action_count] clipped and scaled actions
):
    """Turn each world's action row into PD targets and a base command (launch dim world_count)."""
    world = wp.tid()
    for j in range(actions.shape[1]):
        processed[world, j] = wp.clamp(actions[world, j], -amap.clip, amap.clip) * amap.scale[j]
    b = amap.base_first
    if b >= 0:
        base_command[world] = wp.spatial_vector(processed[world, b], processed[world, b + 1], processed[world, b + 2],
                                                processed[world, b + 3], processed[world, b + 4], processed[world, b + 5])
    else:
        base_command[world] = wp.spatial_vector()
    for m in range(amap.motor_action.shape[0]):
        target = nominal[world, m]
        a = amap.motor_action[m]
        if a >= 0:
            target += processed[world, a]
        c = amap.motor_coord[m]
        if c >= 0:  # a welded motor (-1) has no servo
            joint_target_q[world * amap.coord_count + c] = wp.clamp(target, amap.motor_lower[m], amap.motor_upper[m])


@wp.kernel(enable_backward=False)
def object_frame_bases(
    body_q: wp.array[wp.transform],  # [world_count * body_count] world poses
    body_count: int,
    base_body: wp.array[wp.int32],  # [robot_count] world-local root of each robot
    hand_body: wp.array[wp.int32],  # [robot_count] world-local body of each robot that holds the object
    object_body: int,
    length: wp.array[wp.int32],  # [world_count] steps into the episode (0: its first step)
    # in/out
    grasp: wp.array2d[wp.transform],  # [world_count, robot_count] the object's root in each hand's frame, as held
    base_command: wp.array2d[wp.spatial_vector],  # [world_count, robot_count] in: (vx, vy, ., ., ., wz) of the
    # object; out: each base's
):
    """SD with ``ActionConfig.base_frame='object'`` (launch dim world_count): each robot's planar base
    columns are the held object's desired twist (vx, vy in the object-plane frame, yaw rate wz), and
    this turns them into every base's body-frame twist through the rigid-grasp lever arm,
    ``v_b = v_o + w x (p_b - p_o)``, ``w_b = w``.

    The object's pose is not read after the episode's first step: ``grasp`` records it in each hand's
    frame then, and later steps carry it along with that hand (``p_o = T_hand * grasp``), which the
    robot knows from its own joints. With several robots (robot_count > 1) the world moves ONE
    object twist: each robot's (vx, vy) is rotated to the world by the object heading its own grasp
    carries, and the robots' world-frame object twists are averaged (v_o, w), about the mean of their
    estimates of the object's root (p_o); every base then moves with that one rigid motion through
    its own lever arm, so the bases' velocities never differ by more than the object's rotation
    makes them (``v_b1 - v_b0 = w x (p_b1 - p_b0)``) and the arms no longer absorb a difference
    between them. One robot is the mean of one: its own command. Each base's vz, wx, wy columns
    pass through unchanged.
    """
    world = wp.tid()
    robot_count = base_body.shape[0]
    o = world * body_count
    first = length[world] == 0
    # the robots' commands as one object twist in the world, about the mean of their object estimates
    v_sum = wp.vec3(0.0, 0.0, 0.0)
    p_sum = wp.vec3(0.0, 0.0, 0.0)
    w_sum = float(0.0)
    for r in range(robot_count):
        hand = body_q[o + hand_body[r]]
        if first:
            grasp[world, r] = wp.transform_multiply(wp.transform_inverse(hand), body_q[o + object_body])
        held = wp.transform_multiply(hand, grasp[world, r])
        lin = wp.spatial_top(base_command[world, r])
        v_sum = v_sum + rotate_z(wp.vec3(lin[0], lin[1], 0.0), heading_of(wp.transform_get_rotation(held)))
        w_sum = w_sum + wp.spatial_bottom(base_command[world, r])[2]
        p_sum = p_sum + wp.transform_get_translation(held)
    inv = 1.0 / float(robot_count)
    v_o = v_sum * inv
    w = w_sum * inv
    p_o = p_sum * inv
    for r in range(robot_count):
        base = body_q[o + base_body[r]]
        p_b = wp.transform_get_translation(base)
        v_b = wp.vec3(v_o[0] - w * (p_b[1] - p_o[1]), v_o[1] + w * (p_b[0] - p_o[0]), 0.0)
        local = rotate_z(v_b, -heading_of(wp.transform_get_rotation(base)))
        cmd = base_command[world, r]
        lin, ang = wp.spatial_top(cmd), wp.spatial_bottom(cmd)
        base_command[world, r] = wp.spatial_vector(local[0], local[1], lin[2], ang[0], ang[1], w)


@wp.kernel(enable_backward=False)
def ramp_base_twist(
    base_command: wp.array[wp.spatial_vector],  # [world_count] commanded (linear, angular), robot frame
    accel_linear: float,  # [m/s^2] largest change of the linear velocity; <= 0: none (follow at once)
    accel_angular: float,  # [rad/s^2]
    dt: float,  # substep [s]
    # output
    base_twist: wp.array[wp.spatial_vector],  # [world_count] the twist the base moves with (state)
):
    """Move each base's twist toward its command at bounded acceleration (dim world_count).

    Spot's own controller tracks a velocity command with finite acceleration; a kinematic base that
    jumped to every command would jerk the held object at each policy step.
    """
    world = wp.tid()
    cmd = base_command[world]
    cur = base_twist[world]
    dv = wp.spatial_top(cmd) - wp.spatial_top(cur)
    dw = wp.spatial_bottom(cmd) - wp.spatial_bottom(cur)
    if accel_linear > 0.0:
        n = wp.length(dv)
        if n > accel_linear * dt:
            dv = dv * (accel_linear * dt / n)
    if accel_angular > 0.0:
        n = wp.length(dw)
        if n > accel_angular * dt:
            dw = dw * (accel_angular * dt / n)
    v = wp.spatial_top(cur) + dv
    w = wp.spatial_bottom(cur) + dw
    base_twist[world] = wp.spatial_vector(v[0], v[1], v[2], w[0], w[1], w[2])


@wp.struct
class KinematicBase:
    """Where SD mode's kinematic root lives in the state and how high it may go (static)."""

    root_coord: int  # world-local coordinate of the root (px, py, pz, qx, qy, qz, qw)
    root_dof: int
    coord_count: int
    dof_count: int
    root_com: wp.vec3  # root body COM in its frame [m]
    height_min: float  # [m] the base is kept inside [height_min, height_max]
    height_max: float


@wp.kernel(enable_backward=False)
def integrate_kinematic_base(
    base_command: wp.array[wp.spatial_vector],  # [world_count] (linear, angular), robot frame
    base: KinematicBase,
    dt: float,  # substep [s]
    # output
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
):
    """Advance the kinematic root one substep by its commanded body-frame twist (dim world_count).

    SolverMuJoCo holds a kinematic root where its coordinates say and reads its velocity from
    ``joint_qd`` (COM linear and angular, world frame), so the pose is integrated here.
    """
    world = wp.tid()
    c = world * base.coord_count + base.root_coord
    d = world * base.dof_count + base.root_dof
    q = wp.normalize(wp.quat(joint_q[c + 3], joint_q[c + 4], joint_q[c + 5], joint_q[c + 6]))
    cmd = base_command[world]
    v_world = wp.quat_rotate(q, wp.spatial_top(cmd))
    w_local = wp.spatial_bottom(cmd)
    w_world = wp.quat_rotate(q, w_local)
    p = wp.vec3(joint_q[c], joint_q[c + 1], joint_q[c + 2]) + v_world * dt
    z = wp.clamp(p[2], base.height_min, base.height_max)
    if z != p[2]:
        v_world = wp.vec3(v_world[0], v_world[1], 0.0)
    angle = wp.length(w_local) * dt
    if angle > 1.0e-12:
        q = wp.normalize(wp.mul(q, wp.quat_from_axis_angle(w_local / wp.length(w_local), angle)))
    joint_q[c] = p[0]
    joint_q[c + 1] = p[1]
    joint_q[c + 2] = z
    for i in range(4):
        joint_q[c + 3 + i] = q[i]
    v_com = v_world + wp.cross(w_world, wp.quat_rotate(q, base.root_com))
    for i in range(3):
        joint_qd[d + i] = v_com[i]
        joint_qd[d + 3 + i] = w_world[i]


class Actions:
    """The action stage: each world's action row (torch writes it), its processed form, the nominal
    targets its offsets are added to (written at reset) and, in SD, the base's twist.

    Args:
        world_count: worlds.
        motor_action: [motor_count] the action column that offsets each motor's target, -1: none.
        motor_coord: [motor_count] world-local coordinate of each motor; ``lower``, ``upper`` its limits [rad].
        scale: [action_count] per-column scale; ``clip`` the bound actions are clipped to first.
        base: SD's kinematic root (its twist is the first 6 columns), or None (FD: no base twist).
        accel: (linear [m/s^2], angular [rad/s^2]) limits of the base's twist change; 0: none.
        base_command: [world_count] spatial_vector array the base command is written to (a column of
            :class:`ObjectFrameBases`' buffer, whose kernel rewrites it from the object's twist), or None: its own.
    """

    def __init__(self, world_count: int, *, motor_action, motor_coord, lower, upper, scale, clip: float,
                 coord_count: int, base: KinematicBase | None, accel, device, base_command=None):
        def arr(values, dtype):
            return wp.array(np.asarray(values), dtype=dtype, device=device)

        amap = ActionMap()
        amap.scale = arr(np.asarray(scale, dtype=np.float32), float)
        amap.motor_action = arr(np.asarray(motor_action, dtype=np.int32), wp.int32)
        amap.motor_coord = arr(np.asarray(motor_coord, dtype=np.int32), wp.int32)
        amap.motor_lower, amap.motor_upper = arr(lower, float), arr(upper, float)
        amap.base_first = -1 if base is None else 0
        amap.clip, amap.coord_count = float(clip), int(coord_count)
        n, m = len(scale), len(motor_action)
        z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        self.amap, self.base, self.accel, self.device = amap, base, tuple(accel), device
        self.world_count = world_count
        self.actions, self.prev_actions, self.processed = z((world_count, n)), z((world_count, n)), z((world_count, n))
        self.nominal = z((world_count, m))
        self.base_command = z(world_count, wp.spatial_vector) if base_command is None else base_command
        self.base_twist = z(world_count, wp.spatial_vector)  # SD: the twist the base moves with (ramps to the command)

    def launch(self, joint_target_q):
        """PD targets (and SD's base command) from this step's actions."""
        wp.launch(apply_actions, dim=self.world_count, device=self.device,
                  inputs=[self.actions, self.amap, self.nominal],
                  outputs=[joint_target_q, self.base_command, self.processed])

    def move_base(self, joint_q, joint_qd, dt: float):
        """SD, once per substep: ramp the base's twist toward the command and move the root by it."""
        wp.launch(ramp_base_twist, dim=self.world_count, device=self.device,
                  inputs=[self.base_command, self.accel[0], self.accel[1], dt], outputs=[self.base_twist])
        wp.launch(integrate_kinematic_base, dim=self.world_count, device=self.device,
                  inputs=[self.base_twist, self.base, dt], outputs=[joint_q, joint_qd])

    def remember(self):
        """Keep this step's actions for the next step's action-rate term."""
        wp.copy(self.prev_actions, self.actions)


class ObjectFrameBases:
    """SD, ``ActionConfig.base_frame='object'``: the world's robots' base commands in one
    [world_count, robot_count] buffer (robot r's :class:`Actions` writes column r) and each hand's
    record of the held object, turned from the object's twist into every base's by
    :func:`object_frame_bases`: one robot's own lever arm, or for several robots one rigid motion of
    the object that every base follows.

    Args:
        world_count: worlds.
        base_body, hand_body: [robot_count] world-local root and holding body of each robot.
        object_body: the object's world-local body; ``body_count`` bodies per world.
    """

    def __init__(self, world_count: int, *, base_body, hand_body, object_body: int, body_count: int, device):
        robot_count = len(base_body)
        if len(hand_body) != robot_count:
            raise ValueError(f"{robot_count} robots' roots but {len(hand_body)} hands")
        self.world_count, self.robot_count, self.device = world_count, robot_count, device
        self.base_body = wp.array(np.asarray(base_body, dtype=np.int32), dtype=wp.int32, device=device)
        self.hand_body = wp.array(np.asarray(hand_body, dtype=np.int32), dtype=wp.int32, device=device)
        self.object_body, self.body_count = int(object_body), int(body_count)
        self.base_command = wp.zeros((world_count, robot_count), dtype=wp.spatial_vector, device=device)
        self.grasp = wp.zeros((world_count, robot_count), dtype=wp.transform, device=device)

    def robot_command(self, robot: int):
        """Robot ``robot``'s base command, a [world_count] view of the shared buffer (for its :class:`Actions`)."""
        return self.base_command[:, robot]

    def launch(self, body_q, length):
        """The base columns of this step's commands from the object's desired twist to every base's;
        after every robot's :meth:`Actions.launch`."""
        wp.launch(object_frame_bases, dim=self.world_count, device=self.device,
                  inputs=[body_q, self.body_count, self.base_body, self.hand_body, self.object_body, length],
                  outputs=[self.grasp, self.base_command])
