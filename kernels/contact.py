"""Contact detection: per-world robot/object contact from Newton's contact buffers.

Which force Newton reports: with MuJoCo-Warp's own collision detection, the solver's
``ObservableKind.CONTACT_F`` observable holds, per contact row, the spatial contact force
(linear first, world frame) that shape 1 exerts on **shape 0**, computed by MuJoCo-Warp's
``contact_force_fn`` from the constraint forces of the step (normal and friction together).
So a body resting on another reports its weight: a 2 kg box on the ground gives 19.62 N.
``rigid_contact_point0/1`` are on shape 0's / shape 1's surface, each in its body frame; the
contact point used here is their midpoint, as in Newton's ``SensorContact``. Rows inside the
detection gap carry zero force; the count may exceed the capacity and is clamped here.

Two passes. :func:`contact_accumulate` runs over the contact capacity (returning early past the
live count, read on the device) and scatters each row into its world's accumulators with
atomics; :func:`contact_finalize` runs per world and turns the sums into the result. The
accumulators must be zeroed before the first pass (``ContactBuffers.zero``).
"""

from __future__ import annotations

import warp as wp

__all__ = ["ROLE_GROUND", "ROLE_NONE", "ROLE_OBJECT", "ROLE_ROBOT", "contact_accumulate", "contact_finalize"]

# Shape roles (the world builder fills ``shape_role`` with these).
ROLE_NONE = 0
ROLE_GROUND = 1
ROLE_ROBOT = 2
ROLE_OBJECT = 3
_GROUND = wp.constant(ROLE_GROUND)
_ROBOT = wp.constant(ROLE_ROBOT)
_OBJECT = wp.constant(ROLE_OBJECT)


@wp.kernel(enable_backward=False)
def contact_accumulate(
    contact_count: wp.array[wp.int32],  # [1] live rows (may exceed the capacity)
    contact_shape0: wp.array[wp.int32],  # [capacity] global shape index
    contact_shape1: wp.array[wp.int32],
    contact_point0: wp.array[wp.vec3],  # [capacity] on shape 0, its body frame [m]
    contact_point1: wp.array[wp.vec3],  # [capacity] on shape 1, its body frame [m]
    contact_force: wp.array[wp.spatial_vector],  # [capacity] on shape 0, world frame [N, N m]
    shape_body: wp.array[wp.int32],  # [shape_count] global body of each shape, -1 for static
    shape_world: wp.array[wp.int32],  # [shape_count]
    shape_role: wp.array[wp.int32],  # [shape_count] ROLE_*
    shape_robot_body: wp.array[wp.int32],  # [shape_count] index into the robot's bodies, -1
    shape_gripper: wp.array[wp.int32],  # [shape_count] 1 for gripper shapes
    shape_foot: wp.array[wp.int32],  # [shape_count] foot number 0..3, -1
    body_q: wp.array[wp.transform],  # [body_count] world poses
    # output (accumulated; zero them first)
    force_total: wp.array[float],  # [world_count] sum |f| of robot-object rows [N]
    force_point: wp.array[wp.vec3],  # [world_count] sum |f| * midpoint [N m]
    body_force: wp.array2d[float],  # [world_count, robot_body_count] [N]
    gripper_force: wp.array[float],  # [world_count] gripper-object force [N]
    collision_force: wp.array[float],  # [world_count] object vs non-gripper robot bodies [N]
    foot_force: wp.array2d[float],  # [world_count, 4] foot-ground force [N]
):
    """Scatter one contact row into its world's robot/object and foot/ground sums."""
    tid = wp.tid()
    if tid >= wp.min(contact_count[0], contact_shape0.shape[0]):
        return
    s0 = contact_shape0[tid]
    s1 = contact_shape1[tid]
    if s0 < 0 or s1 < 0:
        return
    r0 = shape_role[s0]
    r1 = shape_role[s1]
    f = wp.spatial_top(contact_force[tid])
    mag = wp.length(f)
    if mag <= 0.0:
        return
    world = shape_world[s0]
    if world < 0:
        world = shape_world[s1]
    if world < 0:
        return

    robot_shape = int(-1)
    if r0 == _ROBOT and r1 == _OBJECT:
        robot_shape = s0
    elif r1 == _ROBOT and r0 == _OBJECT:
        robot_shape = s1
    if robot_shape >= 0:
        # the contact's midpoint, as Newton's SensorContact averages it
        p0 = contact_point0[tid]
        b0 = shape_body[s0]
        if b0 >= 0:
            p0 = wp.transform_point(body_q[b0], p0)
        p1 = contact_point1[tid]
        b1 = shape_body[s1]
        if b1 >= 0:
            p1 = wp.transform_point(body_q[b1], p1)
        p = 0.5 * (p0 + p1)
        wp.atomic_add(force_total, world, mag)
        wp.atomic_add(force_point, world, mag * p)
        rb = shape_robot_body[robot_shape]
        if rb >= 0:
            wp.atomic_add(body_force, world, rb, mag)
        if shape_gripper[robot_shape] != 0:
            wp.atomic_add(gripper_force, world, mag)
        else:
            wp.atomic_add(collision_force, world, mag)
        return

    foot = int(-1)
    if r0 == _ROBOT and r1 == _GROUND:
        foot = shape_foot[s0]
    elif r1 == _ROBOT and r0 == _GROUND:
        foot = shape_foot[s1]
    if foot >= 0:
        wp.atomic_add(foot_force, world, foot, mag)


@wp.kernel(enable_backward=False)
def contact_finalize(
    force_total: wp.array[float],
    force_point: wp.array[wp.vec3],
    body_force: wp.array2d[float],
    gripper_force: wp.array[float],
    collision_force: wp.array[float],
    foot_force: wp.array2d[float],
    force_min: float,  # [N] a contact below this does not count
    # output
    contact_point: wp.array[wp.vec3],  # [world_count] force-weighted robot-object point [m]
    contact_body: wp.array[wp.int32],  # [world_count] robot body with the largest share, -1: none
    has_contact: wp.array[wp.int32],  # [world_count] robot touches the object
    gripper_contact: wp.array[wp.int32],  # [world_count] f_ee > force_min
    collision: wp.array[wp.int32],  # [world_count] a non-gripper robot body touches the object
    foot_contact: wp.array2d[wp.int32],  # [world_count, 4] foot on the ground
):
    """Per world: contact point, contacting body and the contact flags."""
    world = wp.tid()
    total = force_total[world]
    if total > force_min:
        contact_point[world] = force_point[world] / total
        has_contact[world] = 1
        best = int(-1)
        best_f = float(0.0)
        for b in range(body_force.shape[1]):
            if body_force[world, b] > best_f:
                best_f = body_force[world, b]
                best = b
        contact_body[world] = best
    else:
        contact_point[world] = wp.vec3(0.0, 0.0, 0.0)
        has_contact[world] = 0
        contact_body[world] = -1
    gripper_contact[world] = wp.where(gripper_force[world] > force_min, 1, 0)
    collision[world] = wp.where(collision_force[world] > force_min, 1, 0)
    for k in range(foot_force.shape[1]):
        foot_contact[world, k] = wp.where(foot_force[world, k] > force_min, 1, 0)
