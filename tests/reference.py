"""Float64 numpy references for the Warp kernels, written from the method spec (not the kernels).

Each function takes plain numpy arrays (transforms as [..., 7] = (px, py, pz, qx, qy, qz, qw))
and returns what the kernel of the same name must write.
"""

from __future__ import annotations

import numpy as np

from robotmover.geometry import chain_dirs_from_nodes, to_object_plane, yaw_from_quat

ROLE_GROUND, ROLE_ROBOT, ROLE_OBJECT = 1, 2, 3


def qrot(q, v):
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def qmul(a, b):
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def qyaw(yaw):
    yaw = np.asarray(yaw, dtype=np.float64)
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


def tpoint(X, p):
    X = np.asarray(X, dtype=np.float64)
    return qrot(X[..., 3:7], p) + X[..., :3]


def rotz(v, a):
    v = np.asarray(v, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def random_quat(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def random_transforms(rng, n, spread=1.0):
    return np.concatenate([rng.uniform(-spread, spread, size=(n, 3)), random_quat(rng, n)], axis=-1)


def contact_reference(count, shape0, shape1, point0, point1, force, shape_body, shape_world, role, robot_body,
                      gripper, foot, body_q, world_count, robot_body_count, force_min):
    """The per-world contact result, by a plain loop over the live rows."""
    W = world_count
    total = np.zeros(W)
    wpoint = np.zeros((W, 3))
    per_body = np.zeros((W, robot_body_count))
    f_ee = np.zeros(W)
    collide = np.zeros(W)
    feet = np.zeros((W, 4))
    for i in range(min(count, len(shape0))):
        a, b = shape0[i], shape1[i]
        if a < 0 or b < 0:
            continue
        mag = np.linalg.norm(force[i, :3])
        if mag <= 0:
            continue
        w = shape_world[a] if shape_world[a] >= 0 else shape_world[b]
        if w < 0:
            continue
        pair = {role[a], role[b]}
        if pair == {ROLE_ROBOT, ROLE_OBJECT}:
            rs = a if role[a] == ROLE_ROBOT else b
            p0 = tpoint(body_q[shape_body[a]], point0[i]) if shape_body[a] >= 0 else point0[i]
            p1 = tpoint(body_q[shape_body[b]], point1[i]) if shape_body[b] >= 0 else point1[i]
            total[w] += mag
            wpoint[w] += mag * 0.5 * (p0 + p1)
            if robot_body[rs] >= 0:
                per_body[w, robot_body[rs]] += mag
            if gripper[rs]:
                f_ee[w] += mag
            else:
                collide[w] += mag
        elif pair == {ROLE_ROBOT, ROLE_GROUND}:
            rs = a if role[a] == ROLE_ROBOT else b
            if foot[rs] >= 0:
                feet[w, foot[rs]] += mag
    has = total > force_min
    point = np.where(has[:, None], wpoint / np.maximum(total, 1e-30)[:, None], 0.0)
    body = np.where(has, np.argmax(per_body, axis=1), -1)
    return dict(force_total=total, force_point=wpoint, body_force=per_body, gripper_force=f_ee,
                collision_force=collide, foot_force=feet, contact_point=point, contact_body=body,
                has_contact=has.astype(int), gripper_contact=(f_ee > force_min).astype(int),
                collision=(collide > force_min).astype(int), foot_contact=(feet > force_min).astype(int))


def robot_chain_reference(object_pose, keypoints, body_path, has_contact, contact_body, contact_point, max_nodes=6):
    """Nodes object root -> contact -> the contacting body's path keypoints; dirs in the object-plane frame."""
    W = len(object_pose)
    nodes = np.zeros((W, max_nodes, 3))
    dirs = np.zeros((W, max_nodes - 1, 3))
    count = np.zeros(W, dtype=int)
    for w in range(W):
        if not has_contact[w] or contact_body[w] < 0:
            continue
        path = [k for k in body_path[contact_body[w]] if k >= 0]
        pts = [object_pose[w, :3], contact_point[w]] + [keypoints[w, k] for k in path]
        pts = pts[:max_nodes]
        n = len(pts)
        nodes[w, :n] = pts
        count[w] = n
        heading = yaw_from_quat(object_pose[w, 3:7])
        dirs[w, : n - 1] = chain_dirs_from_nodes(np.asarray(pts)[None], np.asarray([heading]))[0]
    return nodes, dirs, count


def align_point(p, a):
    return rotz(p, a[..., 2]) + np.stack([a[..., 0], a[..., 1], np.zeros_like(a[..., 0])], axis=-1)


def object_error(p_h, psi_h, v_h, w_h, p_r, psi_r, v_r, w_r, w):
    dv = np.asarray(v_h)[..., :2] - np.asarray(v_r)[..., :2]
    return (w["w_pos"] * np.linalg.norm(p_h - p_r, axis=-1) + w["w_heading"] * np.abs(wrap(psi_h - psi_r))
            + w["w_vel"] * np.linalg.norm(dv, axis=-1) + w["w_yaw_rate"] * np.abs(w_h - w_r))


def chain_error(ref_dirs, robot_dirs, robot_node_count, alpha):
    """sum_{i < N} alpha_i ||q_h,i - q_r,i|| with N = min(human, robot) segments."""
    W = len(ref_dirs)
    out = np.zeros(W)
    for w in range(W):
        n = min(ref_dirs.shape[1], robot_node_count[w] - 1)
        for i in range(max(n, 0)):
            out[w] += alpha[i] * np.linalg.norm(ref_dirs[w, i] - robot_dirs[w, i])
    return out


def to_plane(v, heading):
    return to_object_plane(np.asarray(v, dtype=np.float64), np.asarray(heading, dtype=np.float64))


def heading(q):
    """Yaw [rad] of the body x axis of (x, y, z, w) quaternions [..., 4]."""
    x = qrot(q, np.broadcast_to([1.0, 0.0, 0.0], np.shape(q)[:-1] + (3,)))
    return np.arctan2(x[..., 1], x[..., 0])


def object_frame_bases_reference(body_q, length, grasp0, cmd, base_body, hand_body, object_body):
    """``object_frame_bases``: each robot's (vx, vy) command is the object's velocity in the object-plane
    frame its own hand carries (the object's root recorded in the hand's frame at length 0), the world
    moves the mean of the robots' world-frame object twists about the mean of their object positions,
    and each base gets that rigid motion at its own root, in its own plane frame.

    body_q [W, B, 7], length [W], grasp0 [W, R, 7] (the record kept when length != 0), cmd [W, R, 6],
    base_body / hand_body [R]. Returns (commands [W, R, 6], grasp [W, R, 7])."""
    body_q, cmd = np.asarray(body_q, dtype=np.float64), np.asarray(cmd, dtype=np.float64)
    hand, obj = body_q[:, hand_body], body_q[:, None, object_body]  # [W, R, 7], [W, 1, 7]
    conj = hand[..., 3:] * np.array([-1.0, -1.0, -1.0, 1.0])
    recorded = np.concatenate([qrot(conj, obj[..., :3] - hand[..., :3]), qmul(conj, np.broadcast_to(obj[..., 3:],
                                                                                                  conj.shape))], -1)
    grasp = np.where((np.asarray(length) == 0)[:, None, None], recorded, grasp0)
    p_held = hand[..., :3] + qrot(hand[..., 3:], grasp[..., :3])
    psi_held = heading(qmul(hand[..., 3:], grasp[..., 3:]))
    v_o = rotz(np.concatenate([cmd[..., :2], np.zeros(cmd.shape[:2] + (1,))], -1), psi_held).mean(axis=1)
    w = cmd[..., 5].mean(axis=1)
    p_o = p_held.mean(axis=1)
    base = body_q[:, base_body]
    r = base[..., :3] - p_o[:, None]
    v_b = np.stack([v_o[:, None, 0] - w[:, None] * r[..., 1], v_o[:, None, 1] + w[:, None] * r[..., 0],
                    np.zeros(r.shape[:2])], -1)
    local = rotz(v_b, -heading(base[..., 3:]))
    out = cmd.copy()
    out[..., :2], out[..., 5] = local[..., :2], w[:, None]
    return out, grasp
