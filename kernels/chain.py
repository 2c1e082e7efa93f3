"""Interaction Chains: the robot's, built from contact, and the human reference's, looked up.

Robot chain (per world): when the robot touches the object, the chain runs
object root -> contact point -> the keypoints on the kinematic path from the contacting body
to the base (a static table, ``body_path`` [robot_body_count, 4]). Node positions are world
positions; segment directions (unit vectors from node i to node i+1) are expressed in the
object-plane frame. Without contact the chain is empty: ``node_count`` 0, every node and
direction zero.

Human chain (per world): the reference clip's nodes and directions at the world's
(clip, frame), from the reference bank uploaded once. The bank is in the demonstration's own
coordinates; each world carries an alignment ``(dx, dy, dyaw)`` that maps them onto the
world (the object-plane directions need none: they are invariant to it).
"""

from __future__ import annotations

import warp as wp

from .geometry import heading_of, quat_from_yaw, rotate_z, to_plane

__all__ = ["keypoint_positions", "reference_lookup", "robot_chain"]

MAX_NODES = 6
"""Longest chain in nodes: object root, contact, and up to 4 keypoints."""


@wp.kernel(enable_backward=False)
def keypoint_positions(
    body_q: wp.array[wp.transform],  # [world_count * body_count]
    body_count: int,  # bodies per world
    keypoint_body: wp.array[wp.int32],  # [keypoint_count] world-local body
    keypoint_offset: wp.array[wp.vec3],  # [keypoint_count] point in that body's frame [m]
    # output
    keypoints: wp.array2d[wp.vec3],  # [world_count, keypoint_count] world positions [m]
):
    """World position of every keypoint in every world; launch dim (world_count, keypoint_count)."""
    world, k = wp.tid()
    X = body_q[world * body_count + keypoint_body[k]]
    keypoints[world, k] = wp.transform_point(X, keypoint_offset[k])


@wp.kernel(enable_backward=False)
def robot_chain(
    body_q: wp.array[wp.transform],
    body_count: int,
    object_body: int,  # world-local object body
    keypoints: wp.array2d[wp.vec3],  # [world_count, keypoint_count] from keypoint_positions
    body_path: wp.array2d[wp.int32],  # [robot_body_count, 4] keypoints outward to the base, -1 pad
    has_contact: wp.array[wp.int32],  # [world_count]
    contact_body: wp.array[wp.int32],  # [world_count] index into the robot bodies
    contact_point: wp.array[wp.vec3],  # [world_count] [m]
    # output
    nodes: wp.array2d[wp.vec3],  # [world_count, MAX_NODES] world positions [m]
    dirs: wp.array2d[wp.vec3],  # [world_count, MAX_NODES - 1] unit, object-plane frame
    node_count: wp.array[wp.int32],  # [world_count] 0 when there is no contact
):
    """Build each world's robot chain from its contact (launch dim world_count)."""
    world = wp.tid()
    max_nodes = nodes.shape[1]
    for i in range(max_nodes):
        nodes[world, i] = wp.vec3(0.0, 0.0, 0.0)
    for i in range(max_nodes - 1):
        dirs[world, i] = wp.vec3(0.0, 0.0, 0.0)
    body = contact_body[world]
    if has_contact[world] == 0 or body < 0:
        node_count[world] = 0
        return
    X = body_q[world * body_count + object_body]
    heading = heading_of(wp.transform_get_rotation(X))
    nodes[world, 0] = wp.transform_get_translation(X)
    nodes[world, 1] = contact_point[world]
    n = int(2)
    for j in range(body_path.shape[1]):
        k = body_path[body, j]
        if k >= 0 and n < max_nodes:
            nodes[world, n] = keypoints[world, k]
            n += 1
    node_count[world] = n
    for i in range(n - 1):
        d = nodes[world, i + 1] - nodes[world, i]
        length = wp.length(d)
        if length > 1.0e-9:
            dirs[world, i] = to_plane(d / length, heading)


@wp.func
def _align_point(p: wp.vec3, align: wp.vec3) -> wp.vec3:
    return rotate_z(p, align[2]) + wp.vec3(align[0], align[1], 0.0)


@wp.kernel(enable_backward=False)
def reference_lookup(
    clip_start: wp.array[wp.int32],  # [clip_count] first bank frame of each clip
    clip_length: wp.array[wp.int32],  # [clip_count]
    bank_obj_pos: wp.array[wp.vec3],  # [frame_count] demonstration coordinates [m]
    bank_obj_quat: wp.array[wp.quat],  # [frame_count] xyzw
    bank_obj_lin_vel: wp.array[wp.vec3],  # [frame_count] world [m/s]
    bank_obj_ang_vel: wp.array[wp.vec3],  # [frame_count] world [rad/s]
    bank_target_vel: wp.array[wp.vec3],  # [frame_count] (vx, vy, yaw rate), object-plane frame
    bank_chain_nodes: wp.array2d[wp.vec3],  # [frame_count, 6] [m]
    bank_chain_dirs: wp.array2d[wp.vec3],  # [frame_count, 5] unit, object-plane frame
    bank_hand_pos: wp.array[wp.vec3],  # [frame_count] [m]
    bank_pelvis_pos: wp.array[wp.vec3],  # [frame_count] [m]
    bank_pelvis_heading: wp.array[float],  # [frame_count] [rad]
    bank_ig_agent: wp.array2d[wp.vec3],  # [frame_count, 5] [m]
    bank_contact: wp.array[float],  # [frame_count] active hand in contact, 0/1
    bank_ig_scale: wp.array[float],  # [clip_count] demonstrator body scale [m]
    clip: wp.array[wp.int32],  # [world_count] the world's clip
    frame: wp.array[wp.int32],  # [world_count] frame within the clip (clamped to its end)
    align: wp.array[wp.vec3],  # [world_count] (dx, dy, dyaw): demonstration -> world
    # output
    ref_obj_pos: wp.array[wp.vec3],  # [world_count] world [m]
    ref_obj_quat: wp.array[wp.quat],
    ref_obj_lin_vel: wp.array[wp.vec3],
    ref_obj_ang_vel: wp.array[wp.vec3],
    ref_target_vel: wp.array[wp.vec3],  # (vx, vy, yaw rate) in the reference object-plane frame
    ref_nodes: wp.array2d[wp.vec3],  # [world_count, 6] world [m]
    ref_dirs: wp.array2d[wp.vec3],  # [world_count, 5] object-plane frame
    ref_hand_pos: wp.array[wp.vec3],  # world [m]
    ref_hand_local: wp.array[wp.vec3],  # hand in the demonstrator-plane frame [m]
    ref_ig_agent: wp.array2d[wp.vec3],  # [world_count, 5] world [m]
    ref_contact: wp.array[float],
    ref_ig_scale: wp.array[float],
):
    """The reference state of every world at its (clip, frame), aligned onto the world."""
    world = wp.tid()
    c = clip[world]
    f = wp.clamp(frame[world], 0, clip_length[c] - 1)
    g = clip_start[c] + f
    a = align[world]
    ref_obj_pos[world] = _align_point(bank_obj_pos[g], a)
    ref_obj_quat[world] = wp.mul(quat_from_yaw(a[2]), bank_obj_quat[g])
    ref_obj_lin_vel[world] = rotate_z(bank_obj_lin_vel[g], a[2])
    ref_obj_ang_vel[world] = rotate_z(bank_obj_ang_vel[g], a[2])
    ref_target_vel[world] = bank_target_vel[g]
    for i in range(ref_nodes.shape[1]):
        ref_nodes[world, i] = _align_point(bank_chain_nodes[g, i], a)
    for i in range(ref_dirs.shape[1]):
        ref_dirs[world, i] = bank_chain_dirs[g, i]
    hand = bank_hand_pos[g]
    ref_hand_pos[world] = _align_point(hand, a)
    pelvis = bank_pelvis_pos[g]
    rel = hand - wp.vec3(pelvis[0], pelvis[1], 0.0)
    ref_hand_local[world] = to_plane(rel, bank_pelvis_heading[g])
    for i in range(ref_ig_agent.shape[1]):
        ref_ig_agent[world, i] = _align_point(bank_ig_agent[g, i], a)
    ref_contact[world] = bank_contact[g]
    ref_ig_scale[world] = bank_ig_scale[c]
