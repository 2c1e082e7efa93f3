"""Mesh objects: an OBJ / STL / PLY file turned into an :class:`~robotmover.scenes.objects.ObjectSpec`.

The mesh itself gives the mass properties (mass, centre of mass and inertia about it, from
trimesh's exact polyhedral integrals at a uniform density); the collision geometry only
approximates the shape, either as one convex hull or as one fitted primitive (box, cylinder,
capsule or sphere) per connected component. How well the approximation covers the mesh is
recorded in the returned spec's ``note``.

Object frame (robotmover's convention, see :mod:`robotmover.scenes.objects`): after ``scale``
and the up-axis conversion, the mesh is translated so that the centre of its x/y bounds is the
origin and its lowest point sits at z = 0 (the floor). Quaternions are (x, y, z, w).

Meshes are assumed to describe solids: a watertight mesh whose connected components do not
interpenetrate (overlapping components are counted twice in the mass). Open meshes are refused
unless ``allow_open=True``, in which case the mass properties come from the convex hull and a
:class:`MeshFallbackWarning` says so.

Hulls come from Qhull (``scipy.spatial.ConvexHull``) and enclosing balls from trimesh's
``minimum_nsphere``; the oriented-box search (hull face normals with rotating calipers) and the
cylinder and capsule fits are written here.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from robotmover.geometry import closest_to_identity, quat_from_matrix

from .objects import GraspPoint, ObjectSpec, Part

__all__ = [
    "COLLISION_MODES",
    "FLAT_HALF_THICKNESS",
    "MAX_HULL_VERTICES",
    "MESH_SIZE_RANGE",
    "SUPPORTED_EXTENSIONS",
    "MeshFallbackWarning",
    "PrimitiveFit",
    "check_mesh_size",
    "convex_hull",
    "fit_primitive",
    "load_mesh_object",
    "mesh_object_report",
]

SUPPORTED_EXTENSIONS = (".obj", ".stl", ".ply")
"""File extensions :func:`load_mesh_object` reads (case-insensitive)."""

COLLISION_MODES = ("convex_hull", "primitives")
"""Collision approximations :func:`load_mesh_object` builds."""

MAX_HULL_VERTICES = 64
"""Default vertex budget of a convex-hull part: Newton's ``Mesh.MAX_HULL_VERTICES``, which
MuJoCo would otherwise enforce by re-hulling the part itself."""

_UP_AXIS_ROTATIONS = {
    # rows map source coordinates to z-up object coordinates
    "z": np.eye(3),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # +90 deg about x: +y -> +z
    "x": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),  # -90 deg about y: +x -> +z
}


class MeshFallbackWarning(UserWarning):
    """A mesh could not be used as given and an approximation was used instead.

    Raised (as a warning) when an open mesh's mass properties come from its convex hull
    (``allow_open=True``) or when a flat connected component is given a thin box. The same text
    is recorded in the returned :class:`ObjectSpec`'s ``note``.
    """


@dataclass(frozen=True)
class PrimitiveFit:
    """The smallest enclosing primitive found for a point set.

    ``shape`` and ``size`` follow :class:`~robotmover.scenes.objects.Part` (box half-extents,
    cylinder / capsule ``(radius, half_height)`` along local z, sphere ``(radius,)``) [m];
    ``pos`` [m] and ``quat`` (x, y, z, w) place the primitive in the points' frame.
    """

    shape: str
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    volume: float
    """Volume of the primitive [m^3]."""
    candidates: dict[str, float]
    """Volume of the best enclosing primitive of each kind that was tried [m^3]."""
    flat: bool = False
    """The points span no volume (coplanar); the box was given a thickness of
    2 x :data:`FLAT_HALF_THICKNESS`."""


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def load_mesh_object(
    path: str | os.PathLike,
    *,
    name: str,
    category: str,
    grasp: GraspPoint,
    density: float | None = None,
    mass: float | None = None,
    friction: float = 0.5,
    collision: str = "convex_hull",
    scale: float | Sequence[float] = 1.0,
    up_axis: str = "z",
    allow_open: bool = False,
    max_hull_vertices: int | None = MAX_HULL_VERTICES,
    note: str = "",
) -> ObjectSpec:
    """Load a triangle mesh as a movable object.

    Args:
        path: OBJ, STL or PLY file. Scenes and multi-object files are concatenated into one mesh
            (all connected components belong to one rigid body).
        name: Object name (for :func:`~robotmover.scenes.objects.register_object`).
        category: Demonstration category: 'chair', 'table', 'stick' or 'cart'.
        grasp: Grasp point in the *final* object frame (after scaling, up-axis conversion and
            re-centring; see the module docstring).
        density: Uniform density [kg/m^3]. Give exactly one of ``density`` and ``mass``.
        mass: Total mass [kg]; the density is then ``mass / volume``.
        friction: Coulomb friction coefficient of the object's surfaces.
        collision: ``"convex_hull"``: one closed convex part (at most ``max_hull_vertices``
            vertices). ``"primitives"``: one smallest-volume enclosing box, cylinder, capsule or
            sphere per connected component of the mesh.
        scale: Factor from file units to metres, a scalar or per-axis ``(sx, sy, sz)`` in file
            axes (e.g. ``0.001`` for a file in millimetres). Must be positive.
        up_axis: The file's up axis, ``"z"``, ``"y"`` (rotated +90 deg about x, so +y becomes
            +z and +z becomes -y) or ``"x"`` (rotated -90 deg about y).
        allow_open: Accept a mesh that is not watertight; its mass properties then come from its
            convex hull, with a :class:`MeshFallbackWarning` and a line in ``note``.
        max_hull_vertices: Vertex budget of the ``convex_hull`` part (``None``: no limit). The
            default matches Newton's ``Mesh.MAX_HULL_VERTICES`` so the simulated hull is the one
            described here. The hull then keeps the farthest-out vertices (an inner approximation).
        note: Free text prepended to the generated description in the spec's ``note``.

    Returns:
        The object, with ``mass``, ``com`` [m, object frame] and ``inertia`` [kg m^2, about the
        COM, object axes] taken from the mesh, and ``parts`` the collision approximation.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: Unsupported extension; an empty mesh (no faces or no volume); non-finite
            vertices; a mesh that is not watertight (unless ``allow_open``); bad arguments.
    """
    import trimesh  # noqa: PLC0415  (heavy import, only for mesh objects)

    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise ValueError(f"{path}: unsupported mesh file extension {ext!r}; supported: "
                         f"{', '.join(SUPPORTED_EXTENSIONS)}")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"mesh file not found: {path}")
    if (density is None) == (mass is None):
        raise ValueError("give exactly one of density [kg/m^3] and mass [kg]")
    if density is not None and not (density > 0.0 and math.isfinite(density)):
        raise ValueError(f"density must be positive and finite, got {density}")
    if mass is not None and not (mass > 0.0 and math.isfinite(mass)):
        raise ValueError(f"mass must be positive and finite, got {mass}")
    if collision not in COLLISION_MODES:
        raise ValueError(f"unknown collision mode {collision!r}; expected one of {COLLISION_MODES}")
    if up_axis not in _UP_AXIS_ROTATIONS:
        raise ValueError(f"unknown up_axis {up_axis!r}; expected one of {tuple(_UP_AXIS_ROTATIONS)}")
    if max_hull_vertices is not None and max_hull_vertices < 4:
        raise ValueError(f"max_hull_vertices must be at least 4 (a tetrahedron), got {max_hull_vertices}")
    scale_xyz = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,)).copy()
    if not (np.all(np.isfinite(scale_xyz)) and np.all(scale_xyz > 0.0)):
        raise ValueError(f"scale must be positive and finite, got {scale}")

    try:
        # process=False keeps non-finite values visible: trimesh would silently drop them
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many exception types for broken files
        raise ValueError(f"{path}: trimesh could not read the file: {exc}") from exc
    vertices = np.asarray(mesh.vertices, dtype=np.float64) if hasattr(mesh, "vertices") else np.empty((0, 3))
    faces = np.asarray(mesh.faces, dtype=np.int64) if hasattr(mesh, "faces") else np.empty((0, 3), np.int64)
    if len(faces) == 0 or len(vertices) == 0:
        raise ValueError(f"{path}: the mesh is empty (no faces)")
    if not np.all(np.isfinite(vertices)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(vertices), axis=1)))
        raise ValueError(f"{path}: {bad} of {len(vertices)} vertices are not finite (NaN or inf)")

    # file units and axes -> metres, z up
    vertices = (vertices * scale_xyz) @ _UP_AXIS_ROTATIONS[up_axis].T
    mesh, components, repairs = _clean_mesh(trimesh.Trimesh(vertices=vertices, faces=faces, process=False))
    if len(mesh.faces) == 0:
        raise ValueError(f"{path}: the mesh is empty (all faces are degenerate)")

    # object frame: footprint centre at the origin, floor at z = 0
    lo, hi = mesh.bounds
    offset = np.array([-(lo[0] + hi[0]) / 2.0, -(lo[1] + hi[1]) / 2.0, -lo[2]])
    mesh.apply_translation(offset)
    for comp in components:
        comp.apply_translation(offset)
    lo, hi = mesh.bounds
    extent = hi - lo
    if not np.all(extent > 0.0):
        raise ValueError(f"{path}: the mesh is flat (bounds {extent.tolist()} m): it encloses no volume")
    check_mesh_size(extent, path, scale)

    messages: list[str] = list(repairs)
    open_edges = _open_edge_count(mesh.faces)
    if open_edges == 0:
        volume = float(mesh.volume)
        if not volume > 0.0 or not math.isfinite(volume):
            raise ValueError(f"{path}: the mesh encloses no positive volume ({volume:.3g} m^3 after scaling); "
                             "it is flat or its faces are wound inward")
        props = mesh.mass_properties
        volume, com, inertia_unit = float(props.volume), np.asarray(props.center_mass), np.asarray(props.inertia)
        mass_source = "mesh"
    else:
        if not allow_open:
            raise ValueError(
                f"{path}: the mesh is not watertight ({open_edges} open edges), so it has no well-defined "
                "volume or mass properties; repair it, or pass allow_open=True to take the mass "
                "properties from its convex hull instead")
        try:
            hull_full = convex_hull(mesh.vertices)
        except ValueError as exc:
            raise ValueError(f"{path}: the open mesh encloses no volume and its convex hull is "
                             f"degenerate: {exc}") from exc
        hull_mesh = trimesh.Trimesh(vertices=hull_full[0], faces=hull_full[1], process=False)
        props = hull_mesh.mass_properties
        volume, com, inertia_unit = float(props.volume), np.asarray(props.center_mass), np.asarray(props.inertia)
        mass_source = "convex hull"
        msg = (f"mesh {os.path.basename(path)} is not watertight ({open_edges} open edges): mass, centre of "
               f"mass and inertia come from its convex hull ({volume:.4g} m^3), not the mesh")
        messages.append(msg)
        warnings.warn(msg, MeshFallbackWarning, stacklevel=2)

    if density is None:
        density = mass / volume
    total_mass = density * volume
    inertia = density * inertia_unit
    inertia = 0.5 * (inertia + inertia.T)

    if collision == "convex_hull":
        hull_v, hull_f = convex_hull(mesh.vertices, max_vertices=max_hull_vertices)
        part = Part(name="hull", shape="convex", size=(), vertices=hull_v, faces=hull_f)
        parts = (part,)
        coverage = (f"collision: convex hull, {len(hull_v)} vertices / {len(hull_f)} faces, "
                    f"volume {part.volume / volume:.3f} x the {mass_source} volume")
    else:
        parts_list: list[Part] = []
        fit_lines = []
        for k, comp in enumerate(components):
            comp_vol = _component_volume(comp)
            fit = fit_primitive(comp.vertices)
            if fit.flat:
                msg = (f"component {k} of {os.path.basename(path)} is flat (encloses no volume); "
                       f"its collision part is a box {2e3 * FLAT_HALF_THICKNESS:.0f} mm thick")
                messages.append(msg)
                warnings.warn(msg, MeshFallbackWarning, stacklevel=2)
            parts_list.append(Part(name=f"part_{k}_{fit.shape}", shape=fit.shape, size=fit.size, pos=fit.pos,
                                   quat=fit.quat))
            ratio = f"{fit.volume / comp_vol:.3f}" if comp_vol > 0.0 else "n/a"
            fit_lines.append(f"{fit.shape} {ratio}")
        parts = tuple(parts_list)
        total = sum(p.volume for p in parts)
        coverage = (f"collision: {len(parts)} primitive(s), volume {total / volume:.3f} x the {mass_source} "
                    f"volume (per component, primitive / component volume: {', '.join(fit_lines)})")

    description = (f"mesh {os.path.basename(path)}: {len(mesh.faces)} faces, {len(components)} component(s), "
                   f"volume {volume:.4g} m^3 at {density:.4g} kg/m^3 ({mass_source}); {coverage}")
    full_note = "; ".join([t for t in (note, description, *messages) if t])
    size_cm = tuple(round(float(v) * 100.0, 1) for v in (extent[1], extent[0], extent[2]))
    return ObjectSpec(
        name=name,
        category=category,
        parts=parts,
        mass=float(total_mass),
        friction=friction,
        grasp=grasp,
        size_cm=size_cm,
        note=full_note,
        com=tuple(float(c) for c in com),
        inertia=tuple(tuple(float(v) for v in row) for row in inertia),
    )


MESH_SIZE_RANGE = (0.05, 10.0)
"""Smallest and largest allowed largest extent of a movable object [m]: outside it, the file's
units or ``scale`` are almost certainly wrong (millimetres read as metres, or the reverse)."""


def check_mesh_size(extent, path, scale) -> None:
    """Refuse a mesh whose largest extent (after ``scale``) is outside :data:`MESH_SIZE_RANGE`.

    Raises:
        ValueError: naming the file, its size in metres and the scale that gave it.
    """
    size = float(np.max(extent))
    lo, hi = MESH_SIZE_RANGE
    if not lo <= size <= hi:
        dims = " x ".join(f"{float(v):.4g}" for v in extent)
        raise ValueError(f"{path}: the object would be {dims} m (scale {scale}); a movable object's largest side "
                         f"must be {lo:g}-{hi:g} m: pass the scale that converts the file's units to metres "
                         "(e.g. scale=0.001 for millimetres)")


def mesh_object_report(spec: ObjectSpec) -> str:
    """A human-readable summary of an object: mass properties, extents, parts and note.

    Args:
        spec: Any object (mesh-based or not).

    Returns:
        Multi-line text (no trailing newline).
    """
    lo, hi = spec.extents()
    lines = [
        f"object {spec.name!r} ({spec.category}): mass {spec.mass:.4g} kg, friction {spec.friction:g}",
        f"  bounds [m]: x {lo[0]:+.4f} .. {hi[0]:+.4f}, y {lo[1]:+.4f} .. {hi[1]:+.4f}, z {lo[2]:+.4f} .. {hi[2]:+.4f}",
    ]
    if spec.com is not None:
        inertia = np.asarray(spec.inertia, dtype=np.float64)
        principal = np.linalg.eigvalsh(inertia)
        lines.append(f"  com [m]: ({spec.com[0]:+.4f}, {spec.com[1]:+.4f}, {spec.com[2]:+.4f}); principal inertia "
                     f"[kg m^2]: {principal[0]:.4g}, {principal[1]:.4g}, {principal[2]:.4g}")
    lines.append(f"  {len(spec.parts)} part(s), collision volume {spec.volume:.4g} m^3:")
    for p in spec.parts:
        if p.shape == "convex":
            desc = f"{len(p.vertices)} vertices, {len(p.faces)} faces"
        else:
            desc = "size " + ", ".join(f"{s:.4f}" for s in p.size)
        lines.append(f"    {p.name}: {p.shape}, {desc}, volume {p.volume:.4g} m^3, pos "
                     f"({p.pos[0]:+.4f}, {p.pos[1]:+.4f}, {p.pos[2]:+.4f})")
    lines.append(f"  grasp {spec.grasp.name!r} at ({spec.grasp.pos[0]:+.4f}, {spec.grasp.pos[1]:+.4f}, "
                 f"{spec.grasp.pos[2]:+.4f})")
    if spec.note:
        lines.append(f"  note: {spec.note}")
    return "\n".join(lines)


def _clean_mesh(mesh):
    """Merge duplicate vertices, drop degenerate / duplicate faces, and wind every watertight
    connected component consistently and outward.

    Done here rather than by ``trimesh.Trimesh.process(validate=True)``, which needs scipy.

    Returns:
        ``(mesh, components, repairs)``: the cleaned mesh, its connected components (each a
        ``trimesh.Trimesh``, in the same frame) and a description of each repair made.
    """
    import trimesh  # noqa: PLC0415

    mesh.merge_vertices()  # STL stores no shared vertices
    mesh.update_faces(mesh.unique_faces() & mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        return mesh, [], []
    components = mesh.split(only_watertight=False) or [mesh]
    rewound = inverted = 0
    for comp in components:
        if not comp.is_winding_consistent:
            trimesh.repair.fix_winding(comp)
            rewound += 1
        if comp.is_watertight and comp.is_winding_consistent and comp.volume < 0.0:
            # a closed component wound inward would subtract its volume
            comp.invert()
            inverted += 1
    repairs = []
    if rewound:
        repairs.append(f"re-wound {rewound} component(s) with inconsistent face winding")
    if inverted:
        repairs.append(f"turned {inverted} inside-out component(s) outward")
    if rewound or inverted:
        mesh = trimesh.util.concatenate(components)
    return mesh, components, repairs


def _open_edge_count(faces: np.ndarray) -> int:
    """Number of undirected edges whose two directions are not used equally often.

    Zero means the surface is closed and consistently wound, the condition under which the
    divergence-theorem mass properties are exact; this also admits closed components that touch
    along an edge (which trimesh's ``is_watertight`` rejects as non-manifold).
    """
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    sign = np.where(directed[:, 0] < directed[:, 1], 1, -1)
    undirected = np.sort(directed, axis=1)
    _, inverse = np.unique(undirected, axis=0, return_inverse=True)
    balance = np.bincount(inverse.reshape(-1), weights=sign)
    return int(np.count_nonzero(balance != 0))


def _component_volume(comp) -> float:
    """Volume of a connected component [m^3]: its own if closed, else its convex hull's."""
    if _open_edge_count(comp.faces) == 0 and comp.volume > 0.0:
        return float(comp.volume)
    try:
        v, f = convex_hull(comp.vertices)
    except ValueError:
        return 0.0
    return _mesh_volume(v, f)


def _mesh_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    tri = vertices[faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


# --------------------------------------------------------------------------------------------
# Convex hull (quickhull, float64)
# --------------------------------------------------------------------------------------------


def convex_hull(points: np.ndarray, *, max_vertices: int | None = None,
                rel_tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of a point set, as a closed outward-wound triangle mesh (Qhull, through scipy).

    Coplanar points (a box's face centres, a cylinder's caps) are not hull vertices (Qhull's
    ``Qc``), so they add no sliver faces.

    Args:
        points: Points, shape [N, 3] [m].
        max_vertices: Stop once the hull has this many vertices (``None``: exact hull). Qhull adds
            points farthest-first, so the truncated hull is the usual greedy inner approximation
            (Qhull's ``TA`` option, which MuJoCo uses for ``maxhullvert``).
        rel_tol: A point set thinner than ``rel_tol`` x (bounding-box diagonal) is refused as flat.

    Returns:
        ``(vertices [V, 3] float64, faces [F, 3] int64)``: only hull vertices, faces wound
        counter-clockwise seen from outside (right-hand normals point out), F = 2 V - 4.

    Raises:
        ValueError: Fewer than 4 distinct points, non-finite points, or all points (nearly)
            coplanar, i.e. no volume.
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(pts)):
        raise ValueError("convex_hull: points must be finite")
    pts = np.unique(pts, axis=0)
    if len(pts) < 4:
        raise ValueError(f"convex_hull: needs at least 4 distinct points, got {len(pts)}")
    if max_vertices is not None and max_vertices < 4:
        raise ValueError(f"convex_hull: max_vertices must be at least 4, got {max_vertices}")
    diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    centred = pts - pts.mean(axis=0)
    thickness = np.ptp(centred @ np.linalg.svd(centred, full_matrices=False)[2][-1])
    if thickness <= rel_tol * diag:
        raise ValueError("convex_hull: the points are coplanar (no volume)")
    options = "Qt" + (f" TA{max_vertices - 4}" if max_vertices is not None else "")
    try:
        hull = ConvexHull(pts, qhull_options=options)
    except QhullError as e:
        raise ValueError(f"convex_hull: Qhull failed: {str(e).splitlines()[0]}") from None
    tri = hull.simplices.astype(np.int64)
    # Qhull's facets are not consistently wound: turn each so its normal agrees with the facet plane's
    n = np.cross(pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]])
    flip = np.einsum("ij,ij->i", n, hull.equations[:, :3]) < 0.0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    used, inverse = np.unique(tri, return_inverse=True)
    return pts[used].copy(), inverse.reshape(-1, 3).astype(np.int64)


# --------------------------------------------------------------------------------------------
# Primitive fitting
# --------------------------------------------------------------------------------------------

FLAT_HALF_THICKNESS = 0.001
"""Half-thickness [m] given to the box fitted to a flat (zero-volume) component."""

_SHAPE_PREFERENCE = ("box", "cylinder", "sphere", "capsule")


def fit_primitive(points: np.ndarray) -> PrimitiveFit:
    """The smallest-volume enclosing primitive of a point set.

    Tries an oriented box (best over the face normals of a reduced convex hull, each with the
    rotating-calipers rectangles of the projection, and the principal axes), cylinders and capsules along the box
    axes and the principal axes (each with the minimum enclosing circle of the projection) and
    the minimum enclosing sphere, and keeps the one with the least volume (ties prefer box,
    cylinder, sphere, capsule). Each candidate encloses every point.

    Args:
        points: Points, shape [N >= 1, 3] [m].

    Returns:
        The winning primitive. A flat point set gets a box 2 x :data:`FLAT_HALF_THICKNESS` thick.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise ValueError("fit_primitive: needs at least one finite point")
    pts = np.unique(pts, axis=0)
    try:
        # a reduced hull seeds the box search; every size below is measured on all points
        seed_v, seed_f = convex_hull(pts, max_vertices=_OBB_HULL_VERTICES)
        flat = False
    except ValueError:
        seed_v, seed_f = pts, None
        flat = True

    candidates: dict[str, tuple[float, tuple, np.ndarray, np.ndarray]] = {}
    box_rot, box_center, box_half = _min_box(pts, seed_v, seed_f)
    if flat:
        box_half = np.maximum(box_half, FLAT_HALF_THICKNESS)
    candidates["box"] = (8.0 * float(np.prod(box_half)), tuple(float(h) for h in box_half), box_center, box_rot)

    if not flat:
        axes = [box_rot[:, k] for k in range(3)] + [_principal_axes(pts)[:, k] for k in range(3)]
        best_cyl = best_cap = None
        for axis in axes:
            cyl, cap = _fit_along_axis(pts, axis)
            if best_cyl is None or cyl[0] < best_cyl[0]:
                best_cyl = cyl
            if best_cap is None or cap[0] < best_cap[0]:
                best_cap = cap
        candidates["cylinder"] = best_cyl
        candidates["capsule"] = best_cap
        center, radius = _min_ball(pts)
        candidates["sphere"] = (4.0 / 3.0 * math.pi * radius**3, (radius,), center, np.eye(3))

    best_vol = min(c[0] for c in candidates.values())
    shape = next(s for s in _SHAPE_PREFERENCE if s in candidates and candidates[s][0] <= best_vol * (1.0 + 1e-6))
    vol, size, center, rot = candidates[shape]
    if shape == "box":
        rot, size = _canonical_box(rot, np.asarray(size))
    elif shape in ("cylinder", "capsule"):
        rot = _rotation_z_to(rot[:, 2])
    quat = tuple(float(c) for c in quat_from_matrix(rot))
    return PrimitiveFit(shape=shape, size=size, pos=tuple(float(c) for c in center), quat=quat,
                        volume=float(vol), candidates={k: float(v[0]) for k, v in candidates.items()}, flat=flat)


def _principal_axes(pts: np.ndarray) -> np.ndarray:
    """Right-handed principal axes (columns) of a point cloud's covariance."""
    centred = pts - pts.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    if np.linalg.det(vecs) < 0.0:
        vecs[:, 2] = -vecs[:, 2]
    return vecs


def _orthonormal_basis(n: np.ndarray) -> np.ndarray:
    """Right-handed rotation whose third column is the unit vector n."""
    n = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, n)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return np.column_stack([u, v, n])


def _hull_2d(p: np.ndarray) -> np.ndarray:
    """Convex hull of 2D points, counter-clockwise, shape [H, 2] (Qhull; the extreme pair if collinear)."""
    from scipy.spatial import ConvexHull, QhullError

    p = np.unique(np.asarray(p, dtype=np.float64), axis=0)
    if len(p) <= 2:
        return p
    try:
        return p[ConvexHull(p).vertices]  # scipy gives 2D hull vertices counter-clockwise
    except QhullError:  # collinear
        d = p @ (p[-1] - p[0])
        return p[[int(np.argmin(d)), int(np.argmax(d))]]


def _edge_directions(p2: np.ndarray) -> np.ndarray:
    """Unit directions of the 2D hull's edges, shape [D, 2] (the x axis for degenerate input)."""
    hull = _hull_2d(p2)
    dirs = (np.roll(hull, -1, axis=0) - hull) if len(hull) >= 2 else np.zeros((0, 2))
    lengths = np.linalg.norm(dirs, axis=1)
    keep = lengths > 0.0
    if not np.any(keep):
        return np.array([[1.0, 0.0]])
    return dirs[keep] / lengths[keep, None]


def _box_in_frame(pts: np.ndarray, rot: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Tightest box with axes ``rot`` (columns): (volume, rot, centre, half-extents)."""
    local = pts @ rot
    lo, hi = local.min(axis=0), local.max(axis=0)
    return float(np.prod(hi - lo)), rot, rot @ ((lo + hi) / 2.0), (hi - lo) / 2.0


_OBB_HULL_VERTICES = 64
"""Vertex budget of the reduced hull whose face normals and edges seed the box search."""


def _min_box(pts: np.ndarray, seed_v: np.ndarray,
             seed_f: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Small oriented bounding box of points: (rotation [3, 3], centre [3], half-extents [3]).

    Candidates: a box face flush with each distinct face of the seed hull (``seed_v``,
    ``seed_f``), rotated about that face normal to each edge direction of the seed hull's
    projection (rotating calipers), plus the principal axes. Every candidate is sized to
    enclose all of ``pts``. For a flat point set (``seed_f`` is ``None``) the box lies in the
    points' plane.
    """
    pca = _principal_axes(pts)
    best = _box_in_frame(pts, pca)
    if seed_f is None:
        seeds, normals = seed_v, pca[:, :1].T  # smallest-variance axis: the plane normal
    else:
        tri = seed_v[seed_f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        seeds, normals = seed_v, np.unique(np.round(n, 9), axis=0)
    for normal in normals:
        basis = _orthonormal_basis(np.asarray(normal, dtype=np.float64))
        dirs = _edge_directions(seeds @ basis[:, :2])  # [D, 2] in the face plane
        u = dirs @ basis[:, :2].T  # [D, 3]
        v = np.cross(basis[:, 2], u)
        a = pts @ u.T  # [N, D]
        b = pts @ v.T
        c = pts @ basis[:, 2]
        vol = (np.ptp(a, axis=0) * np.ptp(b, axis=0)) * np.ptp(c)
        k = int(np.argmin(vol))
        if vol[k] < best[0]:
            best = _box_in_frame(pts, np.column_stack([u[k], v[k], basis[:, 2]]))
    _, rot, centre, half = best
    return rot, centre, half


def _min_ball(p: np.ndarray) -> tuple[np.ndarray, float]:
    """Minimum enclosing circle (2D) or sphere (3D) of points: (centre, radius), trimesh's ``minimum_nsphere``.

    The radius is re-measured over every input point, so the ball encloses them against round-off.
    """
    from trimesh.nsphere import minimum_nsphere

    p = np.unique(np.asarray(p, dtype=np.float64), axis=0)
    if len(p) == 1:
        return p[0].copy(), 0.0
    try:
        centre, _ = minimum_nsphere(p)
        centre = np.asarray(centre, dtype=np.float64)
    except Exception:  # degenerate (collinear / flat) input: the box centre, re-measured below
        centre = (p.min(axis=0) + p.max(axis=0)) / 2.0
    return centre, float(np.max(np.linalg.norm(p - centre, axis=1)))


def _fit_along_axis(pts: np.ndarray, axis: np.ndarray):
    """Enclosing cylinder and capsule with the given axis direction.

    Returns two ``(volume, size, centre, rotation)`` tuples (cylinder, capsule).
    """
    rot = _orthonormal_basis(axis)
    local = pts @ rot
    c2, radius = _min_ball(local[:, :2])
    radius = max(radius, 1e-9)
    t = local[:, 2]
    t_lo, t_hi = float(t.min()), float(t.max())
    cyl_centre = rot @ np.array([c2[0], c2[1], (t_lo + t_hi) / 2.0])
    cyl_half = max((t_hi - t_lo) / 2.0, 1e-9)
    cyl = (math.pi * radius**2 * 2.0 * cyl_half, (radius, cyl_half), cyl_centre, rot)

    # capsule of the same radius: each point needs |t - t0| - h <= sqrt(r^2 - d^2)
    d2 = np.sum((local[:, :2] - c2) ** 2, axis=1)
    s = np.sqrt(np.maximum(radius**2 - d2, 0.0))
    upper = float(np.max(t - s))
    lower = float(np.min(t + s))
    t0 = (upper + lower) / 2.0
    cap_half = max((upper - lower) / 2.0, 1e-9)
    cap_centre = rot @ np.array([c2[0], c2[1], t0])
    cap_vol = math.pi * radius**2 * 2.0 * cap_half + 4.0 / 3.0 * math.pi * radius**3
    cap = (cap_vol, (radius, cap_half), cap_centre, rot)
    return cyl, cap


def _canonical_box(rot: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, tuple[float, float, float]]:
    """The same box with its axes relabelled (one of the 24 proper symmetries) to be as close
    to the identity as possible, so that an axis-aligned box comes back with ``quat`` identity."""
    r, perm = closest_to_identity(rot)
    return r, tuple(float(v) for v in np.asarray(half)[perm])


def _rotation_z_to(axis: np.ndarray) -> np.ndarray:
    """The smallest rotation taking +z to ``axis`` (or to ``-axis``, whichever is smaller)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    if a[2] < 0.0:
        a = -a  # a cylinder's axis has no direction
    # one vector pair: scipy returns the rotation of smallest angle
    return Rotation.align_vectors(a[None], [[0.0, 0.0, 1.0]])[0].as_matrix()

