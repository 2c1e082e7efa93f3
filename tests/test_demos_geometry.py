"""Float64 frame helpers: the reference implementations the GPU kernels are tested against."""

import math

import numpy as np
import pytest

from robotmover.geometry import (
    angular_velocity,
    axis_angle_to_matrix,
    chain_dirs_from_nodes,
    object_plane_frame,
    quat_from_axis_angle,
    quat_from_matrix,
    quat_from_yaw,
    quat_multiply,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
    to_object_plane,
    yaw_from_quat,
)


def test_quaternion_conversions_agree_with_rodrigues():
    """Protects the xyzw convention: axis-angle, matrix and quaternion paths describe one rotation."""
    rng = np.random.default_rng(0)
    rotvec = rng.normal(size=(64, 3)) * 1.5
    q = quat_from_axis_angle(rotvec)
    m = axis_angle_to_matrix(rotvec)
    v = rng.normal(size=(64, 3))
    np.testing.assert_allclose(quat_to_matrix(q), m, atol=1e-12)
    np.testing.assert_allclose(quat_rotate(q, v), np.einsum("nij,nj->ni", m, v), atol=1e-12)
    back = quat_from_matrix(m)
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=-1)), 1.0, atol=1e-12)  # same rotation up to sign


def test_quat_from_matrix_near_180_degrees():
    """Shepperd's branch: a 179.99-degree rotation converts without losing its axis."""
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    m = axis_angle_to_matrix(axis * math.radians(179.99))
    np.testing.assert_allclose(quat_to_matrix(quat_from_matrix(m)), m, atol=1e-12)


def test_xyzw_order_and_yaw():
    """A rotation of 90 degrees about z is (0, 0, sin45, cos45) and maps x to y; its yaw is pi/2."""
    q = quat_from_yaw(math.pi / 2)
    np.testing.assert_allclose(q, [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)], atol=1e-15)
    np.testing.assert_allclose(quat_rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-15)
    assert yaw_from_quat(q) == pytest.approx(math.pi / 2)


def test_yaw_ignores_tilt_about_the_body_y_axis():
    """A chair tipped back (rotation about its own y) keeps its heading: heading = yaw of the x axis."""
    q = quat_multiply(quat_from_yaw(0.7), quat_from_axis_angle([0.0, -0.15, 0.0]))
    assert yaw_from_quat(q) == pytest.approx(0.7, abs=1e-12)


def test_object_plane_frame_projects_root_to_floor():
    """Origin = root projected to z = 0; heading = yaw of the orientation."""
    origin, heading = object_plane_frame(np.array([[1.0, 2.0, 0.3]]), quat_from_yaw(np.array([-1.2])))
    np.testing.assert_allclose(origin, [[1.0, 2.0, 0.0]])
    np.testing.assert_allclose(heading, [-1.2])


def test_to_object_plane_rotates_by_minus_heading():
    """A world +y vector seen from an object heading +90 degrees points along the object's +x."""
    np.testing.assert_allclose(to_object_plane(np.array([0.0, 1.0, 0.5]), math.pi / 2), [1.0, 0.0, 0.5], atol=1e-15)


def test_chain_dirs_unit_and_zero_length_segments_give_zero():
    """Directions are unit vectors in the object-plane frame; a zero-length segment yields (0, 0, 0), never NaN."""
    nodes = np.array([[0.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 2.0, 0.0], [0.0, 2.0, 3.0]])
    dirs = chain_dirs_from_nodes(nodes, math.pi / 2)
    np.testing.assert_allclose(dirs, [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]], atol=1e-15)


def test_chain_dirs_broadcast_over_batch():
    """Leading dimensions broadcast: [T, K, 3] nodes with [T] headings give [T, K-1, 3]."""
    rng = np.random.default_rng(1)
    nodes = rng.normal(size=(7, 6, 3))
    heading = rng.uniform(-3, 3, size=7)
    dirs = chain_dirs_from_nodes(nodes, heading)
    assert dirs.shape == (7, 5, 3)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(dirs[3], chain_dirs_from_nodes(nodes[3], heading[3]), atol=1e-15)


def test_slerp_midpoint_and_shortest_arc():
    """Slerp halfway between yaw 0 and yaw 1 is yaw 0.5, also when one end has the opposite sign."""
    q0, q1 = quat_from_yaw(0.0), quat_from_yaw(1.0)
    assert yaw_from_quat(quat_slerp(q0, q1, 0.5)) == pytest.approx(0.5)
    assert yaw_from_quat(quat_slerp(q0, -q1, 0.5)) == pytest.approx(0.5)
    np.testing.assert_allclose(np.abs(quat_slerp(q0, q1, 1.0) @ q1), 1.0)


def test_angular_velocity_of_constant_rate_rotation():
    """Central differences of a constant 0.4 rad/s rotation about a tilted axis recover it exactly."""
    axis = np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9])
    t = np.arange(50) * 0.05
    q = quat_from_axis_angle(axis[None] * 0.4 * t[:, None])
    w = angular_velocity(q, 0.05)
    np.testing.assert_allclose(w, np.broadcast_to(0.4 * axis, w.shape), atol=1e-9)
