"""The robot as data: a description (``RobotSpec``) and what loading it gives (``RobotLayout``).

The default robot is Spot with an arm, ``scenes/robots/spot_arm.xml`` (authored for robotmover
from public figures, see that file), registered as ``spot_arm``. A robot is an MJCF file plus the
figures an MJCF cannot say, named in a :class:`RobotSpec`: which joints are legs, arm and gripper
(by joint name), the home pose, the gripper's jaw point and opening, stand height, reach. Bodies
are found through the joints that move them, not by their names, and a file without
``<actuator>`` s gets position servos with the spec's default gains.

:func:`add_robot` loads a spec into a Newton ``ModelBuilder`` and returns its
:class:`RobotLayout`: the motors in canonical order (legs, arm, gripper), the action layout of
each mode, the keypoints (the nodes of the robot's Interaction Chain, the feet, the gripper's jaw
point), each body's kinematic path to the base, and the builder-local indices the kernels need.
The environment sizes every per-robot buffer and kernel table from the layout, so this module is
the only one that knows how many joints a robot has.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from xml.etree import ElementTree

import numpy as np

from robotmover.geometry import axis_angle_to_matrix, quat_from_axis_angle, quat_multiply, quat_rotate

__all__ = [
    "ARM_JOINTS",
    "BASE_TWIST",
    "GRIPPER_JOINT",
    "KEYPOINTS",
    "LEG_JOINTS",
    "MOTOR_JOINTS",
    "GripGeometry",
    "RobotLayout",
    "RobotSpec",
    "add_robot",
    "default_robot_path",
    "fit_grip",
    "get_robot",
    "register_robot",
    "robot_names",
    "weld_joints",
]

# Spot's joints: the defaults of RobotSpec.
LEGS = ("fl", "fr", "hl", "hr")
LEG_JOINTS = tuple(f"{leg}_{j}" for leg in LEGS for j in ("hx", "hy", "kn"))
ARM_JOINTS = ("arm_sh0", "arm_sh1", "arm_el0", "arm_el1", "arm_wr0", "arm_wr1")
GRIPPER_JOINT = "arm_f1x"
MOTOR_JOINTS = LEG_JOINTS + ARM_JOINTS + (GRIPPER_JOINT,)
"""Spot's 19 actuated joints in the canonical order used by actions and observations."""

BASE_TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")
"""SD mode's leading action columns: the base's body-frame linear and angular velocity."""

CHAIN_MAX_KEYPOINTS = 4
"""Longest kinematic path from a contacting body to the base, in keypoints (wrist, elbow,
shoulder, base)."""


def default_robot_path() -> pathlib.Path:
    return pathlib.Path(__file__).resolve().parent / "robots" / "spot_arm.xml"


def _keypoint_names(legs: tuple[str, ...]) -> tuple[str, ...]:
    return ("base", "shoulder", "elbow", "wrist", *[f"{leg}_{p}" for leg in legs for p in ("hip", "knee", "foot")])


KEYPOINTS = _keypoint_names(LEGS)
"""Spot's chain keypoints (the gripper's jaw point follows them in a layout's ``keypoint_names``)."""


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """A robot: its MJCF, which joints do what, and the figures the environment needs about it."""

    name: str = "spot_arm"
    """Registry name (:func:`register_robot`; ``EnvConfig.robot`` names it)."""
    mjcf: str = field(default_factory=lambda: str(default_robot_path()))
    """Path to the MJCF file (or its XML text)."""
    legs: tuple[str, ...] = LEGS
    """Leg names (keypoints ``<leg>_hip``, ``<leg>_knee``, ``<leg>_foot``)."""
    leg_joints: tuple[tuple[str, ...], ...] = tuple(tuple(f"{leg}_{j}" for j in ("hx", "hy", "kn")) for leg in LEGS)
    """Each leg's joints, hip first: the first one's child carries the hip point, the last one's the
    knee and (at ``foot_offset``) the foot."""
    arm_joints: tuple[str, ...] = ARM_JOINTS
    """The arm's joints from the shoulder out: a serial chain off the base whose first joint turns
    about the vertical and whose last joint's child is the gripper (wrist) body."""
    elbow_joint: str = "arm_el0"
    """The arm joint whose child carries the elbow point; it and the joints after it form the distal
    arm (self-collision group ``arm_distal``)."""
    gripper_joint: str = GRIPPER_JOINT
    """The finger joint (its parent must be the gripper body)."""
    home_legs: tuple[float, ...] = (0.0, 1.04, -1.8)
    """Standing pose of every leg (one angle per leg joint, hip first) [rad]."""
    home_arm: tuple[float, ...] = (0.0, -3.14, 3.06, 0.0, 0.0, 0.0)
    """Stowed arm, one angle per arm joint [rad]."""
    ik_seed: tuple[float, ...] = (0.0, -1.0, 1.8, 0.0, 0.0, 0.0)
    """Arm angles the reset IK's multi-start search tries first: a grasp straight ahead [rad]."""
    gripper_closed: float = 0.0
    """Finger angle of a closed gripper [rad]."""
    gripper_open: float = -1.57
    """Finger angle of a fully open gripper [rad]."""
    stand_height: float = 0.445
    """Base height [m] the home pose settles to on flat ground under PD (measured on the default model)."""
    base_height_range: tuple[float, float] = (0.30, 0.70)
    """SD: the kinematic base's height is kept inside this range [m]."""
    reach: float = 0.62
    """Horizontal shoulder-to-grasp distance the reset retargets the object placement to [m]
    (``ResetConfig.reach`` overrides it)."""
    gripper_offset: tuple[float, float, float] = (0.17, 0.0, -0.017)
    """Jaw point (the fixed jaw's inner surface, middle of the jaw) in the gripper body frame [m]."""
    foot_offset: tuple[float, float, float] = (0.0, 0.0, -0.3365)
    """Foot centre in the lower-leg (last leg joint's child) body frame [m]."""
    foot_radius: float = 0.036
    default_kp: tuple[float, float, float] = (500.0, 500.0, 400.0)
    """Position gains for (legs, arm, gripper) used when the MJCF has no actuators [N m/rad]."""
    default_kd: tuple[float, float, float] = (40.0, 40.0, 2.0)
    """Damping gains for (legs, arm, gripper) used when the MJCF has no actuators [N m s/rad]."""
    default_effort: tuple[float, float, float] = (115.0, 180.0, 15.0)
    """Torque limits for (legs, arm, gripper) used when the MJCF has no actuators [N m]."""
    grip_torque: float = 13.0
    """Finger torque [N m] toward the material at a zero gripper action: the finger's servo target is
    ``grip_torque / kp`` past the angle where it touches the grasped material (see :func:`fit_grip`),
    so the servo is stiff against an object prying the finger open, up to its effort limit, instead
    of pushing at its limit toward "closed" (where it would give way to any extra load). With the
    pad's load 5-8 cm from the finger's axis and the contact's compliance this pinches about 110 N."""
    finger_pad_conform: bool = True
    """Re-pose the finger's pad (its collision box) so that it lies flat on the grasped material at
    the closing angle, as a compliant pad does, instead of touching it with one corner (which
    turns the pinch into a hinge). Needs a box pad on the finger body."""
    shape_gap: float = 0.01
    """Contact detection gap [m] for the robot's shapes (Newton's default of 0.1 m makes MuJoCo
    keep many far-apart, zero-force contacts that only cost solver rows)."""
    self_collision_pairs: tuple[tuple[str, str], ...] = (
        ("arm_distal", "body"),
        ("arm_distal", "legs"),
    )
    """Robot self-collision pairs that stay enabled, by group; every other pair of robot shapes is
    filtered. Groups: body, legs, arm_proximal (the arm before the elbow joint), arm_distal (the
    elbow joint onward, gripper included)."""

    def __post_init__(self):
        if len(self.legs) != len(self.leg_joints):
            raise ValueError(f"robot {self.name}: {len(self.legs)} leg names for {len(self.leg_joints)} legs")
        for leg in self.leg_joints:
            if len(leg) != len(self.home_legs):
                raise ValueError(f"robot {self.name}: home_legs has {len(self.home_legs)} angles, leg {leg} "
                                 f"{len(leg)} joints")
        for what in ("home_arm", "ik_seed"):
            if len(getattr(self, what)) != len(self.arm_joints):
                raise ValueError(f"robot {self.name}: {what} needs one angle per arm joint "
                                 f"({len(self.arm_joints)}), got {len(getattr(self, what))}")
        if self.elbow_joint not in self.arm_joints:
            raise ValueError(f"robot {self.name}: elbow_joint {self.elbow_joint!r} is not an arm joint")

    @property
    def motor_joints(self) -> tuple[str, ...]:
        """The actuated joints in canonical order: legs (leg by leg), arm, gripper."""
        return (*(j for leg in self.leg_joints for j in leg), *self.arm_joints, self.gripper_joint)

    def with_changes(self, **changes) -> RobotSpec:
        return dataclasses.replace(self, **changes)

    def home_pose(self) -> dict[str, float]:
        """Joint name -> home angle for every motor (gripper closed)."""
        pose = {j: v for leg in self.leg_joints for j, v in zip(leg, self.home_legs, strict=True)}
        pose.update(zip(self.arm_joints, self.home_arm, strict=True))
        pose[self.gripper_joint] = self.gripper_closed
        return pose


_REGISTRY: dict[str, RobotSpec] = {}


def register_robot(spec: RobotSpec, *, replace: bool = False) -> RobotSpec:
    """Add a robot description so that ``EnvConfig.robot`` (and every API taking a name) can name it."""
    if spec.name in _REGISTRY and not replace:
        raise ValueError(f"a robot named {spec.name!r} is already registered")
    _REGISTRY[spec.name] = spec
    return spec


def robot_names() -> list[str]:
    """Names of the registered robots."""
    return list(_REGISTRY)


def get_robot(name: str) -> RobotSpec:
    """The registered robot called ``name``.

    Raises:
        KeyError: naming the known robots.
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown robot {name!r}; known robots: {', '.join(sorted(_REGISTRY))}") from None


register_robot(RobotSpec())


@dataclass(frozen=True)
class RobotLayout:
    """One loaded robot: its joint groups, action layouts, keypoints and builder-local indices.

    Motors are in canonical order (legs, arm, gripper); ``leg_motors``, ``arm_motors`` and
    ``gripper_motor`` index into them. Keypoints are the chain keypoints (``KEYPOINTS`` for Spot)
    followed by ``gripper``, the jaw point.
    """

    spec: RobotSpec
    root_body: int
    root_joint: int
    bodies: tuple[int, ...]
    """All bodies of the robot, root first."""
    shapes: tuple[int, ...]
    """All collision shapes of the robot."""
    motor_names: tuple[str, ...]
    motor_joint: tuple[int, ...]
    """Joint index of each motor."""
    motor_coord: tuple[int, ...]
    """joint_q index of each motor."""
    motor_dof: tuple[int, ...]
    """joint_qd index of each motor."""
    leg_motors: tuple[int, ...]
    arm_motors: tuple[int, ...]
    gripper_motor: int
    home: tuple[float, ...]
    """Home angle of each motor (legs standing, arm stowed, gripper closed) [rad]."""
    root_coord: int
    """joint_q index of the root free joint's first coordinate (px, py, pz, qx, qy, qz, qw)."""
    root_dof: int
    keypoint_names: tuple[str, ...]
    keypoint_body: tuple[int, ...]
    """Body carrying each keypoint."""
    keypoint_offset: tuple[tuple[float, float, float], ...]
    """Each keypoint in its body's frame [m]."""
    gripper_body: int
    """The end effector: the last arm joint's child, carrying the jaw and the finger joint."""
    finger_body: int
    gripper_offset: tuple[float, float, float]
    foot_shapes: tuple[int, ...]
    """Collision shape of each foot (leg order): the shape on the lower leg nearest the foot offset."""
    leg_shapes: tuple[int, ...]
    """Collision shapes of every leg link (hips, upper and lower legs, feet)."""
    gripper_shapes: tuple[int, ...]
    """Collision shapes of the gripper (gripper and finger bodies)."""
    body_path_keypoints: tuple[tuple[int, ...], ...]
    """For every robot body (order ``bodies``), the keypoints on its kinematic path to the base,
    from the body outward to the base, padded with -1 to CHAIN_MAX_KEYPOINTS."""
    welded_motors: tuple[int, ...] = ()
    """Motors welded at their home angle (see :func:`weld_joints`): no coordinate, DOF or servo;
    their ``motor_joint``, ``motor_coord`` and ``motor_dof`` are -1, and the kernels read their
    angle as ``home`` and their velocity and torque as 0."""

    def keypoint(self, name: str) -> int:
        return self.keypoint_names.index(name)

    @property
    def foot_keypoints(self) -> tuple[int, ...]:
        return tuple(self.keypoint(f"{leg}_foot") for leg in self.spec.legs)

    @property
    def ig_keypoints(self) -> tuple[int, ...]:
        """RL-IG's robot points, in the demonstrator's order (pelvis, shoulder, elbow, hand); the
        feet midpoint, the fifth, comes from ``foot_keypoints``."""
        return tuple(self.keypoint(k) for k in ("base", "shoulder", "elbow", "gripper"))

    @property
    def observed_motors(self) -> tuple[int, ...]:
        """Motors whose angle and velocity the policy sees (legs and arm; the gripper enters as its opening)."""
        return (*self.leg_motors, *self.arm_motors)

    def action_motors(self, mode: str) -> tuple[int, ...]:
        """The motor each joint-target action column offsets, in column order after the base twist:
        SD the arm and the gripper (the legs hold their pose), FD every motor."""
        if mode == "sd":
            return (*self.arm_motors, self.gripper_motor)
        return tuple(range(len(self.motor_names)))

    def motor_action(self, mode: str) -> tuple[int, ...]:
        """Per motor, the action column that offsets its target in ``mode`` (-1: none, it holds its nominal)."""
        cols = [-1] * len(self.motor_names)
        first = len(BASE_TWIST) if mode == "sd" else 0
        for i, m in enumerate(self.action_motors(mode)):
            cols[m] = first + i
        return tuple(cols)

    def action_names(self, mode: str) -> tuple[str, ...]:
        """A name per action column: SD starts with the base twist (``BASE_TWIST``)."""
        base = BASE_TWIST if mode == "sd" else ()
        return (*base, *(self.motor_names[m] for m in self.action_motors(mode)))


def _short(label: str) -> str:
    return label.rsplit("/", 1)[-1]


def add_robot(builder, spec: RobotSpec | None = None, *, xform=None, weld_legs: bool = False) -> RobotLayout:
    """Add the robot to ``builder`` (a ``newton.ModelBuilder``) and return its layout.

    The robot gets a free root joint at ``xform`` (default: the origin at ``spec.stand_height``),
    the home pose, position servos on its motors (the MJCF's own where it has actuators, the
    spec's defaults where it has none), and collision filtering per ``spec.self_collision_pairs``.
    ``weld_legs`` welds every leg joint at its home angle (:func:`weld_joints`): the legs keep
    their bodies, masses, shapes and keypoints but add no DOF to the solver (SD, where the policy
    does not move them and the base is kinematic).

    Raises:
        FileNotFoundError: the MJCF path does not exist.
        ValueError: the MJCF is not valid XML, lacks some of the spec's joint names, or they are not hinges.
    """
    import warp as wp

    spec = spec or RobotSpec()
    if xform is None:
        xform = wp.transform(wp.vec3(0.0, 0.0, spec.stand_height), wp.quat_identity())
    body0, joint0, shape0 = builder.body_count, builder.joint_count, builder.shape_count
    home = spec.home_pose()
    welded = tuple(j for leg in spec.leg_joints for j in leg) if weld_legs else ()
    _load_mjcf(builder, spec, xform, weld={n: home[n] for n in welded})
    bodies = tuple(range(body0, builder.body_count))
    joints = range(joint0, builder.joint_count)
    by_name = _motor_joints(builder, spec, joints, joint0, welded)
    motor_names = spec.motor_joints
    motor_joint = tuple(-1 if n in welded else by_name[n] for n in motor_names)
    motor_coord = tuple(-1 if j < 0 else builder.joint_q_start[j] for j in motor_joint)
    motor_dof = tuple(-1 if j < 0 else builder.joint_qd_start[j] for j in motor_joint)
    _home_and_servos(builder, spec, motor_coord, motor_dof)

    child = {j: builder.joint_child[j] for j in joints}
    root_body = builder.joint_child[joint0]
    kp_names = _keypoint_names(spec.legs)
    kp_body, kp_off = _keypoints(spec, kp_names, root_body, lambda name: child[by_name[name]])
    gripper_body = child[by_name[spec.arm_joints[-1]]]
    finger_body = child[by_name[spec.gripper_joint]]
    shapes = tuple(s for s in range(shape0, builder.shape_count) if _collides(builder, s))
    body_shapes = {b: [s for s in shapes if builder.shape_body[s] == b] for b in bodies}
    foot_shapes = _foot_shapes(spec, body_shapes, lambda leg: child[by_name[leg[-1]]], builder)
    gripper_shapes = tuple(body_shapes[gripper_body] + body_shapes[finger_body])
    if not gripper_shapes:
        raise ValueError("robot gripper (gripper and finger bodies) has no collision shape")

    # kinematic path of every body to the base, as keypoints (the jaw point is not on any path)
    parent_of = {builder.joint_child[j]: builder.joint_parent[j] for j in joints}
    joint_of = {builder.joint_child[j]: j for j in joints}
    groups = _body_groups(spec, parent_of, joint_of, by_name, root_body, bodies)
    body_path = []
    for b in bodies:
        path = _path_keypoints(builder, b, parent_of, joint_of, root_body, kp_body, kp_names)
        body_path.append(tuple(path) + (-1,) * (CHAIN_MAX_KEYPOINTS - len(path)))
    _filter_self_collisions(builder, spec, shapes, groups)

    n_legs = sum(len(leg) for leg in spec.leg_joints)
    n_arm = len(spec.arm_joints)
    return RobotLayout(
        spec=spec, root_body=root_body, root_joint=joint0, bodies=bodies, shapes=shapes, motor_names=motor_names,
        motor_joint=motor_joint, motor_coord=motor_coord, motor_dof=motor_dof, leg_motors=tuple(range(n_legs)),
        arm_motors=tuple(range(n_legs, n_legs + n_arm)), gripper_motor=n_legs + n_arm,
        home=tuple(home[n] for n in motor_names), root_coord=builder.joint_q_start[joint0],
        root_dof=builder.joint_qd_start[joint0], keypoint_names=(*kp_names, "gripper"),
        keypoint_body=(*kp_body, gripper_body), keypoint_offset=(*kp_off, tuple(spec.gripper_offset)),
        gripper_body=gripper_body, finger_body=finger_body, gripper_offset=tuple(spec.gripper_offset),
        foot_shapes=tuple(foot_shapes), leg_shapes=tuple(s for s in shapes if groups[builder.shape_body[s]] == "legs"),
        gripper_shapes=gripper_shapes, body_path_keypoints=tuple(body_path),
        welded_motors=tuple(i for i, n in enumerate(motor_names) if n in welded),
    )


def _is_xml_text(src: str) -> bool:
    """An MJCF given as XML text rather than as a file path."""
    return src.lstrip().startswith("<")


def _load_mjcf(builder, spec: RobotSpec, xform, weld: Mapping[str, float] | None = None) -> None:
    src = spec.mjcf
    if not _is_xml_text(src) and not pathlib.Path(src).is_file():
        raise FileNotFoundError(f"robot MJCF not found: {src}")
    resolver = None
    if weld:
        text = weld_joints(src, weld)
        if not _is_xml_text(src):  # relative asset / include paths stay the file's
            base = os.path.dirname(os.path.abspath(src))

            def resolver(base_dir, file_path):
                return os.path.normpath(os.path.join(base_dir or base, file_path))
        src = text
    old_gap = builder.rigid_gap
    builder.rigid_gap = spec.shape_gap
    try:
        builder.add_mjcf(src, xform=xform, floating=True, enable_self_collisions=True, override_root_xform=True,
                         path_resolver=resolver)
    except ElementTree.ParseError as e:
        raise ValueError(f"robot MJCF {src if len(src) < 200 else '<xml>'} is not valid XML: {e}") from None
    finally:
        builder.rigid_gap = old_gap


def _mjcf_joint_defaults(root) -> dict[str, dict[str, str]]:
    """Joint attributes of every MJCF default class, inheritance applied (top-level class: 'main')."""
    out: dict[str, dict[str, str]] = {}

    def walk(node, inherited):
        joint = node.find("joint")
        attrs = {**inherited, **(joint.attrib if joint is not None else {})}
        out[node.get("class", "main")] = attrs
        for child in node.findall("default"):
            walk(child, attrs)

    for top in root.findall("default"):
        walk(top, {})
    return out


def weld_joints(mjcf: str, angles: Mapping[str, float]) -> str:
    """The MJCF ``mjcf`` (a path or XML text) with each hinge named in ``angles`` welded at that angle [rad].

    A welded hinge becomes a fixed joint of the same name (``type="fixed"``, which Newton's MJCF
    importer reads as a weld, so the body keeps its place in the tree and its name lookup): its
    body is turned by the angle about the hinge's axis through the hinge's position, so it and
    every body below it sit exactly where the hinge held at that angle puts them; mass, inertia
    and geoms are untouched. Actuators and sensors on a welded hinge are removed, and so are the
    keyframes (their qpos still counts its coordinates). Only the file's own text is welded, not
    its ``<include>`` s.

    Raises:
        FileNotFoundError: ``mjcf`` is neither XML text nor an existing file.
        ValueError: a named joint is missing, not a hinge, not its body's only joint, or used by
            an equality or a tendon; its body's orientation is not written as ``quat``; the XML is
            malformed.
    """
    text = _is_xml_text(mjcf)
    if not text and not pathlib.Path(mjcf).is_file():
        raise FileNotFoundError(f"robot MJCF not found: {mjcf}")
    try:
        root = ElementTree.fromstring(mjcf) if text else ElementTree.parse(mjcf).getroot()
    except ElementTree.ParseError as e:
        raise ValueError(f"robot MJCF {'<xml>' if text else mjcf} is not valid XML: {e}") from None
    compiler = root.find("compiler")
    degrees = (compiler.get("angle", "degree") if compiler is not None else "degree").lower() == "degree"
    defaults = _mjcf_joint_defaults(root)
    parent = {c: p for p in root.iter() for c in p}
    joints = {j.get("name"): j for j in root.iter("joint") if parent.get(j) is not None and parent[j].tag == "body"}
    missing = sorted(set(angles) - set(joints))
    if missing:
        raise ValueError(f"cannot weld {', '.join(missing)}: no such joint in the MJCF's bodies")
    for section in ("equality", "tendon"):
        for node in root.iter(section):
            used = {v for e in node.iter() for k, v in e.attrib.items() if k in ("joint", "joint1", "joint2")}
            if used & set(angles):
                raise ValueError(f"cannot weld {', '.join(sorted(used & set(angles)))}: used by an MJCF <{section}>")
    for name, angle in angles.items():
        joint = joints[name]
        body = parent[joint]
        cls = joint.get("class")
        up = body
        while cls is None and up is not None:
            cls = up.get("childclass")
            up = parent.get(up)
        attrs = {**defaults.get(cls or "main", defaults.get("main", {})), **joint.attrib}
        if attrs.get("type", "hinge") != "hinge":
            raise ValueError(f"cannot weld {name}: it is a {attrs['type']} joint, not a hinge")
        if len(body.findall("joint")) + len(body.findall("freejoint")) > 1:
            raise ValueError(f"cannot weld {name}: its body {body.get('name')!r} has more than one joint")
        if any(body.get(k) is not None for k in ("axisangle", "euler", "xyaxes", "zaxis")):
            raise ValueError(f"cannot weld {name}: write its body {body.get('name')!r}'s orientation as quat")
        axis = np.array([float(v) for v in attrs.get("axis", "0 0 1").split()], dtype=np.float64)
        axis /= np.linalg.norm(axis)
        ref = float(attrs.get("ref", "0")) * (math.pi / 180.0 if degrees else 1.0)
        p = np.array([float(v) for v in attrs.get("pos", "0 0 0").split()], dtype=np.float64)
        w, x, y, z = (float(v) for v in body.get("quat", "1 0 0 0").split())
        q_body = np.array([x, y, z, w]) / np.linalg.norm([x, y, z, w])  # xyzw
        turn = quat_from_axis_angle(axis * (float(angle) - ref))
        pos = np.array([float(v) for v in body.get("pos", "0 0 0").split()], dtype=np.float64)
        pos = pos + quat_rotate(q_body, p - quat_rotate(turn, p))
        q = quat_multiply(q_body, turn)
        body.set("pos", " ".join(repr(float(v)) for v in pos))
        body.set("quat", " ".join(repr(float(v)) for v in (q[3], q[0], q[1], q[2])))
        joint.attrib.clear()
        joint.set("name", name)
        joint.set("type", "fixed")
    for section in ("actuator", "sensor"):
        for node in root.findall(section):
            for e in list(node):
                if e.get("joint") in angles:
                    node.remove(e)
    for node in root.findall("keyframe"):
        root.remove(node)
    return ElementTree.tostring(root, encoding="unicode")


def _motor_joints(builder, spec: RobotSpec, joints, root_joint, welded: Iterable[str] = ()) -> dict[str, int]:
    """Joint name -> builder joint index, checked: every motor present and a hinge (a fixed joint
    where ``welded``), a free root."""
    import newton

    src = spec.mjcf
    by_name = {_short(builder.joint_label[j]): j for j in joints}
    missing = [n for n in spec.motor_joints if n not in by_name]
    if missing:
        raise ValueError(
            f"robot MJCF {src if len(src) < 200 else '<xml>'} lacks the {spec.name} joint(s) {', '.join(missing)}; "
            f"robot {spec.name} names its {len(spec.motor_joints)} motors {', '.join(spec.motor_joints)}")
    if builder.joint_type[root_joint] != newton.JointType.FREE:
        raise ValueError("robot root joint is not free after loading")
    welded = set(welded)
    for n in spec.motor_joints:
        if n in welded:
            if builder.joint_type[by_name[n]] != newton.JointType.FIXED:
                raise ValueError(f"robot joint {n} was welded but did not load as a fixed joint")
        elif builder.joint_type[by_name[n]] != newton.JointType.REVOLUTE:
            raise ValueError(f"robot joint {n} must be a hinge (revolute) joint")
    return by_name


def _home_and_servos(builder, spec: RobotSpec, motor_coord, motor_dof) -> None:
    """Home pose, and position servos with the spec's default gains where the MJCF has none."""
    import newton

    home = spec.home_pose()
    arm = set(spec.arm_joints)
    for name, c, d in zip(spec.motor_joints, motor_coord, motor_dof, strict=True):
        if c < 0:  # welded: no coordinate, no servo
            continue
        builder.joint_q[c] = home[name]
        builder.joint_target_q[c] = home[name]
        group = 2 if name == spec.gripper_joint else (1 if name in arm else 0)
        if builder.joint_target_mode[d] == int(newton.JointTargetMode.NONE):
            builder.joint_target_mode[d] = int(newton.JointTargetMode.POSITION)
            builder.joint_target_ke[d] = spec.default_kp[group]
            builder.joint_target_kd[d] = spec.default_kd[group]
            builder.joint_effort_limit[d] = spec.default_effort[group]


def _keypoints(spec: RobotSpec, names, root_body, child_of) -> tuple[list[int], list[tuple[float, ...]]]:
    """Body and offset of every chain keypoint (``names``): the root, the arm's points on the child
    bodies of the first, the elbow and the last arm joint, and per leg hip, knee and foot."""
    arm = {"shoulder": spec.arm_joints[0], "elbow": spec.elbow_joint, "wrist": spec.arm_joints[-1]}
    legs = dict(zip(spec.legs, spec.leg_joints, strict=True))
    body, offset = [], []
    for kp in names:
        if kp == "base":
            body.append(root_body)
        elif kp in arm:
            body.append(child_of(arm[kp]))
        else:
            leg, point = kp.rsplit("_", 1)
            body.append(child_of(legs[leg][0] if point == "hip" else legs[leg][-1]))
        offset.append(tuple(spec.foot_offset) if kp.endswith("_foot") else (0.0, 0.0, 0.0))
    return body, offset


def _collides(builder, s: int) -> bool:
    import newton

    return bool(builder.shape_flags[s] & int(newton.ShapeFlags.COLLIDE_SHAPES))


def _foot_shapes(spec: RobotSpec, body_shapes, lower_leg_of, builder) -> list[int]:
    """Each leg's foot: the collision shape on its lower leg nearest the foot offset."""
    feet = []
    for name, leg in zip(spec.legs, spec.leg_joints, strict=True):
        cands = body_shapes[lower_leg_of(leg)]
        if not cands:
            raise ValueError(f"robot lower leg of {name} has no collision shape for its foot")
        off = np.asarray(spec.foot_offset)
        dist = [np.linalg.norm(np.asarray(builder.shape_transform[s][:3]) - off) for s in cands]
        feet.append(cands[int(np.argmin(dist))])
    return feet


def _body_groups(spec: RobotSpec, parent_of, joint_of, by_name, root_body, bodies) -> dict[int, str]:
    """Collision group of every robot body (body, legs, arm_proximal, arm_distal), decided by
    the motor joints on its path to the root."""
    name_of = {j: n for n, j in by_name.items()}
    legs = {j for leg in spec.leg_joints for j in leg}
    distal = {*spec.arm_joints[spec.arm_joints.index(spec.elbow_joint):], spec.gripper_joint}
    groups = {}
    for b in bodies:
        names = []
        x = b
        while x != root_body:
            names.append(name_of.get(joint_of[x], ""))
            x = parent_of[x]
        if b == root_body:
            groups[b] = "body"
        elif any(n in legs for n in names):
            groups[b] = "legs"
        elif any(n in distal for n in names):
            groups[b] = "arm_distal"
        else:
            groups[b] = "arm_proximal"
    return groups


def _path_keypoints(builder, b, parent_of, joint_of, root_body, kp_body, kp_names) -> list[int]:
    """Keypoints on the kinematic path from body ``b`` to the root, outward first.

    A keypoint is on the path when the body carrying it is ``b`` or one of its ancestors, or a
    descendant of ``b`` reached only through joints without offset (its origin is ``b``'s: the
    wrist point belongs to el1 and wr0, whose origins coincide with wr1's). For the default Spot
    this gives: gripper / wrist links (wrist, elbow, shoulder, base), forearm (elbow, shoulder,
    base), shoulder links (shoulder, base), lower leg (foot, knee, hip, base), upper leg (hip,
    base), hip (hip, base), base (base).
    """
    def zero_offset(j):
        p = np.asarray(builder.joint_X_p[j], dtype=np.float64)[:3]
        c = np.asarray(builder.joint_X_c[j], dtype=np.float64)[:3]
        return np.linalg.norm(p) < 1e-6 and np.linalg.norm(c) < 1e-6

    same_point = {b}
    grew = True
    while grew:  # descendants through offset-free joints
        grew = False
        for child_body, parent_body in parent_of.items():
            if parent_body in same_point and child_body not in same_point and zero_offset(joint_of[child_body]):
                same_point.add(child_body)
                grew = True
    path_bodies = []
    x = b
    while True:
        path_bodies.append(x)
        if x == root_body:
            break
        x = parent_of[x]
    out = []
    for depth, body in enumerate(path_bodies):
        owners = same_point if depth == 0 else {body}
        here = [k for k, kb in enumerate(kp_body) if kb in owners]
        # the foot (an offset point at the end of the lower leg) comes before the knee (its origin)
        here.sort(key=lambda k: (0 if kp_names[k].endswith("_foot") else 1, k))
        out.extend(k for k in here if k not in out)
    if len(out) > CHAIN_MAX_KEYPOINTS:
        raise ValueError(f"body {builder.body_label[b]} has {len(out)} keypoints on its path to the base; "
                         f"at most {CHAIN_MAX_KEYPOINTS} are supported")
    return out


def _filter_self_collisions(builder, spec: RobotSpec, shapes, groups) -> None:
    keep = {frozenset(p) for p in spec.self_collision_pairs}
    known = {"body", "legs", "arm_proximal", "arm_distal"}
    for p in spec.self_collision_pairs:
        unknown = set(p) - known
        if unknown:
            raise ValueError(f"unknown self-collision group(s) {sorted(unknown)}; groups are {sorted(known)}")
    for i, a in enumerate(shapes):
        ga = groups[builder.shape_body[a]]
        for b in shapes[i + 1:]:
            gb = groups[builder.shape_body[b]]
            if builder.shape_body[a] == builder.shape_body[b] or frozenset((ga, gb)) not in keep:
                builder.add_shape_collision_filter_pair(a, b)


@dataclass(frozen=True)
class GripGeometry:
    """How the gripper closes on one object's grasp (builder-local numbers, see :func:`fit_grip`)."""

    contact_angle: float
    """Finger joint angle at which the finger touches the material [rad] (closed is 0, open < 0)."""
    finger_kp: float
    """Position gain of the finger servo [N m/rad]."""
    pad_conformed: bool

    def hold_target(self, grip_torque: float, closed: float) -> float:
        """Finger servo target that presses on the material with ``grip_torque`` [N m] (never past
        ``closed``)."""
        squeeze = grip_torque / self.finger_kp
        if closed >= self.contact_angle:
            return min(self.contact_angle + squeeze, closed)
        return max(self.contact_angle - squeeze, closed)


def fit_grip(builder, robot: RobotLayout, thickness: float, edge: float) -> GripGeometry:
    """Find where the finger closes on material of ``thickness`` held on the jaw, and (with
    ``robot.spec.finger_pad_conform``) re-pose the finger's pad to lie flat on it there.

    Geometry in the gripper (wrist) body frame: the jaw's surface is the plane
    ``z = gripper_offset[2]``; the material lies on it, ``thickness`` thick, centred on the jaw
    point ``x = gripper_offset[0]`` and ending ``edge`` closer to the wrist. The finger turns about
    its joint's axis (the y axis of its anchor frame); closing is toward +angle. The contact angle
    is the one at which the finger pad's lowest face point over the material first reaches the
    material's surface (bisection over the joint range).

    Raises:
        ValueError: the finger has no box pad, its joint does not turn about the wrist's y axis, or
            the material is thicker than the finger opens.
    """
    import newton

    spec = robot.spec
    joint = next(j for j in range(robot.root_joint, len(builder.joint_type))
                 if builder.joint_child[j] == robot.finger_body)
    if builder.joint_parent[joint] != robot.gripper_body:
        raise ValueError("the finger joint must connect the finger to the gripper (last arm joint's) body")
    X_p = np.asarray(builder.joint_X_p[joint], dtype=np.float64)
    pivot, q_p = X_p[:3], X_p[3:]
    axis = np.asarray(builder.joint_axis[builder.joint_qd_start[joint]], dtype=np.float64)
    if not np.allclose(np.abs(axis), [0.0, 1.0, 0.0], atol=1e-6) or not np.allclose(np.abs(q_p[3]), 1.0, atol=1e-6):
        raise ValueError("fit_grip expects the finger to turn about the wrist frame's y axis")
    sign = float(np.sign(axis[1]))
    dof = builder.joint_qd_start[joint]
    lower, upper = float(builder.joint_limit_lower[dof]), float(builder.joint_limit_upper[dof])
    pads = [s for s in robot.gripper_shapes if builder.shape_body[s] == robot.finger_body
            and builder.shape_type[s] == int(newton.GeoType.BOX)]
    if not pads:
        raise ValueError("the finger body has no box collision shape to act as its pad")
    pad = pads[0]
    X_s = np.asarray(builder.shape_transform[pad], dtype=np.float64)
    half = np.asarray(builder.shape_scale[pad], dtype=np.float64)
    jaw_x, jaw_z = float(spec.gripper_offset[0]), float(spec.gripper_offset[2])
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    local = quat_rotate(X_s[3:], corners) + X_s[:3]  # pad corners in the finger frame

    def lowest(angle: float) -> float:
        """Lowest pad point over the material (x >= jaw_x - edge), wrist frame z, at ``angle``."""
        pts = (axis_angle_to_matrix([0.0, sign * angle, 0.0]) @ local.T).T + pivot
        # the pad's edges over the material: clip the box's x-extent to the material's
        over = pts[:, 0] >= jaw_x - edge
        if over.all() or not over.any():
            return float(pts[:, 2].min()) if over.any() else float("inf")
        # pad crosses the material's edge: the lowest point is a corner over it or the crossing
        zs = list(pts[over, 2])
        for i in range(len(pts)):
            for k in range(len(pts)):
                a, b = pts[i], pts[k]
                if over[i] and not over[k]:
                    t = (jaw_x - edge - a[0]) / (b[0] - a[0])
                    zs.append(a[2] + t * (b[2] - a[2]))
        return float(min(zs))

    surface = jaw_z + thickness
    closed, opened = (upper, lower) if upper > lower else (lower, upper)
    if lowest(opened) < surface:
        raise ValueError(f"the finger cannot open wide enough for material {thickness * 1000:.0f} mm thick")
    lo, hi = opened, closed  # lowest() decreases toward closed
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if lowest(mid) > surface else (lo, mid)
    angle = 0.5 * (lo + hi)
    conformed = False
    if spec.finger_pad_conform:
        # in the wrist frame at the contact angle the pad is axis-aligned, its inner (-z) face on the
        # material, centred over the jaw point; back in the finger frame that is:
        R = axis_angle_to_matrix([0.0, sign * angle, 0.0])
        centre_w = np.array([jaw_x, X_s[1], surface + half[2]])
        pos_f = R.T @ (centre_w - pivot)
        a = -sign * angle  # the pad's own rotation about y undoes the finger's
        quat_f = quat_from_axis_angle([0.0, a, 0.0])
        import warp as wp

        builder.shape_transform[pad] = wp.transform(wp.vec3(*pos_f), wp.quat(*quat_f))
        conformed = True
    kp = float(builder.joint_target_ke[dof])
    if not kp > 0.0:
        raise ValueError("the finger joint has no position servo (kp = 0)")
    return GripGeometry(contact_angle=angle, finger_kp=kp, pad_conformed=conformed)
