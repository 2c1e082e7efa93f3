"""The N-world builder: one robot and one object per world on a Newton ``ModelBuilder``.

Each world is built once as a template (its own ground plane, the robot at the origin, the
object in front of it) and replicated N times with ``ModelBuilder.replicate``, which puts every
copy in its own world: MuJoCo-Warp simulates them as separate worlds, so nothing collides
across worlds. The per-world ground matters: MuJoCo uses the larger friction of a contact
pair, so one shared ground would mask per-world friction randomization of the objects (the
ground is given a friction below any object's instead).

:func:`build_worlds` returns the finalized model and :class:`WorldIndex`, the index maps the
kernels use: which bodies, coordinates, shapes and keypoints belong to the robot and the
object, in the world-major layout ``global = world * per_world + local``. A world holds one robot
by default, ``WorldSpec.robot_count`` of them for the two-robot collaboration; the index keeps a
tuple of robot layouts (``WorldIndex.robots``, in slot order) and tags every robot shape with its
robot's slot (docs/design.md). With one robot the template is exactly the single-robot one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..kernels.contact import ROLE_GROUND, ROLE_NONE, ROLE_OBJECT, ROLE_ROBOT
from .objects import ObjectSpec, get_object
from .robot import CHAIN_MAX_KEYPOINTS, GripGeometry, RobotLayout, RobotSpec, add_robot, fit_grip

__all__ = [
    "ROLE_GROUND",
    "ROLE_NONE",
    "ROLE_OBJECT",
    "ROLE_ROBOT",
    "ObjectHandles",
    "WorldIndex",
    "WorldSpec",
    "Worlds",
    "add_object",
    "build_template",
    "build_worlds",
]



@dataclass(frozen=True, kw_only=True)
class WorldSpec:
    """What one world holds."""

    object: str | ObjectSpec = "chair"
    """Object name (see ``robotmover.scenes.objects.object_names()``) or an ObjectSpec."""
    robot: RobotSpec = field(default_factory=RobotSpec)
    robot_count: int = 1
    """Robots per world (the same robot; slot r's bodies after slot r-1's, the object after all)."""
    robot_spacing: float = 3.0
    """y offset between robot slots in the template [m] (the reset places them for real)."""
    object_pose: tuple[float, float, float] = (1.2, 0.0, 0.0)
    """Object (x, y, yaw) in the template [m, m, rad]; the environment's reset places it for real."""
    ground_friction: float = 0.05
    """Ground friction, below every object's so that the object's own value decides the pair."""
    object_gap: float = 0.01
    """Contact detection gap of the object's shapes [m]."""
    kinematic_base: bool = False
    """Make the robot's root a kinematic body (SD mode drives it by velocity; SolverMuJoCo
    holds it with a weld)."""
    legs_touch_ground: bool | None = None
    """Whether the legs collide with the ground; None: only when the base is not kinematic. Under a
    kinematic base (SD) the legs carry no weight, so their ground contacts only pit PD-held joints
    against the floor in every substep; they still collide with the object."""
    weld_legs: bool | None = None
    """Weld the leg joints at the home pose (:func:`~robotmover.scenes.robot.weld_joints`); None:
    when the base is kinematic (SD), where nothing moves the legs and their 12 PD-held DOFs would
    only cost the solver."""

    def object_spec(self) -> ObjectSpec:
        return self.object if isinstance(self.object, ObjectSpec) else get_object(self.object)


@dataclass(frozen=True)
class ObjectHandles:
    """Builder-local indices of an object."""

    body: int
    joint: int
    coord: int
    """joint_q index of the object's free joint (px, py, pz, qx, qy, qz, qw)."""
    dof: int
    shapes: tuple[int, ...]
    bodies: tuple[int, ...]
    """The main body first, then wheel (and caster) bodies."""


def _quat(q):
    import warp as wp

    return wp.quat(*[float(c) for c in q])


def add_object(builder, spec: ObjectSpec, *, xform=None, gap: float = 0.01) -> ObjectHandles:
    """Add ``spec`` as a free body (plus jointed wheels, if it has any) to ``builder``."""
    import newton
    import warp as wp

    xform = xform or wp.transform_identity()
    cfg = newton.ModelBuilder.ShapeConfig(mu=spec.friction, gap=gap, density=spec.density)
    if spec.inertia is not None:
        body = builder.add_link(xform=xform, mass=spec.body_mass, com=wp.vec3(*spec.com),
                                inertia=wp.mat33(*np.asarray(spec.inertia, dtype=np.float64).ravel()),
                                lock_inertia=True, label=f"object/{spec.name}")
        cfg.density = 0.0
    else:
        body = builder.add_link(xform=xform, label=f"object/{spec.name}")
    shape0 = builder.shape_count
    for part in spec.parts:
        tf = wp.transform(wp.vec3(*part.pos), _quat(part.quat))
        label = f"object/{spec.name}/{part.name}"
        if part.shape == "box":
            builder.add_shape_box(body, xform=tf, hx=part.size[0], hy=part.size[1], hz=part.size[2], cfg=cfg,
                                  label=label)
        elif part.shape == "capsule":
            builder.add_shape_capsule(body, xform=tf, radius=part.size[0], half_height=part.size[1], cfg=cfg,
                                      label=label)
        elif part.shape == "cylinder":
            builder.add_shape_cylinder(body, xform=tf, radius=part.size[0], half_height=part.size[1], cfg=cfg,
                                       label=label)
        elif part.shape == "sphere":
            builder.add_shape_sphere(body, xform=tf, radius=part.size[0], cfg=cfg, label=label)
        elif part.shape == "convex":
            mesh = newton.Mesh(part.vertices.astype(np.float32), part.faces.astype(np.int32).ravel())
            builder.add_shape_convex_hull(body, xform=tf, mesh=mesh, cfg=cfg, label=label)
        else:  # ObjectSpec validates shapes; this guards a new shape added there but not here
            raise ValueError(f"object {spec.name}: part {part.name} has unsupported shape {part.shape}")
    joints = [builder.add_joint_free(child=body, label=f"object/{spec.name}/root")]
    bodies = [body]
    wheel_cfg = newton.ModelBuilder.ShapeConfig(mu=1.0, gap=gap, density=0.0)
    for w in spec.wheels:
        axle_parent = body
        axle_pos = wp.vec3(*w.pos)
        if w.caster:
            # swivel above the axle, trailing by half a radius so the wheel follows the motion
            swivel = builder.add_link(mass=0.2, inertia=wp.mat33(np.eye(3) * 1e-4), lock_inertia=True,
                                      label=f"object/{spec.name}/{w.name}_swivel")
            joints.append(builder.add_joint_revolute(
                body, swivel, parent_xform=wp.transform(wp.vec3(w.pos[0] + 0.5 * w.radius, w.pos[1], w.pos[2]),
                                                        wp.quat_identity()),
                axis=newton.Axis.Z, damping=0.05, label=f"object/{spec.name}/{w.name}_swivel"))
            bodies.append(swivel)
            axle_parent = swivel
            axle_pos = wp.vec3(-0.5 * w.radius, 0.0, 0.0)
        i_axle = 0.5 * w.mass * w.radius**2
        i_side = w.mass * (3 * w.radius**2 + w.width**2) / 12
        wheel = builder.add_link(mass=w.mass, inertia=wp.mat33(i_side, 0, 0, 0, i_axle, 0, 0, 0, i_side),
                                 lock_inertia=True, label=f"object/{spec.name}/{w.name}")
        # wheel cylinder's axis (local z) turned onto the axle (y)
        builder.add_shape_cylinder(wheel, xform=wp.transform(wp.vec3(0.0, 0.0, 0.0),
                                                             wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0),
                                                                                     0.5 * math.pi)),
                                   radius=w.radius, half_height=0.5 * w.width, cfg=wheel_cfg,
                                   label=f"object/{spec.name}/{w.name}")
        joints.append(builder.add_joint_revolute(axle_parent, wheel, parent_xform=wp.transform(axle_pos,
                                                                                              wp.quat_identity()),
                                                 axis=newton.Axis.Y, damping=0.01,
                                                 label=f"object/{spec.name}/{w.name}_axle"))
        bodies.append(wheel)
    builder.add_articulation(joints, label=f"object/{spec.name}")
    shapes = tuple(range(shape0, builder.shape_count))
    return ObjectHandles(body=body, joint=joints[0], coord=builder.joint_q_start[joints[0]],
                         dof=builder.joint_qd_start[joints[0]], shapes=shapes, bodies=tuple(bodies))


def build_template(spec: WorldSpec):
    """One world's builder (ground, robot, object), the local handles of its parts and how the
    gripper closes on the object's grasp (:func:`robotmover.scenes.robot.fit_grip`, which also
    lays the finger pad flat on the grasped material when the robot spec asks for it)."""
    import newton
    import warp as wp

    b = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(b)
    ground = b.add_ground_plane(cfg=newton.ModelBuilder.ShapeConfig(mu=spec.ground_friction, gap=spec.object_gap),
                                label="ground")
    if spec.robot_count < 1:
        raise ValueError(f"robot_count must be at least 1, got {spec.robot_count}")
    robots = []
    for r in range(spec.robot_count):
        xform = None if r == 0 else wp.transform(wp.vec3(0.0, r * spec.robot_spacing, spec.robot.stand_height),
                                                 wp.quat_identity())
        weld = spec.kinematic_base if spec.weld_legs is None else spec.weld_legs
        robot = add_robot(b, spec.robot, xform=xform, weld_legs=weld)
        if spec.kinematic_base:
            b.body_flags[robot.root_body] = int(newton.BodyFlags.KINEMATIC)
        touch = (not spec.kinematic_base) if spec.legs_touch_ground is None else spec.legs_touch_ground
        if not touch:
            for s in robot.leg_shapes:
                b.add_shape_collision_filter_pair(s, ground)
        robots.append(robot)
    ox, oy, oyaw = spec.object_pose
    ospec = spec.object_spec()
    obj = add_object(b, ospec, gap=spec.object_gap,
                     xform=wp.transform(wp.vec3(ox, oy, 0.0),
                                        wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), float(oyaw))))
    grips = [fit_grip(b, robot, ospec.grasp.thickness, ospec.grasp.edge) for robot in robots]
    robot_out = robots[0] if spec.robot_count == 1 else tuple(robots)
    return b, ground, robot_out, obj, grips[0]


@dataclass
class WorldIndex:
    """Index maps of the replicated worlds (numpy, builder-local unless said otherwise).

    The layout is world-major: body ``b`` of world ``w`` is ``w * body_count + b`` in the
    model, and likewise for shapes, joints, coordinates (``coord_count``) and DOFs.
    """

    world_count: int
    body_count: int
    """Bodies per world."""
    shape_count: int
    joint_count: int
    coord_count: int
    dof_count: int
    robots: tuple[RobotLayout, ...]
    """The robots of a world, in slot order (one today)."""
    object: ObjectHandles
    ground_shape: int
    grip: GripGeometry
    """How the finger closes on this object's grasp."""
    # per-shape tables over all worlds' shapes (global shape index)
    shape_role: np.ndarray = field(default=None, repr=False)
    """Role of every shape (ROLE_*), shape [model.shape_count], int32."""
    shape_robot: np.ndarray = field(default=None, repr=False)
    """For robot shapes, their robot's slot in its world (index into ``robots``); else -1. int32."""
    shape_robot_body: np.ndarray = field(default=None, repr=False)
    """For robot shapes, the index of their body within their robot's ``bodies``; else -1. int32."""
    shape_gripper: np.ndarray = field(default=None, repr=False)
    """1 for gripper shapes (wrist body and finger), else 0. int32."""
    shape_foot: np.ndarray = field(default=None, repr=False)
    """Foot number (0..3 for fl, fr, hl, hr) of foot shapes, else -1. int32."""

    @property
    def robot(self) -> RobotLayout:
        """The world's robot (worlds hold one; two-robot worlds will index ``robots``)."""
        if len(self.robots) != 1:
            raise ValueError(f"the worlds hold {len(self.robots)} robots: index WorldIndex.robots")
        return self.robots[0]


@dataclass
class Worlds:
    """A finalized model of N worlds and its index maps."""

    model: object
    """The ``newton.Model``."""
    index: WorldIndex
    spec: WorldSpec
    object_spec: ObjectSpec


def build_worlds(world_count: int, spec: WorldSpec | None = None, *, device: str | None = None) -> Worlds:
    """Build ``world_count`` independent worlds and finalize them on ``device`` ('cpu', 'cuda:0').

    Raises:
        ValueError: ``world_count`` < 1, or the replicated layout is not world-major (a Newton
            change this code relies on).
    """
    import newton

    if world_count < 1:
        raise ValueError(f"world_count must be at least 1, got {world_count}")
    spec = spec or WorldSpec()
    template, ground, robot, obj, grip = build_template(spec)
    robots = (robot,) if spec.robot_count == 1 else robot
    main = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(main)
    main.replicate(template, world_count)
    model = main.finalize(device=device)

    nb, ns, nj = template.body_count, template.shape_count, template.joint_count
    nc, nd = template.joint_coord_count, template.joint_dof_count
    _check_world_major(model, world_count, nb, ns, nj, nc, nd)

    index = WorldIndex(world_count=world_count, body_count=nb, shape_count=ns, joint_count=nj,
                       coord_count=nc, dof_count=nd, robots=robots, object=obj, ground_shape=ground,
                       grip=grip)
    role = np.zeros(ns, dtype=np.int32)
    robot_slot = np.full(ns, -1, dtype=np.int32)
    robot_body = np.full(ns, -1, dtype=np.int32)
    gripper = np.zeros(ns, dtype=np.int32)
    foot = np.full(ns, -1, dtype=np.int32)
    role[ground] = ROLE_GROUND
    for slot, robot in enumerate(robots):
        body_pos = {b: i for i, b in enumerate(robot.bodies)}
        for s in robot.shapes:
            role[s] = ROLE_ROBOT
            robot_slot[s] = slot
            robot_body[s] = body_pos[template.shape_body[s]]
        for s in robot.gripper_shapes:
            gripper[s] = 1
        for i, s in enumerate(robot.foot_shapes):
            foot[s] = i
    for s in obj.shapes:
        role[s] = ROLE_OBJECT
    index.shape_role = np.tile(role, world_count)
    index.shape_robot = np.tile(robot_slot, world_count)
    index.shape_robot_body = np.tile(robot_body, world_count)
    index.shape_gripper = np.tile(gripper, world_count)
    index.shape_foot = np.tile(foot, world_count)
    for robot in robots:
        assert np.asarray(robot.body_path_keypoints).shape == (len(robot.bodies), CHAIN_MAX_KEYPOINTS)
        assert robot.body_path_keypoints == robots[0].body_path_keypoints  # one path table serves every slot
    return Worlds(model=model, index=index, spec=spec, object_spec=spec.object_spec())


def _check_world_major(model, n, nb, ns, nj, nc, nd) -> None:
    """The kernels index worlds as ``world * per_world + local``; make sure that holds."""
    checks = {
        "bodies": (model.body_count, nb, model.body_world.numpy()),
        "shapes": (model.shape_count, ns, model.shape_world.numpy()),
        "joints": (model.joint_count, nj, model.joint_world.numpy()),
    }
    for what, (total, per, world_of) in checks.items():
        expect = np.repeat(np.arange(n, dtype=world_of.dtype), per)
        if total != n * per or not np.array_equal(world_of, expect):
            raise ValueError(f"replicated {what} are not laid out world-major ({total} for {n} x {per})")
    if model.joint_coord_count != n * nc or model.joint_dof_count != n * nd:
        raise ValueError("replicated joint coordinates / DOFs are not laid out world-major")
    q_start = model.joint_q_start.numpy()[: model.joint_count].reshape(n, nj)
    if not np.array_equal(q_start - q_start[:1], np.arange(n)[:, None] * nc * np.ones((1, nj), dtype=int)):
        raise ValueError("replicated joint coordinates are not laid out world-major")
