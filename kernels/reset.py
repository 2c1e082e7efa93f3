"""Resets of masked worlds, on the device: episode sampling, object placement, arm IK, state.

Everything here takes a boolean world mask and leaves unmasked worlds untouched, so a step
that resets its finished worlds stays one capturable sequence of launches.

Placement follows the paper's reset: the robot stands at its world origin (random height);
the object is placed at the pose the demonstration gives relative to the demonstrator's
root at the clip's start frame. Since the robot's body is much longer than a person's and its
arm differs, that pose is retargeted by one radial shift (about the robot's shoulder) that puts
the grasp point at the arm's comfortable reach, keeping the direction and relative yaw from the
demonstration. The shift defines the world's alignment (demonstration -> world) used for the
reference track; position and yaw noise then move the actual object away from it. Clips of
another category's object (the trash cart on chair clips; ``PlaceParams.aim_along_grasp``) were
re-anchored on this object's grasp when the environment loaded them
(``robotmover.demos.processing.regrasp_bank``); for them the shift puts the grasp at the reach
straight ahead along its approach axis instead, since the demonstrator's stance fits the
demonstrated grasp, not this one.

The arm IK is generated per arm joint count (:func:`arm_ik_kernel`): its matrices are sized
at compile time from the robot layout, not fixed to Spot's six joints. :class:`Reset` is the
stage. (No ``from __future__ import annotations`` here: Warp resolves the generated kernel's
annotations, which name local types, when it defines them.)
"""

import functools

import numpy as np
import warp as wp

from .geometry import heading_of, quat_from_yaw, rotate_z
from .reference import BankArrays

__all__ = [
    "ArmChain",
    "IkParams",
    "ObjectDraw",
    "PlaceParams",
    "Placement",
    "Reset",
    "ResetPose",
    "ResetRobots",
    "RobotPlaceParams",
    "arm_ik_kernel",
    "place_episodes",
    "place_robots",
    "randomize_objects",
    "sample_episodes",
    "write_reset_state",
    "write_robot_state",
]


@wp.kernel(enable_backward=False)
def sample_episodes(
    mask: wp.array[wp.bool],  # [world_count] worlds to reset
    seed: int,
    rng_counter: wp.array[wp.int32],  # [world_count] resets so far, advanced here
    clip_length: wp.array[wp.int32],  # [clip_count]
    clip_pool: wp.array[wp.int32],  # [pool] the clips episodes are drawn from (the training split)
    min_frames: int,  # an episode starts at least this many frames before its clip's end
    # output
    clip: wp.array[wp.int32],
    frame: wp.array[wp.int32],
):
    """Draw a clip of the pool and a start frame for each masked world (launch dim world_count)."""
    world = wp.tid()
    if not mask[world]:
        return
    n = rng_counter[world]
    rng_counter[world] = n + 1
    state = wp.rand_init(seed, world + mask.shape[0] * n)
    c = clip_pool[wp.randi(state, 0, clip_pool.shape[0])]
    clip[world] = c
    last = wp.max(clip_length[c] - min_frames, 1)
    frame[world] = wp.randi(state, 0, last)


@wp.struct
class PlaceParams:
    grasp_pos: wp.vec3  # grasped material centre, object frame [m]
    grasp_quat: wp.quat  # gripper frame at the grasp, object frame (its x axis: the approach)
    aim_along_grasp: wp.array[wp.int32]  # [clip_count] 1: the grasp goes straight ahead along its approach
    shoulder_xy: wp.vec3  # the robot's shoulder in its plane frame (z ignored) [m]
    reach: float  # horizontal shoulder-to-grasp distance after retargeting [m]
    pos_noise: float  # object xy noise, uniform +-[m]
    yaw_noise: float  # object yaw noise, uniform +-[rad]
    stand_height: float  # [m]
    height_noise: float  # base height noise, uniform +-[m]


@wp.struct
class Placement:
    """Each world's placement at its last reset."""

    align: wp.array[wp.vec3]  # [world_count] (dx, dy, dyaw) demonstration -> world
    object_pos: wp.array[wp.vec3]  # [world_count] actual (noisy) object root
    object_quat: wp.array[wp.quat]
    base_height: wp.array[float]  # [world_count] [m]


@wp.kernel(enable_backward=False)
def place_episodes(
    mask: wp.array[wp.bool],
    seed: int,
    rng_counter: wp.array[wp.int32],  # read only: sample_episodes advanced it
    clip: wp.array[wp.int32],
    frame: wp.array[wp.int32],
    bank: BankArrays,
    params: PlaceParams,
    # output
    out: Placement,
):
    """Place each masked world's object and base from its clip's start frame."""
    world = wp.tid()
    if not mask[world]:
        return
    g = bank.clip_start[clip[world]] + frame[world]
    psi_p = bank.pelvis_heading[g]
    pel = bank.pelvis_pos[g]
    dyaw = -psi_p
    d = -rotate_z(wp.vec3(pel[0], pel[1], 0.0), dyaw)
    q_w = wp.mul(quat_from_yaw(dyaw), bank.obj_quat[g])
    p_w = rotate_z(bank.obj_pos[g], dyaw) + d
    grasp_w = p_w + wp.quat_rotate(q_w, params.grasp_pos)
    rel = wp.vec3(grasp_w[0] - params.shoulder_xy[0], grasp_w[1] - params.shoulder_xy[1], 0.0)
    dist = wp.length(rel)
    u = wp.vec3(1.0, 0.0, 0.0)
    if dist > 1.0e-6:
        u = rel / dist
    shift = u * (params.reach - dist)
    if params.aim_along_grasp[clip[world]] != 0:
        # a clip of another object held by this one's grasp (robotmover.demos.processing.regrasp_bank):
        # the demonstrator's stance fits the demonstrated grasp, not this one (a person beside a chair
        # holds its backrest; a forward pinch on a cart's handle is reached from behind it), so the
        # grasp goes to the reach straight ahead along its approach axis, keeping the object's yaw
        a = wp.quat_rotate(wp.mul(q_w, params.grasp_quat), wp.vec3(1.0, 0.0, 0.0))
        a_len = wp.length(wp.vec3(a[0], a[1], 0.0))
        if a_len > 0.1:
            target = wp.vec3(params.shoulder_xy[0] + params.reach * a[0] / a_len,
                             params.shoulder_xy[1] + params.reach * a[1] / a_len, 0.0)
            shift = wp.vec3(target[0] - grasp_w[0], target[1] - grasp_w[1], 0.0)
    out.align[world] = wp.vec3(d[0] + shift[0], d[1] + shift[1], dyaw)

    state = wp.rand_init(seed + 7919, world + mask.shape[0] * rng_counter[world])
    nx = wp.randf(state, -params.pos_noise, params.pos_noise)
    ny = wp.randf(state, -params.pos_noise, params.pos_noise)
    nyaw = wp.randf(state, -params.yaw_noise, params.yaw_noise)
    out.object_pos[world] = p_w + shift + wp.vec3(nx, ny, 0.0)
    out.object_quat[world] = wp.mul(quat_from_yaw(nyaw), q_w)
    out.base_height[world] = params.stand_height + wp.randf(state, -params.height_noise, params.height_noise)


@wp.struct
class ArmChain:
    """The arm as a serial chain off the base (static; one row per arm joint)."""

    base_x_offset: wp.transform  # fixed transform of the arm's base body from the root (identity for Spot)
    joint_X_p: wp.array[wp.transform]  # [joint_count] parent anchor frames
    joint_X_c: wp.array[wp.transform]  # [joint_count] child anchor frames
    joint_axis: wp.array[wp.vec3]  # [joint_count] rotation axes in the anchor frame
    lower: wp.array[float]  # [joint_count] joint limits [rad]
    upper: wp.array[float]
    shoulder: wp.vec3  # arm shoulder in the base frame [m]
    tool: wp.vec3  # jaw point in the gripper body frame [m]


@wp.struct
class IkParams:
    grasp_jaw: wp.vec3  # jaw point at the grasp, object frame [m]
    grasp_quat: wp.quat  # gripper frame at the grasp, object frame
    iterations: int
    rot_weight: float  # [m/rad] orientation error weight against position error
    damping: float  # Levenberg-Marquardt damping


@functools.cache
def arm_ik_kernel(joint_count: int):
    """The damped-least-squares grasp IK for an arm of ``joint_count`` joints (one kernel per count)."""
    n = joint_count
    vecn = wp.types.vector(length=n, dtype=float)
    matn = wp.types.matrix(shape=(n, n), dtype=float)
    jac = wp.types.matrix(shape=(6, n), dtype=float)
    frames = wp.types.matrix(shape=(n, 6), dtype=float)
    vec6 = wp.types.vector(length=6, dtype=float)

    @wp.func
    def cholesky_solve(A: matn, b: vecn) -> vecn:
        """Solve A x = b for a symmetric positive-definite A."""
        L = matn()
        for i in range(n):
            for j in range(i + 1):
                s = A[i, j]
                for k in range(j):
                    s -= L[i, k] * L[j, k]
                if i == j:
                    L[i, j] = wp.sqrt(wp.max(s, 1.0e-12))
                else:
                    L[i, j] = s / L[j, j]
        y = vecn()
        for i in range(n):
            s = b[i]
            for k in range(i):
                s -= L[i, k] * y[k]
            y[i] = s / L[i, i]
        x = vecn()
        for ii in range(n):
            i = n - 1 - ii
            s = y[i]
            for k in range(i + 1, n):
                s -= L[k, i] * x[k]
            x[i] = s / L[i, i]
        return x

    @wp.func
    def arm_fk(X_base: wp.transform, q: vecn, arm: ArmChain):
        """Gripper body pose, tool point and every joint's world axis and anchor."""
        X = X_base
        axes = frames()  # row i: world axis of joint i (first 3 columns), anchor (last 3)
        for i in range(n):
            X_anchor = wp.transform_multiply(X, arm.joint_X_p[i])
            a = wp.transform_vector(X_anchor, arm.joint_axis[i])
            o = wp.transform_get_translation(X_anchor)
            for k in range(3):
                axes[i, k] = a[k]
                axes[i, 3 + k] = o[k]
            X_j = wp.transform(wp.vec3(0.0, 0.0, 0.0), wp.quat_from_axis_angle(arm.joint_axis[i], q[i]))
            X = wp.transform_multiply(wp.transform_multiply(X_anchor, X_j), wp.transform_inverse(arm.joint_X_c[i]))
        return X, wp.transform_point(X, arm.tool), axes

    @wp.kernel(enable_backward=False, module="unique")
    def arm_ik(
        mask: wp.array[wp.bool],
        base_height: wp.array[float],  # [world_count] base at (0, 0, h), yaw 0
        object_pos: wp.array[wp.vec3],
        object_quat: wp.array[wp.quat],
        arm: ArmChain,
        params: IkParams,
        q_init: wp.array2d[float],  # [world_count, joint_count] start of the iteration: a straight-ahead grasp
        # output
        q_arm: wp.array2d[float],  # [world_count, joint_count]
        residual: wp.array[float],  # [world_count] final jaw position error [m]
    ):
        """Arm joint angles that put the jaw point on the grasp with the grasp's orientation.

        Damped least squares on the arm joints (position and weighted orientation error, analytic
        revolute Jacobian), clamped to the joint limits each iteration. The first arm joint must
        turn about the base's vertical (Spot's sh0).
        """
        world = wp.tid()
        if not mask[world]:
            return
        X_base = wp.transform_multiply(
            wp.transform(wp.vec3(0.0, 0.0, base_height[world]), wp.quat_identity()), arm.base_x_offset)
        qo = object_quat[world]
        target_p = object_pos[world] + wp.quat_rotate(qo, params.grasp_jaw)
        target_q = wp.mul(qo, params.grasp_quat)
        q = vecn()
        for i in range(n):
            q[i] = q_init[world, i]
        # the start solves a grasp straight ahead; turning the first (vertical) joint toward the
        # target's azimuth brings it close for grasps to the side
        rel = target_p - wp.transform_point(X_base, arm.shoulder)
        q[0] = wp.clamp(q[0] + wp.atan2(rel[1], rel[0]), arm.lower[0], arm.upper[0])
        for it in range(params.iterations):
            X, p, axes = arm_fk(X_base, q, arm)
            ep = target_p - p
            dq = wp.mul(target_q, wp.quat_inverse(wp.transform_get_rotation(X)))
            if dq[3] < 0.0:
                dq = -dq
            er = 2.0 * wp.vec3(dq[0], dq[1], dq[2]) * params.rot_weight
            e = vec6(ep[0], ep[1], ep[2], er[0], er[1], er[2])
            J = jac()
            for i in range(n):
                a = wp.vec3(axes[i, 0], axes[i, 1], axes[i, 2])
                o = wp.vec3(axes[i, 3], axes[i, 4], axes[i, 5])
                lin = wp.cross(a, p - o)
                for k in range(3):
                    J[k, i] = lin[k]
                    J[3 + k, i] = a[k] * params.rot_weight
            JtJ = wp.transpose(J) * J
            for i in range(n):
                JtJ[i, i] = JtJ[i, i] + params.damping
            step = cholesky_solve(JtJ, wp.transpose(J) * e)
            for i in range(n):
                q[i] = wp.clamp(q[i] + step[i], arm.lower[i], arm.upper[i])
        X, p, axes = arm_fk(X_base, q, arm)
        residual[world] = wp.length(target_p - p)
        for i in range(n):
            q_arm[world, i] = q[i]

    return arm_ik


@wp.struct
class ResetPose:
    """Where a reset writes the robot and the object (static)."""

    coord_count: int
    dof_count: int
    root_coord: int
    object_coord: int
    motor_coord: wp.array[wp.int32]  # [motor_count] world-local coordinate of each motor; -1: welded (legs only)
    home: wp.array[float]  # [motor_count] home targets (legs home, arm stowed, gripper closed)
    arm_motor: wp.array[wp.int32]  # [arm_joint_count] the arm's motors, shoulder first
    gripper_motor: int
    finger_start: float  # the finger's angle at reset [rad]: touching the material (grasped start), open (open start)
    finger_nominal: float  # the finger's zero-action servo target [rad]: the holding squeeze (grasped), half-closed (open)
    default_q: wp.array[float]  # [coord_count] the model's default coordinates (wheels etc.)


@wp.func
def write_motor_pose(
    pose: ResetPose,
    world: int,
    c0: int,  # the world's (or robot's) first coordinate
    q_arm: wp.array2d[float],
    joint_q: wp.array[float],
    joint_target_q: wp.array[float],
    nominal: wp.array2d[float],
):
    """One robot's motors at reset: legs home, the arm at its reset angles (on the grasp, or at the open
    start's standoff), the finger at its start angle with its zero-action servo target; the
    zero-action targets alike."""
    for m in range(pose.motor_coord.shape[0]):
        nominal[world, m] = pose.home[m]
        c = pose.motor_coord[m]
        if c >= 0:  # a welded motor (-1) has no coordinate: it is at home by construction
            joint_target_q[c0 + c] = pose.home[m]
            joint_q[c0 + c] = pose.home[m]
    for i in range(pose.arm_motor.shape[0]):
        m = pose.arm_motor[i]
        nominal[world, m] = q_arm[world, i]
        joint_target_q[c0 + pose.motor_coord[m]] = q_arm[world, i]
        joint_q[c0 + pose.motor_coord[m]] = q_arm[world, i]
    g = c0 + pose.motor_coord[pose.gripper_motor]
    joint_q[g] = pose.finger_start
    nominal[world, pose.gripper_motor] = pose.finger_nominal
    joint_target_q[g] = pose.finger_nominal


@wp.kernel(enable_backward=False)
def write_reset_state(
    mask: wp.array[wp.bool],
    pose: ResetPose,
    place: Placement,
    q_arm: wp.array2d[float],  # [world_count, arm_joint_count]
    # output
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    joint_target_q: wp.array[float],
    nominal: wp.array2d[float],  # [world_count, motor_count] zero-action targets
):
    """Write a masked world's reset pose: base, home legs, grasping arm, object (dim world_count)."""
    world = wp.tid()
    if not mask[world]:
        return
    c0 = world * pose.coord_count
    for i in range(pose.coord_count):
        joint_q[c0 + i] = pose.default_q[i]
        joint_target_q[c0 + i] = pose.default_q[i]
    for i in range(pose.dof_count):
        joint_qd[world * pose.dof_count + i] = 0.0
    root = c0 + pose.root_coord
    joint_q[root + 0] = 0.0
    joint_q[root + 1] = 0.0
    joint_q[root + 2] = place.base_height[world]
    for i in range(3):
        joint_q[root + 3 + i] = 0.0
    joint_q[root + 6] = 1.0
    write_motor_pose(pose, world, c0, q_arm, joint_q, joint_target_q, nominal)
    p = place.object_pos[world]
    q = place.object_quat[world]
    for i in range(3):
        joint_q[c0 + pose.object_coord + i] = p[i]
    for i in range(4):
        joint_q[c0 + pose.object_coord + 3 + i] = q[i]


@wp.struct
class ObjectDraw:
    """What a reset draws for the object, and where it lands in the model (static)."""

    body_count: int
    shape_count: int
    object_body: int
    shape_first: int  # world-local range of the object's body shapes (wheels excluded)
    shape_end: int
    nominal_mass: float  # [kg]
    nominal_inertia: wp.mat33  # [kg m^2]
    mass_scale_lo: float
    mass_scale_hi: float
    friction_lo: float
    friction_hi: float


@wp.kernel(enable_backward=False)
def randomize_objects(
    mask: wp.array[wp.bool],
    seed: int,
    rng_counter: wp.array[wp.int32],
    draw: ObjectDraw,
    # output
    body_mass: wp.array[float],
    body_inv_mass: wp.array[float],
    body_inertia: wp.array[wp.mat33],
    body_inv_inertia: wp.array[wp.mat33],
    shape_mu: wp.array[float],
    mass_out: wp.array[float],  # [world_count] drawn mass (for logging and tests)
    friction_out: wp.array[float],
):
    """Draw a masked world's object mass (inertia scaled alike) and friction (dim world_count)."""
    world = wp.tid()
    if not mask[world]:
        return
    state = wp.rand_init(seed + 104729, world + mask.shape[0] * rng_counter[world])
    s = wp.randf(state, draw.mass_scale_lo, draw.mass_scale_hi)
    mu = wp.randf(state, draw.friction_lo, draw.friction_hi)
    b = world * draw.body_count + draw.object_body
    m = draw.nominal_mass * s
    body_mass[b] = m
    body_inv_mass[b] = 1.0 / m
    inertia = draw.nominal_inertia * s
    body_inertia[b] = inertia
    body_inv_inertia[b] = wp.inverse(inertia)
    for k in range(draw.shape_first, draw.shape_end):
        shape_mu[world * draw.shape_count + k] = mu
    mass_out[world] = m
    friction_out[world] = mu


@wp.struct
class RobotPlaceParams:
    """Where one robot of a two-robot world grasps and stands (static, one per robot slot)."""

    grasp_pos: wp.vec3  # the object's grasp, object frame [m]; a robot's grasp slides along y from it
    grasp_jaw: wp.vec3  # the jaw point at that grasp, object frame [m]
    shoulder_xy: wp.vec3  # the robot's shoulder in its base frame (z ignored) [m]
    reach: float  # horizontal shoulder-to-grasp distance [m]
    side: float  # +1: this robot takes the object's +y half (the left hand), -1 the -y half (the right)
    y_min: float  # |grasp y| at least this [m] (half the smallest spacing of the two grasps)
    y_max: float  # |grasp y| at most this [m] (the grasped edge's half length less a margin)
    splay: float  # the robot's yaw away from the other robot [rad]


@wp.kernel(enable_backward=False)
def place_robots(
    mask: wp.array[wp.bool],
    clip: wp.array[wp.int32],
    frame: wp.array[wp.int32],
    bank: BankArrays,  # the object's reference (any arm's bank: the object fields are shared)
    hand_pos: wp.array[wp.vec3],  # [frame_count] this robot's arm's hand, demonstration coordinates [m]
    align: wp.array[wp.vec3],  # [world_count] (dx, dy, dyaw) demonstration -> world (place_episodes)
    object_pos: wp.array[wp.vec3],  # [world_count] the placed (noisy) object
    object_quat: wp.array[wp.quat],
    params: RobotPlaceParams,
    # output
    base_pose: wp.array[wp.vec3],  # [world_count] this robot's base (x, y, yaw), world [m, m, rad]
    ik_object_pos: wp.array[wp.vec3],  # [world_count] the object pose the reset IK takes, base frame
    ik_object_quat: wp.array[wp.quat],
    grasp_y: wp.array[float],  # [world_count] the grasp's y along the edge, object frame [m]
):
    """Place one robot of each masked world from its arm's hand at the clip's start frame.

    The grasp is the object's own, slid along the grasped edge (object y) to where the demonstrator's
    hand is, clamped to ``side * [y_min, y_max]``; the robot turns by ``-side * splay`` away from the
    other robot and stands where that grasp is straight ahead of its shoulder at ``reach``, in the
    reference object's plane frame. The arm IK (written for a grasp of the object's own) is handed an
    object pose moved so that its grasp lands on this robot's (same jaw, turned by the robot's yaw).
    """
    world = wp.tid()
    if not mask[world]:
        return
    g = bank.clip_start[clip[world]] + frame[world]
    pd = bank.obj_pos[g]
    qd = bank.obj_quat[g]
    h = wp.quat_rotate_inv(qd, hand_pos[g] - pd)
    y = params.side * wp.clamp(params.side * h[1], params.y_min, params.y_max)
    grasp_y[world] = y
    a = align[world]
    p_ref = rotate_z(pd, a[2]) + wp.vec3(a[0], a[1], 0.0)
    psi_ref = heading_of(wp.mul(quat_from_yaw(a[2]), qd))
    yaw_r = -params.side * params.splay
    grasp = wp.vec3(params.grasp_pos[0], y, params.grasp_pos[2])
    ahead = rotate_z(wp.vec3(params.shoulder_xy[0] + params.reach, params.shoulder_xy[1], 0.0), yaw_r)
    b = wp.vec3(p_ref[0], p_ref[1], 0.0) + rotate_z(wp.vec3(grasp[0] - ahead[0], grasp[1] - ahead[1], 0.0), psi_ref)
    yaw = psi_ref + yaw_r
    base_pose[world] = wp.vec3(b[0], b[1], yaw)
    rel_p = rotate_z(object_pos[world] - b, -yaw)
    rel_q = wp.mul(quat_from_yaw(-yaw), object_quat[world])
    e_q = wp.mul(rel_q, quat_from_yaw(yaw_r))
    jaw = grasp + rotate_z(params.grasp_jaw - params.grasp_pos, yaw_r)
    ik_object_quat[world] = e_q
    ik_object_pos[world] = rel_p + wp.quat_rotate(rel_q, jaw) - wp.quat_rotate(e_q, params.grasp_jaw)


@wp.kernel(enable_backward=False)
def write_robot_state(
    mask: wp.array[wp.bool],
    pose: ResetPose,  # this robot's coordinates and motors
    base_pose: wp.array[wp.vec3],  # [world_count] (x, y, yaw) of its base [m, m, rad]
    base_height: wp.array[float],  # [world_count] [m]
    q_arm: wp.array2d[float],  # [world_count, arm_joint_count]
    # output
    joint_q: wp.array[float],
    joint_target_q: wp.array[float],
    nominal: wp.array2d[float],  # [world_count, motor_count] this robot's zero-action targets
):
    """Write one robot of a masked world: its base pose, home legs, grasping arm, closed finger (after
    :func:`write_reset_state` wrote the world's defaults and the object)."""
    world = wp.tid()
    if not mask[world]:
        return
    c0 = world * pose.coord_count
    root = c0 + pose.root_coord
    bp = base_pose[world]
    q = quat_from_yaw(bp[2])
    joint_q[root + 0] = bp[0]
    joint_q[root + 1] = bp[1]
    joint_q[root + 2] = base_height[world]
    for i in range(4):
        joint_q[root + 3 + i] = q[i]
    write_motor_pose(pose, world, c0, q_arm, joint_q, joint_target_q, nominal)


def nominal_grasp(arm: ArmChain, ik: IkParams, *, first_guess, base_height: float, object_pos, starts: int = 64,
                  device) -> tuple[np.ndarray, float]:
    """Arm angles for the nominal grasp (the object, unrotated, at ``object_pos``), found once by a
    multi-start search: ``first_guess``, then random angles inside the limits. Returns the best
    solution and its jaw position error [m]."""
    lo, hi = arm.lower.numpy(), arm.upper.numpy()
    n = len(lo)
    guesses = np.random.default_rng(0).uniform(lo, hi, size=(starts, n)).astype(np.float32)
    guesses[0] = first_guess
    q_out = wp.zeros((starts, n), dtype=float, device=device)
    res = wp.zeros(starts, dtype=float, device=device)
    wp.launch(arm_ik_kernel(n), dim=starts, device=device, inputs=[
        wp.full(starts, True, dtype=wp.bool, device=device), wp.full(starts, base_height, dtype=float, device=device),
        wp.array(np.tile(np.asarray(object_pos, dtype=np.float32), (starts, 1)), dtype=wp.vec3, device=device),
        wp.array(np.tile([0, 0, 0, 1.0], (starts, 1)).astype(np.float32), dtype=wp.quat, device=device),
        arm, ik, wp.array(guesses, dtype=float, device=device)], outputs=[q_out, res])
    res_np = res.numpy()
    best = int(np.argmin(res_np))
    return q_out.numpy()[best], float(res_np[best])


class Reset:
    """The reset stage: draws, places, solves the arm and writes the state of the masked worlds.

    Args:
        world_count: worlds; ``seed`` the seed of every world's random streams.
        clip_pool: the clips episodes are drawn from; ``min_frames`` how far before a clip's end
            an episode may start.
        place, arm, ik, pose, draw: the static parameters of the five kernels.
        ik_start: [arm_joint_count] the nominal grasp every world's IK iterates from.
        ik_grasp: the open start's grasp itself (``ik`` then solves the standoff pose the arm starts
            at): solved after it into ``q_grasp`` [world_count, arm_joint_count], the arm angles that
            would put the jaw on the grasp (what the scripted tracker reaches for); None: the grasped
            start, ``q_grasp`` is ``q_arm``.
    """

    def __init__(self, world_count: int, *, seed: int, clip_pool, min_frames: int, place: PlaceParams,
                 arm: ArmChain, ik: IkParams, ik_start, pose: ResetPose, draw: ObjectDraw, device,
                 ik_grasp: "IkParams | None" = None):
        W = world_count
        z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        self.seed, self.min_frames, self.device, self.world_count = int(seed), int(min_frames), device, W
        self.clip_pool = wp.array(np.asarray(clip_pool, dtype=np.int32), dtype=wp.int32, device=device)
        self.place, self.arm, self.ik, self.pose, self.draw = place, arm, ik, pose, draw
        self.ik_init = wp.array(np.tile(np.asarray(ik_start, dtype=np.float32), (W, 1)), dtype=float, device=device)
        self._arm_ik = arm_ik_kernel(len(ik_start))
        self.rng_counter = z(W, wp.int32)
        self.placement = Placement()
        self.placement.align, self.placement.object_pos = z(W, wp.vec3), z(W, wp.vec3)
        self.placement.object_quat, self.placement.base_height = z(W, wp.quat), z(W)
        self.q_arm = z((W, len(ik_start)))
        self.ik_residual = z(W)
        self.ik_grasp = ik_grasp
        self.q_grasp, self.grasp_residual = (self.q_arm, self.ik_residual) if ik_grasp is None else (
            z((W, len(ik_start))), z(W))
        self.drawn_mass, self.drawn_friction = z(W), z(W)

    def launch(self, mask, ep, bank: BankArrays, model, state, control, nominal, *, sample: bool = True):
        """Reset the worlds in ``mask``: a clip and start frame (unless ``sample`` is False: keep
        ``ep.clip`` / ``ep.frame``), the placement, the arm's grasp, the state, the object's draws."""
        W, dev = self.world_count, self.device
        self._sample_and_place(mask, ep, bank, sample)
        p = self.placement
        wp.launch(self._arm_ik, dim=W, device=dev, inputs=[
            mask, p.base_height, p.object_pos, p.object_quat, self.arm, self.ik, self.ik_init],
            outputs=[self.q_arm, self.ik_residual])
        if self.ik_grasp is not None:  # open start: the grasp the arm starts short of (the kernel turns the
            # first joint toward the target from its start, so it starts from the nominal grasp too)
            wp.launch(self._arm_ik, dim=W, device=dev, inputs=[
                mask, p.base_height, p.object_pos, p.object_quat, self.arm, self.ik_grasp, self.ik_init],
                outputs=[self.q_grasp, self.grasp_residual])
        wp.launch(write_reset_state, dim=W, device=dev, inputs=[mask, self.pose, p, self.q_arm],
                  outputs=[state.joint_q, state.joint_qd, control.joint_target_q, nominal])
        self._randomize(mask, model)

    def _sample_and_place(self, mask, ep, bank: BankArrays, sample: bool):
        W, dev, seed = self.world_count, self.device, self.seed
        if sample:
            wp.launch(sample_episodes, dim=W, device=dev, inputs=[
                mask, seed, self.rng_counter, bank.clip_length, self.clip_pool, self.min_frames],
                outputs=[ep.clip, ep.frame])
        wp.launch(place_episodes, dim=W, device=dev, inputs=[
            mask, seed, self.rng_counter, ep.clip, ep.frame, bank, self.place], outputs=[self.placement])

    def _randomize(self, mask, model):
        wp.launch(randomize_objects, dim=self.world_count, device=self.device, inputs=[
            mask, self.seed, self.rng_counter, self.draw], outputs=[
            model.body_mass, model.body_inv_mass, model.body_inertia, model.body_inv_inertia, model.shape_material_mu,
            self.drawn_mass, self.drawn_friction])


class ResetRobots(Reset):
    """The reset stage of worlds with several robots (the two-robot collaboration).

    The clip, start frame and object placement are drawn as for one robot (:class:`Reset`); then each
    robot is placed from its arm's hand (:func:`place_robots`), its arm solved by the same IK against
    its grasp, and written (:func:`write_robot_state`) after the world's defaults and the object.

    Args (beyond :class:`Reset`'s; ``pose`` is robot 0's):
        poses: [robot_count] each robot's :class:`ResetPose`.
        robot_place: [robot_count] each robot's :class:`RobotPlaceParams`.
        hand_pos: [robot_count] device arrays [frame_count] of each robot's arm's hand (its bank's ``hand_pos``).
    """

    def __init__(self, world_count: int, *, poses, robot_place, hand_pos, **kwargs):
        super().__init__(world_count, pose=poses[0], **kwargs)
        R, W, n = len(poses), world_count, self.q_arm.shape[1]
        z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=self.device)  # noqa: E731
        self.poses, self.robot_place, self.hand_pos, self.robot_count = list(poses), list(robot_place), list(hand_pos), R
        self.base_pose, self.grasp_y = z((W, R), wp.vec3), z((W, R))
        self.ik_object_pos, self.ik_object_quat = z((W, R), wp.vec3), z((W, R), wp.quat)
        self.q_arms = [z((W, n)) for _ in range(R)]
        self.ik_residual = z((R, W))  # every robot's IK error (diagnostics reads the largest)

    def launch(self, mask, ep, bank: BankArrays, model, state, control, nominal, *, sample: bool = True):
        """As :meth:`Reset.launch`; ``nominal`` is a list, one [world_count, motor_count] array per robot."""
        W, dev = self.world_count, self.device
        self._sample_and_place(mask, ep, bank, sample)
        p = self.placement
        for r in range(self.robot_count):
            wp.launch(place_robots, dim=W, device=dev, inputs=[
                mask, ep.clip, ep.frame, bank, self.hand_pos[r], p.align, p.object_pos, p.object_quat,
                self.robot_place[r]], outputs=[self.base_pose[:, r], self.ik_object_pos[:, r],
                                               self.ik_object_quat[:, r], self.grasp_y[:, r]])
            wp.launch(self._arm_ik, dim=W, device=dev, inputs=[
                mask, p.base_height, self.ik_object_pos[:, r], self.ik_object_quat[:, r], self.arm, self.ik,
                self.ik_init], outputs=[self.q_arms[r], self.ik_residual[r]])
        wp.launch(write_reset_state, dim=W, device=dev, inputs=[mask, self.pose, p, self.q_arms[0]],
                  outputs=[state.joint_q, state.joint_qd, control.joint_target_q, nominal[0]])
        for r in range(self.robot_count):
            wp.launch(write_robot_state, dim=W, device=dev, inputs=[
                mask, self.poses[r], self.base_pose[:, r], p.base_height, self.q_arms[r]],
                outputs=[state.joint_q, control.joint_target_q, nominal[r]])
        self._randomize(mask, model)
