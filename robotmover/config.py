"""Configuration: frozen, keyword-only dataclasses; variants via ``dataclasses.replace``.

One :class:`EnvConfig` says everything an environment needs: object, mode, method, world
count, device, physics and reward settings. :func:`override` applies ``section.field=value``
strings (what the CLI's ``--set`` takes) to any of these dataclasses.

Every value is checked where it is defined: ``__post_init__`` checks each field's type (numbers
finite, integers integral, tuples of the right length) and its range or choices, and a bad value
raises :class:`~robotmover.errors.ConfigError` naming ``Class.field``. The same checks run for a
config read back from a run folder or a checkpoint.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import typing
from dataclasses import dataclass, field

from robotmover.errors import ConfigError
from robotmover.methods import METHODS

__all__ = [
    "METHODS",
    "MODES",
    "ActionConfig",
    "EnvConfig",
    "ResetConfig",
    "RewardConfig",
    "SolverConfig",
    "TerminationConfig",
    "from_dict",
    "override",
    "validate",
]

MODES = ("sd", "fd")
"""Simplified dynamics (velocity-driven base) and full dynamics (every motor)."""


# ------------------------------------------------------------------------------------ validation
def at_least(lo, *, strict: bool = False):
    """Rule: ``value >= lo`` (``> lo`` when strict); applied to each element of a tuple."""
    def rule(v):
        return None if (v > lo if strict else v >= lo) else f"{'>' if strict else '>='} {lo}"
    return rule


def at_most(hi):
    """Rule: ``value <= hi``; applied to each element of a tuple."""
    return lambda v: None if v <= hi else f"<= {hi}"


def between(lo, hi, *, lo_open: bool = False):
    """Rule: ``lo <= value <= hi`` (``lo < value`` when lo_open); applied to each element of a tuple."""
    def rule(v):
        ok = (lo < v if lo_open else lo <= v) and v <= hi
        return None if ok else f"in {'(' if lo_open else '['}{lo}, {hi}]"
    return rule


def one_of(*options):
    """Rule: the value is one of ``options``."""
    def rule(v):
        return None if v in options else f"one of {', '.join(map(str, options))}"
    rule.choices = options
    return rule


def ordered_range(lo_min: float):
    """Rule for a (low, high) pair: ``lo_min < low <= high``."""
    def rule(v):
        return None if lo_min < v[0] <= v[1] else f"a range (low, high) with {lo_min} < low <= high"
    rule.whole = True
    return rule


@functools.cache
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _type_problem(value, typ) -> str | None:
    """What is wrong with ``value`` as a ``typ`` (None: nothing)."""
    origin = typing.get_origin(typ)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = typing.get_args(typ)
        if value is None and type(None) in args:
            return None
        problems = [_type_problem(value, a) for a in args if a is not type(None)]
        return None if any(p is None for p in problems) else problems[0]
    if origin is tuple:
        args = typing.get_args(typ)
        if not isinstance(value, tuple):
            return f"a tuple, got {type(value).__name__}"
        if len(args) == 2 and args[1] is Ellipsis:
            inner = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                return f"{len(args)} values, got {len(value)}"
            inner = list(args)
        for item, t in zip(value, inner):
            p = _type_problem(item, t)
            if p is not None:
                return f"a tuple of {getattr(t, '__name__', t)} ({p})"
        return None
    if typ is bool:
        return None if isinstance(value, bool) else f"true or false, got {value!r}"
    if typ is int:
        return None if isinstance(value, int) and not isinstance(value, bool) else f"an integer, got {value!r}"
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"a number, got {value!r}"
        return None if math.isfinite(value) else f"a finite number, got {value!r}"
    if typ is str:
        return None if isinstance(value, str) else f"a string, got {value!r}"
    if dataclasses.is_dataclass(typ):
        return None if isinstance(value, typ) else f"a {typ.__name__}, got {type(value).__name__}"
    return None


def validate(cfg, **rules) -> None:
    """Check every field of the dataclass ``cfg``: its type (see the module docstring) and ``rules``.

    ``rules`` maps field names to rules (:func:`at_least`, :func:`between`, :func:`one_of`, ...).

    Raises:
        ConfigError: naming ``Class.field``, what it must be and what it is.
    """
    cls = type(cfg)
    hints = _hints(cls)
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        name = f"{cls.__name__}.{f.name}"
        problem = _type_problem(value, hints[f.name])
        if problem is not None:
            raise ConfigError(f"{name} must be {problem}")
        rule = rules.get(f.name)
        if rule is None or value is None:
            continue
        items = value if isinstance(value, tuple) and not getattr(rule, "whole", False) else (value,)
        for item in items:
            need = rule(item)
            if need is not None:
                if hasattr(rule, "choices"):
                    raise ConfigError(f"unknown {f.name} {item!r} ({name}); choose one of "
                                      f"{', '.join(map(str, rule.choices))}")
                raise ConfigError(f"{name} must be {need}, got {value!r}")


_NONNEG = at_least(0.0)
_POS = at_least(0.0, strict=True)
_PENALTY = at_most(0.0)


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    """Reward terms and weights (see ``robotmover.kernels.reward`` for the formulas)."""

    method: str = "robotmover"
    """Which method is rewarded, a row of ``robotmover.methods.METHODS``: robotmover, rl, rl_ee, rl_ik, rl_ig."""
    method_weight: float = 1.0
    """Weight of the active method's terms against the regularizers. Kept 1: RobotMover's chain factor
    (~0.39-0.41) makes its regularizers weigh ~2.6x more than RL's, but 2.5-2.56, which restores RL's
    ratio, measured no gain in either action (docs/results.md, "RL's regularizer ratio does not close
    the gap")."""
    chain_weights: tuple[float, ...] = (0.6, 0.4, 0.3, 0.2, 0.1)
    """alpha_i of the chain segments, object side first (largest at i = 0, as the paper says)."""
    w_pos: float = 1.0
    """Object position error weight in err_obj [1/m]."""
    w_heading: float = 0.5
    """Object heading error weight [1/rad]."""
    w_vel: float = 0.5
    """Object planar velocity error weight [s/m]."""
    w_yaw_rate: float = 0.2
    """Object yaw-rate error weight [s/rad]."""
    w_ee: float = 2.0
    """RL-EE: hand-vs-gripper distance weight [1/m]."""
    w_ik: float = 2.0
    """RL-IK: local hand-vs-gripper distance weight [1/m]."""
    w_ig: float = 2.0
    """RL-IG: mean normalized edge error weight."""
    force_min: float = 0.1
    """Gripper-object force above which the gripper is in contact [N]."""
    gate_baselines: bool = False
    """Also zero the baselines' reward without gripper contact (the paper gates RobotMover only)."""
    # Regularizer weights are per control step and kept below the imitation term's typical value:
    # a mostly negative per-step reward would teach the policy to end episodes early.
    base_height: float = -2.0
    """Weight of (h - h*)^2 [1/m^2]."""
    torque: float = -1.0e-6
    """Weight of sum tau^2 [1/(N m)^2] (legs and arm: standing costs ~0.01 per step)."""
    orientation: float = -1.0
    """Weight of roll^2 + pitch^2 (projected gravity)."""
    action_rate: float = -0.005
    """Weight of sum (a - a_prev)^2."""
    robot_ig_scale: float | None = None
    """The robot's body scale for interaction-graph edges [m]; None: the gripper-to-base path
    length of its chain (the demonstrator's scale is the same path, hand to pelvis)."""

    def __post_init__(self):
        if isinstance(self.chain_weights, tuple) and len(self.chain_weights) != 5:
            raise ConfigError(f"RewardConfig.chain_weights needs 5 values (one per chain segment), got "
                              f"{len(self.chain_weights)}")
        validate(self, method=one_of(*METHODS), method_weight=_NONNEG, chain_weights=_NONNEG, w_pos=_NONNEG,
                 w_heading=_NONNEG, w_vel=_NONNEG, w_yaw_rate=_NONNEG, w_ee=_NONNEG, w_ik=_NONNEG, w_ig=_NONNEG,
                 force_min=_NONNEG, base_height=_PENALTY, torque=_PENALTY, orientation=_PENALTY,
                 action_rate=_PENALTY, robot_ig_scale=_POS)

    def term_weights(self) -> dict[str, float]:
        """Weight of every reward term: the method's row (times ``method_weight``) and the regularizers."""
        from robotmover.kernels.reward import TERMS

        w = dict.fromkeys(TERMS, 0.0)
        for term, weight in METHODS[self.method].terms.items():
            w[term] += self.method_weight * weight
        for term in ("base_height", "torque", "orientation", "action_rate"):
            w[term] += getattr(self, term)
        return w


@dataclass(frozen=True, kw_only=True)
class ActionConfig:
    """How policy actions become PD targets and base velocities."""

    clip: float = 1.0
    """Actions are clipped to [-clip, clip] before scaling."""
    sd_scale: tuple[float, ...] = (1.0, 0.8, 0.1, 0.2, 0.2, 1.0, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.0325)
    """SD: base (vx, vy, vz) [m/s], (wx, wy, wz) [rad/s], then one offset per arm joint and the gripper's
    [rad] (Spot's 6 + 1; another robot needs one value per SD action column, the env checks). The base
    limits cover the demonstrations (object up to 0.78 m/s, 0.6 m/s sideways, 0.58 rad/s) plus the
    lever of ~1 m between the object and the base in turns, below Spot's 1.6 m/s top speed. The
    gripper's offset is RobotSpec.grip_torque / kp, the squeeze of the hold: an action of -1 leaves
    the finger's target at the material (no squeeze), 0 holds the grasp as at reset, +1 squeezes twice
    as hard; it cannot open the gripper (no task here releases the object).
    Arm offsets of 0.1 instead of 0.3 rad (with base_frame='object', H200, 3.5 min) raised RobotMover's
    held-out chair score from 0.685 to 0.773 (three seeds; 0.788 after 8.6 min alone on an H100), RL's
    and RL-EE's by 0.06-0.10: the arm can no longer do the base's work. The default keeps 0.3 until the
    robot frame is measured with 0.1 (docs/results.md, "Less arm authority", "Nine minutes alone")."""
    base_accel: float = 0.0
    """SD: a linear acceleration limit of the base toward its commanded velocity [m/s^2] (a stand-in for
    the smoothing of Spot's own velocity controller); 0: the base takes each command at once. Off by
    default, the paper's velocity-driven base. At 2 m/s^2 (and base_ang_accel 2) exploration noise of
    std 0.3 drops 1 of 22 probe episodes instead of 18 of 32 and the scripted ceilings hardly move
    (chair 0.953 / 0.940, stick 0.783 / 0.811); training does not gain (H200, RobotMover, object frame:
    0.716 against 0.685 held-out, about what that run's extra steps are worth; docs/results.md, "Less
    arm authority")."""
    base_ang_accel: float = 0.0
    """SD: the base's angular acceleration limit [rad/s^2]; 0: none."""
    base_frame: str = "robot"
    """SD: what the base columns (vx, vy, wz) command. 'robot' (default, the paper's): the robot root's
    twist in its own frame. 'object': the held object's desired twist (vx, vy in the object-plane frame,
    the frame of the observed target velocity; wz its yaw rate), turned into the root's twist through the
    rigid-grasp lever arm (`kernels.action.object_frame_bases`): the object's pose is the one held in the
    hand at the episode's first step (the reset's forward kinematics; from the open start, where the
    open hand sits 3 cm off the grasp then), carried along with the hand, so the policy still needs no
    object state. Copying the observed target velocity into these columns is then the `feedforward` agent. A
    deliberate departure from the paper's action, for the lever measured in docs/results.md ("What the
    observation allows"); vz, wx, wy stay the root's. Two robots per world (chain per_robot): each
    robot's columns are read so, and the world moves the mean of the robots' object twists, every base
    following that one rigid motion of the object through its own lever arm, so the two bases no longer
    pull the held table between them (docs/two-arm.md). SD only."""
    fd_scale: tuple[float, ...] = (0.25,) * 12 + (0.3,) * 6 + (0.0325,)
    """FD: one target offset per motor [rad] (Spot: 12 leg, 6 arm, 1 gripper; the gripper's as in sd_scale)."""

    def scale(self, mode: str) -> tuple[float, ...]:
        return self.sd_scale if mode == "sd" else self.fd_scale

    def __post_init__(self):
        validate(self, clip=_POS, sd_scale=_NONNEG, fd_scale=_NONNEG, base_accel=_NONNEG, base_ang_accel=_NONNEG)
        if self.base_frame not in ("robot", "object"):
            raise ConfigError(f"ActionConfig.base_frame must be 'robot' or 'object', got {self.base_frame!r}")


@dataclass(frozen=True, kw_only=True)
class ResetConfig:
    """Episode starts: placement retargeting, noise, domain randomization."""

    start: str = "grasped"
    """How an episode starts. 'grasped' (the design spec's reset, default): the arm's jaw on the grasp,
    the finger closed on the material, the zero action holding it. 'open' (the paper's simulation:
    the robot "at its default pose" with "the gripper positioned near the object, allowing blind
    contact"): the arm solved for a jaw point ``standoff`` back from the grasp along its approach and
    ``clearance`` off the material, the gripper fully open; the gripper's action column then spans open (-1) to the holding squeeze (+1),
    the zero action half-closed, and an episode that has not touched the object within
    ``TerminationConfig.grasp_time`` ends as dropped. One robot per world."""
    standoff: float = 0.03
    """'open' start: how far back along the grasp's approach the jaw point starts [m]. The SD arm action
    (+-0.3 rad offsets from the start pose) bounds it: over 32 chair resets the grasp is up to 0.25 rad
    (elbow) from the start at 0.03 m, 0.43 rad at 0.05 m, out of the action's reach."""
    clearance: float = 0.015
    """'open' start: how far the jaw starts off the material's face, along the jaw's normal [m] (the
    arm's PD sags by ~1-3 cm under gravity when nothing supports the hand: without it the open jaw
    lands on the material's edge)."""
    reach: float | None = None
    """Horizontal shoulder-to-grasp distance the object placement is retargeted to [m]; None: the
    robot's own (``RobotSpec.reach``, 0.62 m for Spot)."""
    pos_noise: float = 0.03
    """Object position noise, uniform +- [m]."""
    yaw_noise: float = 0.08
    """Object yaw noise, uniform +- [rad]."""
    height_noise: float = 0.03
    """Base height noise, uniform +- [m]."""
    mass_scale: tuple[float, float] = (0.7, 1.3)
    """Object mass scale range (inertia scales alike)."""
    friction_scale: tuple[float, float] = (0.6, 1.4)
    """Object friction range as a multiple of the object's nominal friction (the training objects'
    nominal 0.25 gives 0.15-0.35: furniture sliding on a smooth floor; see docs/results.md)."""
    mass_constants: str = "fast"
    """How randomized masses reach MuJoCo: 'fast' writes MuJoCo's body mass, COM and inertia for all
    worlds (two small kernels); 'exact' also recomputes MuJoCo's derived constants (set_const:
    subtree masses, the inverse weights that scale constraint softness), which costs ~8 ms per step
    at 4096 worlds on an H100, about a fifth of the step. The dynamics use the new mass either way."""
    min_episode_s: float = 3.0
    """An episode starts at least this long before its clip ends [s]."""
    clip_repeat: str = ""
    """Draw the training clips of some kinds more often: ``KIND=N[,KIND=N...]`` counts each clip of KIND
    N times in the pool episodes start from (uniformly), e.g. ``sideways=3``. Kinds as
    ``robotmover.demos.kinds`` names them (``forward``, ``sideways``, ``turn``, ``sideways+turn``, ...);
    '' (default): every clip once. RobotMover lost most on pure sideways clips (docs/results.md, "Nine
    minutes alone"); ``sideways=3`` did not raise their score (three seeds, H200: docs/results.md, "More
    sideways episodes"), so it stays off."""
    clip_curriculum: float = 0.0
    """Share of the reset's pool drawn by how badly each training clip is tracked (0: off, the static pool;
    up to 1): once per training iteration each clip's running training tracking score is updated from its
    finished episodes and that share of the pool is spread over the clips in proportion to
    ``max(1 - score, 0.05)`` (times their ``clip_repeat`` count); the rest stays the static pool
    (``robotmover.curriculum``). The issue's "curriculum on clip speed" in its adaptive form: the sideways
    clips RobotMover tracks worst are drawn more often without naming them. At 0.5 it drew them as
    predicted and scored 0.04 lower held-out (one seed, H200: docs/results.md, "More sideways episodes"),
    so it stays off."""
    ik_iterations: int = 30
    """Damped-least-squares iterations of the reset IK."""
    splay: float = 0.35
    """Two robots per world (chain per_robot): each robot's yaw away from the other [rad]; 0.35 (20 deg)
    keeps two Spots' shoulders >= 0.6 m apart at the grasps' smallest spacing (0.2 m)."""
    grasp_spacing: float = 0.2
    """Two robots per world: the smallest distance between their grasps along the grasped edge [m]."""
    grasp_margin: float = 0.12
    """Two robots per world: how far a grasp stays from the end of the grasped edge [m] (0.12 keeps a
    turned gripper's lower jaw clear of a table's corner legs: at 0.05 it pressed into the coffee
    table's leg with ~3 kN)."""

    def __post_init__(self):
        validate(self, start=one_of("grasped", "open"), standoff=between(0.0, 0.3),
                 clearance=between(0.0, 0.1),
                 splay=between(0.0, 0.5 * math.pi), grasp_spacing=_POS, grasp_margin=_NONNEG, reach=_POS, pos_noise=_NONNEG, yaw_noise=between(0.0, math.pi), height_noise=_NONNEG,
                 mass_scale=ordered_range(0.0), friction_scale=ordered_range(0.0),
                 mass_constants=one_of("fast", "exact"), min_episode_s=_NONNEG, ik_iterations=at_least(1),
                 clip_curriculum=between(0.0, 1.0))
        self.clip_repeats()  # refuses a malformed value now, not at the env's build

    def clip_repeats(self) -> dict[str, int]:
        """``clip_repeat`` as {kind: count}."""
        from robotmover.demos.kinds import KINDS

        out = {}
        for item in filter(None, (p.strip() for p in self.clip_repeat.split(","))):
            kind, eq, n = item.partition("=")
            kind = kind.strip()
            if not eq or kind not in KINDS or not n.strip().isdigit() or int(n) < 1:
                raise ConfigError(f"ResetConfig.clip_repeat: {item!r} is not KIND=N with N >= 1 and KIND one of "
                                  f"{', '.join(KINDS)}")
            if kind in out:
                raise ConfigError(f"ResetConfig.clip_repeat names {kind!r} twice")
            out[kind] = int(n)
        return out


@dataclass(frozen=True, kw_only=True)
class TerminationConfig:
    """When an episode ends."""

    drop_time: float = 1.0
    """Episode ends after this long without gripper contact [s]."""
    grasp_time: float = 2.0
    """'open' start (``ResetConfig.start``): an episode that has not touched the object this long after
    its start ends as dropped [s]; from the first contact on, ``drop_time`` applies."""
    collision: bool = True
    """End the episode when the object touches a non-gripper robot body."""
    collision_force: float = 5.0
    """Object-robot force that counts as a collision [N]."""
    base_height_min: float = 0.25
    """FD: the robot has fallen below this base height [m]."""
    base_tilt_max: float = 0.8
    """The robot has fallen past this base tilt [rad]."""
    object_tilt_max: float = 0.9
    """The object has tipped past this tilt from upright [rad]."""
    episode_length_s: float = 20.0
    """Time-out [s] (an episode also times out at the end of its clip)."""

    def __post_init__(self):
        validate(self, drop_time=_POS, grasp_time=_POS, collision_force=_NONNEG, base_height_min=_NONNEG,
                 base_tilt_max=between(0.0, math.pi, lo_open=True), object_tilt_max=between(0.0, math.pi, lo_open=True),
                 episode_length_s=_POS)


@dataclass(frozen=True, kw_only=True)
class SolverConfig:
    """MuJoCo-Warp physics settings."""

    substeps: int = 10
    """Physics substeps per 20 Hz control step."""
    iterations: int = 10
    """MuJoCo solver iterations per substep."""
    ls_iterations: int = 10
    """MuJoCo line-search iterations per solver iteration."""
    solver: str = "newton"
    """MuJoCo's constraint solver: 'newton' (a Cholesky factorization per iteration, few iterations) or
    'cg' (conjugate gradient: cheaper iterations, more of them)."""
    tolerance: float = 1e-8
    """MuJoCo's solver tolerance (its default): a world stops iterating when its cost improves by less.
    Loosening it to 1e-4 barely shortens the solve here (docs/measurements.md, "What a captured substep
    iterates"): the threshold is not what stops most worlds, and the iteration cap binds."""
    ls_tolerance: float = 0.01
    """MuJoCo's line-search tolerance (its default)."""
    cone: str = "pyramidal"
    """Friction cone: 'pyramidal' or 'elliptic'."""
    integrator: str = "implicitfast"
    """MuJoCo integrator: 'euler', 'implicitfast', 'implicit' or 'rk4'."""
    multiccd: bool = True
    """MuJoCo's multi-point convex collision: up to 4 contacts per pair of convex shapes (a box pad on a
    cylindrical pole) instead of 1, so such a pinch resists twisting."""
    impratio: float = 1.0
    """MuJoCo's frictional-to-normal constraint impedance ratio: above 1 friction is stiffer (less
    creep in a pinch grasp)."""
    nconmax: int | None = None
    """Contacts per world (MuJoCo-Warp pools nconmax x world_count); None: sized from the scene."""
    njmax: int | None = None
    """Constraint rows per world; None: sized from the scene."""

    def __post_init__(self):
        validate(self, substeps=at_least(1), iterations=at_least(1), ls_iterations=at_least(1),
                 cone=one_of("pyramidal", "elliptic"), solver=one_of("newton", "cg"),
                 tolerance=between(0.0, 1.0, lo_open=True), ls_tolerance=between(0.0, 1.0, lo_open=True),
                 integrator=one_of("euler", "rk4", "implicit", "implicitfast", "discrete"),
                 impratio=at_least(1.0), nconmax=at_least(1), njmax=at_least(1))


_DEVICE = re.compile(r"cpu|cuda(:\d+)?")


@dataclass(frozen=True, kw_only=True)
class EnvConfig:
    """Everything an environment needs: object, mode, method, worlds, device, physics and reward."""

    object: str = "chair"
    """Object to move (``robotmover.scenes.objects.object_names()``)."""
    robot: str = "spot_arm"
    """Robot that moves it (``robotmover.scenes.robot.robot_names()``; ``register_robot`` adds one)."""
    demos: str | None = None
    """Reference bank / demonstration file (.npz), or a named default set (two-arm-symmetric,
    two-arm-asymmetric, two-arm-mixed: synthetic two-arm coffee-table clips; chair-n250, chair-seed1
    and the like: the default synthetic set of another size or generator seed,
    ``robotmover.demos.named_set``); None: the default synthetic set of the object's category."""
    chain: str = "bank"
    """Which human chain the robots imitate. 'bank': the bank's own (one-arm clips: the dominant arm;
    two-arm clips as the bank was built, aggregated by default). Two-arm sets only: 'aggregate' (the
    node-wise midpoint of the left and right chains, same endpoints; paper eq. two_arms), 'left',
    'right', or 'per_robot': two robots per world, robot 0 imitating the left arm and robot 1 the
    right, one centralized policy over both (the paper's multi-robot collaboration)."""
    demo_category: str | None = None
    """Demonstration category to train on; None: the object's own (the cart uses chair demos)."""
    legs_touch_ground: bool | None = None
    """Whether the robot's legs collide with the ground; None: in FD only (in SD the base is kinematic
    and the legs carry no weight; they still collide with the object)."""
    weld_legs: bool | None = None
    """Weld the leg joints at their standing pose (no leg DOF, servo or torque in the solver; the legs
    keep their mass, shapes and keypoints, and are observed at the home angles with zero velocity);
    None: in SD, where the policy does not move the legs and the base is kinematic. FD actuates
    the legs, so it cannot weld them."""
    clips: str = "train"
    """Which reference clips episodes are drawn from: 'train' (the bank minus every 5th clip in name
    order, which evaluation holds out), 'eval' (only those) or 'all'."""
    mode: str = "sd"
    """'sd': simplified dynamics (base twist, arm and gripper targets; kinematic base; 13 actions for Spot);
    'fd': full dynamics (a target per motor; 19 for Spot)."""
    num_envs: int = 8
    """Parallel worlds, >= 1 (the CLI's --num-envs: 4096 on a GPU, 16 on a CPU by default)."""
    device: str | None = None
    """'cpu', 'cuda:0', ...; None: cuda:0 when available, else cpu."""
    seed: int = 0
    """Seed of the reset noise (each world draws its own stream from it), in [0, 2^31)."""
    control_dt: float = 0.05
    """Policy period [s] (20 Hz)."""
    cuda_graph: bool = True
    """Capture the step in a CUDA graph on GPU (always eager on CPU)."""
    critic_chain: bool = False
    """Append the reference chain's segment directions (3 per segment, object-plane frame) to the
    critic's observation. RobotMover's chain term moves with the demonstrator's arm, which the
    paper's critic (object state and target) does not see, so its part of the return enters the
    advantages as noise; off by default (the paper's critic), a lever to measure."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    action: ActionConfig = field(default_factory=ActionConfig)
    reset: ResetConfig = field(default_factory=ResetConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)

    def __post_init__(self):
        validate(self, mode=one_of(*MODES), num_envs=at_least(1), seed=between(0, 2**31 - 1),
                 control_dt=_POS, demo_category=one_of("chair", "table", "stick"),
                 clips=one_of("train", "eval", "all"),
                 chain=one_of("bank", "aggregate", "left", "right", "per_robot"))
        if self.device is not None and not _DEVICE.fullmatch(self.device):
            raise ConfigError(f"EnvConfig.device must be cpu, cuda or cuda:<index>, got {self.device!r}")
        if self.demos is not None and not self.demos.strip():
            raise ConfigError("EnvConfig.demos must be a file name or None, got an empty string")
        if self.weld_legs and self.mode == "fd":
            raise ConfigError("EnvConfig.weld_legs=true needs mode sd: FD's actions drive the leg joints")
        from robotmover.scenes.objects import get_object
        from robotmover.scenes.robot import get_robot

        get_object(self.object)  # fails with the list of known objects
        get_robot(self.robot)

    @property
    def method(self) -> str:
        return self.reward.method

    @property
    def welds_legs(self) -> bool:
        """Whether the env welds the legs (``weld_legs``, None resolved: SD only)."""
        return self.mode == "sd" if self.weld_legs is None else self.weld_legs

    @property
    def robot_count(self) -> int:
        """Robots per world: 2 with ``chain='per_robot'``, else 1."""
        return 2 if self.chain == "per_robot" else 1


def _convert(value: str, typ):
    origin = typing.get_origin(typ)
    if typ is bool:
        if value.lower() in ("1", "true", "yes", "on"):
            return True
        if value.lower() in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"expected true or false, got {value!r}")
    if origin is tuple:
        args = typing.get_args(typ)
        parts = [p for p in value.replace(",", " ").split() if p]
        inner = args[0]
        return tuple(_convert(p, inner) for p in parts)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(typ) if a is not type(None)]
        if value.lower() in ("none", "null"):
            return None
        return _convert(value, args[0])
    if typ is str:
        return value
    if typ in (int, float):
        try:
            return typ(value)
        except ValueError:
            raise ConfigError(f"expected {'an integer' if typ is int else 'a number'}, got {value!r}") from None
    raise ConfigError(f"cannot set a field of type {typ}")


def override(cfg, assignments: list[str]):
    """Apply ``a.b.c=value`` assignments to a (nested) frozen dataclass, returning a new one.

    Unknown names fail with the list of valid ones; values are checked by the dataclasses.

    Raises:
        ConfigError: naming the assignment and the field.
    """
    for item in assignments:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form name=value")
        key, value = item.split("=", 1)
        try:
            cfg = _set(cfg, key.strip().replace("-", "_").split("."), value.strip())
        except ConfigError as e:
            raise ConfigError(f"override {item!r}: {e}") from None
    return cfg


def _set(obj, path: list[str], value: str, done: tuple[str, ...] = ()):
    hints = _hints(type(obj))
    names = [f.name for f in dataclasses.fields(obj)]
    name = path[0]
    where = ".".join((*done, name))
    if name not in names:
        from robotmover.config_doc import field_docs, suggest

        here = ".".join(done)
        every = [d.path for d in field_docs(type(obj), f"{here}." if here else "") if not d.section]
        close = suggest(where, every) or suggest(name, names)
        hint = f"; did you mean {' or '.join(close)}?" if close else ""
        raise ConfigError(f"unknown config field {where!r}: {type(obj).__name__} has no field {name!r}{hint} "
                         f"(its fields: {', '.join(names)}; `robotmover config` lists every field)")
    current = getattr(obj, name)
    if len(path) > 1:
        if not dataclasses.is_dataclass(current):
            raise ConfigError(f"{where} is a field, not a section: set it as {where}=VALUE")
        return dataclasses.replace(obj, **{name: _set(current, path[1:], value, (*done, name))})
    if dataclasses.is_dataclass(current):
        raise ConfigError(f"{where} is a section; set one of its fields ({where}.FIELD=VALUE)")
    try:
        converted = _convert(value, hints[name])
    except ValueError as e:
        raise ConfigError(f"{where}={value}: {e}") from None
    return dataclasses.replace(obj, **{name: converted})


def from_dict(cls, data, *, where: str = ""):
    """Rebuild a (nested) config dataclass from its ``dataclasses.asdict`` form (e.g. read from JSON).

    Unknown keys and values of the wrong type are errors naming the field (``where`` prefixes the
    message, e.g. the file's name); missing keys take their defaults.

    Raises:
        ConfigError
    """
    prefix = f"{where}: " if where else ""
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix}{cls.__name__} must be a JSON object, got {type(data).__name__}")
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{prefix}{cls.__name__} has no field(s) {', '.join(map(repr, unknown))}")
    kwargs = {}
    for name, v in data.items():
        t = hints[name]
        if dataclasses.is_dataclass(t):
            v = from_dict(t, v, where=where)
        elif isinstance(v, list):
            v = tuple(tuple(x) if isinstance(x, list) else x for x in v)
        kwargs[name] = v
    try:
        return cls(**kwargs)
    except ConfigError as e:
        raise ConfigError(f"{prefix}{e}") from None
