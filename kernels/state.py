"""The per-world view of Newton's state that the stages read.

Newton's arrays are flat and world-major (``global = world * per_world + local``, see
``robotmover.scenes.builder.WorldIndex``); :class:`WorldState` carries them with the per-world
counts and the two bodies every stage asks about, so a kernel takes one argument for all of it
and reads a body through :func:`body_pose` / :func:`body_twist`.
"""

from __future__ import annotations

import warp as wp

__all__ = ["WorldState", "body_pose", "body_twist", "world_state"]


@wp.struct
class WorldState:
    """Newton's state arrays (all worlds) and where one world's robot and object sit in them."""

    joint_q: wp.array[float]  # [world_count * coord_count]
    joint_qd: wp.array[float]  # [world_count * dof_count]
    body_q: wp.array[wp.transform]  # [world_count * body_count] world poses
    body_qd: wp.array[wp.spatial_vector]  # [world_count * body_count] COM linear, angular velocity, world frame
    body_com: wp.array[wp.vec3]  # [world_count * body_count] COM in the body frame [m] (the model's)
    coord_count: int  # joint coordinates per world
    dof_count: int  # joint DOFs per world
    body_count: int  # bodies per world
    robot_root: int  # world-local body of the robot's root
    object_body: int  # world-local body of the object


@wp.func
def body_pose(s: WorldState, world: int, body: int) -> wp.transform:
    """World pose of world-local ``body`` of ``world``."""
    return s.body_q[world * s.body_count + body]


@wp.func
def body_twist(s: WorldState, world: int, body: int) -> wp.spatial_vector:
    """COM velocity (linear, angular; world frame) of world-local ``body`` of ``world``."""
    return s.body_qd[world * s.body_count + body]


def world_state(model, state, index, robot: int = 0) -> WorldState:
    """The :class:`WorldState` of a Newton ``model`` / ``state`` built by ``build_worlds`` (``index``),
    seen from robot slot ``robot`` (its root is ``robot_root``; a world of two robots has one view each)."""
    s = WorldState()
    s.joint_q, s.joint_qd, s.body_q, s.body_qd = state.joint_q, state.joint_qd, state.body_q, state.body_qd
    s.body_com = model.body_com
    s.coord_count, s.dof_count, s.body_count = index.coord_count, index.dof_count, index.body_count
    s.robot_root, s.object_body = index.robots[robot].root_body, index.object.body
    return s
