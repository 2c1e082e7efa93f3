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
live count, read on the device) and scatters each row into its world's and robot's accumulators
with atomics; :func:`contact_finalize` runs per world and robot and turns the sums into the
result. Per-robot buffers are ``[world, robot, ...]`` (one robot per world today: the axis the
two-robot worlds use). :class:`Contact` is the stage: it owns both sets of buffers and zeroes the
sums before each pass.
"""

from __future__ import annotations

import warp as wp

__all__ = ["ROLE_GROUND", "ROLE_NONE", "ROLE_OBJECT", "ROLE_ROBOT", "Contact", "ContactResult", "ContactShapes",
           "ContactSums", "combine_robots", "contact_accumulate", "contact_finalize"]

# Shape roles (the world builder fills ``shape_role`` with these).
ROLE_NONE = 0
ROLE_GROUND = 1
ROLE_ROBOT = 2
ROLE_OBJECT = 3
_GROUND = wp.constant(ROLE_GROUND)
_ROBOT = wp.constant(ROLE_ROBOT)
_OBJECT = wp.constant(ROLE_OBJECT)


@wp.struct
class ContactShapes:
    """What each shape is (static tables over every world's shapes, global shape index)."""

    body: wp.array[wp.int32]  # [shape_count] global body of each shape, -1 for static
    world: wp.array[wp.int32]  # [shape_count]
    role: wp.array[wp.int32]  # [shape_count] ROLE_*
    robot: wp.array[wp.int32]  # [shape_count] robot slot within its world, -1
    robot_body: wp.array[wp.int32]  # [shape_count] index into its robot's bodies, -1
    gripper: wp.array[wp.int32]  # [shape_count] 1 for gripper shapes
    foot: wp.array[wp.int32]  # [shape_count] foot number, -1


@wp.struct
class ContactSums:
    """Per world and robot, accumulated over the contact rows (zeroed before each pass)."""

    force_total: wp.array2d[float]  # [world_count, robot_count] sum |f| of robot-object rows [N]
    force_point: wp.array2d[wp.vec3]  # sum |f| * midpoint [N m]
    body_force: wp.array3d[float]  # [world_count, robot_count, robot_body_count] [N]
    gripper_force: wp.array2d[float]  # gripper-object force f_ee [N]
    collision_force: wp.array2d[float]  # object vs non-gripper robot bodies [N]
    foot_force: wp.array3d[float]  # [world_count, robot_count, foot_count] foot-ground force [N]


@wp.struct
class ContactResult:
    """Per world and robot, the contact the chain, reward and terminations read."""

    point: wp.array2d[wp.vec3]  # [world_count, robot_count] force-weighted robot-object point [m]
    body: wp.array2d[wp.int32]  # robot body with the largest share, -1: none
    has_contact: wp.array2d[wp.int32]  # the robot touches the object
    gripper_contact: wp.array2d[wp.int32]  # f_ee > force_min
    collision: wp.array2d[wp.int32]  # a non-gripper robot body touches the object
    foot_contact: wp.array3d[wp.int32]  # [world_count, robot_count, foot_count] foot on the ground


@wp.kernel(enable_backward=False)
def contact_accumulate(
    contact_count: wp.array[wp.int32],  # [1] live rows (may exceed the capacity)
    contact_shape0: wp.array[wp.int32],  # [capacity] global shape index
    contact_shape1: wp.array[wp.int32],
    contact_point0: wp.array[wp.vec3],  # [capacity] on shape 0, its body frame [m]
    contact_point1: wp.array[wp.vec3],  # [capacity] on shape 1, its body frame [m]
    contact_force: wp.array[wp.spatial_vector],  # [capacity] on shape 0, world frame [N, N m]
    shapes: ContactShapes,
    body_q: wp.array[wp.transform],  # [body_count] world poses
    # output (accumulated; zero them first)
    sums: ContactSums,
):
    """Scatter one contact row into its world's robot/object and foot/ground sums."""
    tid = wp.tid()
    if tid >= wp.min(contact_count[0], contact_shape0.shape[0]):
        return
    s0 = contact_shape0[tid]
    s1 = contact_shape1[tid]
    if s0 < 0 or s1 < 0:
        return
    r0 = shapes.role[s0]
    r1 = shapes.role[s1]
    f = wp.spatial_top(contact_force[tid])
    mag = wp.length(f)
    if mag <= 0.0:
        return
    world = shapes.world[s0]
    if world < 0:
        world = shapes.world[s1]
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
        b0 = shapes.body[s0]
        if b0 >= 0:
            p0 = wp.transform_point(body_q[b0], p0)
        p1 = contact_point1[tid]
        b1 = shapes.body[s1]
        if b1 >= 0:
            p1 = wp.transform_point(body_q[b1], p1)
        p = 0.5 * (p0 + p1)
        robot = shapes.robot[robot_shape]
        wp.atomic_add(sums.force_total, world, robot, mag)
        wp.atomic_add(sums.force_point, world, robot, mag * p)
        rb = shapes.robot_body[robot_shape]
        if rb >= 0:
            wp.atomic_add(sums.body_force, world, robot, rb, mag)
        if shapes.gripper[robot_shape] != 0:
            wp.atomic_add(sums.gripper_force, world, robot, mag)
        else:
            wp.atomic_add(sums.collision_force, world, robot, mag)
        return

    foot_shape = int(-1)
    if r0 == _ROBOT and r1 == _GROUND:
        foot_shape = s0
    elif r1 == _ROBOT and r0 == _GROUND:
        foot_shape = s1
    if foot_shape >= 0:
        foot = shapes.foot[foot_shape]
        if foot >= 0:
            wp.atomic_add(sums.foot_force, world, shapes.robot[foot_shape], foot, mag)


@wp.kernel(enable_backward=False)
def contact_finalize(
    sums: ContactSums,
    force_min: float,  # [N] a contact below this does not count
    # output
    out: ContactResult,
):
    """Per world and robot: contact point, contacting body and the contact flags
    (launch dim (world_count, robot_count))."""
    world, robot = wp.tid()
    total = sums.force_total[world, robot]
    if total > force_min:
        out.point[world, robot] = sums.force_point[world, robot] / total
        out.has_contact[world, robot] = 1
        best = int(-1)
        best_f = float(0.0)
        for b in range(sums.body_force.shape[2]):
            if sums.body_force[world, robot, b] > best_f:
                best_f = sums.body_force[world, robot, b]
                best = b
        out.body[world, robot] = best
    else:
        out.point[world, robot] = wp.vec3(0.0, 0.0, 0.0)
        out.has_contact[world, robot] = 0
        out.body[world, robot] = -1
    out.gripper_contact[world, robot] = wp.where(sums.gripper_force[world, robot] > force_min, 1, 0)
    out.collision[world, robot] = wp.where(sums.collision_force[world, robot] > force_min, 1, 0)
    for k in range(sums.foot_force.shape[2]):
        out.foot_contact[world, robot, k] = wp.where(sums.foot_force[world, robot, k] > force_min, 1, 0)


@wp.kernel(enable_backward=False)
def combine_robots(
    gripper_contact: wp.array2d[wp.int32],  # [world_count, robot_count]
    collision_force: wp.array2d[float],  # [world_count, robot_count] [N]
    # output
    all_contact: wp.array[wp.int32],  # [world_count] 1: every robot's gripper holds the object
    collision_max: wp.array[float],  # [world_count] the largest robot's collision force [N]
):
    """A world's contact as its terminations read it when it holds several robots (dim world_count)."""
    world = wp.tid()
    c = int(1)
    f = float(0.0)
    for r in range(gripper_contact.shape[1]):
        c = wp.min(c, gripper_contact[world, r])
        f = wp.max(f, collision_force[world, r])
    all_contact[world] = c
    collision_max[world] = f


class Contact:
    """The contact stage: robot/object and foot/ground contact per world and robot.

    Args:
        world_count, robot_count: worlds and robots per world.
        robot_body_count, foot_count: bodies and feet per robot.
        shapes: the static shape tables.
        force_min: [N] a contact below this does not count.
    """

    def __init__(self, world_count: int, robot_count: int, robot_body_count: int, foot_count: int,
                 shapes: ContactShapes, force_min: float, device):
        W, R = world_count, robot_count
        z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        self.shapes, self.force_min, self.device, self.dim = shapes, float(force_min), device, (W, R)
        self.sums = ContactSums()
        self.sums.force_total, self.sums.force_point = z((W, R)), z((W, R), wp.vec3)
        self.sums.body_force = z((W, R, robot_body_count))
        self.sums.gripper_force, self.sums.collision_force = z((W, R)), z((W, R))
        self.sums.foot_force = z((W, R, foot_count))
        self.result = ContactResult()
        self.result.point, self.result.body = z((W, R), wp.vec3), z((W, R), wp.int32)
        self.result.has_contact, self.result.gripper_contact = z((W, R), wp.int32), z((W, R), wp.int32)
        self.result.collision, self.result.foot_contact = z((W, R), wp.int32), z((W, R, foot_count), wp.int32)

    def launch(self, contacts, contact_force, body_q):
        """This step's contact from Newton's ``contacts`` and the solver's ``CONTACT_F`` observable."""
        s = self.sums
        for a in (s.force_total, s.force_point, s.body_force, s.gripper_force, s.collision_force, s.foot_force):
            a.zero_()
        wp.launch(contact_accumulate, dim=contacts.rigid_contact_max, device=self.device, inputs=[
            contacts.rigid_contact_count, contacts.rigid_contact_shape0, contacts.rigid_contact_shape1,
            contacts.rigid_contact_point0, contacts.rigid_contact_point1, contact_force, self.shapes, body_q],
            outputs=[s])
        wp.launch(contact_finalize, dim=self.dim, device=self.device, inputs=[s, self.force_min],
                  outputs=[self.result])
