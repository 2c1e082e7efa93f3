"""robotmover.geometry's rotation wrappers (scipy's Rotation inside) against float64 formulas
written out here, on fresh random inputs: batches, broadcasting, near-identity and 180 degrees.

The references use other formulations than scipy (the 4x4 product matrix, the quaternion matrix
formula, Rodrigues' formula, the sin-weighted slerp), so a convention slip (w first, conjugated
product, transposed matrix) fails here even though it would be self-consistent inside scipy.
"""

import math

import numpy as np
import pytest

from robotmover.geometry import (
    angular_velocity,
    axis_angle_to_matrix,
    quat_from_axis_angle,
    quat_from_matrix,
    quat_multiply,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
)

ATOL = 1e-12


def ref_multiply(a, b):
    """Hamilton product as [a]_L b with the left-multiplication matrix of a = (x, y, z, w)."""
    x, y, z, w = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    left = np.stack([np.stack([w, -z, y, x], -1), np.stack([z, w, -x, y], -1),
                     np.stack([-y, x, w, z], -1), np.stack([-x, -y, -z, w], -1)], -2)
    return np.einsum("...ij,...j->...i", left, np.asarray(b, dtype=np.float64))


def ref_matrix(q):
    """R = (w^2 - u.u) I + 2 u u^T + 2 w [u]x for unit q = (u, w)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    u, w = q[..., :3], q[..., 3]
    ux, uy, uz = np.moveaxis(u, -1, 0)
    zero = np.zeros_like(ux)
    skew = np.stack([zero, -uz, uy, uz, zero, -ux, -uy, ux, zero], -1).reshape(u.shape[:-1] + (3, 3))
    eye = np.broadcast_to(np.eye(3), skew.shape)
    return ((w * w - np.sum(u * u, -1))[..., None, None] * eye + 2.0 * u[..., :, None] * u[..., None, :]
            + 2.0 * w[..., None, None] * skew)


def ref_rodrigues(rotvec):
    r = np.asarray(rotvec, dtype=np.float64)
    out = np.empty(r.shape[:-1] + (3, 3))
    for idx in np.ndindex(r.shape[:-1]):
        v = r[idx]
        theta = np.linalg.norm(v)
        if theta == 0.0:
            out[idx] = np.eye(3)
            continue
        n = v / theta
        k = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
        out[idx] = np.eye(3) + math.sin(theta) * k + (1.0 - math.cos(theta)) * k @ k
    return out


def ref_from_axis_angle(rotvec):
    r = np.asarray(rotvec, dtype=np.float64)
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    n = np.divide(r, theta, out=np.zeros_like(r), where=theta > 0)
    return np.concatenate([n * np.sin(theta / 2), np.cos(theta / 2)], -1)


def ref_slerp(q0, q1, t):
    """sin((1 - t) theta) / sin(theta) q0 + sin(t theta) / sin(theta) q1', q1' in q0's hemisphere."""
    q0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, -1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    theta = np.arccos(np.clip(np.abs(dot), -1.0, 1.0))
    s = np.sin(theta)
    return (np.sin((1 - t) * theta) * q0 + np.sin(t * theta) * q1) / s


def random_quat(rng, shape):
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def special_rotvecs():
    """Identity, near-identity, exactly and nearly 180 degrees about axes and a skew axis."""
    skew = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    rows = [np.zeros(3), [1e-12, 0.0, 0.0], skew * 1e-9, skew * 1e-6,
            [math.pi, 0, 0], [0, math.pi, 0], [0, 0, math.pi], skew * math.pi,
            skew * (math.pi - 1e-7), -skew * (math.pi - 1e-9)]
    return np.array(rows, dtype=np.float64)


@pytest.fixture
def rng():
    return np.random.default_rng()  # fresh inputs every run: the formulas must hold for any


def test_multiply_equals_the_hamilton_product_sign_and_all(rng):
    a, b = random_quat(rng, (3, 5)), random_quat(rng, (3, 5))
    got = quat_multiply(a, b)
    assert got.shape == (3, 5, 4) and got.dtype == np.float64
    np.testing.assert_allclose(got, ref_multiply(a, b), atol=ATOL)  # the same quaternion, not only the same rotation
    np.testing.assert_allclose(quat_multiply(a[0, 0], b), ref_multiply(a[0, 0], b), atol=ATOL)  # broadcast
    np.testing.assert_allclose(quat_multiply(a[1, 2], b[0, 3]), ref_multiply(a[1, 2], b[0, 3]), atol=ATOL)
    # apply b first, then a
    v = rng.normal(size=3)
    np.testing.assert_allclose(quat_rotate(quat_multiply(a[0, 0], b[0, 0]), v),
                               ref_matrix(a[0, 0]) @ ref_matrix(b[0, 0]) @ v, atol=ATOL)


def test_rotate_and_matrix_agree_with_the_quaternion_formula(rng):
    q = np.concatenate([random_quat(rng, (40,)), quat_from_axis_angle(special_rotvecs())])
    v = rng.normal(size=(len(q), 3))
    m = quat_to_matrix(q)
    assert m.shape == (len(q), 3, 3) and m.dtype == np.float64
    np.testing.assert_allclose(m, ref_matrix(q), atol=ATOL)
    np.testing.assert_allclose(quat_rotate(q, v), np.einsum("nij,nj->ni", ref_matrix(q), v), atol=ATOL)
    # q v q* by the reference product, and the broadcasts the callers use
    qv = ref_multiply(ref_multiply(q, np.concatenate([v, np.zeros((len(q), 1))], -1)), q * [-1, -1, -1, 1])
    np.testing.assert_allclose(quat_rotate(q, v), qv[:, :3], atol=ATOL)
    np.testing.assert_allclose(quat_rotate(q[0], v), v @ ref_matrix(q[0]).T, atol=ATOL)  # one q, many v
    np.testing.assert_allclose(quat_rotate(q, v[0]), ref_matrix(q) @ v[0], atol=ATOL)  # many q, one v
    q3, v3 = random_quat(rng, (2, 3, 4)), rng.normal(size=(2, 3, 4, 3))
    np.testing.assert_allclose(quat_rotate(q3, v3), np.einsum("...ij,...j->...i", ref_matrix(q3), v3), atol=ATOL)
    assert quat_rotate(q[0], v[0]).shape == (3,)


def test_axis_angle_conversions_match_rodrigues(rng):
    r = np.concatenate([rng.normal(size=(40, 3)) * 2.0, special_rotvecs()])
    np.testing.assert_allclose(axis_angle_to_matrix(r), ref_rodrigues(r), atol=ATOL)
    np.testing.assert_allclose(quat_from_axis_angle(r), ref_from_axis_angle(r), atol=ATOL)  # sign included
    r4 = rng.normal(size=(2, 5, 3))
    assert quat_from_axis_angle(r4).shape == (2, 5, 4) and axis_angle_to_matrix(r4).shape == (2, 5, 3, 3)
    # tiny rotations keep full relative precision (no 1 - cos cancellation)
    tiny = np.array([3e-13, -1e-13, 2e-13])
    np.testing.assert_allclose(quat_from_axis_angle(tiny)[:3], tiny / 2, rtol=1e-12)


def test_matrix_to_quaternion_round_trips_with_w_non_negative(rng):
    q = np.concatenate([random_quat(rng, (40,)), quat_from_axis_angle(special_rotvecs())])
    back = quat_from_matrix(ref_matrix(q))
    assert np.all(back[:, 3] >= 0.0)
    np.testing.assert_allclose(ref_matrix(back), ref_matrix(q), atol=ATOL)
    np.testing.assert_allclose(np.abs(np.sum(back * q, -1)), 1.0, atol=ATOL)  # same rotation, up to sign
    np.testing.assert_allclose(quat_from_matrix(ref_matrix(q[:6]).reshape(2, 3, 3, 3)).reshape(6, 4), back[:6],
                               atol=ATOL)
    # exactly 180 degrees about x, y, z: (1, 0, 0, 0) etc.
    for i in range(3):
        m = np.diag([1.0, 1.0, 1.0]) * -1.0
        m[i, i] = 1.0
        np.testing.assert_allclose(np.abs(quat_from_matrix(m)), np.eye(4)[i], atol=ATOL)


def test_slerp_matches_the_sine_weighted_formula(rng):
    q0, q1 = random_quat(rng, (30,)), random_quat(rng, (30,))
    t = rng.uniform(0.0, 1.0, size=30)
    got = quat_slerp(q0, q1, t)
    np.testing.assert_allclose(got, ref_slerp(q0, q1, t), atol=1e-11)  # same hemisphere as q0
    np.testing.assert_allclose(quat_slerp(q0, q1, 0.0), q0, atol=ATOL)
    np.testing.assert_allclose(np.abs(np.sum(quat_slerp(q0, q1, 1.0) * q1, -1)), 1.0, atol=ATOL)
    # one pair over many t, and nearly equal ends (the formula's 0/0 is no problem here)
    ts = np.linspace(0.0, 1.0, 7)
    np.testing.assert_allclose(quat_slerp(q0[0], q1[0], ts), ref_slerp(q0[:1], q1[:1], ts), atol=1e-11)
    near = quat_multiply(q0, quat_from_axis_angle(rng.normal(size=(30, 3)) * 1e-9))
    np.testing.assert_allclose(quat_slerp(q0, near, t), q0, atol=1e-8)
    # 180 degrees apart (either arc is shortest): still unit, angle t * pi from q0
    half = quat_multiply(q0, quat_from_axis_angle(np.array([0.0, 0.0, math.pi])))
    mid = quat_slerp(q0, half, 0.25)
    np.testing.assert_allclose(np.linalg.norm(mid, axis=-1), 1.0, atol=ATOL)
    np.testing.assert_allclose(2 * np.arccos(np.clip(np.abs(np.sum(mid * q0, -1)), 0, 1)), math.pi / 4, atol=1e-7)


def test_angular_velocity_matches_finite_differences_of_the_matrices(rng):
    q = np.cumsum(rng.normal(size=(12, 4)) * 0.05, 0) + [0, 0, 0, 1]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    dt = 0.05
    w = angular_velocity(q, dt)
    m = ref_matrix(q)
    for i in range(1, 11):
        d = m[i + 1] @ m[i - 1].T  # rotation from t-1 to t+1, world frame
        angle = math.acos(np.clip((np.trace(d) - 1) / 2, -1, 1))
        axis = np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]]) / (2 * math.sin(angle))
        np.testing.assert_allclose(w[i], axis * angle / (2 * dt), atol=1e-9)


def test_read_only_and_broadcast_inputs_are_accepted(rng):
    """The callers pass np.broadcast_to views and a Demonstration's frozen arrays."""
    q = random_quat(rng, (5,))
    q.setflags(write=False)
    v = np.broadcast_to(rng.normal(size=3), (5, 3))
    m = ref_matrix(q)
    m.setflags(write=False)
    r = np.broadcast_to(rng.normal(size=3), (5, 3))
    np.testing.assert_allclose(quat_rotate(q, v), np.einsum("nij,nj->ni", m, v), atol=ATOL)
    np.testing.assert_allclose(quat_multiply(q, np.broadcast_to(q[0], (5, 4))), ref_multiply(q, q[0]), atol=ATOL)
    np.testing.assert_allclose(np.abs(np.sum(quat_from_matrix(m) * q, -1)), 1.0, atol=ATOL)
    np.testing.assert_allclose(axis_angle_to_matrix(r), ref_rodrigues(r), atol=ATOL)
    np.testing.assert_allclose(quat_slerp(q[1:], np.broadcast_to(q[0], (4, 4)), 0.5), ref_slerp(q[1:], q[:1], 0.5),
                               atol=1e-11)
    np.testing.assert_allclose(quat_to_matrix(q), m, atol=ATOL)


def test_side_view_hull_of_the_demo_plot():
    """plotting._hull_xz (Qhull): the x-z hull of a box's corners is its rectangle, counter-clockwise;
    collinear points give the segment's two ends."""
    from robotmover.demos.plotting import _hull_xz

    corners = np.array([[x, y, z] for x in (-1.0, 2.0) for y in (0.0, 1.0) for z in (0.0, 0.5)])
    inner = np.array([[0.5, 0.3, 0.25], [1.0, 0.0, 0.1]])
    x, z = _hull_xz(np.concatenate([corners, inner]))
    assert sorted(zip(x.tolist(), z.tolist())) == [(-1.0, 0.0), (-1.0, 0.5), (2.0, 0.0), (2.0, 0.5)]
    area = 0.5 * np.sum(x * np.roll(z, -1) - np.roll(x, -1) * z)
    assert area == pytest.approx(1.5)  # positive: counter-clockwise
    x, z = _hull_xz(np.array([[0.0, 0, 0.0], [1.0, 0, 1.0], [2.0, 0, 2.0]]))
    assert list(zip(x.tolist(), z.tolist())) == [(0.0, 0.0), (2.0, 2.0)]
