"""Rewards: RobotMover's Interaction-Chain imitation reward, the four baselines, regularizers.

One kernel writes one column per term into ``terms[world_count, TERM_COUNT]``; the reward is
``sum_k weight[k] * terms[:, k]``, so which method trains is a choice of weights, not code.
Every method's term is computed every step (it costs little) so a run can be scored on the
others' measures too. Term values (positive numbers; the weights carry the sign):

- ``imitation`` (RobotMover): ``exp(-err_c) * 1(f_ee > f_min)`` with the chain error
  ``err_c = err_obj + sum_{i<N} alpha_i ||q_h,i - q_r,i||``, N = min(human, robot) segments
  from the object side (paper eq. norm_error / imi_2).
- ``track`` (RL): ``exp(-err_obj)``: the object trajectory only.
- ``ee`` (RL-EE): ``exp(-(err_obj + w_ee ||hand_ref - gripper||))``, both global.
- ``ik`` (RL-IK): ``exp(-(err_obj + w_ik ||hand_ref_local - gripper_local||))``, the hand in the
  demonstrator-plane frame and the gripper in the robot-plane frame.
- ``ig`` (RL-IG): ``exp(-(err_obj + w_ig mean_e ||e_h - e_r||))`` over 15 interaction-graph
  edges: (5 agent keypoints) x (3 object keypoints), each edge vector in the object-plane frame
  divided by the agent's body scale.
- ``base_height`` ``(h - h*)^2``, ``torque`` ``sum tau^2``, ``orientation`` ``roll^2 + pitch^2``
  (from the projected gravity), ``action_rate`` ``sum (a - a_prev)^2`` (after legged_gym).
- ``chain_error`` ``err_c`` itself, for logging.

``err_obj = w_pos ||p_h - p_r|| + w_heading |wrap(psi_h - psi_r)| + w_vel ||v_h,xy - v_r,xy||
+ w_yaw_rate |w_h,z - w_r,z|``: the object's position, heading and velocity (the paper's
``x^ao``), the reference aligned onto the world.

The tracking score's running sum ``exp(-(||dxy|| + |dpsi|))`` is accumulated here too.
"""

from __future__ import annotations

import warp as wp

import numpy as np

from .geometry import heading_of, to_plane, wrap_angle
from .reference import ReferenceFrame
from .state import WorldState, body_pose, body_twist

__all__ = ["TERMS", "Reward", "RewardParams", "RewardTables", "RobotRewards", "RobotStep", "reward_terms", "reward_total",
           "sum_robots"]

TERMS = (
    "imitation",
    "track",
    "ee",
    "ik",
    "ig",
    "base_height",
    "torque",
    "orientation",
    "action_rate",
    "chain_error",
)
"""The reward terms, one column each of ``terms`` (a method weights them: ``robotmover.methods``)."""
TERM_COUNT = len(TERMS)
T_IMITATION = wp.constant(TERMS.index("imitation"))
T_TRACK = wp.constant(TERMS.index("track"))
T_EE = wp.constant(TERMS.index("ee"))
T_IK = wp.constant(TERMS.index("ik"))
T_IG = wp.constant(TERMS.index("ig"))
T_BASE_HEIGHT = wp.constant(TERMS.index("base_height"))
T_TORQUE = wp.constant(TERMS.index("torque"))
T_ORIENTATION = wp.constant(TERMS.index("orientation"))
T_ACTION_RATE = wp.constant(TERMS.index("action_rate"))
T_CHAIN_ERROR = wp.constant(TERMS.index("chain_error"))

IG_AGENT_POINTS = 5
"""Interaction-graph agent keypoints: root, shoulder, elbow, hand/gripper, feet midpoint."""
IG_OBJECT_POINTS = 3
"""Interaction-graph object keypoints: root, grasp point, top centre."""


@wp.struct
class RewardParams:
    """Scalar parameters of the reward kernel (captured by value in a CUDA graph)."""

    w_pos: float  # [1/m] object position error weight in err_obj
    w_heading: float  # [1/rad]
    w_vel: float  # [s/m]
    w_yaw_rate: float  # [s/rad]
    w_ee: float  # [1/m] RL-EE hand distance weight
    w_ik: float  # [1/m] RL-IK local hand distance weight
    w_ig: float  # [1] RL-IG mean edge error weight
    force_min: float  # [N] gripper force above which there is contact
    base_height_target: float  # [m]
    robot_ig_scale: float  # [m] the robot's body scale for interaction-graph edges
    gate_baselines: int  # 1: baselines also get zero reward without gripper contact


@wp.func
def _object_error(
    p_h: wp.vec3, psi_h: float, v_h: wp.vec3, w_h: float,
    p_r: wp.vec3, psi_r: float, v_r: wp.vec3, w_r: float,
    params: RewardParams,
) -> float:
    dv = wp.vec3(v_h[0] - v_r[0], v_h[1] - v_r[1], 0.0)
    return (params.w_pos * wp.length(p_h - p_r) + params.w_heading * wp.abs(wrap_angle(psi_h - psi_r))
            + params.w_vel * wp.length(dv) + params.w_yaw_rate * wp.abs(w_h - w_r))


@wp.struct
class RewardTables:
    """Static tables of the reward: chain weights, the robot's keypoints and motors, the object's points."""

    chain_weights: wp.array[float]  # [segment_count] alpha_i, object side first
    gripper_kp: int  # keypoint index of the gripper jaw point
    ig_robot_kp: wp.array[wp.int32]  # [4] robot keypoints: root, shoulder, elbow, gripper
    foot_kp: wp.array[wp.int32]  # [foot_count] robot feet keypoints
    object_kp_offset: wp.array[wp.vec3]  # [3] object keypoints in the object frame
    motor_dof: wp.array[wp.int32]  # [motor_count] world-local DOF of each motor; -1: welded


@wp.struct
class RobotStep:
    """One robot's values this step, per world (views of the chain and contact stages' buffers)."""

    keypoints: wp.array2d[wp.vec3]  # [world_count, keypoint_count] world [m]
    dirs: wp.array2d[wp.vec3]  # [world_count, segment_count] the robot chain, object-plane frame
    node_count: wp.array[wp.int32]  # [world_count]
    gripper_force: wp.array[float]  # [world_count] f_ee [N]


@wp.kernel(enable_backward=False)
def reward_terms(
    state: WorldState,
    ref: ReferenceFrame,  # the reference, aligned onto the world
    robot: RobotStep,
    tables: RewardTables,
    joint_torque: wp.array[float],  # [world_count * dof_count] actuator torques [N m]
    actions: wp.array2d[float],  # [world_count, action_count]
    prev_actions: wp.array2d[float],
    params: RewardParams,
    # output
    terms: wp.array2d[float],  # [world_count, TERM_COUNT]
    track_sum: wp.array[float],  # [world_count] += this step's tracking score
):
    """Every reward term of every world (launch dim world_count)."""
    world = wp.tid()
    Xo = body_pose(state, world, state.object_body)
    qo = wp.transform_get_rotation(Xo)
    p_r = wp.transform_get_translation(Xo)
    psi_r = heading_of(qo)
    qd = body_twist(state, world, state.object_body)
    w_world = wp.spatial_bottom(qd)
    com_world = wp.quat_rotate(qo, state.body_com[world * state.body_count + state.object_body])
    v_root = wp.spatial_top(qd) - wp.cross(w_world, com_world)  # COM velocity -> root velocity

    p_h = ref.obj_pos[world]
    psi_h = heading_of(ref.obj_quat[world])
    err_obj = _object_error(p_h, psi_h, ref.obj_lin_vel[world], ref.obj_ang_vel[world][2],
                            p_r, psi_r, v_root, w_world[2], params)

    # Interaction Chain: first N segments from the object side
    n_h = ref.dirs.shape[1]
    n_r = robot.node_count[world] - 1
    n = wp.min(n_h, n_r)
    chain = float(0.0)
    for i in range(n):
        chain += tables.chain_weights[i] * wp.length(ref.dirs[world, i] - robot.dirs[world, i])
    err_c = err_obj + chain
    in_contact = robot.gripper_force[world] > params.force_min
    gate = wp.where(in_contact, 1.0, 0.0)
    base_gate = wp.where(params.gate_baselines != 0, gate, 1.0)
    terms[world, T_IMITATION] = wp.where(n_r > 0, wp.exp(-err_c), 0.0) * gate
    terms[world, T_CHAIN_ERROR] = err_c
    terms[world, T_TRACK] = wp.exp(-err_obj) * base_gate

    # RL-EE: global hand vs gripper
    grip = robot.keypoints[world, tables.gripper_kp]
    terms[world, T_EE] = wp.exp(-(err_obj + params.w_ee * wp.length(ref.hand_pos[world] - grip))) * base_gate

    # RL-IK: hand in the demonstrator-plane frame vs gripper in the robot-plane frame
    Xb = body_pose(state, world, state.robot_root)
    pb = wp.transform_get_translation(Xb)
    qb = wp.transform_get_rotation(Xb)
    grip_local = to_plane(grip - wp.vec3(pb[0], pb[1], 0.0), heading_of(qb))
    terms[world, T_IK] = wp.exp(-(err_obj + params.w_ik * wp.length(ref.hand_local[world] - grip_local))) * base_gate

    # RL-IG: 15 normalized agent-object edges in each object's plane frame
    feet = wp.vec3(0.0, 0.0, 0.0)
    for k in range(tables.foot_kp.shape[0]):
        feet += robot.keypoints[world, tables.foot_kp[k]]
    feet = feet / float(tables.foot_kp.shape[0])
    q_h = ref.obj_quat[world]
    ig = float(0.0)
    for a in range(IG_AGENT_POINTS):
        agent_h = ref.ig_agent[world, a]
        agent_r = feet
        if a < 4:
            agent_r = robot.keypoints[world, tables.ig_robot_kp[a]]
        for o in range(IG_OBJECT_POINTS):
            off = tables.object_kp_offset[o]
            obj_h = p_h + wp.quat_rotate(q_h, off)
            obj_r = p_r + wp.quat_rotate(qo, off)
            e_h = to_plane(obj_h - agent_h, psi_h) / ref.ig_scale[world]
            e_r = to_plane(obj_r - agent_r, psi_r) / params.robot_ig_scale
            ig += wp.length(e_h - e_r)
    ig = ig / float(IG_AGENT_POINTS * IG_OBJECT_POINTS)
    terms[world, T_IG] = wp.exp(-(err_obj + params.w_ig * ig)) * base_gate

    # regularizers
    dh = pb[2] - params.base_height_target
    terms[world, T_BASE_HEIGHT] = dh * dh
    tau = float(0.0)
    for m in range(tables.motor_dof.shape[0]):
        dof = tables.motor_dof[m]
        if dof >= 0:  # a welded motor (-1) exerts no torque
            t = joint_torque[world * state.dof_count + dof]
            tau += t * t
    terms[world, T_TORQUE] = tau
    g = wp.quat_rotate_inv(qb, wp.vec3(0.0, 0.0, -1.0))
    terms[world, T_ORIENTATION] = g[0] * g[0] + g[1] * g[1]
    rate = float(0.0)
    for j in range(actions.shape[1]):
        d = actions[world, j] - prev_actions[world, j]
        rate += d * d
    terms[world, T_ACTION_RATE] = rate

    # tracking score: xy position and heading
    dxy = wp.vec3(p_h[0] - p_r[0], p_h[1] - p_r[1], 0.0)
    step_score = wp.exp(-(wp.length(dxy) + wp.abs(wrap_angle(psi_h - psi_r))))
    if wp.isfinite(step_score):  # a step the NaN guard ends scores nothing, and spoils no sum
        track_sum[world] = track_sum[world] + step_score


@wp.kernel(enable_backward=False)
def reward_total(
    terms: wp.array2d[float],  # [world_count, TERM_COUNT]
    weights: wp.array[float],  # [TERM_COUNT]
    # output
    reward: wp.array[float],  # [world_count]
    episode_sums: wp.array2d[float],  # [world_count, TERM_COUNT] += weight * term
):
    """The weighted reward and the per-term episode sums (launch dim world_count)."""
    world = wp.tid()
    total = float(0.0)
    for k in range(terms.shape[1]):
        v = weights[k] * terms[world, k]
        episode_sums[world, k] = episode_sums[world, k] + v
        total += v
    reward[world] = total


@wp.kernel(enable_backward=False)
def sum_robots(
    rewards: wp.array2d[float],  # [robot_count, world_count] each robot's reward
    episode_sums: wp.array3d[float],  # [robot_count, world_count, TERM_COUNT] each robot's running sums
    # output
    reward: wp.array[float],  # [world_count] the world's reward: the sum over its robots
    world_sums: wp.array2d[float],  # [world_count, TERM_COUNT] the sums over its robots
):
    """A world's reward and episode sums when it holds several robots (launch dim world_count)."""
    world = wp.tid()
    total = float(0.0)
    for r in range(rewards.shape[0]):
        total += rewards[r, world]
    reward[world] = total
    for k in range(world_sums.shape[1]):
        s = float(0.0)
        for r in range(episode_sums.shape[0]):
            s += episode_sums[r, world, k]
        world_sums[world, k] = s


class Reward:
    """The reward stage: every term of every world, the weighted reward and the episode's sums.

    Args:
        world_count: worlds.
        weights: [TERM_COUNT] weight of each term (the method's row, see ``robotmover.methods``).
        tables: the static tables; ``params`` the scalar weights (captured by value).
    """

    def __init__(self, world_count: int, weights, tables: RewardTables, params: RewardParams, device):
        z = lambda shape: wp.zeros(shape, dtype=float, device=device)  # noqa: E731
        self.weights = wp.array(np.asarray(weights, dtype=np.float32), dtype=float, device=device)
        self.tables, self.params, self.device, self.world_count = tables, params, device, world_count
        self.terms = z((world_count, TERM_COUNT))
        self.reward = z(world_count)
        self.episode_sums = z((world_count, TERM_COUNT))  # weighted term sums of the running episode
        self.track_sum = z(world_count)  # tracking-score sum of the running episode

    def launch(self, state: WorldState, ref: ReferenceFrame, robot: RobotStep, joint_torque, actions, prev_actions):
        wp.launch(reward_terms, dim=self.world_count, device=self.device, inputs=[
            state, ref, robot, self.tables, joint_torque, actions, prev_actions, self.params],
            outputs=[self.terms, self.track_sum])
        wp.launch(reward_total, dim=self.world_count, device=self.device, inputs=[self.terms, self.weights],
                  outputs=[self.reward, self.episode_sums])


class RobotRewards:
    """The reward stage of worlds with several robots: one :class:`Reward` per robot (each against its
    own assigned human chain), and the world's reward, the sum over its robots.

    Each robot's ``reward``, ``terms`` and ``episode_sums`` are rows of this stage's
    ``[robot_count, ...]`` buffers, so one kernel sums them. The tracking score (the object's) is
    robot 0's (every robot scores the same object).

    Args:
        world_count: worlds.
        stages: [robot_count] the robots' :class:`Reward` stages.
    """

    def __init__(self, world_count: int, stages, device):
        R, W = len(stages), world_count
        z = lambda shape: wp.zeros(shape, dtype=float, device=device)  # noqa: E731
        self.stages, self.device, self.world_count = list(stages), device, W
        self.robot_rewards, self.terms, self.robot_sums = z((R, W)), z((R, W, TERM_COUNT)), z((R, W, TERM_COUNT))
        for r, stage in enumerate(self.stages):
            stage.reward, stage.terms, stage.episode_sums = self.robot_rewards[r], self.terms[r], self.robot_sums[r]
        self.reward = z(W)
        self.episode_sums = z((W, TERM_COUNT))  # the sums over the robots (recomputed every step)
        self.track_sum = self.stages[0].track_sum

    def launch(self, states, refs, robots, joint_torque, acts):
        """Every robot's reward (``states``, ``refs``, ``robots``, ``acts``: one per robot), then the sums."""
        for stage, state, ref, robot, a in zip(self.stages, states, refs, robots, acts, strict=True):
            stage.launch(state, ref, robot, joint_torque, a.actions, a.prev_actions)
        wp.launch(sum_robots, dim=self.world_count, device=self.device, inputs=[self.robot_rewards, self.robot_sums],
                  outputs=[self.reward, self.episode_sums])
