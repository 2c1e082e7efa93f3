"""Observation packing: policy and critic rows in contiguous buffers torch reads in place.

The layout is sized by the robot: ``J`` observed joints (the legs and the arm; the gripper
enters as its opening), ``J = 18`` for Spot (policy 47, critic 61). :func:`observation_layout`
names every block, the kernel writes them in the same order.

Policy (paper, "Model Representation"; no object state):
  [0:3]           target object velocity (vx, vy, yaw rate), current object-plane frame
  [3:9]           base linear and angular velocity, robot-plane frame
  [9:9+J]         joint angles [rad]
  [9+J:9+2J]      joint velocities [rad/s]
  [9+2J]          gripper opening, 0 closed .. 1 fully open
  [9+2J+1]        gripper-object contact, 0/1
Critic = policy (P = 9 + 2J + 2 columns) plus:
  [P:P+4]         object target orientation, global quaternion (x, y, z, w)
  [P+4:P+8]       object orientation, global quaternion
  [P+8:P+14]      object linear and angular velocity, world frame
  [P+14:P+14+3S]  only with ``EnvConfig.critic_chain``: the reference chain's S segment directions
                  (unit, object-plane frame, object side first), what RobotMover's chain term is
                  measured against
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .geometry import heading_of, to_plane
from .reference import ReferenceFrame
from .state import WorldState, body_pose, body_twist

__all__ = ["Observation", "ObservationLayout", "critic_dim", "observation_layout", "pack_critic_chain",
           "pack_observations", "policy_dim", "target_velocity"]

_HEAD = 9  # target velocity (3) and base twist (6)
_CRITIC_EXTRA = 14  # target and object orientation (4 + 4), object twist (6)


def policy_dim(joint_count: int) -> int:
    """Policy observation width for ``joint_count`` observed joints."""
    return _HEAD + 2 * joint_count + 2


def critic_dim(joint_count: int, chain_segments: int = 0) -> int:
    """Critic observation width; ``chain_segments``: reference chain segments appended (critic_chain)."""
    return policy_dim(joint_count) + _CRITIC_EXTRA + 3 * chain_segments


def observation_layout(joint_count: int) -> list[list]:
    """``[what, start, end]`` of every policy block, in column order, for ``joint_count`` observed
    joints (the first ones of the robot's motors, ``joints`` in an exported policy.json)."""
    J = joint_count
    joints = f"order joints[:{J}]"
    return [["target_velocity (vx, vy [m/s], yaw rate [rad/s]), current object-plane frame", 0, 3],
            ["base linear velocity [m/s], robot-plane frame", 3, 6],
            ["base angular velocity [rad/s], robot-plane frame", 6, 9],
            [f"joint angles [rad], {joints}", 9, 9 + J],
            [f"joint velocities [rad/s], {joints}", 9 + J, 9 + 2 * J],
            ["gripper opening, 0 closed .. 1 open", 9 + 2 * J, 10 + 2 * J],
            ["gripper-object contact, 0/1", 10 + 2 * J, 11 + 2 * J]]


@wp.struct
class ObservationLayout:
    """Which joints the policy sees and how the gripper's opening is scaled (static)."""

    joint_coord: wp.array[wp.int32]  # [joint_count] world-local coordinate of each observed joint; -1: welded
    joint_dof: wp.array[wp.int32]  # [joint_count] world-local DOF; -1: welded
    joint_welded_q: wp.array[float]  # [joint_count] the angle a welded joint is observed at (its home) [rad]
    gripper_coord: int  # world-local coordinate of the finger joint
    gripper_closed: float  # [rad] finger angle when closed
    gripper_open: float  # [rad] finger angle when fully open


@wp.kernel(enable_backward=False)
def target_velocity(
    state: WorldState,
    ref: ReferenceFrame,  # the reference root velocity, world [m/s], [rad/s]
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
    heading = heading_of(wp.transform_get_rotation(body_pose(state, world, state.object_body)))
    v = to_plane(ref.obj_lin_vel[world], heading)
    target[world] = wp.vec3(v[0], v[1], ref.obj_ang_vel[world][2])


@wp.kernel(enable_backward=False)
def pack_observations(
    state: WorldState,
    layout: ObservationLayout,
    target: wp.array[wp.vec3],  # [world_count] from target_velocity
    ref_obj_quat: wp.array[wp.quat],  # [world_count] aligned reference orientation
    gripper_contact: wp.array[wp.int32],  # [world_count]
    # output
    policy: wp.array2d[float],  # [world_count, policy_dim]
    critic: wp.array2d[float],  # [world_count, critic_dim]
):
    """Write both observation rows of every world (launch dim world_count)."""
    world = wp.tid()
    t = target[world]
    Xb = body_pose(state, world, state.robot_root)
    vb = body_twist(state, world, state.robot_root)
    heading = heading_of(wp.transform_get_rotation(Xb))
    lin = to_plane(wp.spatial_top(vb), heading)
    ang = to_plane(wp.spatial_bottom(vb), heading)

    row = wp.vector(t[0], t[1], t[2], lin[0], lin[1], lin[2], ang[0], ang[1], ang[2], length=9, dtype=float)
    for i in range(9):
        policy[world, i] = row[i]
        critic[world, i] = row[i]
    J = layout.joint_coord.shape[0]
    for j in range(J):
        q = layout.joint_welded_q[j]
        qd = float(0.0)
        if layout.joint_coord[j] >= 0:
            q = state.joint_q[world * state.coord_count + layout.joint_coord[j]]
            qd = state.joint_qd[world * state.dof_count + layout.joint_dof[j]]
        policy[world, 9 + j] = q
        critic[world, 9 + j] = q
        policy[world, 9 + J + j] = qd
        critic[world, 9 + J + j] = qd
    g = 9 + 2 * J
    grip = state.joint_q[world * state.coord_count + layout.gripper_coord]
    opening = (grip - layout.gripper_closed) / (layout.gripper_open - layout.gripper_closed)
    policy[world, g] = opening
    critic[world, g] = opening
    c = float(gripper_contact[world])
    policy[world, g + 1] = c
    critic[world, g + 1] = c

    P = g + 2
    qt = ref_obj_quat[world]
    qo = wp.transform_get_rotation(body_pose(state, world, state.object_body))
    vo = body_twist(state, world, state.object_body)
    for i in range(4):
        critic[world, P + i] = qt[i]
        critic[world, P + 4 + i] = qo[i]
    for i in range(6):
        critic[world, P + 8 + i] = vo[i]


@wp.kernel(enable_backward=False)
def pack_critic_chain(
    ref_dirs: wp.array2d[wp.vec3],  # [world_count, segment_count] reference chain, object-plane frame
    first: int,  # the critic column the directions start at
    # output
    critic: wp.array2d[float],  # [world_count, critic_dim]
):
    """Append the reference chain's segment directions to the critic rows (launch dim world_count)."""
    world = wp.tid()
    for i in range(ref_dirs.shape[1]):
        d = ref_dirs[world, i]
        for k in range(3):
            critic[world, first + 3 * i + k] = d[k]


class Observation:
    """The observation stage: the target velocity (or a user command) and two sets of policy and
    critic rows that alternate, so the observation a caller holds survives the next step (rsl-rl
    keeps the observation an action was computed from across ``env.step`` and copies it into its
    rollout storage afterwards).

    Args:
        world_count: worlds; ``layout`` the observed joints and the gripper's scale.
        chain_segments: reference chain segments appended to the critic (``EnvConfig.critic_chain``), 0: none.
    """

    def __init__(self, world_count: int, layout: ObservationLayout, device, chain_segments: int = 0):
        W = world_count
        J = layout.joint_coord.shape[0]
        z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        self.layout, self.device, self.world_count = layout, device, W
        self.chain_segments, self.chain_first = int(chain_segments), critic_dim(J)
        self.target, self.command, self.use_command = z(W, wp.vec3), z(W, wp.vec3), z(W, wp.int32)
        self.policy = [z((W, policy_dim(J))), z((W, policy_dim(J)))]
        self.critic = [z((W, critic_dim(J, chain_segments))), z((W, critic_dim(J, chain_segments)))]

    def launch(self, state: WorldState, ref: ReferenceFrame, gripper_contact, into: int):
        """Observations into buffer set ``into`` (0 or 1)."""
        wp.launch(target_velocity, dim=self.world_count, device=self.device,
                  inputs=[state, ref, self.command, self.use_command], outputs=[self.target])
        wp.launch(pack_observations, dim=self.world_count, device=self.device,
                  inputs=[state, self.layout, self.target, ref.obj_quat, gripper_contact],
                  outputs=[self.policy[into], self.critic[into]])
        if self.chain_segments:
            if ref.dirs.shape[1] != self.chain_segments:
                raise ValueError(f"the critic holds {self.chain_segments} chain segments, the reference has "
                                 f"{ref.dirs.shape[1]}")
            wp.launch(pack_critic_chain, dim=self.world_count, device=self.device,
                      inputs=[ref.dirs, self.chain_first], outputs=[self.critic[into]])

    def set_command(self, velocity, mask: np.ndarray):
        """Drive the masked worlds with a user target velocity (``None``: back to the clip)."""
        use, cmd = self.use_command.numpy(), self.command.numpy()
        if velocity is None:
            use[mask] = 0
        else:
            cmd[mask] = np.asarray(velocity, dtype=np.float32)
            use[mask] = 1
        self.use_command.assign(use)
        self.command.assign(cmd)
