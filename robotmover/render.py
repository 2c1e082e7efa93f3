"""Offscreen rendering of rollouts: MuJoCo's renderer on the solver's own MuJoCo model.

:class:`RolloutRenderer` draws one or a few worlds of a :class:`~robotmover.env.MoveEnv` into
RGB frames: the robot and the object as MuJoCo sees them, and as overlays the two Interaction
Chains (``human``, the reference aligned onto the world, red; ``robot``, blue, drawn only while
the gripper holds the object), the reference object's pose as a translucent box, a floor grid
that moves under the following camera, and a text line (time, clip, world). :class:`VideoWriter`
writes the frames as mp4 (imageio + imageio-ffmpeg, H.264) or gif (imageio's Pillow plugin).

Why MuJoCo's renderer and not Newton's viewer: the solver already holds a compiled
``mujoco.MjModel`` of one world (``SolverMuJoCo.mj_model``), so the picture is exactly the
geometry that collides; MuJoCo renders headless through EGL (GPU, or Mesa's llvmpipe on a
CPU-only machine) or OSMesa with nothing beyond ``mujoco`` and PyOpenGL, which are already
dependencies; and its scene accepts extra geoms (capsule connectors, spheres, lines) and text,
which is all the chains need. Newton's ``ViewerGL`` needs pyglet and a display (or its own EGL
set-up) and is the live viewer (:mod:`robotmover.viewer`), not the video path.

Body poses come from the environment's Newton state (``state0.body_q``, the state the policy
sees, reset worlds included), mapped onto MuJoCo bodies through the solver's
``mjc_body_to_newton``; geom poses are composed here, so no MuJoCo kinematics is run and the
solver's own ``MjData`` is never touched.

The OpenGL backend: ``MUJOCO_GL`` when it is set (``egl``, ``osmesa``, ``glfw``), else the
first of EGL and OSMesa that can make a context. :func:`gl_backend` says which one works, or
why none does.
"""

from __future__ import annotations

import copy
import functools
import math
import os
import pathlib
from collections.abc import Sequence

import numpy as np

from robotmover.geometry import quat_to_matrix

__all__ = ["HUMAN_COLOR", "ROBOT_COLOR", "RenderUnavailable", "RolloutRenderer", "VideoWriter", "gl_backend",
           "tile_frames"]

HUMAN_COLOR = (0.90, 0.10, 0.10, 1.0)
"""Human (reference) Interaction Chain, RGBA; the same red as the USD rollout's ``human`` curve."""
ROBOT_COLOR = (0.10, 0.40, 0.95, 1.0)
ROBOT_COLORS = (ROBOT_COLOR, (0.10, 0.75, 0.25, 1.0))
"""Robot chains by robot slot: blue, then green (the second robot of a collaborating pair)."""
HUMAN_ARM_COLORS = ((0.95, 0.50, 0.40, 1.0), (0.60, 0.05, 0.30, 1.0))
"""A two-arm set's left and right human chains: light and dark red."""
"""Robot Interaction Chain, RGBA; the USD rollout's ``robot`` blue."""
_REFERENCE_BOX = (0.90, 0.10, 0.10, 0.18)
_ROBOT_RGBA = (0.92, 0.76, 0.12, 0.55)  # see-through: the robot chain runs inside its links
_OBJECT_RGBA = (0.60, 0.40, 0.24, 1.0)
_GROUND_RGBA = (0.82, 0.83, 0.85, 1.0)
_GRID_RGBA = (0.55, 0.56, 0.60, 1.0)
_BACKENDS = ("egl", "osmesa")


class RenderUnavailable(RuntimeError):
    """No OpenGL backend can make an offscreen context on this machine (the message says why)."""


# ------------------------------------------------------------------------------------ GL backend
def _context_class(name: str):
    if name == "egl":
        from mujoco.egl import GLContext
    elif name == "osmesa":
        from mujoco.osmesa import GLContext
    elif name == "glfw":
        from mujoco.glfw import GLContext
    else:
        raise RenderUnavailable(f"MUJOCO_GL={name!r} is not an offscreen backend robotmover knows (egl, osmesa, glfw)")
    return GLContext


@functools.cache
def _probe() -> tuple[str | None, str]:
    """(backend, reason): the first backend that makes a 1x1 context, or None and what each said."""
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    names = (wanted,) if wanted else _BACKENDS
    errors = []
    for name in names:
        # PyOpenGL fixes its platform on first import; EGL and OSMesa each need their own
        if os.environ.get("PYOPENGL_PLATFORM", name) != name and name in _BACKENDS:
            errors.append(f"{name}: PYOPENGL_PLATFORM is {os.environ['PYOPENGL_PLATFORM']!r}")
            continue
        try:
            ctx = _context_class(name)(1, 1)
            ctx.make_current()
            ctx.free()
            return name, ""
        except Exception as e:  # ImportError, OSError (library missing), GL errors
            errors.append(f"{name}: {type(e).__name__}: {e}".strip())
            if name in _BACKENDS:
                os.environ.pop("PYOPENGL_PLATFORM", None)  # let the next backend choose its own
    hint = ("install Mesa's EGL (Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) or OSMesa "
            "(libosmesa6), or set MUJOCO_GL")
    return None, "no offscreen OpenGL backend works here (" + "; ".join(errors) + f"); {hint}"


def gl_backend() -> tuple[str | None, str]:
    """The offscreen OpenGL backend MuJoCo renders with here: ``(name, "")`` or ``(None, reason)``."""
    return _probe()


# ------------------------------------------------------------------------------------ geometry
def tile_frames(frames: Sequence[np.ndarray], columns: int | None = None) -> np.ndarray:
    """Frames of equal size [H, W, 3] side by side in a grid (``columns`` default: up to 2)."""
    n = len(frames)
    cols = columns or min(n, 2)
    rows = math.ceil(n / cols)
    h, w, c = frames[0].shape
    out = np.zeros((rows * h, cols * w, c), dtype=frames[0].dtype)
    for i, f in enumerate(frames):
        r, k = divmod(i, cols)
        out[r * h:(r + 1) * h, k * w:(k + 1) * w] = f
    return out


# ------------------------------------------------------------------------------------ renderer
class RolloutRenderer:
    """Offscreen frames of ``worlds`` of a :class:`~robotmover.env.MoveEnv`, chains drawn as overlays.

    Args:
        env: The environment (any device); read, never written.
        worlds: World indices to draw; several are tiled in a grid (2 columns).
        width, height: Size of one world's picture [px] (even, for H.264).
        distance: Camera distance from the point it follows [m].
        azimuth, elevation: Camera direction [deg] (MuJoCo's free camera convention); the
            azimuth is relative to the object's heading, so the default 80 deg looks at robot and
            object from the side, the robot on the left.
        show_reference: Draw the human chain and the reference object box (off when a target
            velocity, not a clip, drives the policy: then there is no reference to show).

    Raises:
        RenderUnavailable: No offscreen OpenGL backend works here.
    """

    def __init__(self, env, *, worlds: Sequence[int] = (0,), width: int = 640, height: int = 480,
                 distance: float = 3.6, azimuth: float = 80.0, elevation: float = -25.0,
                 show_reference: bool = True):
        import mujoco

        worlds = [int(w) for w in worlds]
        if not worlds or any(w < 0 or w >= env.num_envs for w in worlds):
            raise ValueError(f"worlds must be indices in [0, {env.num_envs}), got {worlds}")
        if width < 16 or height < 16 or width % 2 or height % 2:
            raise ValueError(f"frame size must be even and at least 16 px, got {width}x{height}")
        backend, reason = gl_backend()
        if backend is None:
            raise RenderUnavailable(reason)
        self.backend = backend
        self.env = env
        self.worlds = worlds
        self.width, self.height = width, height
        self.show_reference = show_reference
        self.cols = min(len(worlds), 2)
        self.rows = math.ceil(len(worlds) / self.cols)
        solver = env.solver
        self.model = m = copy.deepcopy(solver.mj_model)  # our own: visual settings change below
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, width * self.cols)
        m.vis.global_.offheight = max(m.vis.global_.offheight, height * self.rows)
        m.vis.headlight.ambient[:] = (0.45, 0.45, 0.45)
        m.vis.headlight.diffuse[:] = (0.55, 0.55, 0.55)
        m.vis.headlight.specular[:] = (0.1, 0.1, 0.1)
        m.vis.quality.shadowsize = 0
        self._body_map = solver.mjc_body_to_newton.numpy()  # [nworld, nbody] global Newton body, -1: world
        self._color_geoms(env)
        self.data = mujoco.MjData(m)
        self.scene = mujoco.MjvScene(m, maxgeom=m.ngeom + 400)
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.elevation = distance, elevation
        self.azimuth = azimuth
        self.perturb = mujoco.MjvPerturb()
        self._gl = _context_class(backend)(width * self.cols, height * self.rows)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
        self._pixels = np.empty((height * self.rows, width * self.cols, 3), dtype=np.uint8)
        lo, hi = env.object_spec.extents()
        self._object_half = 0.5 * (np.asarray(hi, float) - np.asarray(lo, float))
        self._object_center = 0.5 * (np.asarray(hi, float) + np.asarray(lo, float))
        B = env.index.body_count
        self._B = B
        self._object_body = env.index.object.body
        self._root_body = env.index.robots[0].root_body  # the camera follows robot 0 (and the object)
        self._mujoco = mujoco

    def _color_geoms(self, env) -> None:
        """Robot yellow, object wood, ground light grey (Newton's converter colours every geom alike)."""
        import mujoco as mj

        m = self.model
        body_to_newton = self._body_map[0]
        obj = env.index.object.body
        obj_bodies = {obj, *getattr(env.index.object, "bodies", ())}
        for g in range(m.ngeom):
            b = int(m.geom_bodyid[g])
            nb = int(body_to_newton[b])
            if nb < 0:
                m.geom_rgba[g] = _GROUND_RGBA
                if m.geom_type[g] == mj.mjtGeom.mjGEOM_PLANE:
                    m.geom_size[g, :2] = 100.0  # drawn to the horizon, not to Newton's 5 m
            elif nb in obj_bodies:
                m.geom_rgba[g] = _OBJECT_RGBA
            else:
                m.geom_rgba[g] = _ROBOT_RGBA
            m.geom_matid[g] = -1

    # -------------------------------------------------------------------------------- state
    def _read(self, world: int) -> dict:
        """Host copies of what one world's frame shows (only that world's slices are read)."""
        env, B, w = self.env, self._B, world

        def host(a):  # slice on the device first: a training env has thousands of worlds
            return np.array(a.numpy(), dtype=np.float64)

        chains, ref, ep = env.chain.chains, env.reference.frame, env.episode.ep
        robots = []
        for k in range(getattr(env, "robot_count", 1)):  # every robot of the world (one, or two collaborating)
            n = int(chains.node_count[w:w + 1, k].numpy()[0])
            robots.append(host(chains.nodes[w, k])[:n])
        out = {}
        if getattr(env, "two_arm", False):  # both arms' human chains of a two-arm set
            clip, frame = ep.clip[w:w + 1].numpy(), ep.frame[w:w + 1].numpy()
            out["ref_arm_nodes"] = env._reference_arm_nodes(clip, frame, world=w)[0]
        return {
            **out,
            "robots_nodes": robots,
            "body_q": host(env.state0.body_q[w * B:(w + 1) * B]),
            "robot_nodes": robots[0],
            "ref_nodes": host(ref.nodes[w]),
            "ref_obj_pos": host(ref.obj_pos[w:w + 1])[0],
            "ref_obj_quat": host(ref.obj_quat[w:w + 1])[0],
            "clip": int(ep.clip[w:w + 1].numpy()[0]),
            "step": int(ep.length[w:w + 1].numpy()[0]),
        }

    def _pose_geoms(self, world: int, body_q: np.ndarray) -> None:
        """Body and geom poses of MuJoCo's data from one world's Newton body poses [body_count, 7]."""
        m, d = self.model, self.data
        nb = self._body_map[world]
        local = np.where(nb >= 0, nb - world * self._B, -1)
        xpos = np.zeros((m.nbody, 3))
        xmat = np.tile(np.eye(3), (m.nbody, 1, 1))
        moving = local >= 0
        xpos[moving] = body_q[local[moving], :3]
        xmat[moving] = quat_to_matrix(body_q[local[moving], 3:7])
        d.xpos[:] = xpos
        d.xmat[:] = xmat.reshape(m.nbody, 9)
        gb = m.geom_bodyid
        gm = quat_to_matrix(np.roll(m.geom_quat, -1, axis=-1))  # MuJoCo: (w, x, y, z)
        d.geom_xpos[:] = xpos[gb] + np.einsum("gij,gj->gi", xmat[gb], m.geom_pos)
        d.geom_xmat[:] = np.einsum("gij,gjk->gik", xmat[gb], gm).reshape(m.ngeom, 9)

    # -------------------------------------------------------------------------------- overlays
    def _add_geom(self, kind, size, pos, mat, rgba):
        mj, scn = self._mujoco, self.scene
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        mj.mjv_initGeom(g, kind, np.asarray(size, np.float64), np.asarray(pos, np.float64),
                        np.asarray(mat, np.float64).reshape(9), np.asarray(rgba, np.float32))
        g.category = mj.mjtCatBit.mjCAT_DECOR
        scn.ngeom += 1
        return g

    def _add_chain(self, nodes: np.ndarray, rgba, radius: float = 0.018) -> None:
        mj = self._mujoco
        for p in nodes:
            self._add_geom(mj.mjtGeom.mjGEOM_SPHERE, (2.0 * radius, 0, 0), p, np.eye(3), rgba)
        for a, b in zip(nodes[:-1], nodes[1:]):
            if np.linalg.norm(b - a) < 1e-6:
                continue
            g = self._add_geom(mj.mjtGeom.mjGEOM_CAPSULE, (radius, 0, 0), np.zeros(3), np.eye(3), rgba)
            if g is not None:
                mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, radius, np.asarray(a, np.float64),
                                 np.asarray(b, np.float64))

    def _add_grid(self, center: np.ndarray, half: float = 5.0, step: float = 0.5) -> None:
        """Floor grid lines (thin capsules half in the floor; line geoms are hidden by the plane)."""
        mj = self._mujoco
        c = np.floor(center[:2] / step) * step
        for t in np.arange(-half, half + 1e-9, step):
            for a, b in (((c[0] + t, c[1] - half, 0.0), (c[0] + t, c[1] + half, 0.0)),
                         ((c[0] - half, c[1] + t, 0.0), (c[0] + half, c[1] + t, 0.0))):
                g = self._add_geom(mj.mjtGeom.mjGEOM_CAPSULE, (0.004, 0, 0), np.zeros(3), np.eye(3), _GRID_RGBA)
                if g is not None:
                    mj.mjv_connector(g, mj.mjtGeom.mjGEOM_CAPSULE, 0.004, np.asarray(a, float), np.asarray(b, float))

    # -------------------------------------------------------------------------------- frames
    def render(self, *, text: str | None = None) -> np.ndarray:
        """One RGB frame [rows * height, cols * width, 3] uint8 of the current state."""
        mj = self._mujoco
        self._gl.make_current()
        names = self.env.bank.clip_names
        for i, world in enumerate(self.worlds):
            s = self._read(world)
            self._pose_geoms(world, s["body_q"])
            obj_p = s["body_q"][self._object_body, :3]
            base_p = s["body_q"][self._root_body, :3]
            look = 0.5 * (obj_p + base_p)
            self.camera.lookat[:] = (look[0], look[1], 0.45)
            qx, qy, qz, qw = s["body_q"][self._object_body, 3:7]
            heading = math.degrees(math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz)))
            self.camera.azimuth = heading + self.azimuth
            mj.mjv_updateScene(self.model, self.data, self.option, self.perturb, self.camera,
                               mj.mjtCatBit.mjCAT_ALL.value, self.scene)
            self._add_grid(look)
            if self.show_reference:
                R = quat_to_matrix(s["ref_obj_quat"])
                center = s["ref_obj_pos"] + R @ self._object_center
                self._add_geom(mj.mjtGeom.mjGEOM_BOX, self._object_half, center, R, _REFERENCE_BOX)
                if len(s["robots_nodes"]) == 1:  # two robots imitate the arms' chains, not the bank's
                    self._add_chain(s["ref_nodes"], HUMAN_COLOR)
                for k, nodes in enumerate(s.get("ref_arm_nodes", ())):
                    self._add_chain(nodes, HUMAN_ARM_COLORS[k])
            for k, nodes in enumerate(s["robots_nodes"]):
                if len(nodes) >= 2:
                    self._add_chain(nodes, ROBOT_COLORS[k % len(ROBOT_COLORS)])
            r, k = divmod(i, self.cols)
            # OpenGL's origin is bottom-left; row 0 of the tiling is the top
            rect = mj.MjrRect(k * self.width, (self.rows - 1 - r) * self.height, self.width, self.height)
            mj.mjr_render(rect, self.scene, self._ctx)
            line = text if text is not None else (
                f"t {s['step'] * self.env.dt:5.2f} s   clip {names[s['clip']]}   world {world}")
            if len(s["robots_nodes"]) > 1:
                legend = "blue / green: robot chains" + (
                    "   light / dark red: left / right arm chains, reference" if self.show_reference else "")
            else:
                legend = "blue: robot chain" + ("   red: human chain, reference" if self.show_reference else "")
            mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL.value, mj.mjtGridPos.mjGRID_TOPLEFT.value, rect, line, "",
                           self._ctx)
            mj.mjr_overlay(mj.mjtFont.mjFONT_NORMAL.value, mj.mjtGridPos.mjGRID_BOTTOMLEFT.value, rect, legend, "",
                           self._ctx)
        full = mj.MjrRect(0, 0, self.width * self.cols, self.height * self.rows)
        mj.mjr_readPixels(self._pixels, None, full, self._ctx)
        return np.flipud(self._pixels).copy()

    def close(self) -> None:
        if getattr(self, "_ctx", None) is not None:
            self._gl.make_current()
            self._ctx.free()
            self._ctx = None
        if getattr(self, "_gl", None) is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> RolloutRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # at interpreter exit the GL libraries may be gone already
            pass


# ------------------------------------------------------------------------------------ video files
class VideoWriter:
    """Frames to ``.mp4`` (H.264 through imageio-ffmpeg, streamed) or ``.gif`` (Pillow, at the end).

    Args:
        path: Output file; its suffix picks the format.
        fps: Frames per second (the control rate, 20 Hz, plays in real time).
    """

    FORMATS = (".mp4", ".gif")

    def __init__(self, path, fps: float):
        self.path = pathlib.Path(path)
        self.fps = float(fps)
        self.kind = self.path.suffix.lower()
        if self.kind not in self.FORMATS:
            raise ValueError(f"video file {self.path} must end in .mp4 or .gif")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.frames = 0
        self._gif: list[np.ndarray] = []
        self._mp4 = None

    def add(self, frame: np.ndarray) -> None:
        if self.kind == ".gif":
            self._gif.append(np.asarray(frame))
        else:
            if self._mp4 is None:
                import imageio.v2 as imageio

                self._mp4 = imageio.get_writer(self.path, format="FFMPEG", mode="I", fps=self.fps, codec="libx264",
                                               pixelformat="yuv420p", macro_block_size=2, quality=7)
            self._mp4.append_data(np.asarray(frame))
        self.frames += 1

    def close(self) -> pathlib.Path:
        if self.frames == 0:
            raise ValueError(f"no frames to write to {self.path}")
        if self.kind == ".gif":
            import imageio.v3 as iio

            iio.imwrite(self.path, np.stack(self._gif), extension=".gif", duration=1000.0 / self.fps, loop=0)
            self._gif = []
        elif self._mp4 is not None:
            self._mp4.close()
            self._mp4 = None
        return self.path
