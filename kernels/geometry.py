"""Small geometric ``wp.func`` s shared by the kernels: headings, planar frames, angle wrapping.

The *object-plane frame* (and the robot-plane frame) has its origin at the body's root
projected to the ground, z up, and x along the body's heading: the yaw of its x axis.
Vectors go into it by a rotation of ``-heading`` about z.
"""

from __future__ import annotations

import warp as wp

__all__ = [
    "heading_of",
    "quat_from_yaw",
    "rotate_z",
    "to_plane",
    "wrap_angle",
]


@wp.func
def heading_of(q: wp.quat) -> float:
    """Yaw [rad] of the body x axis of rotation ``q`` (xyzw), in (-pi, pi]."""
    x = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
    return wp.atan2(x[1], x[0])


@wp.func
def wrap_angle(a: float) -> float:
    """``a`` wrapped into [-pi, pi) [rad]."""
    return a - 2.0 * wp.pi * wp.floor((a + wp.pi) / (2.0 * wp.pi))


@wp.func
def rotate_z(v: wp.vec3, angle: float) -> wp.vec3:
    """``v`` rotated by ``angle`` [rad] about the world z axis."""
    c = wp.cos(angle)
    s = wp.sin(angle)
    return wp.vec3(c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


@wp.func
def to_plane(v: wp.vec3, heading: float) -> wp.vec3:
    """A world vector expressed in the planar frame of heading ``heading`` [rad]."""
    return rotate_z(v, -heading)


@wp.func
def quat_from_yaw(yaw: float) -> wp.quat:
    return wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw)
