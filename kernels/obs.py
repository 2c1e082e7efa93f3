"""Observation packing: policy (47) and critic (61) rows in contiguous buffers torch reads in place.

Policy (paper, "Model Representation"; no object state):
  [0:3]   target object velocity (vx, vy, yaw rate), current object-plane frame
  [3:9]   base linear and angular velocity, robot-plane frame
  [9:27]  18 joint angles (12 leg, 6 arm) [rad]
  [27:45] 18 joint velocities [rad/s]
  [45]    gripper opening, 0 closed .. 1 fully open
  [46]    gripper-object contact, 0/1
Critic = policy plus:
  [47:51] object target orientation, global quaternion (x, y, z, w)
  [51:55] object orientation, global quaternion
  [55:61] object linear and angular velocity, world frame
"""

from __future__ import annotations

import warp as wp

from .geometry import heading_of, to_plane

__all__ = ["CRITIC_DIM", "POLICY_DIM", "pack_observations", "target_velocity"]

POLICY_DIM = 47
CRITIC_DIM = 61
JOINT_OBS = 18  # legs and arm; the gripper enters as its opening


@wp.kernel(enable_backward=False)
def target_velocity(
    body_q: wp.array[wp.transform],
    body_count: int,
    object_body: int,
    ref_obj_lin_vel: wp.array[wp.vec3],  # [world_count] reference root velocity, world [m/s]
    ref_obj_ang_vel: wp.array[wp.vec3],  # [world_count] world [rad/s]
    command: wp.array[wp.vec3],  # [world_count] user (vx, vy, yaw rate), object-plane frame
    use_command: wp.array[wp.int32],  # [world_count] 1: the command, 0: the reference clip
    # output
    target: wp.array[wp.vec3],  # [world_count] (vx, vy, yaw rate), current object-plane frame
):
    """The target object velocity each world's policy sees (launch dim world_count).

    From a clip, the reference's world velocity is expressed in the *current* object's plane
    frame (so it says where to move the object from where it actually is); a command is already
    given in that frame.
    """
    world = wp.tid()
    if use_command[world] != 0:
        target[world] = command[world]
        return
    heading = heading_of(wp.transform_get_rotation(body_q[world * body_count + object_body]))
    v = to_plane(ref_obj_lin_vel[world], heading)
    target[world] = wp.vec3(v[0], v[1], ref_obj_ang_vel[world][2])


@wp.kernel(enable_backward=False)
def pack_observations(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    coord_count: int,  # coordinates per world
    dof_count: int,  # DOFs per world
    motor_coord: wp.array[wp.int32],  # [19] world-local, canonical order (legs, arm, gripper)
    motor_dof: wp.array[wp.int32],  # [19]
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    body_count: int,
    robot_root: int,
    object_body: int,
    target: wp.array[wp.vec3],  # [world_count] from target_velocity
    ref_obj_quat: wp.array[wp.quat],  # [world_count] aligned reference orientation
    gripper_contact: wp.array[wp.int32],  # [world_count]
    gripper_closed: float,  # [rad] arm_f1x when closed
    gripper_open: float,  # [rad] arm_f1x when fully open
    # output
    policy: wp.array2d[float],  # [world_count, 47]
    critic: wp.array2d[float],  # [world_count, 61]
):
    """Write both observation rows of every world (launch dim world_count)."""
    world = wp.tid()
    t = target[world]
    Xb = body_q[world * body_count + robot_root]
    vb = body_qd[world * body_count + robot_root]
    heading = heading_of(wp.transform_get_rotation(Xb))
    lin = to_plane(wp.spatial_top(vb), heading)
    ang = to_plane(wp.spatial_bottom(vb), heading)

    row = wp.vector(t[0], t[1], t[2], lin[0], lin[1], lin[2], ang[0], ang[1], ang[2], length=9, dtype=float)
    for i in range(9):
        policy[world, i] = row[i]
        critic[world, i] = row[i]
    for j in range(JOINT_OBS):
        q = joint_q[world * coord_count + motor_coord[j]]
        qd = joint_qd[world * dof_count + motor_dof[j]]
        policy[world, 9 + j] = q
        critic[world, 9 + j] = q
        policy[world, 27 + j] = qd
        critic[world, 27 + j] = qd
    grip = joint_q[world * coord_count + motor_coord[JOINT_OBS]]
    opening = (grip - gripper_closed) / (gripper_open - gripper_closed)
    policy[world, 45] = opening
    critic[world, 45] = opening
    c = float(gripper_contact[world])
    policy[world, 46] = c
    critic[world, 46] = c

    qt = ref_obj_quat[world]
    Xo = body_q[world * body_count + object_body]
    qo = wp.transform_get_rotation(Xo)
    vo = body_qd[world * body_count + object_body]
    for i in range(4):
        critic[world, 47 + i] = qt[i]
        critic[world, 51 + i] = qo[i]
    for i in range(6):
        critic[world, 55 + i] = vo[i]

