"""USD stages of a Newton model: one world as a static scene, with UsdPhysics, and the validators.

Everything here reads a finalized :class:`newton.Model` generically (bodies, shapes, joints,
articulations of one world). :func:`export_scene` writes the stage; :func:`validate_stage` runs
every validator registered with usd-core's ``UsdValidation`` (core, UsdGeom, UsdShade,
UsdPhysics, UsdSkel, UsdLux, UsdUtils) and returns the errors. The model view and the authoring
helpers are shared with :mod:`robotmover.usd.rollout`. Layout and units: see :mod:`robotmover.usd`.
"""

from __future__ import annotations

import math
import os
import pathlib
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from robotmover.geometry import closest_to_identity, quat_from_matrix, quat_multiply, quat_normalize

if TYPE_CHECKING:  # pragma: no cover
    import newton
    from pxr import Usd

__all__ = ["USD_EXTENSIONS", "UsdExportWarning", "export_scene", "stage_validator_names", "validate_stage"]

USD_EXTENSIONS = (".usda", ".usdc", ".usd")
"""File extensions the exporters write (``.usd`` is written as binary crate)."""

GROUND_SIZE = 20.0
"""Side length [m] drawn for an infinite ground plane (Newton plane scale 0)."""

LIMIT_UNLIMITED = 1.0e9
"""Joint limits at or beyond this magnitude (Newton uses 1e10) are treated as absent."""

# Newton enums, mirrored so that this module imports without newton (values from
# newton/_src/geometry/types.py GeoType, newton/_src/sim/enums.py JointType,
# newton/_src/geometry/flags.py ShapeFlags, BodyFlags).
_GEO = {"PLANE": 1, "HFIELD": 2, "SPHERE": 3, "CAPSULE": 4, "ELLIPSOID": 5, "CYLINDER": 6, "BOX": 7,
        "MESH": 8, "CONE": 9, "CONVEX_MESH": 10, "GAUSSIAN": 11}
_JOINT = {"PRISMATIC": 0, "REVOLUTE": 1, "BALL": 2, "FIXED": 3, "FREE": 4, "DISTANCE": 5, "D6": 6, "ROD": 7}
_SHAPE_VISIBLE, _SHAPE_COLLIDE, _SHAPE_SITE = 1 << 0, 1 << 1, 1 << 3
_BODY_KINEMATIC = 1 << 1

_GROUND_COLOR = (0.35, 0.36, 0.38)
_STATIC_COLOR = (0.55, 0.55, 0.55)
_ARTICULATED_COLORS = ((0.90, 0.75, 0.10), (0.20, 0.55, 0.85), (0.60, 0.35, 0.75))
"""Groups of several bodies (robots, the cart), in group order."""
_BODY_COLORS = ((0.62, 0.42, 0.25), (0.25, 0.62, 0.45), (0.80, 0.35, 0.30))
"""Single-body groups (the movable objects), in group order."""


class UsdExportWarning(UserWarning):
    """Something in the model has no faithful USD counterpart and was skipped or simplified."""


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def export_scene(
    model: newton.Model,
    path: str | os.PathLike,
    *,
    world: int = 0,
    state: newton.State | None = None,
    physics: bool = True,
    root_name: str = "World",
    colors: str = "role",
    include_sites: bool = False,
) -> pathlib.Path:
    """Write one world of a Newton model as a USD stage.

    Args:
        model: A finalized Newton model (any number of worlds).
        path: Output file, ``.usda`` (text), ``.usdc`` or ``.usd`` (binary).
        world: Index of the world to export, ``0 <= world < model.world_count``. Shapes and
            bodies of the global world (-1) are exported with it.
        state: Body poses from ``state.body_q``; ``None``: ``model.body_q``.
        physics: Author UsdPhysics (scene, rigid bodies with mass properties, colliders,
            physics materials, joints, articulation roots).
        root_name: Name of the root Xform (the defaultPrim).
        colors: ``"role"``: one display colour per group (ground, articulated groups, single
            bodies); ``"model"``: ``model.shape_color``.
        include_sites: Also draw site shapes (non-colliding reference markers).

    Returns:
        The path written.

    Raises:
        ValueError: Bad ``world``, extension, ``colors`` or ``root_name``.
    """
    pxr = _import_pxr()
    path = _check_path(path)
    body_q = _body_q_numpy(model, state)
    layout = _Layout.build(model, world, include_sites=include_sites)
    stage = _new_stage(pxr, root_name)
    _author_scene(pxr, stage, layout, body_q, physics=physics, colors=colors)
    return _save(pxr, stage, path)


def validate_stage(stage_or_path: Usd.Stage | str | os.PathLike, *, include_warnings: bool = False) -> list[str]:
    """Run every validator registered with usd-core on a stage.

    Uses ``UsdValidation.ValidationRegistry().GetOrLoadAllValidators()`` (see
    :func:`stage_validator_names` for the list) in one ``UsdValidation.ValidationContext``.

    Args:
        stage_or_path: An open ``Usd.Stage`` or a file path.
        include_warnings: Also return the validators' warnings (not only errors).

    Returns:
        One line per problem, ``"<validator>: <message> (at <sites>)"``; empty when the stage
        passes.
    """
    pxr = _import_pxr()
    Usd, UsdValidation = pxr.Usd, pxr.UsdValidation
    if isinstance(stage_or_path, Usd.Stage):
        stage = stage_or_path
    else:
        file = os.fspath(stage_or_path)
        if not os.path.isfile(file):
            raise FileNotFoundError(f"USD file not found: {file}")
        layer = pxr.Sdf.Layer.Find(file)
        if layer is not None:
            layer.Reload()  # pick up a file rewritten since it was first opened
        stage = Usd.Stage.Open(file)
        if stage is None:
            return [f"Usd.Stage.Open: could not open {file}"]
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    context = UsdValidation.ValidationContext(validators)
    kinds = {UsdValidation.ValidationErrorType.Error}
    if include_warnings:
        kinds.add(UsdValidation.ValidationErrorType.Warn)
    problems = []
    for error in context.Validate(stage):
        if error.GetType() not in kinds:
            continue
        validator = error.GetValidator()
        name = validator.GetMetadata().name if validator is not None else error.GetName()
        sites = []
        for site in error.GetSites():
            if site.IsProperty():
                sites.append(str(site.GetProperty().GetPath()))
            elif site.IsPrim():
                sites.append(str(site.GetPrim().GetPath()))
        where = f" (at {', '.join(sites)})" if sites else ""
        problems.append(f"{name}: {error.GetMessage()}{where}")
    return problems


def stage_validator_names() -> list[str]:
    """Names of the validators :func:`validate_stage` runs (all registered with usd-core)."""
    pxr = _import_pxr()
    validators = pxr.UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    return sorted(v.GetMetadata().name for v in validators)


# --------------------------------------------------------------------------------------------
# Model view: which bodies, shapes and joints belong to the world, and their prim names
# --------------------------------------------------------------------------------------------


@dataclass
class _Group:
    name: str
    articulation: int  # -1: bodies in no articulation / static shapes
    bodies: list[int] = field(default_factory=list)
    joints: list[int] = field(default_factory=list)
    static: bool = False


@dataclass
class _Layout:
    """Numpy copies of the model arrays and the world's bodies, shapes, joints and names."""

    model: Any
    world: int
    bodies: list[int]
    body_names: dict[int, str]
    body_group: dict[int, int]
    groups: list[_Group]
    body_shapes: dict[int, list[int]]  # body index (-1: static) -> shapes
    shape_names: dict[int, str]
    joint_names: dict[int, str]
    arrays: dict[str, np.ndarray]

    @staticmethod
    def build(model, world: int, *, include_sites: bool) -> _Layout:
        world_count = int(model.world_count)
        if not (isinstance(world, (int, np.integer)) and 0 <= world < max(world_count, 1)):
            raise ValueError(f"world must be in [0, {max(world_count, 1) - 1}], got {world}")
        world = int(world)

        def arr(name):
            value = getattr(model, name, None)
            return None if value is None else (value.numpy() if hasattr(value, "numpy") else np.asarray(value))

        a = {name: arr(name) for name in (
            "body_world", "body_mass", "body_com", "body_inertia", "body_flags",
            "shape_type", "shape_scale", "shape_transform", "shape_body", "shape_world", "shape_flags",
            "shape_color", "shape_material_mu", "shape_material_restitution",
            "joint_type", "joint_parent", "joint_child", "joint_X_p", "joint_X_c", "joint_axis",
            "joint_qd_start", "joint_dof_dim", "joint_limit_lower", "joint_limit_upper", "joint_world",
            "joint_articulation", "joint_enabled", "articulation_world", "gravity")}
        body_count, shape_count, joint_count = int(model.body_count), int(model.shape_count), int(model.joint_count)

        in_world = lambda w: (w == world) | (w == -1)  # noqa: E731  (global entities go with every world)
        bodies = [b for b in range(body_count) if in_world(a["body_world"][b])] if body_count else []
        body_set = set(bodies)
        joints = [j for j in range(joint_count) if in_world(a["joint_world"][j])
                  and int(a["joint_child"][j]) in body_set] if joint_count else []

        # group per articulation (in articulation order), then loose bodies, then static shapes
        child_joint = {int(a["joint_child"][j]): j for j in joints}
        art_of_body = {}
        for b in bodies:
            j = child_joint.get(b)
            art_of_body[b] = int(a["joint_articulation"][j]) if j is not None else -1
        art_labels = list(getattr(model, "articulation_label", []) or [])
        groups: list[_Group] = []
        group_of_art: dict[int, int] = {}
        for b in bodies:
            art = art_of_body[b]
            if art not in group_of_art:
                group_of_art[art] = len(groups)
                if art >= 0:
                    label = art_labels[art] if art < len(art_labels) else f"articulation_{art}"
                    short = _short(label)
                    if short.endswith("_articulation") and len(short) > len("_articulation"):
                        short = short[: -len("_articulation")]  # Newton's automatic label of add_body
                else:
                    short = "bodies"
                groups.append(_Group(name=short, articulation=art))
            groups[group_of_art[art]].bodies.append(b)
        for j in joints:
            groups[group_of_art[art_of_body[int(a["joint_child"][j])]]].joints.append(j)

        shape_ok = []
        for s in range(shape_count):
            if not in_world(a["shape_world"][s]):
                continue
            body = int(a["shape_body"][s])
            if body >= 0 and body not in body_set:
                continue
            flags = int(a["shape_flags"][s])
            if flags & _SHAPE_SITE and not include_sites:
                continue
            if not flags & (_SHAPE_VISIBLE | _SHAPE_COLLIDE | _SHAPE_SITE):
                continue
            shape_ok.append(s)
        body_shapes: dict[int, list[int]] = {}
        for s in shape_ok:
            body_shapes.setdefault(int(a["shape_body"][s]), []).append(s)
        if -1 in body_shapes:
            groups.append(_Group(name="static", articulation=-1, static=True))

        # unique, valid prim names
        used: set[str] = set()
        for g in groups:
            g.name = _unique_name(_sanitize_plain(g.name), used | {"physicsScene", "physicsMaterials", "chains"})
            used.add(g.name)
        body_names: dict[int, str] = {}
        body_group: dict[int, int] = {}
        labels = list(model.body_label) if getattr(model, "body_label", None) else []
        for gi, g in enumerate(groups):
            names: set[str] = {"joints"}
            for b in g.bodies:
                body_names[b] = _unique_name(_sanitize_plain(_short(labels[b]) if b < len(labels) else f"body_{b}"),
                                             names)
                names.add(body_names[b])
                body_group[b] = gi
        shape_labels = list(getattr(model, "shape_label", []) or [])
        shape_names: dict[int, str] = {}
        for body, shapes in body_shapes.items():
            names = set()
            for s in shapes:
                base = _short(shape_labels[s]) if s < len(shape_labels) and shape_labels[s] else f"shape_{s}"
                shape_names[s] = _unique_name(_sanitize_plain(base), names)
                names.add(shape_names[s])
        joint_labels = list(getattr(model, "joint_label", []) or [])
        joint_names: dict[int, str] = {}
        for g in groups:
            names = set()
            for j in g.joints:
                base = _short(joint_labels[j]) if j < len(joint_labels) and joint_labels[j] else f"joint_{j}"
                joint_names[j] = _unique_name(_sanitize_plain(base), names)
                names.add(joint_names[j])
        return _Layout(model=model, world=world, bodies=bodies, body_names=body_names, body_group=body_group,
                       groups=groups, body_shapes=body_shapes, shape_names=shape_names, joint_names=joint_names,
                       arrays=a)


@dataclass
class _Scene:
    root: Any
    body_paths: dict[int, str]
    body_ops: dict[int, tuple[Any, Any]]  # body -> (translate op, orient op)


# --------------------------------------------------------------------------------------------
# Authoring
# --------------------------------------------------------------------------------------------


def _author_scene(pxr, stage, layout: _Layout, body_q: np.ndarray, *, physics: bool, colors: str) -> _Scene:
    if colors not in ("role", "model"):
        raise ValueError(f"colors must be 'role' or 'model', got {colors!r}")
    Gf, UsdGeom, UsdPhysics = pxr.Gf, pxr.UsdGeom, pxr.UsdPhysics
    a = layout.arrays
    root = stage.GetDefaultPrim()
    root_path = root.GetPath()
    if physics:
        scene = UsdPhysics.Scene.Define(stage, root_path.AppendChild("physicsScene"))
        gravity = np.zeros(3)
        if a["gravity"] is not None and len(a["gravity"]):
            per_world = np.asarray(a["gravity"], dtype=np.float64).reshape(-1, 3)  # [world_count (+1), 3]
            gravity = per_world[layout.world] if layout.world < len(per_world) else per_world[-1]
        magnitude = float(np.linalg.norm(gravity))
        direction = gravity / magnitude if magnitude > 0.0 else np.array([0.0, 0.0, -1.0])
        scene.CreateGravityDirectionAttr(Gf.Vec3f(*(direction + 0.0)))  # + 0.0: no "-0" in the file
        scene.CreateGravityMagnitudeAttr(magnitude)

    materials = _Materials(pxr, stage, root_path.AppendChild("physicsMaterials")) if physics else None
    articulated_count = single_count = 0
    body_paths: dict[int, str] = {}
    body_ops: dict[int, tuple[Any, Any]] = {}

    for g in layout.groups:
        group_path = root_path.AppendChild(g.name)
        group_xf = UsdGeom.Xform.Define(stage, group_path)
        if g.static:
            color = _STATIC_COLOR
        elif len(g.bodies) > 1:
            color = _ARTICULATED_COLORS[articulated_count % len(_ARTICULATED_COLORS)]
            articulated_count += 1
        else:
            color = _BODY_COLORS[single_count % len(_BODY_COLORS)]
            single_count += 1
        if g.static:
            for s in layout.body_shapes.get(-1, []):
                _author_shape(pxr, stage, layout, s, group_path, color, colors, physics, materials,
                              dynamic=False)
            continue
        for b in g.bodies:
            path = group_path.AppendChild(layout.body_names[b])
            xf = UsdGeom.Xform.Define(stage, path)
            translate = xf.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble)
            orient = xf.AddOrientOp(UsdGeom.XformOp.PrecisionDouble)
            p, q = body_q[b, :3], body_q[b, 3:]
            translate.Set(Gf.Vec3d(*map(float, p)))
            orient.Set(Gf.Quatd(float(q[3]), Gf.Vec3d(*map(float, q[:3]))))
            body_paths[b] = str(path)
            body_ops[b] = (translate, orient)
            prim = xf.GetPrim()
            prim.SetCustomDataByKey("newton:body", int(b))
            kinematic = bool(a["body_flags"] is not None and int(a["body_flags"][b]) & _BODY_KINEMATIC)
            if physics:
                rb = UsdPhysics.RigidBodyAPI.Apply(prim)
                if kinematic:
                    rb.CreateKinematicEnabledAttr(True)
                _author_mass(pxr, prim, float(a["body_mass"][b]), a["body_com"][b], a["body_inertia"][b])
            for s in layout.body_shapes.get(b, []):
                _author_shape(pxr, stage, layout, s, path, color, colors, physics, materials,
                              dynamic=not kinematic)
        if physics:
            joint_paths = [_author_joint(pxr, stage, layout, j, group_path.AppendChild("joints"), body_paths)
                           for j in g.joints]
            if g.articulation >= 0 and any(p is not None for p in joint_paths):
                UsdPhysics.ArticulationRootAPI.Apply(group_xf.GetPrim())
    return _Scene(root=root, body_paths=body_paths, body_ops=body_ops)


def _author_mass(pxr, prim, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
    """MassAPI from Newton's mass [kg], COM [m, body frame] and inertia about the COM [kg m^2]."""
    Gf, UsdPhysics = pxr.Gf, pxr.UsdPhysics
    if not mass > 0.0:
        return  # massless (static-like) body: nothing to state; USD would derive it from colliders
    api = UsdPhysics.MassAPI.Apply(prim)
    api.CreateMassAttr(float(mass))
    api.CreateCenterOfMassAttr(Gf.Vec3f(*map(float, com)))
    tensor = 0.5 * (np.asarray(inertia, dtype=np.float64) + np.asarray(inertia, dtype=np.float64).T)
    moments, axes = _principal_frame(tensor)
    qx, qy, qz, qw = (float(c) for c in quat_from_matrix(axes))
    api.CreateDiagonalInertiaAttr(Gf.Vec3f(*map(float, np.maximum(moments, 0.0))))
    api.CreatePrincipalAxesAttr(Gf.Quatf(qw, qx, qy, qz))


class _Materials:
    """Physics materials shared by shapes with the same friction and restitution."""

    def __init__(self, pxr, stage, scope_path):
        self.pxr, self.stage, self.scope_path = pxr, stage, scope_path
        self.cache: dict[tuple[float, float], Any] = {}

    def get(self, mu: float, restitution: float):
        key = (round(float(mu), 6), round(float(restitution), 6))
        if key not in self.cache:
            UsdGeom, UsdShade, UsdPhysics = self.pxr.UsdGeom, self.pxr.UsdShade, self.pxr.UsdPhysics
            if not self.stage.GetPrimAtPath(self.scope_path):
                UsdGeom.Scope.Define(self.stage, self.scope_path)
            material = UsdShade.Material.Define(self.stage, self.scope_path.AppendChild(f"material_{len(self.cache)}"))
            api = UsdPhysics.MaterialAPI.Apply(material.GetPrim())
            api.CreateStaticFrictionAttr(key[0])
            api.CreateDynamicFrictionAttr(key[0])
            api.CreateRestitutionAttr(key[1])
            self.cache[key] = material
        return self.cache[key]


def _author_shape(pxr, stage, layout: _Layout, s: int, parent_path, color, colors: str, physics: bool,
                  materials, *, dynamic: bool) -> None:
    """One geometry prim for shape ``s`` under ``parent_path`` (its body, or the static group)."""
    Gf, UsdGeom, UsdPhysics, UsdShade, Vt = pxr.Gf, pxr.UsdGeom, pxr.UsdPhysics, pxr.UsdShade, pxr.Vt
    a = layout.arrays
    geo = int(a["shape_type"][s])
    scale = np.asarray(a["shape_scale"][s], dtype=np.float64)
    xform = np.asarray(a["shape_transform"][s], dtype=np.float64)
    flags = int(a["shape_flags"][s])
    path = parent_path.AppendChild(layout.shape_names[s])
    source = layout.model.shape_source[s] if s < len(layout.model.shape_source) else None
    cube_scale = None
    is_mesh = False

    if geo == _GEO["BOX"]:
        gprim = UsdGeom.Cube.Define(stage, path)
        gprim.CreateSizeAttr(2.0)
        cube_scale = scale
    elif geo == _GEO["SPHERE"]:
        gprim = UsdGeom.Sphere.Define(stage, path)
        gprim.CreateRadiusAttr(float(scale[0]))
    elif geo in (_GEO["CAPSULE"], _GEO["CYLINDER"], _GEO["CONE"]):
        cls = {_GEO["CAPSULE"]: UsdGeom.Capsule, _GEO["CYLINDER"]: UsdGeom.Cylinder, _GEO["CONE"]: UsdGeom.Cone}[geo]
        gprim = cls.Define(stage, path)
        gprim.CreateRadiusAttr(float(scale[0]))
        gprim.CreateHeightAttr(float(2.0 * scale[1]))  # capsule: the cylinder part, caps excluded
        gprim.CreateAxisAttr(UsdGeom.Tokens.z)
    elif geo == _GEO["PLANE"]:
        gprim = UsdGeom.Plane.Define(stage, path)
        gprim.CreateWidthAttr(float(scale[0]) if scale[0] > 0.0 else GROUND_SIZE)
        gprim.CreateLengthAttr(float(scale[1]) if scale[1] > 0.0 else GROUND_SIZE)
        gprim.CreateAxisAttr(UsdGeom.Tokens.z)
        gprim.CreateDoubleSidedAttr(True)
        color = _GROUND_COLOR
    elif geo in (_GEO["MESH"], _GEO["CONVEX_MESH"], _GEO["ELLIPSOID"], _GEO["HFIELD"]):
        vertices, faces = _shape_triangles(geo, scale, source)
        if vertices is None:
            warnings.warn(f"shape {layout.shape_names[s]!r} (GeoType {geo}) has no geometry source; skipped",
                          UsdExportWarning, stacklevel=4)
            return
        gprim = UsdGeom.Mesh.Define(stage, path)
        gprim.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(vertices, dtype=np.float32)))
        gprim.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(faces)))
        gprim.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(faces.reshape(-1),
                                                                                     dtype=np.int32)))
        gprim.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        is_mesh = True
    else:
        warnings.warn(f"shape {layout.shape_names[s]!r}: GeoType {geo} has no USD counterpart here; skipped",
                      UsdExportWarning, stacklevel=4)
        return

    gprim.AddTranslateOp().Set(Gf.Vec3d(*map(float, xform[:3])))
    gprim.AddOrientOp().Set(Gf.Quatf(float(xform[6]), Gf.Vec3f(*map(float, xform[3:6]))))
    if cube_scale is not None:
        gprim.AddScaleOp().Set(Gf.Vec3f(*map(float, cube_scale)))
    extent = UsdGeom.Boundable.ComputeExtentFromPlugins(gprim, pxr.Usd.TimeCode.Default())
    if extent is not None:
        gprim.CreateExtentAttr(extent)

    if colors == "model" and a["shape_color"] is not None:
        color = tuple(float(c) for c in a["shape_color"][s])
    gprim.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*color)]))
    prim = gprim.GetPrim()
    prim.SetCustomDataByKey("newton:shape", int(s))
    collides = bool(flags & _SHAPE_COLLIDE)
    if not flags & _SHAPE_VISIBLE:
        gprim.CreatePurposeAttr(UsdGeom.Tokens.guide)  # collision-only or site: hidden in renders
    if physics and collides:
        UsdPhysics.CollisionAPI.Apply(prim)
        if is_mesh:
            approx = UsdPhysics.Tokens.convexHull if (geo == _GEO["CONVEX_MESH"] or dynamic) else UsdPhysics.Tokens.none
            UsdPhysics.MeshCollisionAPI.Apply(prim).CreateApproximationAttr(approx)
        mu = float(a["shape_material_mu"][s]) if a["shape_material_mu"] is not None else 0.5
        rest = float(a["shape_material_restitution"][s]) if a["shape_material_restitution"] is not None else 0.0
        material = materials.get(mu, rest)
        UsdShade.MaterialBindingAPI.Apply(prim).Bind(material, UsdShade.Tokens.weakerThanDescendants,
                                                      "physics")  # the UsdPhysics material purpose


def _shape_triangles(geo: int, scale: np.ndarray, source) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Triangles of a mesh-like shape in its local frame, scale applied: (vertices [V, 3], faces [F, 3])."""
    if geo == _GEO["ELLIPSOID"]:
        import newton  # noqa: PLC0415

        mesh = newton.Mesh.create_ellipsoid(*map(float, scale[:3]), num_latitudes=16, num_longitudes=32,
                                            compute_inertia=False)
        return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.indices, np.int64).reshape(-1, 3)
    if source is None:
        return None, None
    if geo == _GEO["HFIELD"]:
        import newton  # noqa: PLC0415

        heights = source.min_z + np.asarray(source.data) * (source.max_z - source.min_z)
        mesh = newton.Mesh.create_heightfield(heightfield=heights.T, extent_x=source.hx * 2.0,
                                              extent_y=source.hy * 2.0, ground_z=source.min_z,
                                              compute_inertia=False)
        vertices, indices = mesh.vertices, mesh.indices
    else:
        vertices, indices = source.vertices, source.indices
    s = np.where(np.asarray(scale, dtype=np.float64) > 0.0, scale, 1.0)
    return np.asarray(vertices, np.float64) * s, np.asarray(indices, np.int64).reshape(-1, 3)


def _author_joint(pxr, stage, layout: _Layout, j: int, joints_path, body_paths: dict[int, str]):
    """One UsdPhysics joint for Newton joint ``j``; ``None`` for joints with no USD prim (free)."""
    Gf, Sdf, UsdGeom, UsdPhysics = pxr.Gf, pxr.Sdf, pxr.UsdGeom, pxr.UsdPhysics
    a = layout.arrays
    jtype = int(a["joint_type"][j])
    name = layout.joint_names[j]
    if jtype == _JOINT["FREE"]:
        return None  # a free body has no joint in UsdPhysics
    if jtype in (_JOINT["DISTANCE"], _JOINT["ROD"]):
        warnings.warn(f"joint {name!r}: Newton joint type {jtype} has no UsdPhysics counterpart here; skipped",
                      UsdExportWarning, stacklevel=4)
        return None
    if not stage.GetPrimAtPath(joints_path):
        UsdGeom.Scope.Define(stage, joints_path)
    path = joints_path.AppendChild(name)
    parent, child = int(a["joint_parent"][j]), int(a["joint_child"][j])
    x_p = np.asarray(a["joint_X_p"][j], dtype=np.float64)
    x_c = np.asarray(a["joint_X_c"][j], dtype=np.float64)
    q_p, q_c = quat_normalize(x_p[3:]), quat_normalize(x_c[3:])
    start = int(a["joint_qd_start"][j])
    n_lin, n_ang = (int(v) for v in a["joint_dof_dim"][j])
    axes = np.asarray(a["joint_axis"][start:start + n_lin + n_ang], dtype=np.float64)
    lower = np.asarray(a["joint_limit_lower"][start:start + n_lin + n_ang], dtype=np.float64)
    upper = np.asarray(a["joint_limit_upper"][start:start + n_lin + n_ang], dtype=np.float64)

    if jtype in (_JOINT["REVOLUTE"], _JOINT["PRISMATIC"]):
        cls = UsdPhysics.RevoluteJoint if jtype == _JOINT["REVOLUTE"] else UsdPhysics.PrismaticJoint
        joint = cls.Define(stage, path)
        token, frame_rot = _axis_token(axes[0])
        q_p, q_c = quat_multiply(q_p, frame_rot), quat_multiply(q_c, frame_rot)
        joint.CreateAxisAttr(token)
        lo, hi = float(lower[0]), float(upper[0])
        if _limited(lo) and _limited(hi):
            conv = math.degrees if jtype == _JOINT["REVOLUTE"] else float
            joint.CreateLowerLimitAttr(float(conv(lo)))
            joint.CreateUpperLimitAttr(float(conv(hi)))
    elif jtype == _JOINT["FIXED"]:
        joint = UsdPhysics.FixedJoint.Define(stage, path)
    elif jtype == _JOINT["BALL"]:
        joint = UsdPhysics.SphericalJoint.Define(stage, path)
        joint.CreateAxisAttr(UsdGeom.Tokens.x)
    else:  # D6: a generic joint, one LimitAPI per locked or limited degree of freedom
        joint = UsdPhysics.Joint.Define(stage, path)
        _author_d6_limits(pxr, joint.GetPrim(), name, axes[:n_lin], lower[:n_lin], upper[:n_lin],
                          axes[n_lin:], lower[n_lin:], upper[n_lin:])

    if parent >= 0:
        joint.CreateBody0Rel().SetTargets([Sdf.Path(body_paths[parent])])
    joint.CreateBody1Rel().SetTargets([Sdf.Path(body_paths[child])])
    joint.CreateLocalPos0Attr(Gf.Vec3f(*map(float, x_p[:3])))
    joint.CreateLocalRot0Attr(Gf.Quatf(float(q_p[3]), *map(float, q_p[:3])))
    joint.CreateLocalPos1Attr(Gf.Vec3f(*map(float, x_c[:3])))
    joint.CreateLocalRot1Attr(Gf.Quatf(float(q_c[3]), *map(float, q_c[:3])))
    if a["joint_enabled"] is not None and not bool(a["joint_enabled"][j]):
        joint.CreateJointEnabledAttr(False)
    if int(a["joint_articulation"][j]) < 0:
        joint.CreateExcludeFromArticulationAttr(True)  # Newton keeps it out of the tree (a loop closure)
    joint.GetPrim().SetCustomDataByKey("newton:joint", int(j))
    return path


def _author_d6_limits(pxr, prim, name, lin_axes, lin_lo, lin_hi, ang_axes, ang_lo, ang_hi) -> None:
    """LimitAPI per DOF of a D6 joint whose axes are (signed) joint-frame axes; others locked."""
    UsdPhysics = pxr.UsdPhysics
    free: dict[str, tuple[float, float]] = {}
    for prefix, axes, lows, highs, conv in (("trans", lin_axes, lin_lo, lin_hi, float),
                                            ("rot", ang_axes, ang_lo, ang_hi, math.degrees)):
        for axis, lo, hi in zip(axes, lows, highs):
            k = int(np.argmax(np.abs(axis)))
            if abs(abs(axis[k]) - 1.0) > 1e-6 * max(np.linalg.norm(axis), 1.0):
                warnings.warn(f"joint {name!r}: D6 axis {axis.tolist()} is not a joint-frame axis; exported as "
                              "locked", UsdExportWarning, stacklevel=5)
                continue
            if axis[k] < 0.0:
                lo, hi = -hi, -lo
            free[prefix + "XYZ"[k]] = (conv(lo), conv(hi)) if _limited(lo) and _limited(hi) else (None, None)
    for dof in ("transX", "transY", "transZ", "rotX", "rotY", "rotZ"):
        if dof in free and free[dof][0] is None:
            continue  # free and unlimited: no LimitAPI
        api = UsdPhysics.LimitAPI.Apply(prim, dof)
        lo, hi = free.get(dof, (1.0, -1.0))  # low > high: locked (UsdPhysics convention)
        api.CreateLowAttr(float(lo))
        api.CreateHighAttr(float(hi))


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def _import_pxr():
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, UsdShade, UsdValidation, Vt  # noqa: PLC0415
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise ImportError("robotmover.usd needs usd-core (the 'pxr' package): pip install usd-core") from exc

    class _Pxr:
        pass

    mod = _Pxr()
    for name, value in (("Gf", Gf), ("Sdf", Sdf), ("Tf", Tf), ("Usd", Usd), ("UsdGeom", UsdGeom),
                        ("UsdPhysics", UsdPhysics), ("UsdShade", UsdShade), ("UsdValidation", UsdValidation),
                        ("Vt", Vt)):
        setattr(mod, name, value)
    return mod


def _check_path(path) -> pathlib.Path:
    p = pathlib.Path(os.fspath(path))
    if p.suffix.lower() not in USD_EXTENSIONS:
        raise ValueError(f"{p}: USD output needs one of the extensions {', '.join(USD_EXTENSIONS)}")
    return p


def _new_stage(pxr, root_name: str):
    Usd, UsdGeom, UsdPhysics = pxr.Usd, pxr.UsdGeom, pxr.UsdPhysics
    if not root_name or not pxr.Sdf.Path.IsValidIdentifier(root_name):
        raise ValueError(f"root_name must be a valid USD prim name, got {root_name!r}")
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, pxr.Sdf.Path.absoluteRootPath.AppendChild(root_name))
    stage.SetDefaultPrim(root.GetPrim())
    stage.GetRootLayer().documentation = "robotmover: Newton model export"
    return stage


def _save(pxr, stage, path: pathlib.Path) -> pathlib.Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    file = str(path)
    if not stage.GetRootLayer().Export(file):
        raise OSError(f"could not write USD file {file}")
    layer = pxr.Sdf.Layer.Find(file)
    if layer is not None:
        layer.Reload()  # stages already holding this file see the new content
    return path


def _body_q_numpy(model, state) -> np.ndarray:
    source = state.body_q if state is not None else model.body_q
    if source is None:
        return np.tile(np.array([0, 0, 0, 0, 0, 0, 1.0]), (int(model.body_count), 1))
    q = np.asarray(source.numpy() if hasattr(source, "numpy") else source, dtype=np.float64).reshape(-1, 7)
    if len(q) != int(model.body_count):
        raise ValueError(f"body_q has {len(q)} rows, the model has {model.body_count} bodies")
    return q


def _short(label: str) -> str:
    """Last ``/`` component of a Newton label (labels are full paths)."""
    return str(label).rstrip("/").rsplit("/", 1)[-1] or str(label)


def _sanitize_plain(name: str) -> str:
    """A valid USD prim name: invalid characters become '_', a leading digit gets a '_' prefix."""
    out = "".join(c if (c.isascii() and (c.isalnum() or c == "_")) else "_" for c in str(name))
    if not out:
        out = "unnamed"
    if out[0].isdigit():
        out = "_" + out
    return out


def _unique_name(name: str, used: set[str]) -> str:
    if name not in used:
        return name
    k = 1
    while f"{name}_{k}" in used:
        k += 1
    return f"{name}_{k}"


def _limited(value: float) -> bool:
    return math.isfinite(value) and abs(value) < LIMIT_UNLIMITED


def _axis_token(axis: np.ndarray) -> tuple[str, np.ndarray]:
    """UsdPhysics axis token for a joint axis, and the rotation to apply to both joint frames.

    A +X/+Y/+Z axis keeps the frames (rotation identity). Any other axis ``a`` (including
    negative ones) rotates both joint frames by ``R`` with ``R x = a`` and uses ``X``: the
    relative rotation about ``a`` in the old frames is a rotation about ``x`` in the new ones.
    """
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    for token, e in (("X", (1.0, 0.0, 0.0)), ("Y", (0.0, 1.0, 0.0)), ("Z", (0.0, 0.0, 1.0))):
        if np.allclose(a, e, atol=1e-7):
            return token, np.array([0.0, 0.0, 0.0, 1.0])
    # one vector pair: scipy returns the rotation of smallest angle (a = -x: a half turn about z)
    return "X", Rotation.align_vectors(a[None], [[1.0, 0.0, 0.0]])[0].as_quat()


def _principal_frame(tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments [3] and axes (columns of a proper rotation) of a symmetric 3x3 tensor.

    Of the 24 equivalent labellings of the eigenvectors, the one closest to the identity is
    returned, so a diagonal tensor keeps its own axes and order (principalAxes = identity).
    """
    moments, vecs = np.linalg.eigh(tensor)
    r, perm = closest_to_identity(vecs)
    return moments[perm], r

