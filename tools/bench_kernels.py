#!/usr/bin/env python3
"""Benchmark the contact, chain, reward and observation stages against vectorized torch.

    python tools/bench_kernels.py --device cuda:0 --worlds 4096 --out kernels.json
    python tools/bench_kernels.py --device cpu --worlds 8 --repeats 3          # CI-sized

The inputs are random but shaped like the real scene (contact rows per world, robot bodies,
keypoints, DOFs of the default Spot + chair). The torch version computes the same math with
batched tensor ops (scatter-adds for the contact reduction, gathers for the chain) and is
checked against the Warp outputs before anything is timed. Warp's launches are captured in a
CUDA graph (as in the environment); torch runs eagerly, and also replayed from a CUDA graph so
launch overhead alone cannot explain the ratio. Timing: CUDA events around ``--inner`` back-to-back
calls after warm-up, median of ``--repeats``; host clocks with synchronization on CPU.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time

import numpy as np

ROLE_GROUND, ROLE_ROBOT, ROLE_OBJECT = 1, 2, 3
S, B, RB, K, C, D, NA = 32, 21, 20, 18, 33, 31, 13  # per-world shapes, bodies, robot bodies, keypoints, coords, dofs
ROWS_PER_WORLD, LIVE_PER_WORLD = 99, 40


def make_inputs(W: int, seed: int = 0) -> dict:
    """Random inputs shaped like W worlds of the default scene (numpy, float32 / int32)."""
    rng = np.random.default_rng(seed)
    role = np.zeros(W * S, np.int32)
    robot_body = np.full(W * S, -1, np.int32)
    gripper = np.zeros(W * S, np.int32)
    foot = np.full(W * S, -1, np.int32)
    shape_body = np.full(W * S, -1, np.int32)
    shape_world = np.repeat(np.arange(W, dtype=np.int32), S)
    for k in range(1, 26):  # robot shapes on robot bodies 0..19
        role[k::S] = ROLE_ROBOT
        robot_body[k::S] = k % RB
        shape_body[k::S] = np.arange(W) * B + k % RB
    gripper[22::S] = gripper[23::S] = gripper[25::S] = 1
    for i, k in enumerate((4, 8, 12, 16)):
        foot[k::S] = i
    for k in range(26, S):
        role[k::S] = ROLE_OBJECT
        shape_body[k::S] = np.arange(W) * B + 20
    rows = W * ROWS_PER_WORLD
    world = rng.integers(0, W, rows)
    kind = rng.random(rows)
    # a realistic mix: feet/legs on the ground, object on the ground, gripper and arm on the object
    a = np.where(kind < 0.3, 0, np.where(kind < 0.6, 26 + rng.integers(0, 6, rows), 22 + rng.integers(0, 4, rows)))
    b = np.where(kind < 0.3, rng.integers(1, 26, rows), np.where(kind < 0.6, 0, 26 + rng.integers(0, 6, rows)))
    q = rng.normal(size=(W * B, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    body_q = np.concatenate([rng.uniform(-1, 1, (W * B, 3)), q], axis=1)
    d = rng.normal(size=(W, 5, 3))
    return dict(
        W=W, count=np.array([W * LIVE_PER_WORLD], np.int32),
        shape0=(world * S + a).astype(np.int32), shape1=(world * S + b).astype(np.int32),
        point0=rng.normal(size=(rows, 3)) * 0.1, point1=rng.normal(size=(rows, 3)) * 0.1,
        force=rng.normal(size=(rows, 6)) * 20.0, shape_body=shape_body, shape_world=shape_world, role=role,
        robot_body=robot_body, gripper=gripper, foot=foot, body_q=body_q, body_qd=rng.normal(size=(W * B, 6)),
        body_com=rng.normal(size=(W * B, 3)) * 0.05,
        keypoint_body=rng.integers(0, RB, K).astype(np.int32), keypoint_offset=rng.normal(size=(K, 3)) * 0.1,
        body_path=np.stack([np.r_[rng.choice(K - 1, 1 + b % 4, replace=False), [-1] * (3 - b % 4)]
                            for b in range(RB)]).astype(np.int32),
        ref_obj_pos=rng.normal(size=(W, 3)), ref_obj_quat=_unit(rng.normal(size=(W, 4))),
        ref_obj_lin_vel=rng.normal(size=(W, 3)), ref_obj_ang_vel=rng.normal(size=(W, 3)),
        ref_dirs=d / np.linalg.norm(d, axis=-1, keepdims=True), ref_hand_pos=rng.normal(size=(W, 3)),
        ref_hand_local=rng.normal(size=(W, 3)), ref_ig_agent=rng.normal(size=(W, 5, 3)),
        ref_ig_scale=rng.uniform(1.1, 1.4, W), object_kp_offset=rng.normal(size=(3, 3)) * 0.3,
        chain_weights=np.array([0.6, 0.4, 0.3, 0.2, 0.1]), joint_torque=rng.normal(size=W * D) * 10,
        motor_dof=np.arange(6, 25, dtype=np.int32), motor_coord=np.arange(7, 26, dtype=np.int32),
        actions=rng.normal(size=(W, NA)), prev_actions=rng.normal(size=(W, NA)),
        joint_q=rng.normal(size=W * C), joint_qd=rng.normal(size=W * D), target=rng.normal(size=(W, 3)),
        ig_robot_kp=np.array([0, 1, 2, K - 1], np.int32), foot_kp=np.array([6, 9, 12, 15], np.int32),
    )


def _unit(q):
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


PARAMS = dict(w_pos=1.0, w_heading=0.5, w_vel=0.5, w_yaw_rate=0.2, w_ee=2.0, w_ik=2.0, w_ig=2.0, force_min=0.1,
              base_height_target=0.445, robot_ig_scale=1.27, gate_baselines=0)
OBJECT_BODY, ROBOT_ROOT = 20, 0


# ------------------------------------------------------------------------------------- warp
class WarpPipeline:
    """The environment's stages (``robotmover.kernels``) on these inputs, launched in the step's order."""

    def __init__(self, x: dict, device: str):
        from types import SimpleNamespace

        import warp as wp

        from robotmover.kernels import chain, contact, obs, reference, reward
        from robotmover.kernels.state import WorldState

        self.wp, self.device = wp, device
        W = x["W"]
        A = lambda k, t: wp.array(np.ascontiguousarray(x[k]), dtype=t, device=device)  # noqa: E731
        v3, i32, f = wp.vec3, wp.int32, float
        st = self.state = WorldState()
        st.joint_q, st.joint_qd, st.body_q = A("joint_q", f), A("joint_qd", f), A("body_q", wp.transform)
        st.body_qd, st.body_com = A("body_qd", wp.spatial_vector), A("body_com", v3)
        st.coord_count, st.dof_count, st.body_count, st.robot_root, st.object_body = C, D, B, ROBOT_ROOT, OBJECT_BODY
        shapes = contact.ContactShapes()
        shapes.body, shapes.world, shapes.role = A("shape_body", i32), A("shape_world", i32), A("role", i32)
        shapes.robot = wp.array(np.where(x["role"] == ROLE_ROBOT, 0, -1).astype(np.int32), dtype=i32, device=device)
        shapes.robot_body, shapes.gripper, shapes.foot = A("robot_body", i32), A("gripper", i32), A("foot", i32)
        self.contacts = SimpleNamespace(  # what the contact stage reads of newton.Contacts
            rigid_contact_max=len(x["shape0"]), rigid_contact_count=A("count", i32), rigid_contact_shape0=A("shape0", i32),
            rigid_contact_shape1=A("shape1", i32), rigid_contact_point0=A("point0", v3),
            rigid_contact_point1=A("point1", v3))
        self.force = A("force", wp.spatial_vector)
        self.contact = contact.Contact(W, 1, RB, 4, shapes, PARAMS["force_min"], device)
        self.chain = chain.Chain(W, [x["keypoint_body"]], [x["keypoint_offset"]], x["body_path"], device)
        ref = self.ref = reference.ReferenceFrame()
        for name in ("obj_pos", "obj_lin_vel", "obj_ang_vel", "hand_pos", "hand_local"):
            setattr(ref, name, A(f"ref_{name}", v3))
        ref.obj_quat, ref.dirs, ref.ig_agent = A("ref_obj_quat", wp.quat), A("ref_dirs", v3), A("ref_ig_agent", v3)
        ref.ig_scale = A("ref_ig_scale", f)
        tables = reward.RewardTables()
        tables.chain_weights, tables.gripper_kp = A("chain_weights", f), K - 1
        tables.ig_robot_kp, tables.foot_kp, tables.motor_dof = A("ig_robot_kp", i32), A("foot_kp", i32), A("motor_dof", i32)
        tables.object_kp_offset = A("object_kp_offset", v3)
        p = reward.RewardParams()
        for key, val in PARAMS.items():
            setattr(p, key, val)
        self.rewards = reward.Reward(W, np.ones(reward.TERM_COUNT), tables, p, device)
        c = self.chain.chains
        self.robot = reward.RobotStep()
        self.robot.keypoints, self.robot.dirs, self.robot.node_count = c.keypoints[:, 0], c.dirs[:, 0], c.node_count[:, 0]
        self.robot.gripper_force = self.contact.sums.gripper_force[:, 0]
        self.gripper_contact = self.contact.result.gripper_contact[:, 0]
        layout = obs.ObservationLayout()
        mc, md = x["motor_coord"], x["motor_dof"]
        layout.joint_coord = wp.array(mc[:18], dtype=i32, device=device)
        layout.joint_dof = wp.array(md[:18], dtype=i32, device=device)
        layout.joint_welded_q = wp.zeros(18, dtype=float, device=device)  # unused: no joint is welded here
        layout.gripper_coord, layout.gripper_closed, layout.gripper_open = int(mc[18]), 0.0, -1.57
        self.obs = obs.Observation(W, layout, device)
        self.obs.command.assign(x["target"].astype(np.float32))  # the target velocity given as a command
        self.obs.use_command.fill_(1)
        self.joint_torque, self.actions, self.prev_actions = A("joint_torque", f), A("actions", f), A("prev_actions", f)

    def __call__(self):
        self.rewards.track_sum.zero_()
        self.contact.launch(self.contacts, self.force, self.state.body_q)
        self.chain.launch(self.state, self.contact.result)
        self.rewards.launch(self.state, self.ref, self.robot, self.joint_torque, self.actions, self.prev_actions)
        self.obs.launch(self.state, self.ref, self.gripper_contact, 0)

    def outputs(self) -> dict:
        s, r, c = self.contact.sums, self.contact.result, self.chain.chains
        return {"gripper_force": s.gripper_force.numpy()[:, 0], "collision_force": s.collision_force.numpy()[:, 0],
                "foot_force": s.foot_force.numpy()[:, 0], "contact_point": r.point.numpy()[:, 0],
                "contact_body": r.body.numpy()[:, 0], "robot_dirs": c.dirs.numpy()[:, 0],
                "node_count": c.node_count.numpy()[:, 0], "terms": self.rewards.terms.numpy(),
                "track": self.rewards.track_sum.numpy(), "policy": self.obs.policy[0].numpy(),
                "critic": self.obs.critic[0].numpy()}


# ------------------------------------------------------------------------------------ torch
def _qrot(q, v):
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * torch_cross(u, v)
    return v + w * t + torch_cross(u, t)


def torch_cross(a, b):
    import torch

    a, b = torch.broadcast_tensors(a, b)
    return torch.linalg.cross(a, b, dim=-1)


def _yaw(q):
    import torch

    x, y, z, w = q.unbind(-1)
    return torch.atan2(2 * (x * y + z * w), 1 - 2 * (y * y + z * z))


def _to_plane(v, heading):
    import torch

    c, s = torch.cos(-heading), torch.sin(-heading)
    return torch.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], v[..., 2]], dim=-1)


def _wrap(a):
    return a - 2 * math.pi * ((a + math.pi) / (2 * math.pi)).floor()


class TorchPipeline:
    """The same math with batched torch ops."""

    def __init__(self, x: dict, device: str):
        import torch

        self.t = {k: (torch.as_tensor(v, device=device) if isinstance(v, np.ndarray) else v) for k, v in x.items()}
        for k, v in self.t.items():
            if isinstance(v, torch.Tensor) and v.dtype == torch.float64:
                self.t[k] = v.float()
            if isinstance(v, torch.Tensor) and v.dtype == torch.int32:
                self.t[k] = v.long()
        self.W = x["W"]
        self.dev = device
        self.down = torch.tensor([0.0, 0.0, -1.0], device=device)  # made here: no host copies in a capture

    def __call__(self):
        import torch

        t, W = self.t, self.W
        # The live count stays on the device in the Warp version; here we take the rows up to it with a
        # mask (no host read) so that the torch version is graph-capturable too.
        live = torch.arange(t["shape0"].shape[0], device=self.dev) < t["count"][0]
        s0, s1 = t["shape0"], t["shape1"]
        f = t["force"][:, :3]
        mag = f.norm(dim=1)
        valid = live & (s0 >= 0) & (s1 >= 0) & (mag > 0)
        s0c, s1c = s0.clamp(min=0), s1.clamp(min=0)
        r0, r1 = t["role"][s0c], t["role"][s1c]
        world = torch.where(t["shape_world"][s0c] >= 0, t["shape_world"][s0c], t["shape_world"][s1c])
        ro = valid & (((r0 == ROLE_ROBOT) & (r1 == ROLE_OBJECT)) | ((r1 == ROLE_ROBOT) & (r0 == ROLE_OBJECT)))
        rs = torch.where(r0 == ROLE_ROBOT, s0c, s1c)
        b0, b1 = t["shape_body"][s0c], t["shape_body"][s1c]
        X0, X1 = t["body_q"][b0.clamp(min=0)], t["body_q"][b1.clamp(min=0)]
        p0 = torch.where((b0 >= 0)[:, None], _qrot(X0[:, 3:], t["point0"].float()) + X0[:, :3], t["point0"].float())
        p1 = torch.where((b1 >= 0)[:, None], _qrot(X1[:, 3:], t["point1"].float()) + X1[:, :3], t["point1"].float())
        p = 0.5 * (p0 + p1)
        m_ro = mag * ro
        total = torch.zeros(W, device=self.dev).index_add_(0, world, m_ro)
        point = torch.zeros(W, 3, device=self.dev).index_add_(0, world, m_ro[:, None] * p)
        rb = t["robot_body"][rs]
        body_force = torch.zeros(W * RB, device=self.dev).index_add_(
            0, world * RB + rb.clamp(min=0), m_ro * (rb >= 0)).view(W, RB)
        g = t["gripper"][rs] == 1
        grip_f = torch.zeros(W, device=self.dev).index_add_(0, world, m_ro * g)
        coll_f = torch.zeros(W, device=self.dev).index_add_(0, world, m_ro * ~g)
        rg = valid & (((r0 == ROLE_ROBOT) & (r1 == ROLE_GROUND)) | ((r1 == ROLE_ROBOT) & (r0 == ROLE_GROUND)))
        ft = t["foot"][rs]
        foot_f = torch.zeros(W * 4, device=self.dev).index_add_(0, world * 4 + ft.clamp(min=0),
                                                                mag * (rg & (ft >= 0))).view(W, 4)
        fmin = PARAMS["force_min"]
        has = total > fmin
        cpoint = torch.where(has[:, None], point / total.clamp(min=1e-30)[:, None], torch.zeros_like(point))
        cbody = torch.where(has, body_force.argmax(dim=1), torch.full_like(has, -1, dtype=torch.long))

        # keypoints and chain
        kb = torch.arange(W, device=self.dev)[:, None] * B + t["keypoint_body"][None, :]
        Xk = t["body_q"][kb]
        kps = _qrot(Xk[..., 3:], t["keypoint_offset"].float()[None]) + Xk[..., :3]
        Xo = t["body_q"][torch.arange(W, device=self.dev) * B + OBJECT_BODY]
        path = t["body_path"][cbody.clamp(min=0)]  # [W, 4]
        path_ok = path >= 0
        kpath = kps[torch.arange(W, device=self.dev)[:, None], path.clamp(min=0)]
        nodes = torch.cat([Xo[:, None, :3], cpoint[:, None], kpath], dim=1)  # [W, 6, 3]
        count = torch.where(has & (cbody >= 0), 2 + path_ok.sum(dim=1), torch.zeros_like(cbody))
        seg = nodes[:, 1:] - nodes[:, :-1]
        length = seg.norm(dim=-1, keepdim=True)
        psi_r = _yaw(Xo[:, 3:])
        dirs = _to_plane(torch.where(length > 1e-9, seg / length.clamp(min=1e-9), torch.zeros_like(seg)),
                         psi_r[:, None])
        seg_ok = torch.arange(5, device=self.dev)[None] < (count[:, None] - 1)
        dirs = dirs * seg_ok[..., None]

        # rewards
        qd = t["body_qd"][torch.arange(W, device=self.dev) * B + OBJECT_BODY]
        w_world = qd[:, 3:]
        com = t["body_com"][torch.arange(W, device=self.dev) * B + OBJECT_BODY]
        v_root = qd[:, :3] - torch_cross(w_world, _qrot(Xo[:, 3:], com))
        P = PARAMS
        p_h, q_h = t["ref_obj_pos"], t["ref_obj_quat"]
        psi_h = _yaw(q_h)
        dv = t["ref_obj_lin_vel"][:, :2] - v_root[:, :2]
        e_obj = (P["w_pos"] * (p_h - Xo[:, :3]).norm(dim=1) + P["w_heading"] * _wrap(psi_h - psi_r).abs()
                 + P["w_vel"] * dv.norm(dim=1) + P["w_yaw_rate"] * (t["ref_obj_ang_vel"][:, 2] - w_world[:, 2]).abs())
        nseg = torch.clamp(torch.minimum(torch.full_like(count, 5), count - 1), min=0)
        use = torch.arange(5, device=self.dev)[None] < nseg[:, None]
        chain = ((t["ref_dirs"] - dirs).norm(dim=-1) * t["chain_weights"][None] * use).sum(dim=1)
        gate = (grip_f > fmin).float()
        err_c = e_obj + chain
        grip = kps[:, K - 1]
        Xb = t["body_q"][torch.arange(W, device=self.dev) * B + ROBOT_ROOT]
        rel = grip - torch.cat([Xb[:, :2], torch.zeros(W, 1, device=self.dev)], dim=1)
        grip_local = _to_plane(rel, _yaw(Xb[:, 3:]))
        feet = kps[:, t["foot_kp"]].mean(dim=1)
        agents_r = torch.cat([kps[:, t["ig_robot_kp"]], feet[:, None]], dim=1)
        off = t["object_kp_offset"].float()
        obj_h = p_h[:, None] + _qrot(q_h[:, None], off[None])
        obj_r = Xo[:, None, :3] + _qrot(Xo[:, None, 3:], off[None])
        e_h = _to_plane(obj_h[:, None] - t["ref_ig_agent"][:, :, None], psi_h[:, None, None]) \
            / t["ref_ig_scale"][:, None, None, None]
        e_r = _to_plane(obj_r[:, None] - agents_r[:, :, None], psi_r[:, None, None]) / P["robot_ig_scale"]
        ig = (e_h - e_r).norm(dim=-1).mean(dim=(1, 2))
        tau = t["joint_torque"].view(W, D)[:, t["motor_dof"]]
        g_b = _qrot(torch.cat([-Xb[:, 3:6], Xb[:, 6:7]], dim=1), self.down)
        terms = torch.stack([
            torch.exp(-err_c) * gate * (count > 1), torch.exp(-e_obj),
            torch.exp(-(e_obj + P["w_ee"] * (t["ref_hand_pos"] - grip).norm(dim=1))),
            torch.exp(-(e_obj + P["w_ik"] * (t["ref_hand_local"] - grip_local).norm(dim=1))),
            torch.exp(-(e_obj + P["w_ig"] * ig)), (Xb[:, 2] - P["base_height_target"]) ** 2, (tau ** 2).sum(dim=1),
            g_b[:, 0] ** 2 + g_b[:, 1] ** 2, ((t["actions"] - t["prev_actions"]) ** 2).sum(dim=1), err_c], dim=1)
        dxy = (p_h - Xo[:, :3])[:, :2].norm(dim=1)
        track = torch.exp(-(dxy + _wrap(psi_h - psi_r).abs()))

        # observations
        vb = t["body_qd"][torch.arange(W, device=self.dev) * B + ROBOT_ROOT]
        hb = _yaw(Xb[:, 3:])
        q = t["joint_q"].view(W, C)[:, t["motor_coord"]]
        qdd = t["joint_qd"].view(W, D)[:, t["motor_dof"]]
        policy = torch.cat([t["target"], _to_plane(vb[:, :3], hb), _to_plane(vb[:, 3:], hb), q[:, :18], qdd[:, :18],
                            q[:, 18:19] / -1.57, (grip_f > fmin).float()[:, None]], dim=1)
        critic = torch.cat([policy, q_h, Xo[:, 3:], qd], dim=1)
        self.out = dict(gripper_force=grip_f, contact_point=cpoint, contact_body=cbody, robot_dirs=dirs,
                        node_count=count, terms=terms, track=track, policy=policy, critic=critic,
                        collision_force=coll_f, foot_force=foot_f)

    def outputs(self) -> dict:
        return {k: v.detach().cpu().numpy() for k, v in self.out.items()}


# ------------------------------------------------------------------------------------ timing
def _timer(device):
    import torch

    if device.startswith("cuda"):
        def run(fn, inner):
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            start.record()
            for _ in range(inner):
                fn()
            end.record()
            torch.cuda.synchronize()
            return start.elapsed_time(end) / 1e3 / inner
    else:
        def run(fn, inner):
            t0 = time.perf_counter()
            for _ in range(inner):
                fn()
            return (time.perf_counter() - t0) / inner
    return run


def bench(W: int, device: str, repeats: int, inner: int, warmup: int) -> dict:
    import torch
    import warp as wp

    x = make_inputs(W)
    wpp = WarpPipeline(x, device)
    tp = TorchPipeline(x, device)
    wpp()
    tp()
    wp.synchronize_device(device)
    a, b = wpp.outputs(), tp.outputs()
    worst = {}
    for k in a:
        ref = b[k].astype(np.float64)
        err = np.abs(a[k].astype(np.float64) - ref).max() / max(1.0, np.abs(ref).max())
        worst[k] = float(err)
        if not err < 2e-3:
            raise AssertionError(f"warp and torch disagree on {k}: max relative error {err:.2e}")
    run = _timer(device)
    warp_fn = wpp
    torch_graph_fn = None
    if device.startswith("cuda"):
        stream = wp.get_stream(device)
        with wp.ScopedStream(stream):
            wpp()
            with wp.ScopedCapture(device=device, stream=stream) as cap:
                wpp()
        graph = cap.graph

        def warp_fn():
            wp.capture_launch(graph, stream=stream)

        tg = torch.cuda.CUDAGraph()
        s = torch.cuda.Stream()
        s.wait_stream(torch.cuda.current_stream())
        with torch.cuda.stream(s):
            for _ in range(2):
                tp()
        torch.cuda.current_stream().wait_stream(s)
        with torch.cuda.graph(tg):
            tp()
        torch_graph_fn = tg.replay
    for _ in range(warmup):
        warp_fn()
        tp()
    res = {"worlds": W, "device": device, "max_rel_error": worst}
    res["warp_ms"] = 1e3 * statistics.median(run(warp_fn, inner) for _ in range(repeats))
    res["torch_ms"] = 1e3 * statistics.median(run(tp, inner) for _ in range(repeats))
    res["ratio_torch_over_warp"] = res["torch_ms"] / res["warp_ms"]
    if torch_graph_fn is not None:
        res["torch_graph_ms"] = 1e3 * statistics.median(run(torch_graph_fn, inner) for _ in range(repeats))
        res["ratio_torch_graph_over_warp"] = res["torch_graph_ms"] / res["warp_ms"]
    return res


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None)
    p.add_argument("--worlds", default="4096")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--inner", type=int, default=20)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    from robotmover.runtime import init_warp

    device = init_warp(args.device)
    rows = [bench(int(w), device, args.repeats, args.inner, args.warmup) for w in args.worlds.split(",")]
    card = _card(device)
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"card": card, "rows": rows}, f, indent=2)
    print(card)
    print(f"{'worlds':>7} {'warp ms':>9} {'torch ms':>9} {'torch/warp':>11} {'torch graph ms':>15} {'graph/warp':>11}")
    for r in rows:
        print(f"{r['worlds']:>7} {r['warp_ms']:9.3f} {r['torch_ms']:9.3f} {r['ratio_torch_over_warp']:11.1f} "
              f"{r.get('torch_graph_ms', float('nan')):15.3f} {r.get('ratio_torch_graph_over_warp', float('nan')):11.1f}")
    return 0


def _card(device):
    if device.startswith("cuda"):
        import torch

        return torch.cuda.get_device_name(device)
    import platform

    return f"CPU ({platform.machine()})"


if __name__ == "__main__":
    sys.exit(main())
