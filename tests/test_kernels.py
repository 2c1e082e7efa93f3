"""Kernels against float64 numpy references on fresh random inputs, plus their defining properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

from reference import (
    ROLE_GROUND,
    ROLE_OBJECT,
    ROLE_ROBOT,
    align_point,
    chain_error,
    contact_reference,
    heading,
    object_frame_bases_reference,
    object_error,
    qmul,
    qrot,
    qyaw,
    random_quat,
    random_transforms,
    robot_chain_reference,
    rotz,
    to_plane,
    tpoint,
    wrap,
)
from robotmover.geometry import yaw_from_quat
from robotmover.kernels import chain as kchain
from robotmover.kernels import contact as kcontact
from robotmover.kernels import obs as kobs
from robotmover.kernels import reference as kref
from robotmover.kernels import reward as kreward
from robotmover.kernels.action import (ActionMap, KinematicBase, apply_actions, integrate_kinematic_base,
                                       object_frame_bases, ramp_base_twist)
from robotmover.kernels.state import WorldState

SENTINEL = -12345.0


def A(x, dtype, device):
    return wp.array(np.ascontiguousarray(x), dtype=dtype, device=device)


def filled(shape, dtype, device, value=SENTINEL):
    """An output buffer pre-filled with a sentinel, to prove the kernel writes every element."""
    a = wp.zeros(shape, dtype=dtype, device=device)
    np_a = np.full(a.numpy().shape, value, dtype=a.numpy().dtype)
    a.assign(np_a)
    return a


def assert_written(a, name):
    v = a.numpy()
    assert not np.any(v == SENTINEL), f"{name}: some elements were never written"


def struct(cls, device, **fields):
    """A Warp struct ``cls`` with numpy fields uploaded (to the field's dtype) and the others as given."""
    s = cls()
    for name, value in fields.items():
        if isinstance(value, np.ndarray):
            value = A(value, cls.vars[name].type.dtype, device)
        setattr(s, name, value)
    return s


def world_state(device, B, body_q, body_qd=None, body_com=None, object_body=0, robot_root=0, joint_q=None,
                joint_qd=None, C=0, D=0):
    """A WorldState of numpy arrays (world-major, ``B`` bodies, ``C`` coordinates, ``D`` DOFs per world)."""
    empty = np.zeros((0, 3))
    return struct(WorldState, device, body_q=body_q, body_qd=np.zeros((0, 6)) if body_qd is None else body_qd,
                  body_com=empty if body_com is None else body_com,
                  joint_q=np.zeros(0) if joint_q is None else joint_q, joint_qd=np.zeros(0) if joint_qd is None else joint_qd,
                  coord_count=C, dof_count=D, body_count=B, robot_root=robot_root, object_body=object_body)


# ----------------------------------------------------------------------------------- contact
def _random_contact_scene(rng, W=5, S=12, B=6, rows=160, count=130):
    """Shapes per world: 0 ground, 1-6 robot (1,2 gripper; 3,4 feet), 7-11 object."""
    role = np.zeros(W * S, dtype=np.int32)
    robot_body = np.full(W * S, -1, dtype=np.int32)
    gripper = np.zeros(W * S, dtype=np.int32)
    foot = np.full(W * S, -1, dtype=np.int32)
    shape_body = np.full(W * S, -1, dtype=np.int32)
    shape_world = np.repeat(np.arange(W, dtype=np.int32), S)
    for w in range(W):
        o = w * S
        role[o] = ROLE_GROUND
        for k in range(1, 7):
            role[o + k] = ROLE_ROBOT
            rb = (k - 1) % 4  # robot bodies 0..3 carry the robot shapes
            robot_body[o + k] = rb
            shape_body[o + k] = w * B + rb
        gripper[o + 1] = gripper[o + 2] = 1
        foot[o + 3], foot[o + 4] = 0, 2
        for k in range(7, S):
            role[o + k] = ROLE_OBJECT
            shape_body[o + k] = w * B + 4 + (k % 2)
    world = rng.integers(0, W, size=rows)
    s0 = world * S + rng.integers(0, S, size=rows)
    s1 = world * S + rng.integers(0, S, size=rows)
    s0[rng.random(rows) < 0.03] = -1  # invalid rows are skipped
    force = rng.normal(size=(rows, 6)) * 20.0
    force[rng.random(rows) < 0.1] = 0.0  # rows inside the gap carry no force
    return dict(count=count, shape0=s0.astype(np.int32), shape1=s1.astype(np.int32),
                point0=rng.normal(size=(rows, 3)) * 0.1, point1=rng.normal(size=(rows, 3)) * 0.1,
                force=force, shape_body=shape_body, shape_world=shape_world, role=role, robot_body=robot_body,
                gripper=gripper, foot=foot, body_q=random_transforms(rng, W * B), W=W, RB=4)


def _run_contact(scene, device, force_min=0.5):
    """Both contact passes on one robot per world; every output is [world, robot(, ...)], returned for robot 0."""
    s = scene
    W, RB = s["W"], s["RB"]
    shapes = struct(kcontact.ContactShapes, device, body=s["shape_body"], world=s["shape_world"], role=s["role"],
                    robot=np.where(s["role"] == ROLE_ROBOT, 0, -1).astype(np.int32), robot_body=s["robot_body"],
                    gripper=s["gripper"], foot=s["foot"])
    z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
    sums = struct(kcontact.ContactSums, device, force_total=z((W, 1)), force_point=z((W, 1), wp.vec3),
                  body_force=z((W, 1, RB)), gripper_force=z((W, 1)), collision_force=z((W, 1)), foot_force=z((W, 1, 4)))
    wp.launch(kcontact.contact_accumulate, dim=len(s["shape0"]), device=device, inputs=[
        A(np.array([s["count"]], dtype=np.int32), wp.int32, device), A(s["shape0"], wp.int32, device),
        A(s["shape1"], wp.int32, device), A(s["point0"], wp.vec3, device), A(s["point1"], wp.vec3, device),
        A(s["force"], wp.spatial_vector, device), shapes, A(s["body_q"], wp.transform, device)], outputs=[sums])
    out = dict(point=filled((W, 1), wp.vec3, device), body=filled((W, 1), wp.int32, device, -99),
               has_contact=filled((W, 1), wp.int32, device, -99), gripper_contact=filled((W, 1), wp.int32, device, -99),
               collision=filled((W, 1), wp.int32, device, -99), foot_contact=filled((W, 1, 4), wp.int32, device, -99))
    wp.launch(kcontact.contact_finalize, dim=(W, 1), device=device, inputs=[sums, force_min],
              outputs=[struct(kcontact.ContactResult, device, **out)])
    for k, v in out.items():
        assert not np.any(v.numpy() == (-99 if v.dtype == wp.int32 else SENTINEL)), f"{k} not fully written"
    got = {k: getattr(sums, k).numpy()[:, 0] for k in kcontact.ContactSums.vars}
    got.update({("contact_point" if k == "point" else "contact_body" if k == "body" else k): v.numpy()[:, 0]
                for k, v in out.items()})
    return got


def test_contact_matches_reference(device):
    rng = np.random.default_rng(1)
    scene = _random_contact_scene(rng)
    got = _run_contact(scene, device)
    ref = contact_reference(scene["count"], scene["shape0"], scene["shape1"], scene["point0"], scene["point1"],
                            scene["force"], scene["shape_body"], scene["shape_world"], scene["role"],
                            scene["robot_body"], scene["gripper"], scene["foot"], scene["body_q"], scene["W"],
                            scene["RB"], 0.5)
    assert ref["has_contact"].sum() >= 3, "the random scene should have robot-object contact in most worlds"
    for k in ("force_total", "force_point", "body_force", "gripper_force", "collision_force", "foot_force",
              "contact_point"):
        np.testing.assert_allclose(got[k], ref[k], rtol=1e-4, atol=1e-3, err_msg=k)
    for k in ("contact_body", "has_contact", "gripper_contact", "collision", "foot_contact"):
        np.testing.assert_array_equal(got[k], ref[k], err_msg=k)


def test_contact_ignores_other_worlds_pairs_and_rows_past_the_count(device):
    rng = np.random.default_rng(2)
    scene = _random_contact_scene(rng, W=3, rows=8, count=3)
    S = 12
    # world 1: a gripper-object row; world 0: object-ground and robot(non-foot)-ground rows only
    scene["shape0"][:3] = [1 * S + 1, 0 * S + 7, 0 * S + 5]
    scene["shape1"][:3] = [1 * S + 8, 0 * S + 0, 0 * S + 0]
    scene["force"][:3] = [[0, 0, 30.0, 0, 0, 0], [0, 0, 40.0, 0, 0, 0], [0, 0, 50.0, 0, 0, 0]]
    # rows past the live count look valid but must not count
    scene["shape0"][3:] = 0 * S + 1
    scene["shape1"][3:] = 0 * S + 8
    scene["force"][3:] = 100.0
    got = _run_contact(scene, device)
    assert got["gripper_force"][1] == pytest.approx(30.0, rel=1e-6)
    assert got["gripper_force"][0] == 0.0 and got["force_total"][0] == 0.0 and got["has_contact"][0] == 0
    assert got["foot_force"].sum() == 0.0, "shape 5 is no foot: robot-ground rows of other shapes do not count"
    assert got["force_total"][2] == 0.0


def _gripper_on_box(device):
    import newton

    b = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(b)
    b.rigid_gap = 0.005
    ground = b.add_ground_plane()
    box = b.add_body(xform=wp.transform(wp.vec3(0.0, 0.0, 0.15), wp.quat_identity()), label="box")
    box_shape = b.add_shape_box(box, hx=0.15, hy=0.15, hz=0.15, cfg=newton.ModelBuilder.ShapeConfig(density=200.0))
    grip = b.add_body(xform=wp.transform(wp.vec3(0.02, 0.01, 0.33), wp.quat_identity()), label="gripper")
    grip_shape = b.add_shape_box(grip, hx=0.05, hy=0.04, hz=0.03, cfg=newton.ModelBuilder.ShapeConfig(density=0.0))
    b.body_mass[grip] = 1.5
    b.body_inertia[grip] = wp.mat33(np.eye(3) * 0.002)
    model = b.finalize(device=device)
    return model, ground, box_shape, grip_shape, grip


def test_gripper_resting_on_a_box_reports_its_weight(device):
    """MuJoCo-Warp's contact force (through Newton's CONTACT_F) on a 1.5 kg gripper resting on a box is m g,
    and the kernel's force and point agree with Newton's own SensorContact."""
    import newton
    from newton.sensors import SensorContact

    model, ground, box_shape, grip_shape, grip = _gripper_on_box(device)
    solver = newton.solvers.SolverMuJoCo(model, njmax=64, nconmax=32)
    contacts = newton.Contacts(solver.get_max_contact_count(), 0, device=device)
    obs = solver.observables({solver.ObservableKind.CONTACT_F}, contacts=contacts)
    sensor = SensorContact(model, sensing_bodies=[grip], counterpart_shapes=[box_shape],
                           request_contact_attributes=False)
    s0, s1 = model.state(), model.state()
    for _ in range(300):
        solver.step(s0, s1, None, contacts, 0.002, observables=obs)
        s0, s1 = s1, s0
    sensor.update(s0, contacts, observables=obs)
    n = model.shape_count
    role = np.zeros(n, dtype=np.int32)
    role[ground], role[box_shape], role[grip_shape] = ROLE_GROUND, ROLE_OBJECT, ROLE_ROBOT
    robot_body = np.full(n, -1, dtype=np.int32)
    robot_body[grip_shape] = 0
    gripper = np.zeros(n, dtype=np.int32)
    gripper[grip_shape] = 1
    scene = dict(count=int(contacts.rigid_contact_count.numpy()[0]), shape0=contacts.rigid_contact_shape0.numpy(),
                 shape1=contacts.rigid_contact_shape1.numpy(), point0=contacts.rigid_contact_point0.numpy(),
                 point1=contacts.rigid_contact_point1.numpy(), force=obs.contact_f.numpy(),
                 shape_body=model.shape_body.numpy(), shape_world=np.zeros(n, dtype=np.int32), role=role,
                 robot_body=robot_body, gripper=gripper, foot=np.full(n, -1, dtype=np.int32),
                 body_q=s0.body_q.numpy(), W=1, RB=1)
    got = _run_contact(scene, device)
    weight = 1.5 * 9.81
    assert got["gripper_force"][0] == pytest.approx(weight, rel=0.02)
    sensed = np.linalg.norm(sensor.force_matrix.numpy()[0, 0])
    assert got["gripper_force"][0] == pytest.approx(sensed, rel=0.01)
    np.testing.assert_allclose(got["contact_point"][0], sensor.position_matrix.numpy()[0, 0], atol=5e-3)
    assert got["contact_point"][0][2] == pytest.approx(0.30, abs=0.01), "the contact is on the box top"


# ------------------------------------------------------------------------------------ chains
def test_keypoint_positions_match_reference(device):
    rng = np.random.default_rng(3)
    W, B, K = 4, 5, 7
    body_q = random_transforms(rng, W * B)
    kb = rng.integers(0, B, size=K).astype(np.int32)
    off = rng.normal(size=(K, 3)) * 0.2
    out = filled((W, 1, K), wp.vec3, device)
    kp = struct(kchain.RobotKeypoints, device, body=kb[None], offset=off[None], path=np.zeros((1, 4), np.int32))
    wp.launch(kchain.keypoint_positions, dim=(W, 1, K), device=device,
              inputs=[world_state(device, B, body_q), kp], outputs=[out])
    ref = np.stack([tpoint(body_q[w * B + kb], off) for w in range(W)])
    np.testing.assert_allclose(out.numpy()[:, 0], ref, atol=1e-5)


def _run_robot_chain(device, object_pose, keypoints, body_path, has, cbody, cpoint, B=3, object_body=2):
    """The chain kernel on one robot per world (its [world, robot] buffers returned for robot 0)."""
    W = len(object_pose)
    body_q = random_transforms(np.random.default_rng(0), W * B)
    body_q[object_body::B] = object_pose
    chains = struct(kchain.Chains, device, keypoints=np.asarray(keypoints)[:, None],
                    nodes=filled((W, 1, 6), wp.vec3, device), dirs=filled((W, 1, 5), wp.vec3, device),
                    node_count=filled((W, 1), wp.int32, device, -1))
    kp = struct(kchain.RobotKeypoints, device, path=body_path)
    contact = struct(kcontact.ContactResult, device, has_contact=has[:, None], body=cbody[:, None],
                     point=np.asarray(cpoint)[:, None])
    wp.launch(kchain.robot_chain, dim=(W, 1), device=device,
              inputs=[world_state(device, B, body_q, object_body=object_body), kp, contact], outputs=[chains])
    assert_written(chains.nodes, "nodes")
    assert_written(chains.dirs, "dirs")
    return chains.nodes.numpy()[:, 0], chains.dirs.numpy()[:, 0], chains.node_count.numpy()[:, 0]


def test_robot_chain_matches_reference(device):
    rng = np.random.default_rng(4)
    W, K, RB = 9, 8, 6
    object_pose = random_transforms(rng, W)
    keypoints = rng.normal(size=(W, K, 3))
    body_path = np.full((RB, 4), -1, dtype=np.int32)
    for b in range(RB):  # paths of 1..4 keypoints
        n = 1 + b % 4
        body_path[b, :n] = rng.choice(K, size=n, replace=False)
    has = (rng.random(W) < 0.7).astype(np.int32)
    has[0], has[1] = 0, 1
    cbody = rng.integers(0, RB, size=W).astype(np.int32)
    cbody[2] = -1  # contact without a robot body: no chain
    cpoint = rng.normal(size=(W, 3))
    nodes, dirs, count = _run_robot_chain(device, object_pose, keypoints, body_path, has, cbody, cpoint)
    rn, rd, rc = robot_chain_reference(object_pose, keypoints, body_path, has, cbody, cpoint)
    np.testing.assert_array_equal(count, rc)
    np.testing.assert_allclose(nodes, rn, atol=1e-5)
    np.testing.assert_allclose(dirs, rd, atol=1e-5)
    assert count[0] == 0 and np.all(nodes[0] == 0) and np.all(dirs[0] == 0), "no contact: an empty chain"
    live = count > 0
    np.testing.assert_allclose(np.linalg.norm(dirs[live, 0], axis=-1), 1.0, atol=1e-5)


def test_chain_worked_example_by_hand():
    """One chain computed by hand: object at (1, 0, 0) heading 90 deg, gripper contact above it.

    Nodes: root (1,0,0) -> contact (1,-0.5,0.8) -> wrist (1,-0.5,1.0) -> elbow (0.7,-0.8,1.0) ->
    shoulder (0.3,-0.8,0.6) -> base (0,-0.8,0.5). In the object-plane frame (heading 90 deg: world
    -y is plane +x, world +x is plane -y... i.e. (x, y) -> (y, -x)):
      seg0 = (0,-0.5,0.8)/0.9434 -> (-0.5, 0, 0.8)/0.9434 = (-0.5300, 0, 0.8480)
      seg1 = (0, 0, 1)
      seg2 = (-0.3,-0.3,0)/0.4243 -> (-0.3, 0.3, 0)/0.4243 = (-0.7071, 0.7071, 0)
      seg3 = (-0.4, 0, -0.4)/0.5657 -> (0, 0.4, -0.4)/0.5657 = (0, 0.7071, -0.7071)
      seg4 = (-0.3, 0, -0.1)/0.3162 -> (0, 0.3, -0.1)/0.3162 = (0, 0.9487, -0.3162)
    Against a human chain equal to these but with seg0 = (0,0,1), alpha = (1, .8, .6, .4, .3):
      chain error = 1 * |(-0.5300, 0, -0.1520)| = 0.5514.
    """
    dev = "cpu"
    heading = math.pi / 2
    obj = np.array([[1.0, 0.0, 0.0, 0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2)]])
    kps = np.array([[[1, -0.5, 1.0], [0.7, -0.8, 1.0], [0.3, -0.8, 0.6], [0, -0.8, 0.5]]], dtype=np.float64)
    path = np.array([[0, 1, 2, 3]], dtype=np.int32)
    nodes, dirs, count = _run_robot_chain(dev, obj, kps, path, np.array([1], np.int32), np.array([0], np.int32),
                                          np.array([[1.0, -0.5, 0.8]]))
    expect = np.array([[-0.5300, 0, 0.8480], [0, 0, 1], [-0.7071, 0.7071, 0], [0, 0.7071, -0.7071],
                       [0, 0.9487, -0.3162]])
    assert count[0] == 6
    np.testing.assert_allclose(dirs[0], expect, atol=1e-4)
    human = expect.copy()
    human[0] = [0, 0, 1]
    err = _chain_only_error(human[None], dirs, count, (1.0, 0.8, 0.6, 0.4, 0.3))
    assert err[0] == pytest.approx(0.5514, abs=1e-4)


# ----------------------------------------------------------------------------------- rewards
PARAM_KEYS = dict(w_pos=1.0, w_heading=0.5, w_vel=0.5, w_yaw_rate=0.2, w_ee=2.0, w_ik=1.5, w_ig=2.5, force_min=0.5,
                  base_height_target=0.45, robot_ig_scale=0.63, gate_baselines=0)


def _params(**over):
    p = kreward.RewardParams()
    vals = {**PARAM_KEYS, **over}
    for k, v in vals.items():
        setattr(p, k, v)
    return p, vals


def _reward_inputs(rng, W=6, B=4, K=8, D=25, A_=13):
    inp = dict(W=W, B=B, K=K, D=D)
    inp["body_q"] = random_transforms(rng, W * B)
    inp["body_qd"] = rng.normal(size=(W * B, 6))
    inp["body_com"] = rng.normal(size=(W * B, 3)) * 0.1
    inp["object_body"], inp["robot_root"] = 3, 0
    inp["ref_obj_pos"] = rng.normal(size=(W, 3))
    inp["ref_obj_quat"] = random_quat(rng, W)
    inp["ref_obj_lin_vel"] = rng.normal(size=(W, 3))
    inp["ref_obj_ang_vel"] = rng.normal(size=(W, 3))
    d = rng.normal(size=(W, 5, 3))
    inp["ref_dirs"] = d / np.linalg.norm(d, axis=-1, keepdims=True)
    d = rng.normal(size=(W, 5, 3))
    inp["robot_dirs"] = d / np.linalg.norm(d, axis=-1, keepdims=True)
    inp["robot_node_count"] = rng.integers(3, 7, size=W).astype(np.int32)
    inp["robot_node_count"][0] = 0  # no chain
    inp["chain_weights"] = np.array([1.0, 0.8, 0.6, 0.4, 0.3])
    inp["gripper_force"] = rng.uniform(0.0, 3.0, size=W)
    inp["gripper_force"][W // 2] = 0.1  # below force_min
    inp["keypoints"] = rng.normal(size=(W, K, 3))
    inp["gripper_kp"] = K - 1
    inp["ig_robot_kp"] = np.array([0, 1, 2, K - 1], dtype=np.int32)
    inp["foot_kp"] = np.array([3, 4, 5, 6], dtype=np.int32)
    inp["ref_hand_pos"] = rng.normal(size=(W, 3))
    inp["ref_hand_local"] = rng.normal(size=(W, 3))
    inp["ref_ig_agent"] = rng.normal(size=(W, 5, 3))
    inp["ref_ig_scale"] = rng.uniform(1.2, 1.6, size=W)
    inp["object_kp_offset"] = rng.normal(size=(3, 3)) * 0.3
    inp["joint_torque"] = rng.normal(size=W * D) * 10
    inp["motor_dof"] = rng.choice(D, size=19, replace=False).astype(np.int32)
    inp["actions"] = rng.normal(size=(W, A_))
    inp["prev_actions"] = rng.normal(size=(W, A_))
    return inp


def _run_reward(device, inp, params):
    W = inp["W"]
    terms = filled((W, kreward.TERM_COUNT), float, device)
    track = A(np.full(W, 0.25), float, device)
    state = world_state(device, inp["B"], inp["body_q"], inp["body_qd"], inp["body_com"], inp["object_body"],
                        inp["robot_root"], D=inp["D"])
    ref = struct(kref.ReferenceFrame, device, obj_pos=inp["ref_obj_pos"], obj_quat=inp["ref_obj_quat"],
                 obj_lin_vel=inp["ref_obj_lin_vel"], obj_ang_vel=inp["ref_obj_ang_vel"], dirs=inp["ref_dirs"],
                 hand_pos=inp["ref_hand_pos"], hand_local=inp["ref_hand_local"], ig_agent=inp["ref_ig_agent"],
                 ig_scale=inp["ref_ig_scale"])
    robot = struct(kreward.RobotStep, device, keypoints=inp["keypoints"], dirs=inp["robot_dirs"],
                   node_count=inp["robot_node_count"], gripper_force=inp["gripper_force"])
    tables = struct(kreward.RewardTables, device, chain_weights=inp["chain_weights"], gripper_kp=inp["gripper_kp"],
                    ig_robot_kp=inp["ig_robot_kp"], foot_kp=inp["foot_kp"], object_kp_offset=inp["object_kp_offset"],
                    motor_dof=inp["motor_dof"])
    wp.launch(kreward.reward_terms, dim=W, device=device, inputs=[
        state, ref, robot, tables, A(inp["joint_torque"], float, device), A(inp["actions"], float, device),
        A(inp["prev_actions"], float, device), params], outputs=[terms, track])
    assert_written(terms, "terms")
    return terms.numpy(), track.numpy()


def _reward_reference(inp, w):
    W, B = inp["W"], inp["B"]
    ob = np.arange(W) * B + inp["object_body"]
    rb = np.arange(W) * B + inp["robot_root"]
    Xo = inp["body_q"][ob]
    p_r, q_r = Xo[:, :3], Xo[:, 3:]
    psi_r = yaw_from_quat(q_r)
    qd = inp["body_qd"][ob]
    w_world = qd[:, 3:]
    v_root = qd[:, :3] - np.cross(w_world, qrot(q_r, inp["body_com"][ob]))
    p_h, q_h = inp["ref_obj_pos"], inp["ref_obj_quat"]
    psi_h = yaw_from_quat(q_h)
    e_obj = object_error(p_h, psi_h, inp["ref_obj_lin_vel"], inp["ref_obj_ang_vel"][:, 2], p_r, psi_r, v_root,
                         w_world[:, 2], w)
    e_chain = chain_error(inp["ref_dirs"], inp["robot_dirs"], inp["robot_node_count"], inp["chain_weights"])
    gate = (inp["gripper_force"] > w["force_min"]).astype(float)
    base_gate = gate if w["gate_baselines"] else np.ones(W)
    out = np.zeros((W, kreward.TERM_COUNT))
    T = {n: i for i, n in enumerate(kreward.TERMS)}
    out[:, T["chain_error"]] = e_obj + e_chain
    out[:, T["imitation"]] = np.exp(-(e_obj + e_chain)) * gate * (inp["robot_node_count"] > 1)
    out[:, T["track"]] = np.exp(-e_obj) * base_gate
    grip = inp["keypoints"][:, inp["gripper_kp"]]
    out[:, T["ee"]] = np.exp(-(e_obj + w["w_ee"] * np.linalg.norm(inp["ref_hand_pos"] - grip, axis=-1))) * base_gate
    Xb = inp["body_q"][rb]
    rel = grip - np.concatenate([Xb[:, :2], np.zeros((W, 1))], axis=-1)
    grip_local = to_plane(rel, yaw_from_quat(Xb[:, 3:]))
    out[:, T["ik"]] = np.exp(-(e_obj + w["w_ik"] * np.linalg.norm(inp["ref_hand_local"] - grip_local, axis=-1))) \
        * base_gate
    feet = inp["keypoints"][:, inp["foot_kp"]].mean(axis=1)
    agents_r = np.concatenate([inp["keypoints"][:, inp["ig_robot_kp"]], feet[:, None]], axis=1)  # [W, 5, 3]
    off = inp["object_kp_offset"]
    obj_h = p_h[:, None] + qrot(q_h[:, None], off[None])  # [W, 3, 3]
    obj_r = p_r[:, None] + qrot(q_r[:, None], off[None])
    e_h = to_plane(obj_h[:, None] - inp["ref_ig_agent"][:, :, None], psi_h[:, None, None]) \
        / inp["ref_ig_scale"][:, None, None, None]
    e_r = to_plane(obj_r[:, None] - agents_r[:, :, None], psi_r[:, None, None]) / w["robot_ig_scale"]
    ig = np.linalg.norm(e_h - e_r, axis=-1).mean(axis=(1, 2))
    out[:, T["ig"]] = np.exp(-(e_obj + w["w_ig"] * ig)) * base_gate
    out[:, T["base_height"]] = (Xb[:, 2] - w["base_height_target"]) ** 2
    dof = inp["motor_dof"]
    tau = np.where(dof >= 0, inp["joint_torque"].reshape(W, -1)[:, np.maximum(dof, 0)], 0.0)
    out[:, T["torque"]] = (tau**2).sum(axis=1)
    g = qrot(np.stack([-Xb[:, 3], -Xb[:, 4], -Xb[:, 5], Xb[:, 6]], axis=-1), np.array([0.0, 0.0, -1.0]))
    out[:, T["orientation"]] = g[:, 0] ** 2 + g[:, 1] ** 2
    out[:, T["action_rate"]] = ((inp["actions"] - inp["prev_actions"]) ** 2).sum(axis=1)
    dxy = np.linalg.norm((p_h - p_r)[:, :2], axis=-1)
    track = 0.25 + np.exp(-(dxy + np.abs(wrap(psi_h - psi_r))))
    return out, track


@pytest.mark.parametrize("gate_baselines,welded", [(0, False), (1, False), (0, True)],
                         ids=["ungated", "gated", "legs-welded"])
def test_reward_terms_match_reference(device, gate_baselines, welded):
    rng = np.random.default_rng(5 + gate_baselines + 2 * welded)
    inp = _reward_inputs(rng)
    if welded:  # SD's welded legs have no DOF (-1) and add no torque
        inp["motor_dof"][:12] = -1
    params, w = _params(gate_baselines=gate_baselines)
    got, track = _run_reward(device, inp, params)
    ref, ref_track = _reward_reference(inp, w)
    np.testing.assert_allclose(got, ref, rtol=2e-4, atol=2e-5)
    np.testing.assert_allclose(track, ref_track, rtol=1e-5, atol=1e-6)


def _chain_only_error(ref_dirs, robot_dirs, count, alpha, device="cpu"):
    """The chain part of err_c, through the reward kernel with the object state matched exactly."""
    W = len(ref_dirs)
    inp = _reward_inputs(np.random.default_rng(7), W=W)
    inp["ref_dirs"], inp["robot_dirs"] = np.asarray(ref_dirs), np.asarray(robot_dirs)
    inp["robot_node_count"] = np.asarray(count, dtype=np.int32)
    inp["chain_weights"] = np.asarray(alpha, dtype=np.float64)
    _match_object(inp)
    got, _ = _run_reward(device, inp, _params()[0])
    return got[:, kreward.TERMS.index("chain_error")]


def _match_object(inp):
    """Reference object = simulated object, at rest: err_obj = 0."""
    W, B = inp["W"], inp["B"]
    ob = np.arange(W) * B + inp["object_body"]
    inp["ref_obj_pos"] = inp["body_q"][ob, :3].copy()
    inp["ref_obj_quat"] = inp["body_q"][ob, 3:].copy()
    inp["body_qd"][ob] = 0.0
    inp["ref_obj_lin_vel"][:] = 0.0
    inp["ref_obj_ang_vel"][:] = 0.0


def test_chain_error_is_zero_for_identical_chains(device):
    rng = np.random.default_rng(8)
    inp = _reward_inputs(rng)
    _match_object(inp)
    inp["robot_dirs"] = inp["ref_dirs"].copy()
    inp["robot_node_count"][:] = 6
    inp["gripper_force"][:] = 2.0
    got, _ = _run_reward(device, inp, _params()[0])
    np.testing.assert_allclose(got[:, kreward.TERMS.index("chain_error")], 0.0, atol=1e-5)
    np.testing.assert_allclose(got[:, kreward.TERMS.index("imitation")], 1.0, atol=1e-5)


def test_imitation_reward_is_zero_without_contact(device):
    rng = np.random.default_rng(9)
    inp = _reward_inputs(rng)
    inp["gripper_force"][:] = 0.2  # below force_min = 0.5
    got, _ = _run_reward(device, inp, _params()[0])
    assert np.all(got[:, kreward.TERMS.index("imitation")] == 0.0)
    assert np.all(got[:, kreward.TERMS.index("track")] > 0.0), "the RL baseline is not gated by default"
    inp["gripper_force"][:] = 2.0
    inp["robot_node_count"][:] = 0  # contact force but no chain: still no imitation reward
    got, _ = _run_reward(device, inp, _params()[0])
    assert np.all(got[:, kreward.TERMS.index("imitation")] == 0.0)


def test_larger_object_side_weight_changes_the_error_as_specified(device):
    """err_c is linear in alpha_0 with slope ||q_h,0 - q_r,0||; other segments unchanged."""
    rng = np.random.default_rng(10)
    W = 6
    ref = rng.normal(size=(W, 5, 3))
    rob = rng.normal(size=(W, 5, 3))
    count = np.full(W, 6)
    base = _chain_only_error(ref, rob, count, (1.0, 0.8, 0.6, 0.4, 0.3), device)
    more = _chain_only_error(ref, rob, count, (3.0, 0.8, 0.6, 0.4, 0.3), device)
    np.testing.assert_allclose(more - base, 2.0 * np.linalg.norm(ref[:, 0] - rob[:, 0], axis=-1), rtol=1e-5)
    short = _chain_only_error(ref, rob, np.full(W, 3), (1.0, 0.8, 0.6, 0.4, 0.3), device)  # 2 robot segments
    np.testing.assert_allclose(short, np.linalg.norm(ref[:, 0] - rob[:, 0], axis=-1)
                               + 0.8 * np.linalg.norm(ref[:, 1] - rob[:, 1], axis=-1), rtol=1e-5)


def test_chain_error_invariant_to_a_common_rigid_motion_about_the_vertical(device):
    """Move object, contact and keypoints of both scenes by one yaw + translation: the error stays."""
    rng = np.random.default_rng(11)
    W = 5
    obj = random_transforms(rng, W)
    obj[:, 3:] = qmul(qyaw(rng.uniform(-3, 3, W)), random_quat(rng, W) * 0.05 + np.array([0, 0, 0, 1.0]))
    obj[:, 3:] /= np.linalg.norm(obj[:, 3:], axis=-1, keepdims=True)
    kps = rng.normal(size=(W, 4, 3))
    path = np.array([[0, 1, 2, 3]], dtype=np.int32)
    cp = rng.normal(size=(W, 3))
    human_nodes = rng.normal(size=(W, 6, 3))
    from robotmover.geometry import chain_dirs_from_nodes

    def error(yaw, shift):
        o = obj.copy()
        o[:, :3] = rotz(obj[:, :3], yaw) + shift
        o[:, 3:] = qmul(qyaw(np.full(W, yaw)), obj[:, 3:])
        k = rotz(kps, yaw) + shift
        c = rotz(cp, yaw) + shift
        hn = rotz(human_nodes, yaw) + shift
        _, dirs, count = _run_robot_chain(device, o, k, path, np.ones(W, np.int32), np.zeros(W, np.int32), c)
        hdirs = chain_dirs_from_nodes(hn, yaw_from_quat(o[:, 3:]))
        return _chain_only_error(hdirs, dirs, count, (1.0, 0.8, 0.6, 0.4, 0.3), device)

    e0 = error(0.0, np.zeros(3))
    e1 = error(1.1, np.array([2.0, -3.0, 0.0]))
    assert np.all(e0 > 0.1)
    np.testing.assert_allclose(e1, e0, rtol=1e-4, atol=1e-5)


def test_reward_total_and_episode_sums(device):
    rng = np.random.default_rng(12)
    W, T = 5, kreward.TERM_COUNT
    terms = rng.normal(size=(W, T))
    weights = rng.normal(size=T)
    sums0 = rng.normal(size=(W, T))
    reward = filled(W, float, device)
    sums = A(sums0, float, device)
    wp.launch(kreward.reward_total, dim=W, device=device, inputs=[A(terms, float, device), A(weights, float, device)],
              outputs=[reward, sums])
    np.testing.assert_allclose(reward.numpy(), terms @ weights, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(sums.numpy(), sums0 + terms * weights, rtol=1e-5, atol=1e-5)


# ----------------------------------------------------------------------------- reference lookup
def test_reference_lookup_matches_reference(device):
    rng = np.random.default_rng(13)
    C, W = 3, 7
    lengths = np.array([5, 9, 4], dtype=np.int32)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int32)
    F = int(lengths.sum())
    bank = dict(obj_pos=rng.normal(size=(F, 3)), obj_quat=random_quat(rng, F), obj_lin_vel=rng.normal(size=(F, 3)),
                obj_ang_vel=rng.normal(size=(F, 3)), target_vel=rng.normal(size=(F, 3)),
                chain_nodes=rng.normal(size=(F, 6, 3)), chain_dirs=rng.normal(size=(F, 5, 3)),
                hand_pos=rng.normal(size=(F, 3)), pelvis_pos=rng.normal(size=(F, 3)),
                pelvis_heading=rng.uniform(-3, 3, F), ig_agent=rng.normal(size=(F, 5, 3)),
                contact=(rng.random(F) < 0.5).astype(np.float64), ig_scale=rng.uniform(1, 2, C))
    clip = rng.integers(0, C, size=W).astype(np.int32)
    frame = rng.integers(0, 12, size=W).astype(np.int32)  # some past the clip end: clamped
    frame[0] = 50
    align = np.concatenate([rng.normal(size=(W, 2)), rng.uniform(-3, 3, (W, 1))], axis=1)
    v3 = wp.vec3
    outs = dict(obj_pos=filled(W, v3, device), obj_quat=filled(W, wp.quat, device), lin=filled(W, v3, device),
                ang=filled(W, v3, device), target=filled(W, v3, device), nodes=filled((W, 6), v3, device),
                dirs=filled((W, 5), v3, device), hand=filled(W, v3, device), hand_local=filled(W, v3, device),
                ig=filled((W, 5), v3, device), contact=filled(W, float, device), ig_scale=filled(W, float, device))
    names = dict(lin="obj_lin_vel", ang="obj_ang_vel", target="target_vel", hand="hand_pos", ig="ig_agent")
    frame_out = struct(kref.ReferenceFrame, device, **{names.get(k, k): v for k, v in outs.items()})
    dev_bank = struct(kref.BankArrays, device, clip_start=starts, clip_length=lengths, ig_agent_kp=bank["ig_agent"],
                      **{k: v for k, v in bank.items() if k != "ig_agent"})
    wp.launch(kref.reference_lookup, dim=W, device=device, inputs=[
        dev_bank, A(clip, wp.int32, device), A(frame, wp.int32, device), A(align, v3, device)], outputs=[frame_out])
    for k, v in outs.items():
        assert_written(v, k)
    g = starts[clip] + np.minimum(frame, lengths[clip] - 1)
    yaw = align[:, 2]
    np.testing.assert_allclose(outs["obj_pos"].numpy(), align_point(bank["obj_pos"][g], align), atol=1e-5)
    np.testing.assert_allclose(outs["obj_quat"].numpy(), qmul(qyaw(yaw), bank["obj_quat"][g]), atol=1e-5)
    np.testing.assert_allclose(outs["lin"].numpy(), rotz(bank["obj_lin_vel"][g], yaw), atol=1e-5)
    np.testing.assert_allclose(outs["ang"].numpy(), rotz(bank["obj_ang_vel"][g], yaw), atol=1e-5)
    np.testing.assert_allclose(outs["target"].numpy(), bank["target_vel"][g], atol=1e-6)
    np.testing.assert_allclose(outs["nodes"].numpy(), align_point(bank["chain_nodes"][g], align[:, None]), atol=1e-5)
    np.testing.assert_allclose(outs["dirs"].numpy(), bank["chain_dirs"][g], atol=1e-6)
    np.testing.assert_allclose(outs["hand"].numpy(), align_point(bank["hand_pos"][g], align), atol=1e-5)
    rel = bank["hand_pos"][g] - np.concatenate([bank["pelvis_pos"][g][:, :2], np.zeros((W, 1))], axis=1)
    np.testing.assert_allclose(outs["hand_local"].numpy(), to_plane(rel, bank["pelvis_heading"][g]), atol=1e-5)
    np.testing.assert_allclose(outs["ig"].numpy(), align_point(bank["ig_agent"][g], align[:, None]), atol=1e-5)
    np.testing.assert_allclose(outs["contact"].numpy(), bank["contact"][g])
    np.testing.assert_allclose(outs["ig_scale"].numpy(), bank["ig_scale"][clip], rtol=1e-6)


# ------------------------------------------------------------------------------- observations
@pytest.mark.parametrize("welded", [False, True], ids=["jointed", "legs-welded"])
def test_target_velocity_and_observations_match_reference(device, welded):
    rng = np.random.default_rng(14 + welded)
    W, B, C, D = 6, 5, 30, 28
    body_q = random_transforms(rng, W * B)
    body_qd = rng.normal(size=(W * B, 6))
    root, obj = 0, 4
    ref_lin, ref_ang = rng.normal(size=(W, 3)), rng.normal(size=(W, 3))
    command = rng.normal(size=(W, 3))
    use = (np.arange(W) % 2).astype(np.int32)
    target = filled(W, wp.vec3, device)
    state = world_state(device, B, body_q, body_qd, object_body=obj, robot_root=root)
    ref = struct(kref.ReferenceFrame, device, obj_lin_vel=ref_lin, obj_ang_vel=ref_ang)
    wp.launch(kobs.target_velocity, dim=W, device=device, inputs=[
        state, ref, A(command, wp.vec3, device), A(use, wp.int32, device)], outputs=[target])
    heading = yaw_from_quat(body_q[np.arange(W) * B + obj, 3:])
    v = to_plane(ref_lin, heading)
    ref_target = np.where(use[:, None] == 1, command, np.stack([v[:, 0], v[:, 1], ref_ang[:, 2]], axis=-1))
    np.testing.assert_allclose(target.numpy(), ref_target, atol=1e-5)

    joint_q, joint_qd = rng.normal(size=W * C), rng.normal(size=W * D)
    motor_coord = rng.choice(C, 19, replace=False).astype(np.int32)
    motor_dof = rng.choice(D, 19, replace=False).astype(np.int32)
    ref_quat = random_quat(rng, W)
    contact = rng.integers(0, 2, W).astype(np.int32)
    policy = filled((W, kobs.policy_dim(18)), float, device)
    critic = filled((W, kobs.critic_dim(18)), float, device)
    state = world_state(device, B, body_q, body_qd, object_body=obj, robot_root=root, joint_q=joint_q,
                        joint_qd=joint_qd, C=C, D=D)
    welded_q = rng.normal(size=18)
    obs_coord, obs_dof = motor_coord[:18].copy(), motor_dof[:18].copy()
    if welded:  # SD's legs: no coordinate or DOF, observed at their home angle with zero velocity
        obs_coord[:12] = obs_dof[:12] = -1
    layout = struct(kobs.ObservationLayout, device, joint_coord=obs_coord, joint_dof=obs_dof, joint_welded_q=welded_q,
                    gripper_coord=int(motor_coord[18]), gripper_closed=0.0, gripper_open=-1.57)
    wp.launch(kobs.pack_observations, dim=W, device=device, inputs=[
        state, layout, target, A(ref_quat, wp.quat, device), A(contact, wp.int32, device)],
        outputs=[policy, critic])
    assert_written(policy, "policy")
    assert_written(critic, "critic")
    rb, ob = np.arange(W) * B + root, np.arange(W) * B + obj
    hb = yaw_from_quat(body_q[rb, 3:])
    q = joint_q.reshape(W, C)[:, motor_coord]
    qd = joint_qd.reshape(W, D)[:, motor_dof]
    if welded:
        q[:, :12], qd[:, :12] = welded_q[:12], 0.0
    ref_policy = np.concatenate([ref_target, to_plane(body_qd[rb, :3], hb), to_plane(body_qd[rb, 3:], hb), q[:, :18],
                                 qd[:, :18], (q[:, 18:19] - 0.0) / (-1.57), contact[:, None]], axis=1)
    assert ref_policy.shape[1] == 47
    ref_critic = np.concatenate([ref_policy, ref_quat, body_q[ob, 3:], body_qd[ob]], axis=1)
    assert ref_critic.shape[1] == 61
    np.testing.assert_allclose(policy.numpy(), ref_policy, atol=1e-5)
    np.testing.assert_allclose(critic.numpy(), ref_critic, atol=1e-5)


# ------------------------------------------------------------------------------------ actions
def test_object_frame_base_turns_the_held_objects_twist_into_the_bases(device):
    """base_frame='object': at an episode's first step the object's root is recorded in the hand's frame;
    every step the object's pose is that record carried by the hand, the command's (vx, vy) is rotated
    from its plane frame to the world, the base moves by v_o + w x (p_b - p_o) in its own plane frame, and
    vz, wx, wy, wz pass through (float64 reference on fresh random poses). One robot: the kernel's
    [world, robot] buffers with one column."""
    rng = np.random.default_rng()
    W, B, base_b, hand_b, obj_b = 6, 4, 0, 2, 3
    body_q = random_transforms(rng, W * B).reshape(W, B, 7)
    length = np.array([0, 4, 0, 1, 9, 0], dtype=np.int32)
    grasp0 = random_transforms(rng, W, spread=0.5)
    cmd = rng.normal(size=(W, 6))
    bq = A(body_q.reshape(W * B, 7), wp.transform, device)
    grasp = A(grasp0[:, None], wp.transform, device)
    command = A(cmd[:, None], wp.spatial_vector, device)
    wp.launch(object_frame_bases, dim=W, device=device,
              inputs=[bq, B, A([base_b], wp.int32, device), A([hand_b], wp.int32, device), obj_b,
                      A(length, wp.int32, device)], outputs=[grasp, command])
    grasp, command = grasp.reshape((W,)), command.reshape((W,))
    want, g = object_frame_bases_reference(body_q, length, grasp0[:, None], cmd[:, None], np.array([base_b]),
                                           np.array([hand_b]), obj_b)
    local, g = want[:, 0], g[:, 0]
    out = command.numpy()
    np.testing.assert_allclose(out[:, :2], local[:, :2], atol=1e-5)
    np.testing.assert_allclose(out[:, 2:], cmd[:, 2:], atol=1e-6)
    got = grasp.numpy()
    np.testing.assert_allclose(got[length != 0], grasp0[length != 0], atol=1e-6)
    # a quaternion and its negative are the same rotation
    sign = np.sign(np.sum(got[:, 3:] * g[:, 3:], axis=-1, keepdims=True))
    np.testing.assert_allclose(got[:, :3], g[:, :3], atol=1e-5)
    np.testing.assert_allclose(got[:, 3:] * sign, g[:, 3:], atol=1e-5)


def test_object_frame_bases_move_two_robots_bases_with_one_rigid_motion_of_the_object(device):
    """base_frame='object' with two robots: each robot's (vx, vy, wz) is the object's twist in the frame
    its own hand carries; the world moves the mean of the two in the world, about the mean of the two
    estimates of the object's root, and both bases follow that one rigid motion (float64 reference on
    fresh random poses, different commands per robot). So the bases' world velocities differ exactly
    by the rotation, v_b1 - v_b0 = w x (p_b1 - p_b0), whatever the two commands, and vz, wx, wy pass
    through per robot."""
    rng = np.random.default_rng()
    W, B, R, obj_b = 5, 6, 2, 5
    base_b, hand_b = np.array([0, 2], dtype=np.int32), np.array([1, 4], dtype=np.int32)
    body_q = random_transforms(rng, W * B).reshape(W, B, 7)
    length = np.array([0, 3, 0, 7, 1], dtype=np.int32)
    grasp0 = random_transforms(rng, W * R, spread=0.5).reshape(W, R, 7)
    cmd = rng.normal(size=(W, R, 6))
    grasp, command = A(grasp0, wp.transform, device), A(cmd, wp.spatial_vector, device)
    wp.launch(object_frame_bases, dim=W, device=device,
              inputs=[A(body_q.reshape(W * B, 7), wp.transform, device), B, A(base_b, wp.int32, device),
                      A(hand_b, wp.int32, device), obj_b, A(length, wp.int32, device)], outputs=[grasp, command])
    want, g = object_frame_bases_reference(body_q, length, grasp0, cmd, base_b, hand_b, obj_b)
    out = command.numpy()
    np.testing.assert_allclose(out, want, atol=2e-5)
    got = grasp.numpy()
    sign = np.sign(np.sum(got[..., 3:] * g[..., 3:], axis=-1, keepdims=True))
    np.testing.assert_allclose(got[..., :3], g[..., :3], atol=1e-5)
    np.testing.assert_allclose(got[..., 3:] * sign, g[..., 3:], atol=1e-5)
    # one rigid motion: one yaw rate, and the bases' world velocities differ by w x (p_b1 - p_b0)
    np.testing.assert_allclose(out[:, 0, 5], out[:, 1, 5], atol=1e-7)
    base = body_q[:, base_b]
    v_world = rotz(np.concatenate([out[..., :2], np.zeros((W, R, 1))], -1), heading(base[..., 3:]))
    d = base[:, 1, :3] - base[:, 0, :3]
    w = out[:, 0, 5]
    np.testing.assert_allclose(v_world[:, 1, :2] - v_world[:, 0, :2], np.c_[-w * d[:, 1], w * d[:, 0]], atol=2e-5)
    np.testing.assert_allclose(out[..., 2:5], cmd[..., 2:5], atol=1e-6)
    # the mean of both commands, not either robot's alone: each robot alone would have moved differently
    for r in range(R):
        alone, _ = object_frame_bases_reference(body_q, length, grasp0[:, [r]], cmd[:, [r]], base_b[[r]], hand_b[[r]],
                                                obj_b)
        assert np.abs(out[:, r] - alone[:, 0]).max() > 0.1


@pytest.mark.parametrize("mode", ["sd", "fd", "sd-welded"])
def test_apply_actions_match_reference(device, mode):
    rng = np.random.default_rng(15)
    welded = mode == "sd-welded"
    mode = mode[:2]
    W, C = 5, 33
    n = 13 if mode == "sd" else 19
    actions = rng.normal(size=(W, n)) * 1.5  # some beyond the clip
    scale = rng.uniform(0.1, 1.0, n)
    nominal = rng.normal(size=(W, 19))
    motor_coord = np.arange(7, 26, dtype=np.int32)
    if welded:  # the legs have no coordinate: no target is written for them
        motor_coord[:12] = -1
    lo, hi = -np.ones(19) * 1.2, np.ones(19) * 1.2
    jt = filled(W * C, float, device)
    jt_ref = jt.numpy().copy()
    base = filled(W, wp.spatial_vector, device)
    proc = filled((W, n), float, device)
    # Spot's layout: SD offsets the arm and gripper motors [12:19] by columns [6:13], FD every motor
    motor_action = np.r_[[-1] * 12, 6 + np.arange(7)] if mode == "sd" else np.arange(19)
    amap = struct(ActionMap, device, scale=scale, motor_action=motor_action.astype(np.int32), motor_coord=motor_coord,
                  motor_lower=lo, motor_upper=hi, base_first=0 if mode == "sd" else -1, clip=1.0, coord_count=C)
    wp.launch(apply_actions, dim=W, device=device, inputs=[A(actions, float, device), amap, A(nominal, float, device)],
              outputs=[jt, base, proc])
    p = np.clip(actions, -1, 1) * scale
    np.testing.assert_allclose(proc.numpy(), p, atol=1e-6)
    target = nominal.copy()
    if mode == "sd":
        target[:, 12:19] += p[:, 6:13]
        np.testing.assert_allclose(base.numpy(), p[:, :6], atol=1e-6)
    else:
        target += p
        np.testing.assert_allclose(base.numpy(), 0.0)
    target = np.clip(target, lo, hi)
    jt_ref = jt_ref.reshape(W, C)
    live = motor_coord >= 0
    jt_ref[:, motor_coord[live]] = target[:, live]
    np.testing.assert_allclose(jt.numpy().reshape(W, C), jt_ref, atol=1e-6)


@pytest.mark.parametrize("accel", [(2.0, 3.0), (0.0, 1.5), (0.0, 0.0)])
def test_base_twist_ramp_matches_reference(device, accel):
    """``ramp_base_twist``: the linear and the angular part each move toward the command by at most
    accel * dt (the change's direction kept), a limit <= 0 follows at once; worlds already within a
    step of their command land on it."""
    rng = np.random.default_rng(int(1000 * accel[0] + 10 * accel[1]) + 17)
    W, dt = 64, 0.005
    cmd = rng.normal(size=(W, 6))
    cur = rng.normal(size=(W, 6))
    near = rng.random(W) < 0.25
    cur[near] = cmd[near] + rng.normal(size=(near.sum(), 6)) * 1e-3  # within one substep's change
    twist = A(cur, wp.spatial_vector, device)
    wp.launch(ramp_base_twist, dim=W, device=device, inputs=[A(cmd, wp.spatial_vector, device), accel[0], accel[1], dt],
              outputs=[twist])
    want = cur.astype(np.float64).copy()
    for part, limit in ((slice(0, 3), accel[0]), (slice(3, 6), accel[1])):
        d = cmd[:, part] - cur[:, part]
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        if limit > 0:
            d = np.where(n > limit * dt, d * (limit * dt / n), d)
        want[:, part] += d
    got = twist.numpy().reshape(W, 6)
    np.testing.assert_allclose(got, want, atol=1e-6)
    lin = np.linalg.norm(got[:, :3] - cur[:, :3], axis=-1)
    if accel[0] > 0:
        assert lin.max() <= accel[0] * dt + 1e-6 and lin[~near].min() > 0.99 * accel[0] * dt
    else:
        np.testing.assert_allclose(got[:, :3], cmd[:, :3], atol=1e-6)
    np.testing.assert_allclose(got[near], cmd[near], atol=1e-6)


def test_kinematic_base_integration_matches_reference(device):
    rng = np.random.default_rng(16)
    W, C, D = 4, 10, 9
    q0 = rng.normal(size=(W, C))
    quat = random_quat(rng, W)
    q0[:, 3:7] = quat
    q0[:, 2] = [0.4, 0.5, 0.31, 0.69]
    cmd = rng.normal(size=(W, 6)) * 0.5
    com = np.array([0.01, -0.02, 0.03])
    dt = 0.005
    joint_q = A(q0.ravel(), float, device)
    joint_qd = A(rng.normal(size=W * D), float, device)
    base = struct(KinematicBase, device, root_coord=0, root_dof=0, coord_count=C, dof_count=D, root_com=wp.vec3(*com),
                  height_min=0.3, height_max=0.7)
    wp.launch(integrate_kinematic_base, dim=W, device=device, inputs=[A(cmd, wp.spatial_vector, device), base, dt],
              outputs=[joint_q, joint_qd])
    q1 = joint_q.numpy().reshape(W, C)
    qd1 = joint_qd.numpy().reshape(W, D)
    v_world = qrot(quat, cmd[:, :3])
    p = q0[:, :3] + v_world * dt
    clamped = (p[:, 2] < 0.3) | (p[:, 2] > 0.7)
    p[:, 2] = np.clip(p[:, 2], 0.3, 0.7)
    v_world[clamped, 2] = 0.0
    wl = cmd[:, 3:]
    ang = np.linalg.norm(wl, axis=-1) * dt
    axis = wl / np.linalg.norm(wl, axis=-1, keepdims=True)
    dq = np.concatenate([axis * np.sin(ang / 2)[:, None], np.cos(ang / 2)[:, None]], axis=-1)
    qn = qmul(quat, dq)
    np.testing.assert_allclose(q1[:, :3], p, atol=1e-6)
    np.testing.assert_allclose(q1[:, 3:7] * np.sign(q1[:, 6:7]), qn * np.sign(qn[:, 3:4]), atol=1e-6)
    ww = qrot(quat, wl)
    np.testing.assert_allclose(qd1[:, 3:6], ww, atol=1e-5)
    np.testing.assert_allclose(qd1[:, :3], v_world + np.cross(ww, qrot(qn, com)), atol=1e-5)
    np.testing.assert_allclose(q1[:, 7:], q0[:, 7:], err_msg="other coordinates untouched")
