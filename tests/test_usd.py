"""USD export (robotmover.usd): scene layout, sizes, UsdPhysics, validators, rollouts.

One tiny Newton model (ground, a free box, the authored Spot arm) replicated to 2 worlds, built
once per module on CPU. The exported world is 1, with poses different from world 0's, so a
test can tell the worlds apart.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
wp = pytest.importorskip("warp")
newton = pytest.importorskip("newton")

from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics  # noqa: E402

from robotmover.usd import (  # noqa: E402
    RolloutWriter,
    export_scene,
    stage_validator_names,
    validate_stage,
)

SPOT_XML = os.path.join(os.path.dirname(__file__), os.pardir, "scenes", "robots", "spot_arm.xml")
BOX_HALF = (0.2, 0.3, 0.25)  # [m]
BOX_POS_W1 = np.array([2.0, 0.5, 0.25])  # world 1's box, moved away from world 0's (1, 0, 0.3)
SPOT_BODIES = 20  # spot_arm.xml: 20 bodies, 19 hinges under a free joint


@pytest.fixture(scope="module")
def model():
    one = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(one)
    one.add_ground_plane()
    box = one.add_body(xform=wp.transform((1.0, 0.0, 0.3), wp.quat_identity()), label="box")
    one.add_shape_box(box, hx=BOX_HALF[0], hy=BOX_HALF[1], hz=BOX_HALF[2])
    one.add_mjcf(SPOT_XML, floating=True)
    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    scene.replicate(one, copy_count=2)
    return scene.finalize(device="cpu")


@pytest.fixture(scope="module")
def state(model):
    """World 1's box at BOX_POS_W1, yawed 30 degrees; everything else at the model pose."""
    st = model.state()
    q = model.body_q.numpy().copy()
    box_w1 = _body_index(model, "box", world=1)
    half = math.radians(30.0) / 2.0
    q[box_w1] = [*BOX_POS_W1, 0.0, 0.0, math.sin(half), math.cos(half)]
    st.body_q.assign(q)
    return st


@pytest.fixture(scope="module")
def exported(model, state, tmp_path_factory):
    path = export_scene(model, tmp_path_factory.mktemp("usd") / "scene.usda", world=1, state=state)
    return path, Usd.Stage.Open(str(path))


def _body_index(model, short, *, world):
    worlds = model.body_world.numpy()
    hits = [i for i, label in enumerate(model.body_label) if label.rsplit("/", 1)[-1] == short and worlds[i] == world]
    assert len(hits) == 1, (short, hits)
    return hits[0]


def _prims_with(stage, api):
    return [p for p in stage.Traverse() if p.HasAPI(api)]


# ---- layout and metadata ----------------------------------------------------------------------


def test_stage_metadata(exported):
    """z up, metres, kilograms, and a defaultPrim, as the brief and every USD tool expect."""
    _, stage = exported
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert UsdPhysics.GetStageKilogramsPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/World")


def test_one_xform_per_body_of_the_exported_world(model, exported):
    """World 1's 21 bodies (box + 20 Spot links) appear once each, named by their short label."""
    _, stage = exported
    bodies = _prims_with(stage, UsdPhysics.RigidBodyAPI)
    assert len(bodies) == 1 + SPOT_BODIES
    index = {p.GetCustomDataByKey("newton:body") for p in bodies}
    assert index == {i for i, w in enumerate(model.body_world.numpy()) if w == 1}
    for short in ("body", "arm_link_wr1", "arm_link_el0", "arm_link_sh0"):
        prim = stage.GetPrimAtPath(f"/World/spot_arm/{short}")
        assert prim.IsValid() and prim.GetCustomDataByKey("newton:body") == _body_index(model, short, world=1)
    assert stage.GetPrimAtPath("/World/box/box").IsValid()


def test_body_pose_comes_from_the_state_of_that_world(exported):
    """The box Xform sits where world 1's state puts it, not at world 0's pose."""
    _, stage = exported
    m = UsdGeom.Xformable(stage.GetPrimAtPath("/World/box/box")).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
    np.testing.assert_allclose(np.array(m.ExtractTranslation()), BOX_POS_W1, atol=1e-6)
    yaw = math.degrees(math.atan2(m[0][1], m[0][0]))  # Gf matrices are row-vector: row 0 = x axis
    assert yaw == pytest.approx(30.0, abs=1e-4)


def test_shape_sizes_and_types(model, exported):
    """Box = Cube(size 2) scaled by half-extents; capsules keep Newton's radius / half-height."""
    _, stage = exported
    cube = UsdGeom.Cube(stage.GetPrimAtPath("/World/box/box").GetChildren()[0])
    assert cube and cube.GetSizeAttr().Get() == 2.0
    bound = UsdGeom.BBoxCache(Usd.TimeCode.Default(), [UsdGeom.Tokens.default_]).ComputeLocalBound(cube.GetPrim())
    rng = bound.ComputeAlignedRange()
    np.testing.assert_allclose(np.array(rng.GetMax()) - np.array(rng.GetMin()), 2.0 * np.array(BOX_HALF), rtol=1e-6)

    labels = model.shape_label
    s = next(i for i, lbl in enumerate(labels) if lbl.endswith("fl_uleg_geom") and model.shape_world.numpy()[i] == 1)
    radius, half_height = model.shape_scale.numpy()[s][:2]
    capsule = UsdGeom.Capsule(stage.GetPrimAtPath("/World/spot_arm/fl_uleg/fl_uleg_geom"))
    assert capsule and capsule.GetAxisAttr().Get() == UsdGeom.Tokens.z
    assert capsule.GetRadiusAttr().Get() == pytest.approx(radius, rel=1e-6)
    assert capsule.GetHeightAttr().Get() == pytest.approx(2.0 * half_height, rel=1e-6)  # caps excluded
    # sites (non-colliding markers) are left out by default
    assert not stage.GetPrimAtPath("/World/spot_arm/arm_link_wr1/gripper_site").IsValid()


def test_ground_is_a_finite_collision_plane(exported):
    _, stage = exported
    plane = UsdGeom.Plane(stage.GetPrimAtPath("/World/static/ground_plane"))
    assert plane and plane.GetAxisAttr().Get() == UsdGeom.Tokens.z
    assert plane.GetWidthAttr().Get() > 0.0 and plane.GetLengthAttr().Get() > 0.0
    assert plane.GetPrim().HasAPI(UsdPhysics.CollisionAPI)


# ---- physics ----------------------------------------------------------------------------------


def test_mass_api_reproduces_newton_mass_properties(model, exported):
    """mass, centerOfMass and diagonalInertia rotated by principalAxes give back body_inertia."""
    _, stage = exported
    mass, com, inertia = model.body_mass.numpy(), model.body_com.numpy(), model.body_inertia.numpy()
    for prim in _prims_with(stage, UsdPhysics.RigidBodyAPI):
        b = prim.GetCustomDataByKey("newton:body")
        api = UsdPhysics.MassAPI(prim)
        assert api.GetMassAttr().Get() == pytest.approx(mass[b], rel=1e-6)
        np.testing.assert_allclose(np.array(api.GetCenterOfMassAttr().Get()), com[b], atol=1e-7)
        rot = np.array(Gf.Matrix3d(Gf.Rotation(api.GetPrincipalAxesAttr().Get()))).T  # columns = axes
        tensor = rot @ np.diag(np.array(api.GetDiagonalInertiaAttr().Get())) @ rot.T
        np.testing.assert_allclose(tensor, inertia[b], rtol=1e-5, atol=1e-9)


def test_usd_physics_parser_sees_the_articulation(exported):
    """UsdPhysics' own parser finds 21 rigid bodies, 19 revolute joints (limits in degrees),
    one 20-body articulation, the box collider's half-extents, and the physics materials."""
    _, stage = exported
    parsed = UsdPhysics.UsdPhysicsLoadStageFromPrimRange(stage, [Sdf.Path("/World")])
    count = {k: len(v[0]) for k, v in parsed.items()}
    assert count[UsdPhysics.ObjectType.RigidBody] == 1 + SPOT_BODIES
    assert count[UsdPhysics.ObjectType.RevoluteJoint] == SPOT_BODIES - 1
    assert count[UsdPhysics.ObjectType.Articulation] == 1
    assert count[UsdPhysics.ObjectType.PlaneShape] == 1
    (art,) = parsed[UsdPhysics.ObjectType.Articulation][1]
    assert len(art.articulatedBodies) == SPOT_BODIES
    joints = dict(zip(*parsed[UsdPhysics.ObjectType.RevoluteJoint]))
    hx = joints[Sdf.Path("/World/spot_arm/joints/fl_hx")]
    assert hx.axis == UsdPhysics.Axis.X
    assert hx.limit.lower == pytest.approx(-math.degrees(0.785), rel=1e-5)  # spot_arm.xml class "hx"
    cubes = dict(zip(*parsed[UsdPhysics.ObjectType.CubeShape]))
    box = next(d for p, d in cubes.items() if str(p).startswith("/World/box/"))
    np.testing.assert_allclose(np.array(box.halfExtents), BOX_HALF, rtol=1e-6)
    assert box.materials  # bound physics material (friction from the model)


def test_arbitrary_axis_joint_frames_reproduce_newton_fk(tmp_path):
    """A hinge about (0, 1, 1)/sqrt(2) is exported with axis X and rotated frames such that
    body1 = body0 * frame0 * Rx(q) * frame1^-1 equals Newton's forward kinematics."""
    b = newton.ModelBuilder()
    base = b.add_link(mass=1.0, label="arm/base")
    b.add_shape_box(base, hx=0.1, hy=0.1, hz=0.1)
    link = b.add_link(mass=0.5, label="arm/link-1")  # '-' is no valid prim-name character
    b.add_shape_capsule(link, radius=0.03, half_height=0.2)
    fix = b.add_joint_fixed(-1, base, parent_xform=wp.transform((0.0, 0.0, 1.0), wp.quat_identity()))
    hinge = b.add_joint_revolute(
        base, link, axis=wp.vec3(0.0, 1.0 / math.sqrt(2.0), 1.0 / math.sqrt(2.0)),
        parent_xform=wp.transform((0.1, 0.2, 0.3), wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), 0.3)),
        child_xform=wp.transform((0.0, 0.0, -0.2), wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), -0.4)),
        limit_lower=-1.0, limit_upper=1.5, label="arm/hinge")
    b.add_articulation([fix, hinge], label="arm")
    m = b.finalize(device="cpu")
    q = 0.7  # [rad]
    st = m.state()
    m.joint_q.assign(np.array([q], dtype=np.float32))
    newton.eval_fk(m, m.joint_q, m.joint_qd, st)
    stage = Usd.Stage.Open(str(export_scene(m, tmp_path / "hinge.usda", state=st)))
    assert validate_stage(stage) == []

    joint = UsdPhysics.RevoluteJoint(stage.GetPrimAtPath("/World/arm/joints/hinge"))
    assert joint.GetAxisAttr().Get() == UsdPhysics.Tokens.x
    assert joint.GetLowerLimitAttr().Get() == pytest.approx(math.degrees(-1.0), rel=1e-6)
    assert joint.GetUpperLimitAttr().Get() == pytest.approx(math.degrees(1.5), rel=1e-6)

    def xf(pos, rot):  # Gf row-vector convention: local-to-parent = rot then pos
        return Gf.Matrix4d(Gf.Rotation(Gf.Quatd(rot)), Gf.Vec3d(pos))

    t = Usd.TimeCode.Default()
    body0 = UsdGeom.Xformable(stage.GetPrimAtPath("/World/arm/base")).ComputeLocalToWorldTransform(t)
    frame0 = xf(joint.GetLocalPos0Attr().Get(), joint.GetLocalRot0Attr().Get())
    frame1 = xf(joint.GetLocalPos1Attr().Get(), joint.GetLocalRot1Attr().Get())
    spin = Gf.Matrix4d(Gf.Rotation(Gf.Vec3d(1.0, 0.0, 0.0), math.degrees(q)), Gf.Vec3d(0.0))
    body1 = frame1.GetInverse() * spin * frame0 * body0
    expected = st.body_q.numpy()[link]
    np.testing.assert_allclose(np.array(body1.ExtractTranslation()), expected[:3], atol=1e-5)
    got_q = body1.ExtractRotationQuat()
    dot = abs(np.dot([*got_q.GetImaginary(), got_q.GetReal()], expected[3:]))
    assert dot == pytest.approx(1.0, abs=1e-5)
    assert stage.GetPrimAtPath("/World/arm/link_1").IsValid()


def test_every_shape_and_joint_type_exports(tmp_path):
    """Cylinder, cone, ellipsoid, convex hull, mesh and sphere shapes; fixed, prismatic, ball
    and D6 joints: all parse as UsdPhysics objects, pass the validators, and warn about nothing.
    A D6 axis along -z is stored as rotZ with its limits negated and swapped."""
    trimesh = pytest.importorskip("trimesh")
    box = trimesh.creation.box((0.2, 0.1, 0.1))
    b = newton.ModelBuilder()
    b.add_ground_plane()
    base = b.add_link(mass=2.0, label="zoo/base")
    b.add_shape_cylinder(base, radius=0.1, half_height=0.2)
    slider = b.add_link(mass=1.0, label="zoo/slider")
    b.add_shape_cone(slider, radius=0.1, half_height=0.15)
    ball = b.add_link(mass=1.0, label="zoo/ball")
    b.add_shape_ellipsoid(ball, rx=0.1, ry=0.05, rz=0.08)
    tip = b.add_link(mass=1.0, label="zoo/tip")
    b.add_shape_convex_hull(tip, mesh=newton.Mesh(box.vertices, box.faces.reshape(-1)))
    b.add_shape_mesh(tip, xform=wp.transform((0.3, 0.0, 0.0), wp.quat_identity()),
                     mesh=newton.Mesh(box.vertices, box.faces.reshape(-1)))
    b.add_shape_sphere(tip, xform=wp.transform((0.0, 0.3, 0.0), wp.quat_identity()), radius=0.05)
    dof = newton.ModelBuilder.JointDofConfig
    joints = [
        b.add_joint_fixed(-1, base, parent_xform=wp.transform((0.0, 0.0, 0.5), wp.quat_identity())),
        b.add_joint_prismatic(base, slider, axis=(0.0, 0.0, 1.0), limit_lower=-0.1, limit_upper=0.2),
        b.add_joint_ball(slider, ball, parent_xform=wp.transform((0.0, 0.0, 0.3), wp.quat_identity())),
        b.add_joint_d6(ball, tip, linear_axes=[dof(axis=(1.0, 0.0, 0.0), limit_lower=-0.05, limit_upper=0.05)],
                       angular_axes=[dof(axis=(0.0, 0.0, -1.0), limit_lower=-0.5, limit_upper=1.0)]),
    ]
    b.add_articulation(joints, label="zoo")
    m = b.finalize(device="cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        path = export_scene(m, tmp_path / "zoo.usda")
    stage = Usd.Stage.Open(str(path))
    assert validate_stage(stage, include_warnings=True) == []
    parsed = UsdPhysics.UsdPhysicsLoadStageFromPrimRange(stage, [Sdf.Path("/World")])
    count = {k: len(v[0]) for k, v in parsed.items()}
    ot = UsdPhysics.ObjectType
    for kind, n in ((ot.RigidBody, 4), (ot.FixedJoint, 1), (ot.PrismaticJoint, 1), (ot.SphericalJoint, 1),
                    (ot.D6Joint, 1), (ot.CylinderShape, 1), (ot.ConeShape, 1), (ot.SphereShape, 1),
                    (ot.MeshShape, 3), (ot.Articulation, 1)):
        assert count.get(kind) == n, (kind, count)
    d6 = next(p for p in stage.Traverse() if p.GetTypeName() == "PhysicsJoint")
    rot_z = UsdPhysics.LimitAPI(d6, "rotZ")
    assert (rot_z.GetLowAttr().Get(), rot_z.GetHighAttr().Get()) == pytest.approx((-math.degrees(1.0),
                                                                                   math.degrees(0.5)))
    rot_x = UsdPhysics.LimitAPI(d6, "rotX")
    assert rot_x.GetLowAttr().Get() > rot_x.GetHighAttr().Get()  # low > high: locked


def test_physics_off_authors_no_physics(model, tmp_path):
    stage = Usd.Stage.Open(str(export_scene(model, tmp_path / "plain.usdc", world=0, physics=False)))
    assert not any(p.IsA(UsdPhysics.Scene) or p.HasAPI(UsdPhysics.RigidBodyAPI) or p.HasAPI(UsdPhysics.CollisionAPI)
                   for p in stage.Traverse())
    assert len([p for p in stage.Traverse() if p.IsA(UsdGeom.Cube)]) >= 1
    assert validate_stage(stage) == []


# ---- validation -------------------------------------------------------------------------------


def test_every_registered_validator_passes(exported):
    """Zero errors and zero warnings from all of usd-core's validators, UsdPhysics' included."""
    path, _ = exported
    names = stage_validator_names()
    for required in ("usdPhysicsValidators:RigidBodyChecker", "usdPhysicsValidators:ColliderChecker",
                     "usdPhysicsValidators:PhysicsJointChecker", "usdPhysicsValidators:ArticulationChecker",
                     "usdGeomValidators:StageMetadataChecker", "usdValidation:StageMetadataChecker"):
        assert required in names
    assert validate_stage(path, include_warnings=True) == []


def test_broken_stages_are_caught(exported, tmp_path):
    """validate_stage can fail: missing metersPerUnit, and a joint pointing at no prim."""
    path, _ = exported
    broken = tmp_path / "broken.usda"
    layer = Sdf.Layer.FindOrOpen(str(path))
    text = layer.ExportToString().replace("metersPerUnit = 1\n", "")
    broken.write_text(text)
    errors = validate_stage(broken)
    assert any("metersPerUnit" in e for e in errors), errors

    stage = Usd.Stage.Open(Sdf.Layer.OpenAsAnonymous(str(path)))  # a private copy to break
    joint = UsdPhysics.RevoluteJoint(stage.GetPrimAtPath("/World/spot_arm/joints/fl_hx"))
    joint.GetBody0Rel().SetTargets([Sdf.Path("/World/nowhere")])
    errors = validate_stage(stage)
    assert any("PhysicsJointChecker" in e and "fl_hx" in e for e in errors), errors


def test_bad_arguments(model, tmp_path):
    with pytest.raises(ValueError, match="world"):
        export_scene(model, tmp_path / "x.usda", world=2)
    with pytest.raises(ValueError, match="extension"):
        export_scene(model, tmp_path / "x.obj")


def test_import_without_pxr_does_not_fail():
    """The GPU machine has no usd-core: importing robotmover.usd must still work."""
    code = ("import sys; sys.modules['pxr'] = None\n"
            "import robotmover.usd as u\n"
            "try:\n    u.validate_stage('x.usda')\nexcept ImportError as e:\n    print('ImportError', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "ImportError" in out.stdout and "usd-core" in out.stdout


# ---- rollouts ---------------------------------------------------------------------------------


def test_rollout_time_samples_and_chains(model, tmp_path):
    """Every body and chain is sampled once per frame; an invalid chain is empty and invisible;
    node counts may vary; a chain first seen late is hidden before; fps sets the time base."""
    frames, fps = 5, 20.0
    writer = RolloutWriter(model, tmp_path / "rollout.usdc", world=1, fps=fps)
    q0 = model.body_q.numpy()
    world_rows = np.flatnonzero(model.body_world.numpy() == 1)
    rng = np.random.default_rng(0)
    for k in range(frames):
        q = q0.copy()
        q[:, 2] += 0.1 * k  # everything rises 10 cm per frame
        chains = {"robot": rng.random((3 + k % 2, 3)), "human": rng.random((6, 3))}
        if k >= 3:
            chains["late"] = rng.random((2, 3))
        valid = {"robot": k != 2}  # no contact at frame 2
        body_q = q if k % 2 == 0 else q[world_rows]  # all worlds or this world's rows
        assert writer.add_frame(body_q, chains=chains, chain_valid=valid) == k
    path = writer.save()
    assert validate_stage(path) == []

    stage = Usd.Stage.Open(str(path))
    assert stage.GetTimeCodesPerSecond() == fps
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, frames - 1.0)
    box = UsdGeom.Xformable(stage.GetPrimAtPath("/World/box/box"))
    translate = next(op for op in box.GetOrderedXformOps() if op.GetOpType() == UsdGeom.XformOp.TypeTranslate)
    assert translate.GetTimeSamples() == [float(k) for k in range(frames)]
    box_row = _body_index(model, "box", world=1)
    for k in range(frames):
        assert translate.Get(k)[2] == pytest.approx(q0[box_row, 2] + 0.1 * k, abs=1e-6)

    robot = UsdGeom.BasisCurves(stage.GetPrimAtPath(writer.chain_prim_path("robot")))
    assert robot.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    assert len(robot.GetWidthsAttr().Get()) == 1 and robot.GetDisplayColorAttr().Get()
    assert robot.GetPointsAttr().GetTimeSamples() == [float(k) for k in range(frames)]
    counts = [list(robot.GetCurveVertexCountsAttr().Get(k)) for k in range(frames)]
    assert counts == [[3], [4], [], [4], [3]]
    vis = [robot.GetVisibilityAttr().Get(k) for k in range(frames)]
    assert vis == ["inherited", "inherited", "invisible", "inherited", "inherited"]
    late = UsdGeom.BasisCurves(stage.GetPrimAtPath(writer.chain_prim_path("late")))
    assert [late.GetVisibilityAttr().Get(k) for k in range(frames)] == ["invisible"] * 3 + ["inherited"] * 2
    assert len(late.GetPointsAttr().GetTimeSamples()) == frames


def test_rollout_rejects_bad_input(model, tmp_path):
    writer = RolloutWriter(model, tmp_path / "bad.usda", world=0)
    with pytest.raises(ValueError, match="rows"):
        writer.add_frame(np.zeros((3, 7)))
    q = model.body_q.numpy()
    with pytest.raises(ValueError, match="K >= 2"):
        writer.add_frame(q, chains={"robot": np.zeros((1, 3))})
    writer.add_frame(q, chains={"robot": np.full((4, 3), np.nan)}, chain_valid={"robot": False})  # ignored nodes
    with pytest.raises(RuntimeError, match="no frames"):
        RolloutWriter(model, tmp_path / "empty.usda").save()
