"""Mesh objects (robotmover.scenes.mesh): loading, mass properties, frame, collision fits, errors.

Fixtures are written into tmp_path with trimesh; analytic references are float64 formulas.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from robotmover.scenes.mesh import (  # noqa: E402
    MeshFallbackWarning,
    convex_hull,
    fit_primitive,
    load_mesh_object,
    mesh_object_report,
)
from robotmover.scenes.objects import GraspPoint  # noqa: E402

F32_REL = 1e-6
"""STL and PLY store float32 coordinates: ~6e-8 relative per coordinate, a few times that in volume."""

GRASP = GraspPoint(name="edge", pos=(-0.2, 0.0, 0.5), quat=(0.0, 0.0, 0.0, 1.0), thickness=0.02)
BOX = (0.4, 0.6, 0.8)  # full extents x, y, z [m]


def _write(mesh, tmp_path, name):
    path = tmp_path / name
    mesh.export(path)
    return path


def _box(extents=BOX, offset=(1.5, -2.0, 3.0)):
    m = trimesh.creation.box(extents)
    m.apply_translation(offset)  # off-origin, so the loader's re-centring is exercised
    return m


def _l_shape():
    """Two disjoint-interior boxes touching along a face: a 1 m foot and a 1.2 m post."""
    foot = trimesh.creation.box((1.0, 0.2, 0.2))
    foot.apply_translation((0.5, 0.0, 0.1))
    post = trimesh.creation.box((0.2, 0.2, 1.0))
    post.apply_translation((0.1, 0.0, 0.7))
    return trimesh.util.concatenate([foot, post])


def _load(path, **kw):
    kw.setdefault("density", 500.0)
    return load_mesh_object(path, name="mesh_obj", category="chair", grasp=GRASP, **kw)


def _directed_edges(faces):
    return {(int(a), int(b)) for f in faces for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}


# ---- mass properties --------------------------------------------------------------------------


def test_box_mass_com_inertia_match_analytic(tmp_path):
    """Mass = density x volume, COM at the box centre and the solid-box inertia about it."""
    density = 700.0
    spec = _load(_write(_box(), tmp_path, "box.obj"), density=density)
    a, b, c = BOX
    mass = density * a * b * c  # solid box
    inertia = mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    assert spec.mass == pytest.approx(mass, rel=1e-9)
    # object frame: footprint centre at the origin, floor at z = 0 -> centre at (0, 0, c / 2)
    np.testing.assert_allclose(spec.com, (0.0, 0.0, c / 2.0), atol=1e-9)
    np.testing.assert_allclose(np.asarray(spec.inertia), inertia, rtol=1e-9, atol=1e-12)


def test_mass_argument_sets_the_density(tmp_path):
    """Giving ``mass`` instead of ``density`` scales the inertia by mass / volume."""
    spec = _load(_write(_box(), tmp_path, "box.stl"), density=None, mass=12.0)
    a, b, c = BOX
    assert spec.mass == pytest.approx(12.0, rel=1e-12)
    assert spec.inertia[2][2] == pytest.approx(12.0 / 12.0 * (a * a + b * b), rel=F32_REL)


def test_cylinder_mass_matches_its_prism_volume(tmp_path):
    """A 48-gon prism: mass = density x (n/2 r^2 sin(2 pi / n) h), the polygon's exact volume."""
    r, h, n, density = 0.25, 1.1, 48, 300.0
    spec = _load(_write(trimesh.creation.cylinder(r, h, sections=n), tmp_path, "cyl.ply"), density=density)
    volume = n / 2.0 * r * r * math.sin(2.0 * math.pi / n) * h
    assert spec.mass == pytest.approx(density * volume, rel=F32_REL)
    np.testing.assert_allclose(spec.com, (0.0, 0.0, h / 2.0), atol=1e-6)


@pytest.mark.parametrize("ext", ["obj", "stl", "ply"])
def test_every_supported_format_loads_the_same_object(tmp_path, ext):
    """OBJ, STL (no shared vertices on disk) and PLY give the same mass and a closed hull."""
    spec = _load(_write(_box(), tmp_path, f"box.{ext}"), density=1000.0)
    rel = 1e-9 if ext == "obj" else F32_REL
    assert spec.mass == pytest.approx(1000.0 * np.prod(BOX), rel=rel)
    assert spec.parts[0].shape == "convex"
    assert spec.parts[0].volume == pytest.approx(np.prod(BOX), rel=rel)


def test_inside_out_mesh_is_turned_outward_and_noted(tmp_path):
    """An inverted (inward-wound) closed mesh keeps a positive mass; the repair is in the note."""
    m = _box()
    m.invert()
    spec = _load(_write(m, tmp_path, "inv.obj"), density=100.0)
    assert spec.mass == pytest.approx(100.0 * np.prod(BOX), rel=1e-9)
    assert "inside-out" in spec.note


# ---- object frame -----------------------------------------------------------------------------


def test_object_frame_min_z_zero_and_xy_centred(tmp_path):
    """After scale and re-centring the lowest point is at z = 0 and the x/y bounds are centred."""
    m = _l_shape()
    m.apply_translation((3.0, -1.0, 0.7))
    spec = _load(_write(m, tmp_path, "l.obj"), scale=0.5, collision="convex_hull", max_hull_vertices=None)
    v = spec.parts[0].vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    assert lo[2] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2.0, 0.0, atol=1e-12)
    np.testing.assert_allclose(hi - lo, (0.5, 0.1, 0.6), atol=1e-12)  # 0.5 x the L's 1 x 0.2 x 1.2 m
    assert spec.size_cm == pytest.approx((10.0, 50.0, 60.0))  # width y, depth x, height z


def test_y_up_file_is_rotated_to_z_up(tmp_path):
    """A cylinder standing along +y in a y-up file stands along +z in the object frame."""
    m = trimesh.creation.cylinder(0.1, 1.0, sections=32)
    m.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2.0, [1.0, 0.0, 0.0]))  # z -> y
    spec = _load(_write(m, tmp_path, "yup.obj"), up_axis="y", collision="primitives")
    lo, hi = spec.extents()
    np.testing.assert_allclose(hi - lo, (0.2, 0.2, 1.0), atol=1e-9)
    (part,) = spec.parts
    assert part.shape == "cylinder"
    assert part.pos[2] == pytest.approx(0.5, abs=1e-9)


# ---- collision approximations -----------------------------------------------------------------


def test_convex_hull_part_is_closed_outward_and_contains_the_mesh(tmp_path):
    """The exact hull is a closed outward-wound surface whose volume is at least the mesh's."""
    m = _l_shape()
    spec = _load(_write(m, tmp_path, "l.stl"), max_hull_vertices=None)
    (part,) = spec.parts
    edges = _directed_edges(part.faces)
    assert all((b, a) in edges for a, b in edges)  # closed 2-manifold
    mesh_volume = spec.mass / 500.0  # as loaded (float32 STL), at _load's default density
    assert mesh_volume == pytest.approx(0.08, rel=F32_REL)  # 1 x 0.2 x 0.2 + 0.2 x 0.2 x 1 m^3
    assert part.volume >= mesh_volume * (1.0 - 1e-12)  # the hull also fills the L's concave corner
    # + the triangular prism over the corner: legs 0.8 m (x) by 1.0 m (z), 0.2 m deep
    assert part.volume == pytest.approx(0.08 + 0.5 * 0.8 * 1.0 * 0.2, rel=F32_REL)
    assert len(part.faces) == 2 * len(part.vertices) - 4  # Euler: a triangulated sphere


def test_default_hull_respects_newtons_vertex_budget(tmp_path):
    """A 64-gon cylinder (128 hull vertices) is cut to 64 hull vertices, still closed."""
    spec = _load(_write(trimesh.creation.cylinder(0.3, 1.0, sections=64), tmp_path, "c.obj"))
    (part,) = spec.parts
    assert len(part.vertices) <= 64
    edges = _directed_edges(part.faces)
    assert all((b, a) in edges for a, b in edges)
    assert "convex hull, " in spec.note and "x the mesh volume" in spec.note


def test_l_shape_primitives_fit_two_exact_boxes(tmp_path):
    """Each connected component of the L gets its own box, covering it exactly (ratio 1)."""
    spec = _load(_write(_l_shape(), tmp_path, "l.obj"), collision="primitives")
    assert [p.shape for p in spec.parts] == ["box", "box"]
    for p in spec.parts:
        assert sorted(p.size) == pytest.approx([0.1, 0.1, 0.5], rel=1e-9)  # 0.2 x 0.2 x 1.0 m boxes
    assert sum(p.volume for p in spec.parts) == pytest.approx(0.08, rel=1e-9)
    assert "volume 1.000 x the mesh volume" in spec.note
    lo, hi = spec.extents()
    np.testing.assert_allclose(lo, (-0.5, -0.1, 0.0), atol=1e-9)
    np.testing.assert_allclose(hi, (0.5, 0.1, 1.2), atol=1e-9)


def test_flat_component_gets_a_thin_box_and_says_so(tmp_path):
    """A zero-thickness sheet next to a closed box (allow_open): the sheet's part is a 2 mm thick
    box, the box's part is exact, and both fallbacks are warned about and recorded."""
    sheet = trimesh.Trimesh(vertices=[[2.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 1.0, 0.0], [2.0, 1.0, 0.0]],
                            faces=[[0, 1, 2], [0, 2, 3]], process=False)
    mesh = trimesh.util.concatenate([trimesh.creation.box((1.0, 1.0, 1.0)), sheet])
    with pytest.warns(MeshFallbackWarning) as record:
        spec = _load(_write(mesh, tmp_path, "sheet.obj"), collision="primitives", allow_open=True)
    messages = " | ".join(str(w.message) for w in record)
    assert "convex hull" in messages and "flat" in messages
    shapes = sorted((p.shape, tuple(sorted(round(v, 9) for v in p.size))) for p in spec.parts)
    assert shapes == [("box", (0.001, 0.5, 0.5)), ("box", (0.5, 0.5, 0.5))]
    assert "flat" in spec.note and "not watertight" in spec.note


def test_fit_primitive_recovers_rotated_box_and_cylinder():
    """The smallest enclosing primitive of an arbitrarily rotated box / cylinder is itself."""
    rot = trimesh.transformations.random_rotation_matrix(np.random.default_rng(3).random(3))
    box = trimesh.creation.box((0.3, 0.5, 1.0))
    box.apply_transform(rot)
    fit = fit_primitive(box.vertices)
    assert fit.shape == "box"
    assert sorted(fit.size) == pytest.approx([0.15, 0.25, 0.5], rel=1e-9)
    cyl = trimesh.creation.cylinder(0.2, 1.0, sections=64)
    cyl.apply_transform(rot)
    fit = fit_primitive(cyl.vertices)
    assert fit.shape == "cylinder"
    assert fit.size == pytest.approx((0.2, 0.5), rel=1e-9)
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.4)
    fit = fit_primitive(sphere.vertices)
    assert fit.shape == "sphere" and fit.size[0] == pytest.approx(0.4, rel=1e-9)


def test_convex_hull_encloses_random_points():
    """Every input point lies inside or on the hull; F = 2V - 4; coplanar input is refused."""
    pts = np.random.default_rng(0).normal(size=(500, 3))
    v, f = convex_hull(pts)
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    dist = np.einsum("pfk,fk->pf", pts[:, None, :] - tri[None, :, 0, :], n)
    assert dist.max() <= 1e-12
    assert len(f) == 2 * len(v) - 4
    with pytest.raises(ValueError, match="coplanar"):
        convex_hull(np.c_[pts[:, :2], np.zeros(len(pts))])


# ---- failure modes ----------------------------------------------------------------------------


def test_missing_file_names_the_path(tmp_path):
    path = tmp_path / "nope.obj"
    with pytest.raises(FileNotFoundError, match="nope.obj"):
        _load(path)


def test_unsupported_extension_lists_the_supported_ones(tmp_path):
    path = tmp_path / "box.glb"
    path.write_bytes(b"glTF")
    with pytest.raises(ValueError, match=r"\.obj, \.stl, \.ply"):
        _load(path)


def test_empty_file_is_refused(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("")
    with pytest.raises(ValueError, match="empty"):
        _load(path)


def test_flat_mesh_is_refused(tmp_path):
    """A closed but zero-volume surface (a quad and its back side) has no mass."""
    path = tmp_path / "flat.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\nf 1 3 2\nf 1 4 3\n")
    with pytest.raises(ValueError, match="flat|no volume"):
        _load(path)


def test_non_finite_vertices_are_refused(tmp_path):
    """trimesh would silently drop a NaN vertex; the loader refuses it instead."""
    path = tmp_path / "nan.obj"
    path.write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n")
    with pytest.raises(ValueError, match="not finite"):
        _load(path)


def _open_box(tmp_path):
    m = trimesh.creation.box((1.0, 1.0, 1.0))
    m.update_faces(np.arange(len(m.faces)) != 0)  # remove one triangle: a hole
    return _write(m, tmp_path, "open.ply")


def test_open_mesh_is_refused_with_the_way_out(tmp_path):
    with pytest.raises(ValueError, match=r"not watertight.*allow_open=True"):
        _load(_open_box(tmp_path))


def test_open_mesh_fallback_warns_and_is_recorded(tmp_path):
    """allow_open=True takes the hull's mass properties, says so, and never yields zero mass."""
    with pytest.warns(MeshFallbackWarning, match="convex hull"):
        spec = _load(_open_box(tmp_path), density=250.0, allow_open=True)
    assert spec.mass == pytest.approx(250.0 * 1.0, rel=1e-9)  # hull of the open unit box: the box
    assert "not watertight" in spec.note and "convex hull" in spec.note
    np.testing.assert_allclose(spec.com, (0.0, 0.0, 0.5), atol=1e-9)


def test_density_and_mass_are_exclusive(tmp_path):
    path = _write(_box(), tmp_path, "box.obj")
    with pytest.raises(ValueError, match="exactly one"):
        _load(path, density=100.0, mass=3.0)
    with pytest.raises(ValueError, match="exactly one"):
        _load(path, density=None)


def test_report_summarises_the_object(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean closed mesh must not warn
        spec = _load(_write(_l_shape(), tmp_path, "l.obj"), collision="primitives")
    text = mesh_object_report(spec)
    assert "mesh_obj" in text and "part_0_box" in text and "principal inertia" in text
