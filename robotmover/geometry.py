"""Float64 rotation and frame helpers: the one host module for quaternions and planar frames.

Used by the demonstration pipeline, the scene builders (objects, meshes, the gripper fit) and the
USD writer; it imports nothing of robotmover, so every package can depend on it.

Conventions: world z up, metres, seconds, radians. Quaternions are ``(x, y, z, w)`` (Warp and
Newton order) and rotate vectors from the body frame to the world frame. Every function
broadcasts over leading dimensions (``[...]``) and returns float64 arrays.

The rotation algebra (products, rotating vectors, matrix / axis-angle conversions, slerp,
finite-difference angular velocity) is ``scipy.spatial.transform.Rotation``, whose quaternion order
is also ``(x, y, z, w)``; these functions are thin wrappers that keep the array interface. scipy
normalises every quaternion it is given and rejects a zero one (``ValueError``).

These are also the reference implementations the GPU kernels are tested against:
:func:`object_plane_frame`, :func:`to_object_plane`, :func:`chain_dirs_from_nodes` and
:func:`yaw_from_quat` define the object-plane frame and the Interaction Chain directions.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "angular_velocity",
    "axis_angle_to_matrix",
    "central_difference",
    "closest_to_identity",
    "chain_dirs_from_nodes",
    "object_plane_frame",
    "quat_continuous",
    "quat_from_axis_angle",
    "quat_from_matrix",
    "quat_from_yaw",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_slerp",
    "quat_to_matrix",
    "rotate_z",
    "smoothstep",
    "to_object_plane",
    "wrap_angle",
    "yaw_from_quat",
]

_EPS = 1e-12


def _f64(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def wrap_angle(angle) -> np.ndarray:
    """Wrap angles [rad] to ``[-pi, pi)``, shape preserved."""
    a = _f64(angle)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def smoothstep(u) -> np.ndarray:
    """Cubic smoothstep ``3u^2 - 2u^3`` of ``u`` clipped to [0, 1] (zero slope at both ends)."""
    u = np.clip(_f64(u), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _writable(x) -> np.ndarray:
    """A float64 copy: scipy's compiled routines reject read-only buffers (``np.broadcast_to`` views,
    the frozen arrays of a ``Demonstration``)."""
    return np.array(x, dtype=np.float64)


def _rotation(q) -> Rotation:
    """scipy Rotation of quaternions [..., 4] in the (x, y, z, w) order (scipy's own, scalar last)."""
    return Rotation.from_quat(_writable(q))


def quat_normalize(q) -> np.ndarray:
    """Unit quaternions, shape [..., 4] (a zero quaternion stays zero rather than raising)."""
    q = _f64(q)
    return q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``) of unit quaternions, shape [..., 4]."""
    return (_rotation(a) * _rotation(b)).as_quat()


def quat_rotate(q, v) -> np.ndarray:
    """Rotate vectors ``v`` [..., 3] by unit quaternions ``q`` [..., 4] (leading dims broadcast)."""
    return _rotation(q).apply(_writable(v))


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrices [..., 3, 3] of unit quaternions [..., 4] (columns = body axes in world)."""
    return _rotation(q).as_matrix()


def quat_from_matrix(m) -> np.ndarray:
    """Unit quaternions [..., 4] (``w >= 0``) of rotation matrices [..., 3, 3].

    scipy's conversion picks the largest-component branch per element, so rotations near 180
    degrees convert as accurately as small ones.
    """
    return Rotation.from_matrix(_writable(m)).as_quat(canonical=True)


def closest_to_identity(axes) -> tuple[np.ndarray, list[int]]:
    """Of the 24 proper relabellings of a frame's axes (the columns of ``axes`` [3, 3] permuted and
    their signs flipped, determinant +1), the one closest to the identity (largest trace), and the
    column order it took: an axis-aligned frame comes back as the identity, whatever its labels."""
    axes = _f64(axes)
    best = None
    for perm in ((0, 1, 2), (1, 2, 0), (2, 0, 1), (0, 2, 1), (2, 1, 0), (1, 0, 2)):
        for signs in ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1), (-1, -1, -1), (-1, 1, 1), (1, -1, 1),
                      (1, 1, -1)):
            r = axes[:, perm] * np.asarray(signs, dtype=np.float64)
            if np.linalg.det(r) < 0.0:
                continue
            score = float(np.trace(r))
            if best is None or score > best[0] + 1e-12:
                best = (score, r, list(perm))
    return best[1], best[2]


def quat_from_axis_angle(rotvec) -> np.ndarray:
    """Unit quaternions [..., 4] of rotation vectors [..., 3] (axis * angle [rad])."""
    return Rotation.from_rotvec(_writable(rotvec)).as_quat()


def axis_angle_to_matrix(rotvec) -> np.ndarray:
    """Rotation matrices [..., 3, 3] of rotation vectors [..., 3]."""
    return Rotation.from_rotvec(_writable(rotvec)).as_matrix()


def quat_from_yaw(yaw) -> np.ndarray:
    """Quaternions [..., 4] of rotations by ``yaw`` [rad] about world z."""
    half = 0.5 * _f64(yaw)
    zero = np.zeros_like(half)
    return np.stack([zero, zero, np.sin(half), np.cos(half)], axis=-1)


def yaw_from_quat(quat) -> np.ndarray:
    """Heading [rad] in ``[-pi, pi]`` of orientations [..., 4]: the yaw of the body's x axis.

    The heading is the angle of the body x axis projected on the floor, so a chair tipped back
    about its rear legs (a rotation about its own y axis) keeps its heading. It is undefined
    when the body x axis is vertical; that case returns the atan2 of two near-zero numbers.
    """
    x, y, z, w = np.moveaxis(quat_normalize(quat), -1, 0)
    # first column of the rotation matrix: (1 - 2(y^2 + z^2), 2(xy + zw), 2(xz - yw))
    return np.arctan2(2.0 * (x * y + z * w), 1.0 - 2.0 * (y * y + z * z))


def rotate_z(vectors, angle) -> np.ndarray:
    """Rotate vectors [..., 3] (or [..., 2]) by ``angle`` [rad] (broadcast over [...]) about z."""
    v = _f64(vectors)
    a = _f64(angle)
    c, s = np.cos(a), np.sin(a)
    x = c * v[..., 0] - s * v[..., 1]
    y = s * v[..., 0] + c * v[..., 1]
    if v.shape[-1] == 2:
        return np.stack([x, y], axis=-1)
    return np.stack([x, y, v[..., 2] + 0.0 * x], axis=-1)


def object_plane_frame(pos, quat) -> tuple[np.ndarray, np.ndarray]:
    """The object-plane frame of poses: origin on the floor under the root, x along the heading.

    Args:
        pos: object root position, world frame [m], shape [..., 3].
        quat: object orientation (x, y, z, w), shape [..., 4].

    Returns:
        ``(origin, heading)``: the root projected to z = 0 [m], shape [..., 3], and the heading
        (yaw of the object's x axis) [rad], shape [...].
    """
    p = _f64(pos)
    origin = np.concatenate([p[..., :2], np.zeros_like(p[..., 2:3])], axis=-1)
    return origin, yaw_from_quat(quat)


def to_object_plane(vectors, heading) -> np.ndarray:
    """Express world vectors in a plane frame of the given heading (rotate by ``-heading`` about z).

    Args:
        vectors: world-frame vectors (directions or velocities, not points), shape [..., 3].
        heading: plane-frame heading [rad], broadcastable to ``vectors.shape[:-1]``.

    Returns:
        The vectors in the plane frame, shape [..., 3]. Points must be made relative to the
        frame origin first.
    """
    return rotate_z(vectors, -_f64(heading))


def chain_dirs_from_nodes(nodes, heading, *, eps: float = 1e-9) -> np.ndarray:
    """Unit segment directions of Interaction Chains, in the object-plane frame.

    Args:
        nodes: chain nodes, world frame [m], shape [..., K, 3], object side first
            (object root, contact, ..., agent root).
        heading: object heading [rad], shape broadcastable to ``nodes.shape[:-2]``.
        eps: segments shorter than this [m] have no direction.

    Returns:
        ``(nodes[i+1] - nodes[i]) / |nodes[i+1] - nodes[i]|`` rotated by ``-heading`` about z,
        shape [..., K-1, 3]. Zero-length segments (shorter than ``eps``) give the zero vector
        rather than NaN, so a degenerate chain contributes a bounded error, never NaN.
    """
    n = _f64(nodes)
    seg = n[..., 1:, :] - n[..., :-1, :]
    length = np.linalg.norm(seg, axis=-1, keepdims=True)
    dirs = np.where(length > eps, seg / np.maximum(length, eps), 0.0)
    return to_object_plane(dirs, _f64(heading)[..., None])


def quat_slerp(q0, q1, t) -> np.ndarray:
    """Spherical linear interpolation along the shortest arc, shape [..., 4].

    ``q0 * exp(t * log(q0^-1 q1))``: the result lies in ``q0``'s hemisphere, is ``q0`` at ``t = 0``
    and ``q1`` (up to sign) at ``t = 1``.

    Args:
        q0: start orientations, shape [..., 4].
        q1: end orientations, shape [..., 4].
        t: interpolation parameter in [0, 1], shape broadcastable to [...].
    """
    r0 = _rotation(q0)
    step = (r0.inv() * _rotation(q1)).as_rotvec()  # angle in [0, pi]: the shortest arc
    return (r0 * Rotation.from_rotvec(_f64(t)[..., None] * step)).as_quat()


def quat_continuous(q) -> np.ndarray:
    """Flip signs along axis 0 so consecutive quaternions lie in the same hemisphere, shape [T, 4]."""
    q = _f64(q).copy()
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0.0:
            q[i] = -q[i]
    return q


def central_difference(x, dt: float) -> np.ndarray:
    """Time derivative along axis 0: central differences inside, one-sided at both ends.

    Args:
        x: samples, shape [T, ...] with T >= 2.
        dt: sample spacing [s].
    """
    x = _f64(x)
    d = np.empty_like(x)
    d[1:-1] = (x[2:] - x[:-2]) / (2.0 * dt)
    d[0] = (x[1] - x[0]) / dt
    d[-1] = (x[-1] - x[-2]) / dt
    return d


def angular_velocity(quat, dt: float) -> np.ndarray:
    """World-frame angular velocity [rad/s] of an orientation track, shape [T, 3].

    Central differences of the orientation: ``omega_t = log(q_{t+1} q_{t-1}^*) / (2 dt)``
    (one-sided at both ends), so the result is exact for constant-rate rotations.

    Args:
        quat: orientations (x, y, z, w), shape [T, 4], T >= 2.
        dt: sample spacing [s].
    """
    r = _rotation(quat)
    w = np.empty((len(r), 3))
    w[1:-1] = (r[2:] * r[:-2].inv()).as_rotvec() / (2.0 * dt)
    w[0] = (r[1] * r[0].inv()).as_rotvec() / dt
    w[-1] = (r[-1] * r[-2].inv()).as_rotvec() / dt
    return w
