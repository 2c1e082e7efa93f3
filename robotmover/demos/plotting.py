"""Figures of demonstration sets (matplotlib, Agg canvas; no display or pyplot state needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robotmover.geometry import quat_rotate, rotate_z
from robotmover.demos.processing import ARM_NAMES, ReferenceBank

__all__ = ["plot_bank"]

_SEGMENT_COLORS = ("#444444", "#d62728", "#ff7f0e", "#2ca02c", "#1f77b4")  # root-hand ... shoulder-pelvis


def _object_spec(name: str):
    from robotmover.scenes.objects import get_object

    try:
        return get_object(name)
    except KeyError:
        return None


def _footprint(spec) -> np.ndarray:
    lo, hi = spec.extents()
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]], [lo[0], lo[1]]])


def plot_bank(bank: ReferenceBank, out, *, clips: int = 6, side_clip: int = 0, snapshot_every: float = 2.0,
              title: str | None = None) -> Path:
    """Save an overview figure of a reference bank.

    Panels: top-down object paths with chain snapshots and footprints for the first ``clips``
    clips; the side view (object-plane frame, x-z) of clip ``side_clip``'s chain at several
    times; that clip's target velocity over time; and the (vx, yaw rate) coverage of all clips.

    Args:
        bank: the reference bank.
        out: output image path (format from the suffix, e.g. ``.png``, ``.pdf``).
        clips: number of clips in the top-down panel.
        side_clip: clip shown in the side view and the velocity panel.
        snapshot_every: time between chain snapshots [s].
        title: figure title (default: the bank summary).

    Returns:
        The path written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not 0 <= side_clip < bank.num_clips:
        raise ValueError(f"side_clip {side_clip} out of range: the bank has {bank.num_clips} clips")
    fig = Figure(figsize=(14, 10), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2)
    step = max(1, int(round(snapshot_every / bank.dt)))
    palette = [f"C{i % 10}" for i in range(max(clips, 1))]

    ax = axes[0, 0]
    for c in range(min(clips, bank.num_clips)):
        d = bank.clip(c)
        spec = _object_spec(bank.clip_object_names[c])
        color = palette[c]
        ax.plot(d["obj_pos"][:, 0], d["obj_pos"][:, 1], "-", color=color, lw=1.5, label=bank.clip_names[c])
        ax.plot(d["pelvis_pos"][:, 0], d["pelvis_pos"][:, 1], ":", color=color, lw=0.8)
        for t in range(0, len(d["obj_pos"]), step):
            nodes = d["chain_nodes"][t]
            ax.plot(nodes[:, 0], nodes[:, 1], "-", color="k", lw=0.6, alpha=0.6)
            ax.plot(nodes[1, 0], nodes[1, 1], "o", color=color, ms=2.5)
            if spec is not None:
                fp = rotate_z(_footprint(spec), float(d["obj_heading"][t])) + d["obj_pos"][t, :2]
                ax.plot(fp[:, 0], fp[:, 1], "-", color=color, lw=0.5, alpha=0.7)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("top view: object root (solid), pelvis (dotted), chains every "
                 f"{step * bank.dt:g} s")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)

    ax = axes[0, 1]
    d = bank.clip(side_clip)
    spec = _object_spec(bank.clip_object_names[side_clip])
    n = len(d["obj_pos"])
    times = np.linspace(0, n - 1, 5).astype(int)
    for j, t in enumerate(times):
        origin = np.array([d["obj_pos"][t, 0], d["obj_pos"][t, 1], 0.0])
        local = rotate_z(d["chain_nodes"][t] - origin, -float(d["obj_heading"][t]))
        for i in range(local.shape[0] - 1):
            ax.plot(local[i:i + 2, 0], local[i:i + 2, 2], "-", color=_SEGMENT_COLORS[i], lw=1.5,
                    alpha=0.35 + 0.65 * (j + 1) / len(times))
        ax.plot(local[:, 0], local[:, 2], "k.", ms=3)
        if spec is not None and j == 0:
            q = d["obj_quat"][t]
            for part in spec.parts:
                pts = quat_rotate(np.broadcast_to(q, (8, 4)), part.corners()) + d["obj_pos"][t] - origin
                pts = rotate_z(pts, -float(d["obj_heading"][t]))
                ax.fill(*_hull_xz(pts), color="0.8", alpha=0.6, lw=0)
    for i, name in enumerate(("root-hand", "hand-wrist", "wrist-elbow", "elbow-shoulder", "shoulder-pelvis")):
        ax.plot([], [], "-", color=_SEGMENT_COLORS[i], label=name)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x, object-plane frame [m]")
    ax.set_ylabel("z [m]")
    arm = ARM_NAMES[int(bank.active_arm[side_clip])]
    arm = "both arms aggregated" if arm == "both" else f"{arm} arm"
    ax.set_title(f"side view of {bank.clip_names[side_clip]} ({arm}), 5 snapshots")
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)

    ax = axes[1, 0]
    t = np.arange(n) * bank.dt
    tv = d["target_vel"]
    ax.plot(t, tv[:, 0], label="vx [m/s]")
    ax.plot(t, tv[:, 1], label="vy [m/s]")
    ax.plot(t, tv[:, 2], label="yaw rate [rad/s]")
    ax.set_xlabel("time [s]")
    ax.set_title(f"target velocity of {bank.clip_names[side_clip]} (contact {100.0 * float(d['contact'].mean()):.0f}%)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)

    ax = axes[1, 1]
    tv = bank.target_vel
    speed = np.linalg.norm(tv[:, :2], axis=1)
    sc = ax.scatter(tv[:, 0], tv[:, 2], c=tv[:, 1], s=2, cmap="coolwarm", vmin=-0.6, vmax=0.6)
    fig.colorbar(sc, ax=ax, label="vy [m/s]")
    ax.set_xlabel("vx [m/s]")
    ax.set_ylabel("yaw rate [rad/s]")
    ax.set_title(f"coverage: {bank.num_clips} clips, max speed {speed.max():.2f} m/s, "
                 f"max |yaw rate| {np.abs(tv[:, 2]).max():.2f} rad/s")
    ax.grid(alpha=0.3)

    fig.suptitle(title or bank.summary())
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    return out


def _hull_xz(pts: np.ndarray):
    """Convex hull (x, z) of points [N, 3] as two coordinate arrays, counter-clockwise (Qhull)."""
    from scipy.spatial import ConvexHull, QhullError

    p = np.unique(np.round(pts[:, [0, 2]], 9), axis=0)
    if len(p) < 3:
        return p[:, 0], p[:, 1]
    try:
        hull = p[ConvexHull(p).vertices]
    except QhullError:  # all on one line: its two ends (np.unique sorted them)
        hull = p[[0, -1]]
    return hull[:, 0], hull[:, 1]
