"""Scenes: the authored Spot, the objects, the N-world builder."""

from __future__ import annotations

import math
import pathlib
import re

import numpy as np
import pytest

from robotmover.scenes import objects as O
from robotmover.scenes.builder import ROLE_GROUND, ROLE_OBJECT, ROLE_ROBOT, WorldSpec, build_worlds
from robotmover.scenes.robot import KEYPOINTS, MOTOR_JOINTS, RobotSpec, default_robot_path

PAPER_OBJECTS = {  # the paper's diverse-object table, cm (width, depth, height)
    "wood_chair": (49, 44, 80), "heavy_chair": (55, 52, 80), "thin_chair": (57, 55, 80),
    "coffee_table": (55, 55, 45), "heavy_table": (144, 57, 42), "standing_lamp": (20, 20, 175),
    "standing_rack": (60, 60, 175),
}


def _step(model, solver, state0, state1, control, n, dt=0.005, contacts=None, obs=None):
    for _ in range(n):
        solver.step(state0, state1, control, contacts, dt, observables=obs)
        state0, state1 = state1, state0
    return state0, state1


def test_paper_objects_have_the_papers_sizes():
    """The seven diverse objects are built to the appendix's sizes (to the millimetre)."""
    for name, size in PAPER_OBJECTS.items():
        spec = O.get_object(name)
        lo, hi = spec.extents()
        ext_cm = (hi - lo) * 100.0
        np.testing.assert_allclose([ext_cm[1], ext_cm[0], ext_cm[2]], size, atol=0.1, err_msg=name)
        assert lo[2] == pytest.approx(0.0, abs=1e-9), f"{name} must stand on the floor (z = 0)"


def test_trash_cart_is_the_papers_size_and_has_wheels():
    cart = O.get_object("trash_cart")
    lo, hi = cart.extents()
    ext = hi - lo
    assert ext[0] == pytest.approx(1.8, abs=0.06) and ext[1] == pytest.approx(1.0, abs=0.02)
    assert ext[2] == pytest.approx(1.2, abs=0.02)
    assert len(cart.wheels) == 4 and sum(w.caster for w in cart.wheels) == 2


def test_every_object_has_a_grasp_point_on_the_robot_side_within_its_bounds():
    for name in O.object_names():
        spec = O.get_object(name)
        lo, hi = spec.extents()
        g = np.asarray(spec.grasp.pos)
        assert spec.grasp.name and np.all(g >= lo - 1e-9) and np.all(g <= hi + 1e-9), name
        assert g[0] <= 1e-9, f"{name}: the grasp must face the robot on the object's -x side"
        q = np.asarray(spec.grasp.quat)
        assert np.linalg.norm(q) == pytest.approx(1.0), name
        assert 0.0 < spec.grasp.thickness < 0.08, name


def test_unknown_object_lists_the_known_ones():
    with pytest.raises(KeyError, match="known objects: .*chair.*trash_cart"):
        O.get_object("sofa")


def test_object_data_is_validated():
    with pytest.raises(ValueError, match="positive finite sizes"):
        O.Part(name="p", shape="box", size=(0.1, -0.1, 0.1))
    with pytest.raises(ValueError, match="unknown shape"):
        O.Part(name="p", shape="cone", size=(0.1,))
    chair = O.get_object("chair")
    with pytest.raises(ValueError, match="mass must be positive"):
        chair.with_changes(mass=0.0)
    with pytest.raises(ValueError, match="both com and inertia"):
        chair.with_changes(com=(0.0, 0.0, 0.1))
    with pytest.raises(ValueError, match="positive-definite"):
        chair.with_changes(com=(0.0, 0.0, 0.1), inertia=((1, 0, 0), (0, -1, 0), (0, 0, 1)))


@pytest.mark.parametrize("name", O.object_names())
def test_every_object_builds_with_its_mass(name):
    """Each object finalizes into a model whose object bodies weigh the spec's mass."""
    worlds = build_worlds(2, WorldSpec(object=name), device="cpu")
    idx = worlds.index
    masses = worlds.model.body_mass.numpy()
    for w in range(2):
        total = sum(masses[w * idx.body_count + b] for b in idx.object.bodies)
        wheels = sum(0.2 for wh in worlds.object_spec.wheels if wh.caster)  # caster swivel links
        assert total == pytest.approx(worlds.object_spec.mass + wheels, rel=1e-4), name
        assert masses[w * idx.body_count + idx.object.body] > 0.0


def test_spot_has_19_named_actuated_dof():
    import newton

    worlds = build_worlds(1, device="cpu")
    model, idx = worlds.model, worlds.index
    names = [lbl.rsplit("/", 1)[-1] for lbl in model.joint_label]
    assert [names[j] for j in idx.robot.motor_joint] == list(MOTOR_JOINTS)
    mode = model.joint_target_mode.numpy()
    assert all(mode[d] == int(newton.JointTargetMode.POSITION) for d in idx.robot.motor_dof)
    solver = newton.solvers.SolverMuJoCo(model, njmax=200, nconmax=64)
    assert solver.mj_model.nu == 19
    assert len(idx.robot.motor_dof) == 19 and len(set(idx.robot.motor_dof)) == 19


def test_spot_is_authored_from_the_public_figures():
    """Masses, joint ranges (radians, not degrees) and placements follow spot-facts.md."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(default_robot_path()))
    body_mass = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i): m.body_mass[i] for i in range(m.nbody)}
    assert body_mass["body"] == pytest.approx(32.9)
    assert body_mass["fl_hip"] == pytest.approx(1.68) and body_mass["fl_uleg"] == pytest.approx(2.34)
    assert body_mass["arm_link_wr1"] == pytest.approx(0.785) and body_mass["arm_link_fngr"] == pytest.approx(0.2)
    jr = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i): m.jnt_range[i] for i in range(m.njnt)}
    np.testing.assert_allclose(jr["fl_hx"], [-0.785, 0.785])
    np.testing.assert_allclose(jr["fl_kn"], [-2.793, -0.254])
    np.testing.assert_allclose(jr["arm_f1x"], [-1.57, 0.0])
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "fl_hip")
    np.testing.assert_allclose(m.body_pos[bid], [0.29785, 0.055, 0.0])


def _stand(model, n_steps):
    import newton

    solver = newton.solvers.SolverMuJoCo(model, njmax=200, nconmax=64)
    s0, s1, ctl = model.state(), model.state(), model.control()
    start = s0.joint_q.numpy().copy()
    s0, _ = _step(model, solver, s0, s1, ctl, n_steps)
    return start, s0.joint_q.numpy()


def test_spot_stands_for_five_seconds_under_pd():
    """Home pose + PD on flat ground: after 5 s the base has moved < 3 cm and sits at its height."""
    worlds = build_worlds(2, device="cpu")
    idx = worlds.index
    start, end = _stand(worlds.model, 1000)  # 1000 x 5 ms
    for w in range(2):
        c = w * idx.coord_count + idx.robot.root_coord
        drift = np.linalg.norm(end[c:c + 2] - start[c:c + 2])
        assert drift < 0.03, f"world {w}: base drifted {drift:.3f} m"
        assert end[c + 2] == pytest.approx(RobotSpec().stand_height, abs=0.02)
        qx, qy, qz, qw = end[c + 3:c + 7]
        tilt = math.degrees(2 * math.asin(min(1.0, math.hypot(qx, qy))))
        assert tilt < 3.0, f"world {w}: base tilted {tilt:.1f} deg"


def _swapped_mjcf(tmp_path: pathlib.Path) -> pathlib.Path:
    """Our model with other body names and no <actuator>: what a user's own Spot file may look like."""
    xml = default_robot_path().read_text()
    xml = re.sub(r"<actuator>.*?</actuator>", "", xml, flags=re.S)
    xml = xml.replace('body name="arm_link_', 'body name="my_arm_').replace('_uleg"', '_upper_leg"')
    path = tmp_path / "my_spot.xml"
    path.write_text(xml)
    return path


def test_loader_accepts_another_mjcf_with_the_spot_joint_names(tmp_path):
    import newton

    spec = WorldSpec(robot=RobotSpec(mjcf=str(_swapped_mjcf(tmp_path))))
    worlds = build_worlds(2, spec, device="cpu")
    idx = worlds.index
    labels = [lbl.rsplit("/", 1)[-1] for lbl in worlds.model.body_label]
    assert labels[idx.robot.gripper_body] == "my_arm_wr1"
    ke = worlds.model.joint_target_ke.numpy()
    mode = worlds.model.joint_target_mode.numpy()
    assert all(mode[d] == int(newton.JointTargetMode.POSITION) for d in idx.robot.motor_dof)
    assert ke[idx.robot.motor_dof[0]] == RobotSpec().default_kp[0]
    start, end = _stand(worlds.model, 400)
    c = idx.robot.root_coord
    assert end[c + 2] > 0.35, "the swapped-in robot must stand on the default servos"


def test_loader_names_missing_joints(tmp_path):
    xml = default_robot_path().read_text().replace('name="arm_el1"', 'name="elbow_roll"')
    path = tmp_path / "bad.xml"
    path.write_text(xml)
    with pytest.raises(ValueError, match="lacks the spot_arm joint.*arm_el1"):
        build_worlds(1, WorldSpec(robot=RobotSpec(mjcf=str(path))), device="cpu")
    with pytest.raises(FileNotFoundError):
        build_worlds(1, WorldSpec(robot=RobotSpec(mjcf=str(tmp_path / "nope.xml"))), device="cpu")


def test_chain_keypoint_paths():
    """The static table: each robot body's keypoints from the body to the base."""
    worlds = build_worlds(1, device="cpu")
    idx = worlds.index
    labels = [lbl.rsplit("/", 1)[-1] for lbl in worlds.model.body_label]
    table = {labels[b]: [KEYPOINTS[k] for k in path if k >= 0]
             for b, path in zip(idx.robot.bodies, idx.robot.body_path_keypoints, strict=True)}
    assert table["arm_link_fngr"] == ["wrist", "elbow", "shoulder", "base"]
    assert table["arm_link_wr1"] == ["wrist", "elbow", "shoulder", "base"]
    assert table["arm_link_el0"] == ["elbow", "shoulder", "base"]
    assert table["hl_lleg"] == ["hl_foot", "hl_knee", "hl_hip", "base"]
    assert table["body"] == ["base"]


def test_n_worlds_hold_n_robots_and_objects_and_never_touch_each_other():
    """All worlds share the same space; contacts only ever pair shapes of one world."""
    import newton

    n = 4
    worlds = build_worlds(n, WorldSpec(object="chair", object_pose=(0.55, 0.0, 0.0)), device="cpu")
    model, idx = worlds.model, worlds.index
    assert model.world_count == n
    role = idx.shape_role
    shape_world = model.shape_world.numpy()
    for w in range(n):
        mine = shape_world == w
        assert np.sum(role[mine] == ROLE_GROUND) == 1, "each world has its own ground"
        assert np.sum(role[mine] == ROLE_ROBOT) == len(idx.robot.shapes)
        assert np.sum(role[mine] == ROLE_OBJECT) == len(idx.object.shapes)
    assert np.all(shape_world >= 0), "nothing lives in the shared global world"
    solver = newton.solvers.SolverMuJoCo(model, njmax=200, nconmax=64)
    contacts = newton.Contacts(solver.get_max_contact_count(), 0, device="cpu")
    obs = solver.observables({solver.ObservableKind.CONTACT_F}, contacts=contacts)
    s0, s1, ctl = model.state(), model.state(), model.control()
    s0, _ = _step(model, solver, s0, s1, ctl, 40, contacts=contacts, obs=obs)
    count = min(int(contacts.rigid_contact_count.numpy()[0]), contacts.rigid_contact_max)
    a = contacts.rigid_contact_shape0.numpy()[:count]
    b = contacts.rigid_contact_shape1.numpy()[:count]
    assert count > 0
    assert np.all(shape_world[a] == shape_world[b])
    # every world sees the same physics: identical worlds stay identical
    q = s0.joint_q.numpy().reshape(n, -1)
    np.testing.assert_allclose(q, np.broadcast_to(q[0], q.shape), atol=1e-5)


# ----------------------------------------------------------------------------- welded legs (SD)
def _home_keypoints(spec: WorldSpec):
    """World positions of the robot's keypoints and bodies at the home pose (forward kinematics)."""
    import newton

    from robotmover.geometry import quat_rotate

    worlds = build_worlds(1, spec, device="cpu")
    model, r = worlds.model, worlds.index.robot
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    body_q = state.body_q.numpy().astype(np.float64)
    kp = np.array([body_q[b, :3] + quat_rotate(body_q[b, 3:], np.asarray(off))
                   for b, off in zip(r.keypoint_body, r.keypoint_offset, strict=True)])
    return worlds, kp, body_q[list(r.bodies)]


def test_welded_legs_sit_where_the_hinges_hold_them_at_home_and_leave_the_solver():
    import newton

    jointed, kp_j, bodies_j = _home_keypoints(WorldSpec(weld_legs=False))
    welded, kp_w, bodies_w = _home_keypoints(WorldSpec(weld_legs=True))
    np.testing.assert_allclose(kp_w, kp_j, atol=1e-5)
    np.testing.assert_allclose(bodies_w, bodies_j, atol=1e-5)
    rj, rw = jointed.index.robot, welded.index.robot
    assert rw.welded_motors == rw.leg_motors and rj.welded_motors == ()
    assert all(rw.motor_coord[m] == rw.motor_dof[m] == rw.motor_joint[m] == -1 for m in rw.leg_motors)
    assert welded.index.dof_count == jointed.index.dof_count - 12
    assert welded.index.coord_count == jointed.index.coord_count - 12
    # same bodies, masses and shapes: only the leg joints' freedom is gone
    assert welded.index.body_count == jointed.index.body_count
    np.testing.assert_allclose(welded.model.body_mass.numpy(), jointed.model.body_mass.numpy())
    assert len(rw.shapes) == len(rj.shapes) and rw.leg_shapes == rj.leg_shapes
    assert rw.body_path_keypoints == rj.body_path_keypoints
    # the arm and the gripper keep their servos; the solver has no leg actuator
    solver = newton.solvers.SolverMuJoCo(welded.model, njmax=200, nconmax=64)
    assert solver.mj_model.nu == 7 and solver.mj_model.nv == welded.index.dof_count
    names = [lbl.rsplit("/", 1)[-1] for lbl in welded.model.joint_label]
    assert [names[rw.motor_joint[m]] for m in rw.arm_motors] == list(MOTOR_JOINTS[12:18])


def test_the_builder_welds_the_legs_only_under_a_kinematic_base():
    assert build_worlds(1, WorldSpec(kinematic_base=True), device="cpu").index.robot.welded_motors == tuple(range(12))
    assert build_worlds(1, WorldSpec(kinematic_base=False), device="cpu").index.robot.welded_motors == ()


def _hinge_mjcf(joint_attrs: str, body_attrs: str = "", extra: str = "") -> str:
    return f"""<mujoco><compiler angle="radian"/>
  <default><joint axis="0 1 0"/><default class="roll"><joint axis="1 0 0"/></default></default>
  <worldbody><body name="base" pos="0 0 1"><freejoint name="root"/><geom type="box" size="0.1 0.1 0.1"/>
    <body name="link" pos="0.3 0.1 -0.2" {body_attrs}><joint name="j" {joint_attrs}/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0 0 -0.3"/>
      <body name="tip" pos="0 0 -0.3"><geom type="sphere" size="0.03"/></body></body>
  </body></worldbody>{extra}</mujoco>"""


@pytest.mark.parametrize("joint_attrs,body_attrs", [
    ('pos="0.05 -0.02 0.1"', ""),  # the hinge off the body origin, the default class's axis
    ('class="roll"', 'quat="0.9238795 0 0 0.3826834"'),  # a class axis under a turned body
    ('axis="0.3 0.4 0.5" pos="0 0 0.04"', 'quat="0.7071068 0.7071068 0 0"'),
])
def test_weld_joints_matches_the_hinge_at_that_angle(joint_attrs, body_attrs):
    """Against Newton's own forward kinematics of the hinge at the angle, on random angles."""
    import newton

    from robotmover.scenes.robot import weld_joints

    rng = np.random.default_rng(3)
    xml = _hinge_mjcf(joint_attrs, body_attrs)
    for angle in rng.uniform(-2.5, 2.5, 3):
        poses = []
        for src, q in ((xml, angle), (weld_joints(xml, {"j": angle}), None)):
            b = newton.ModelBuilder()
            b.add_mjcf(src, floating=True)
            if q is not None:
                b.joint_q[7] = q
            m = b.finalize(device="cpu")
            s = m.state()
            newton.eval_fk(m, m.joint_q, m.joint_qd, s)
            poses.append(s.body_q.numpy().astype(np.float64))
        jointed, welded = poses
        assert welded.shape == jointed.shape
        np.testing.assert_allclose(welded[:, :3], jointed[:, :3], atol=1e-5)
        dots = np.abs(np.sum(welded[:, 3:] * jointed[:, 3:], axis=1))  # q and -q are one rotation
        np.testing.assert_allclose(dots, 1.0, atol=1e-5)


def test_weld_joints_names_what_it_cannot_weld(tmp_path):
    from robotmover.scenes.robot import weld_joints

    with pytest.raises(ValueError, match="cannot weld nope: no such joint"):
        weld_joints(_hinge_mjcf(""), {"nope": 0.0})
    with pytest.raises(ValueError, match="slide joint, not a hinge"):
        weld_joints(_hinge_mjcf('type="slide"'), {"j": 0.0})
    with pytest.raises(ValueError, match="'link' has more than one joint"):
        weld_joints(_hinge_mjcf('/><joint name="k" axis="1 0 0"'), {"j": 0.0})
    with pytest.raises(ValueError, match="orientation as quat"):
        weld_joints(_hinge_mjcf("", 'euler="0 0 1"'), {"j": 0.0})
    with pytest.raises(ValueError, match="used by an MJCF <equality>"):
        weld_joints(_hinge_mjcf("", extra='<equality><joint joint1="j"/></equality>'), {"j": 0.0})
    with pytest.raises(ValueError, match="not valid XML"):
        weld_joints("<mujoco><worldbody>", {"j": 0.0})
    with pytest.raises(FileNotFoundError):
        weld_joints(str(tmp_path / "none.xml"), {"j": 0.0})
    # the actuator on a welded hinge goes with it; the others stay
    xml = _hinge_mjcf("", extra='<actuator><position joint="j"/><position joint="root"/></actuator>')
    assert weld_joints(xml, {"j": 0.0}).count("<position") == 1
