"""From raw demonstrations to the reference bank the environment uploads to the GPU once.

Per clip (:func:`process_demo`):

1. resample to the 20 Hz control rate (linear interpolation of positions, slerp of
   orientations, nearest frame for contact flags);
2. object velocities by central differences: world linear and angular velocity and the target
   velocity ``(vx, vy, yaw_rate)`` - the root's planar velocity in the object-plane frame plus
   the heading rate;
3. the human Interaction Chain of the dominant arm: object root -> hand -> wrist -> elbow ->
   shoulder -> pelvis (6 nodes, 5 segments), with unit segment directions in the object-plane
   frame; for two-arm clips both chains and their node-wise midpoint (paper eq. two_arms);
4. baseline references: active hand position, pelvis position and heading, the five
   Interaction-Graph agent keypoints and the body scale ``ig_scale``.

:func:`build_reference_bank` concatenates processed clips of one category into a
:class:`ReferenceBank` of float32, C-contiguous arrays (time-major, clips back to back).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from robotmover.demos.data import ARM_KEYPOINTS, KEYPOINT_INDEX, Demonstration
from robotmover.geometry import (
    angular_velocity,
    central_difference,
    chain_dirs_from_nodes,
    object_plane_frame,
    quat_continuous,
    quat_from_yaw,
    quat_slerp,
    rotate_z,
    to_object_plane,
    wrap_angle,
)

__all__ = [
    "ARM_BOTH",
    "ARM_LEFT",
    "ARM_NAMES",
    "ARM_RIGHT",
    "BANK_CLIP_FIELDS",
    "BANK_FRAME_FIELDS",
    "CHAIN_NODES",
    "CONTROL_DT",
    "IG_KEYPOINTS",
    "ProcessedClip",
    "ReferenceBank",
    "SYMMETRY_TOL",
    "TWO_ARM_CHOICES",
    "TWO_ARM_NONE",
    "TWO_ARM_STYLES",
    "aggregate_chains",
    "classify_two_arm",
    "arm_chain_nodes",
    "build_reference_bank",
    "contact_fractions",
    "dominant_arm",
    "process_demo",
    "regrasp_bank",
    "regrasp_clips",
    "resample_demo",
]

CONTROL_DT = 0.05
"""Policy period [s] (20 Hz); the bank's frame spacing."""

CHAIN_NODES: tuple[str, ...] = ("object_root", "hand", "wrist", "elbow", "shoulder", "pelvis")
"""Nodes of a human Interaction Chain, object side first."""

IG_KEYPOINTS: tuple[str, ...] = ("pelvis", "shoulder", "elbow", "hand", "feet_mid")
"""Interaction-Graph agent keypoints (active arm; ``feet_mid`` = midpoint of the two feet)."""

TWO_ARM_CHOICES: tuple[str, ...] = ("aggregate", "left", "right")
"""How a two-arm clip gives its single bank chain: node-wise midpoint, or one arm's chain."""

TWO_ARM_STYLES: tuple[str, ...] = ("none", "symmetric", "asymmetric")
"""``two_arm_style`` codes of a clip: 0 one-arm clip, 1 symmetric (the hands mirror each other
about the object's x axis), 2 asymmetric (each arm has its own role)."""
TWO_ARM_NONE = 0

SYMMETRY_TOL = 0.04
"""Largest median distance [m] between the left hand and the mirrored right hand (object frame,
frames with both hands in contact) of a clip classified symmetric. Synthetic symmetric clips
mirror exactly (0 m); asymmetric ones differ by at least 0.05 m (one hand 5-15 cm further along
the object or on another edge)."""

ARM_LEFT, ARM_RIGHT, ARM_BOTH = 0, 1, 2
ARM_NAMES: tuple[str, ...] = ("left", "right", "both")
"""``active_arm`` codes: 0 left, 1 right, 2 both arms aggregated."""


# ------------------------------------------------------------------------------------------
# resampling


def resample_demo(demo: Demonstration, rate_hz: float) -> Demonstration:
    """The demonstration resampled at ``rate_hz`` over its duration, starting at its first frame.

    Positions (object root, keypoints) are linearly interpolated, orientations slerped, the
    pelvis heading interpolated on its unwrapped track, contact flags taken from the nearest
    native frame. The new clip has ``floor(duration * rate_hz) + 1`` frames (its last frame
    falls at or before the original's last; the few ms after it are dropped).

    Raises:
        ValueError: if the clip is shorter than one new frame period.
    """
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    n = int(np.floor(demo.duration * rate_hz + 1e-6)) + 1
    if n < 2:
        raise ValueError(f"demo {demo.name!r} lasts {demo.duration:.3f} s, too short to resample at {rate_hz:g} Hz "
                         f"(needs at least {1.0 / rate_hz:.3f} s)")
    if abs(rate_hz - demo.fps) < 1e-9:
        return demo
    src = np.arange(n) / rate_hz * demo.fps  # fractional source frame of each new frame
    i0 = np.clip(np.floor(src).astype(int), 0, demo.num_frames - 2)
    frac = np.clip(src - i0, 0.0, 1.0)

    def lerp(a: np.ndarray) -> np.ndarray:
        f = frac.reshape((-1,) + (1,) * (a.ndim - 1))
        return a[i0] * (1.0 - f) + a[i0 + 1] * f

    nearest = np.clip(np.rint(src).astype(int), 0, demo.num_frames - 1)
    heading = np.unwrap(demo.pelvis_heading)
    meta = dict(demo.meta)
    meta.setdefault("native_fps", demo.fps)
    return dataclasses.replace(
        demo,
        fps=float(rate_hz),
        obj_pos=lerp(demo.obj_pos),
        obj_quat=quat_slerp(demo.obj_quat[i0], demo.obj_quat[i0 + 1], frac),
        keypoints=lerp(demo.keypoints),
        contact=demo.contact[nearest],
        pelvis_heading=wrap_angle(lerp(heading)),
        meta=meta,
    )


# ------------------------------------------------------------------------------------------
# chains


def contact_fractions(demo: Demonstration) -> np.ndarray:
    """Fraction of frames each hand is in contact, (left, right), shape [2]."""
    return demo.contact.mean(axis=0)


def dominant_arm(demo: Demonstration, *, two_arm_ratio: float = 0.5, min_fraction: float = 0.2) -> str:
    """Which arm carries the interaction: 'left', 'right' or 'both'.

    A clip is two-armed when both hands are in contact for at least ``min_fraction`` of the
    frames and the less-used hand for at least ``two_arm_ratio`` times as many frames as the
    other. Otherwise the hand with more contact frames wins; without any contact (or a tie),
    the hand nearer the object root on average.
    """
    c = contact_fractions(demo)
    lo, hi = float(c.min()), float(c.max())
    if lo >= min_fraction and lo >= two_arm_ratio * hi:
        return "both"
    if c[0] != c[1]:
        return "left" if c[0] > c[1] else "right"
    d = [np.linalg.norm(demo.keypoints[:, ARM_KEYPOINTS[arm][0]] - demo.obj_pos, axis=-1).mean()
         for arm in ("left", "right")]
    return "left" if d[0] <= d[1] else "right"


def arm_chain_nodes(obj_pos: np.ndarray, keypoints: np.ndarray, arm: str) -> np.ndarray:
    """One arm's chain nodes (``CHAIN_NODES`` order), world frame [m], shape [T, 6, 3].

    Args:
        obj_pos: object root positions [m], shape [T, 3].
        keypoints: human keypoints in ``KEYPOINTS`` order, shape [T, 11, 3].
        arm: 'left' or 'right'.
    """
    hand, wrist, elbow, shoulder = ARM_KEYPOINTS[arm]
    kp = np.asarray(keypoints, dtype=np.float64)
    return np.stack([np.asarray(obj_pos, dtype=np.float64), kp[:, hand], kp[:, wrist], kp[:, elbow], kp[:, shoulder],
                     kp[:, KEYPOINT_INDEX["pelvis"]]], axis=1)


def aggregate_chains(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Node-wise midpoint of two chains (paper eq. two_arms), shape [..., K, 3].

    Both chains start at the object root and end at the pelvis, so the aggregate keeps them.
    """
    return 0.5 * (np.asarray(left, dtype=np.float64) + np.asarray(right, dtype=np.float64))


def classify_two_arm(arm_chain_nodes, obj_quat, arm_contact, *, dominant: str | None = None,
                     label: str | None = None) -> int:
    """The ``TWO_ARM_STYLES`` code of one clip.

    A stored label (a synthetic clip's ``meta["two_arm_style"]``) wins; a clip whose dominant arm
    is not 'both' is a one-arm clip (0); otherwise the clip is symmetric when, over the frames with
    both hands in contact, the median distance between the left hand and the right hand mirrored
    about the object's x axis (object frame) is below :data:`SYMMETRY_TOL`, else asymmetric. This
    is how OMOMO two-arm clips, which carry no label, land in the same sets as synthetic ones.

    Args:
        arm_chain_nodes: both arms' chains (0 left, 1 right; node 0 object root, node 1 hand), [N, 2, K, 3].
        obj_quat: object orientation (x, y, z, w), [N, 4].
        arm_contact: per-hand contact, [N, 2].
        dominant: the clip's dominant arm ('left', 'right', 'both'); None: 'both' when both hands touch.
        label: a stored style ('symmetric' / 'asymmetric'), or None.
    """
    from robotmover.geometry import quat_rotate

    if label is not None:
        if label not in TWO_ARM_STYLES[1:]:
            raise ValueError(f"two_arm_style must be one of {TWO_ARM_STYLES[1:]}, got {label!r}")
        return TWO_ARM_STYLES.index(label)
    contact = np.asarray(arm_contact) > 0.5
    both = contact.all(axis=1)
    if dominant is None:
        dominant = "both" if both.any() else "left"
    if dominant != "both" or not both.any():
        return TWO_ARM_NONE
    nodes = np.asarray(arm_chain_nodes, dtype=np.float64)[both]
    q_inv = np.asarray(obj_quat, dtype=np.float64)[both] * np.array([-1.0, -1.0, -1.0, 1.0])
    left = quat_rotate(q_inv, nodes[:, 0, 1] - nodes[:, 0, 0])
    right = quat_rotate(q_inv, nodes[:, 1, 1] - nodes[:, 1, 0]) * np.array([1.0, -1.0, 1.0])
    asym = float(np.median(np.linalg.norm(left - right, axis=-1)))
    return TWO_ARM_STYLES.index("symmetric" if asym < SYMMETRY_TOL else "asymmetric")


@dataclass(frozen=True, kw_only=True, eq=False)
class ProcessedClip:
    """One demonstration at the control rate with everything the environment references (float64)."""

    name: str
    category: str
    object_name: str
    source: str
    dt: float
    """Frame spacing [s]."""
    dominant: str
    """Dominant arm of the demonstration: 'left', 'right' or 'both'."""
    active_arm: int
    """Which chain the bank uses: 0 left, 1 right, 2 both aggregated."""
    two_arm_style: int
    """``TWO_ARM_STYLES`` code: 0 one-arm clip, 1 symmetric, 2 asymmetric."""
    obj_pos: np.ndarray
    """Object root position, world [m], [N, 3]."""
    obj_quat: np.ndarray
    """Object orientation (x, y, z, w), sign-continuous, [N, 4]."""
    obj_heading: np.ndarray
    """Object heading (object-plane frame yaw) [rad], [N]."""
    obj_lin_vel: np.ndarray
    """Object root linear velocity, world [m/s], [N, 3]."""
    obj_ang_vel: np.ndarray
    """Object angular velocity, world [rad/s], [N, 3]."""
    target_vel: np.ndarray
    """(vx, vy) [m/s] in the object-plane frame and yaw rate [rad/s], [N, 3]."""
    chain_nodes: np.ndarray
    """The bank chain's nodes, world [m], [N, 6, 3]."""
    chain_dirs: np.ndarray
    """The bank chain's unit segment directions, object-plane frame, [N, 5, 3]."""
    arm_chain_nodes: np.ndarray
    """Both arms' chains (0 left, 1 right), world [m], [N, 2, 6, 3]."""
    arm_chain_dirs: np.ndarray
    """Both arms' segment directions, object-plane frame, [N, 2, 5, 3]."""
    arm_contact: np.ndarray
    """Per-hand contact (left, right), [N, 2] bool."""
    contact: np.ndarray
    """Contact of the bank chain's hand (aggregate: either hand), [N] bool."""
    hand_pos: np.ndarray
    """The bank chain's contact node (hand; aggregate: midpoint of hands), world [m], [N, 3]."""
    pelvis_pos: np.ndarray
    """Pelvis position, world [m], [N, 3]."""
    pelvis_heading: np.ndarray
    """Demonstrator heading [rad], [N]."""
    ig_agent_kp: np.ndarray
    """Interaction-Graph agent keypoints (``IG_KEYPOINTS``), world [m], [N, 5, 3]."""
    ig_scale: float
    """Body scale [m]: median over frames of the chain's path length hand -> pelvis."""
    meta: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.obj_pos.shape[0])


def process_demo(demo: Demonstration, *, dt: float = CONTROL_DT, two_arm: str = "aggregate") -> ProcessedClip:
    """Resample one demonstration to ``1/dt`` Hz and extract its references.

    Args:
        demo: the raw demonstration.
        dt: control period [s].
        two_arm: for two-arm clips, the chain the bank uses: 'aggregate' (node-wise midpoint),
            'left' or 'right'. One-arm clips always use their dominant arm.

    Returns:
        The processed clip (float64).
    """
    if two_arm not in TWO_ARM_CHOICES:
        raise ValueError(f"two_arm must be one of {TWO_ARM_CHOICES}, got {two_arm!r}")
    dominant = dominant_arm(demo)
    r = resample_demo(demo, 1.0 / dt)
    pos = r.obj_pos
    quat = quat_continuous(r.obj_quat)
    lin_vel = central_difference(pos, dt)
    ang_vel = angular_velocity(quat, dt)
    _, heading = object_plane_frame(pos, quat)
    yaw_rate = central_difference(np.unwrap(heading), dt)
    planar = np.concatenate([lin_vel[:, :2], np.zeros((len(pos), 1))], axis=-1)
    target_vel = np.concatenate([to_object_plane(planar, heading)[:, :2], yaw_rate[:, None]], axis=-1)

    arm_nodes = np.stack([arm_chain_nodes(pos, r.keypoints, a) for a in ("left", "right")], axis=1)
    arm_dirs = chain_dirs_from_nodes(arm_nodes, heading[:, None])
    arm_contact = r.contact.copy()
    if dominant == "both" and two_arm == "aggregate":
        active = ARM_BOTH
        nodes = aggregate_chains(arm_nodes[:, 0], arm_nodes[:, 1])
        contact = arm_contact.any(axis=1)
    else:
        arm = two_arm if dominant == "both" else dominant
        active = ARM_LEFT if arm == "left" else ARM_RIGHT
        nodes = arm_nodes[:, active]
        contact = arm_contact[:, active]
    dirs = chain_dirs_from_nodes(nodes, heading)
    kp = r.keypoints
    feet_mid = 0.5 * (kp[:, KEYPOINT_INDEX["left_foot"]] + kp[:, KEYPOINT_INDEX["right_foot"]])
    pelvis = kp[:, KEYPOINT_INDEX["pelvis"]]
    ig = np.stack([pelvis, nodes[:, 4], nodes[:, 3], nodes[:, 1], feet_mid], axis=1)
    path = np.linalg.norm(np.diff(nodes[:, 1:], axis=1), axis=-1).sum(axis=1)
    style = classify_two_arm(arm_nodes, quat, arm_contact, dominant=dominant,
                             label=demo.meta.get("two_arm_style") if dominant == "both" else None)
    return ProcessedClip(
        name=demo.name, category=demo.category, object_name=demo.object_name, source=demo.source, dt=float(dt),
        dominant=dominant, active_arm=active, two_arm_style=style, obj_pos=pos, obj_quat=quat, obj_heading=heading,
        obj_lin_vel=lin_vel, obj_ang_vel=ang_vel, target_vel=target_vel, chain_nodes=nodes, chain_dirs=dirs,
        arm_chain_nodes=arm_nodes, arm_chain_dirs=arm_dirs, arm_contact=arm_contact, contact=contact,
        hand_pos=nodes[:, 1].copy(), pelvis_pos=pelvis.copy(), pelvis_heading=r.pelvis_heading.copy(),
        ig_agent_kp=ig, ig_scale=float(np.median(path)), meta=dict(demo.meta),
    )


# ------------------------------------------------------------------------------------------
# the bank

BANK_FRAME_FIELDS: dict[str, tuple[int, ...]] = {
    "obj_pos": (3,),
    "obj_quat": (4,),
    "obj_heading": (),
    "obj_lin_vel": (3,),
    "obj_ang_vel": (3,),
    "target_vel": (3,),
    "chain_nodes": (6, 3),
    "chain_dirs": (5, 3),
    "hand_pos": (3,),
    "contact": (),
    "pelvis_pos": (3,),
    "pelvis_heading": (),
    "ig_agent_kp": (5, 3),
    "arm_chain_nodes": (2, 6, 3),
    "arm_chain_dirs": (2, 5, 3),
    "arm_contact": (2,),
}
"""Per-frame float32 arrays of a :class:`ReferenceBank`: name -> trailing shape (leading dim F)."""

BANK_CLIP_FIELDS: dict[str, str] = {
    "clip_start": "int32",
    "clip_length": "int32",
    "ig_scale": "float32",
    "active_arm": "int32",
    "two_arm_style": "int32",
}
"""Per-clip arrays of a :class:`ReferenceBank` (leading dim C): name -> dtype."""

HOLDOUT_EVERY = 5
"""Every 5th clip (in name order) is held out of training for evaluation (:meth:`ReferenceBank.split`)."""


@dataclass(kw_only=True, eq=False)
class ReferenceBank:
    """All clips of one category at the control rate, packed for a one-time GPU upload.

    Frame ``t`` of clip ``c`` is row ``clip_start[c] + t`` of every per-frame array
    (``t < clip_length[c]``). Per-frame arrays are float32 and C-contiguous, shapes [F, ...] with
    ``F = clip_length.sum()``; per-clip arrays have shape [C]. Frames: world z up [m], [m/s],
    [rad/s]; quaternions (x, y, z, w); ``chain_dirs`` in the object-plane frame.
    """

    clip_start: np.ndarray
    """First row of each clip, int32 [C]."""
    clip_length: np.ndarray
    """Frames per clip, int32 [C] (each >= 2)."""
    clip_names: list[str]
    """Clip names [C]."""
    clip_object_names: list[str]
    """Object moved in each clip [C]."""
    category: str
    """Object category of every clip."""
    object_name: str
    """The clips' object name, or the sorted comma-joined names when clips differ."""
    dt: float
    """Frame spacing [s] (0.05 = 20 Hz)."""
    two_arm: str
    """How two-arm clips chose their chain: 'aggregate', 'left' or 'right'."""
    obj_pos: np.ndarray
    """Object root position, world [m], [F, 3]."""
    obj_quat: np.ndarray
    """Object orientation (x, y, z, w), [F, 4], sign-continuous within a clip."""
    obj_heading: np.ndarray
    """Object heading [rad], [F]."""
    obj_lin_vel: np.ndarray
    """Object linear velocity, world [m/s], [F, 3]."""
    obj_ang_vel: np.ndarray
    """Object angular velocity, world [rad/s], [F, 3]."""
    target_vel: np.ndarray
    """Target velocity (vx, vy [m/s] in the object-plane frame, yaw rate [rad/s]), [F, 3]."""
    chain_nodes: np.ndarray
    """Human chain nodes (object root, hand, wrist, elbow, shoulder, pelvis), world [m], [F, 6, 3]."""
    chain_dirs: np.ndarray
    """Unit segment directions of the chain, object-plane frame, [F, 5, 3]."""
    hand_pos: np.ndarray
    """Active hand position, world [m], [F, 3] (RL-EE / RL-IK baselines)."""
    contact: np.ndarray
    """Active-hand contact, 0/1, [F]."""
    pelvis_pos: np.ndarray
    """Pelvis position, world [m], [F, 3]."""
    pelvis_heading: np.ndarray
    """Demonstrator heading [rad], [F] (with pelvis_pos: the demonstrator-plane frame)."""
    ig_agent_kp: np.ndarray
    """Interaction-Graph agent keypoints (pelvis, shoulder, elbow, hand, feet midpoint), world [m], [F, 5, 3]."""
    ig_scale: np.ndarray
    """Per-clip body scale for normalising IG edges [m], [C]."""
    active_arm: np.ndarray
    """Arm of the bank chain per clip, int32 [C]: 0 left, 1 right, 2 both aggregated."""
    two_arm_style: np.ndarray
    """Two-arm label per clip, int32 [C]: ``TWO_ARM_STYLES`` code (0 one-arm, 1 symmetric, 2 asymmetric)."""
    arm_chain_nodes: np.ndarray
    """Left (0) and right (1) arm chains, world [m], [F, 2, 6, 3] (two-robot mode)."""
    arm_chain_dirs: np.ndarray
    """Left and right chain directions, object-plane frame, [F, 2, 5, 3]."""
    arm_contact: np.ndarray
    """Left and right hand contact, 0/1, [F, 2]."""
    regrasped_for: str | None = None
    """The object :func:`regrasp_bank` re-anchored the other-object clips on (None: as demonstrated);
    not stored in files (a bank is re-anchored when an environment loads it)."""

    @property
    def num_clips(self) -> int:
        return int(len(self.clip_start))

    @property
    def num_frames(self) -> int:
        return int(self.obj_pos.shape[0])

    @property
    def two_arm_set(self) -> str:
        """The bank's two-arm label: 'symmetric' or 'asymmetric' when every clip is a two-arm clip of
        that style, 'one-arm' when none is, else 'mixed'."""
        styles = set(np.asarray(self.two_arm_style).tolist())
        if styles == {TWO_ARM_NONE}:
            return "one-arm"
        if len(styles) == 1:
            return TWO_ARM_STYLES[styles.pop()]
        return "mixed"

    def require_two_arm(self, clips=None, *, what: str = "two-arm training") -> None:
        """Refuse a clip set without both hands' chains: every clip (of ``clips``, indices; all when
        None) must be a two-arm clip (``two_arm_style`` != 0) with both hands in contact somewhere.

        Raises:
            ValueError: one line naming the first clip without both hands' chains.
        """
        ids = range(self.num_clips) if clips is None else [int(c) for c in clips]
        for c in ids:
            sl = self.clip_slice(c)
            both = (self.arm_contact[sl] > 0.5).all(axis=1).any()
            if int(self.two_arm_style[c]) == TWO_ARM_NONE or not both:
                raise ValueError(f"{what} needs clips with both hands' chains, but clip {self.clip_names[c]!r} of the "
                                 f"{self.category} bank is a one-arm demonstration (its set is {self.two_arm_set}); "
                                 "use a two-arm set (--demos two-arm-symmetric | two-arm-asymmetric)")

    def with_chain(self, chain: str) -> "ReferenceBank":
        """A copy whose bank chain (``chain_nodes``, ``chain_dirs``, ``hand_pos``, ``contact``, the
        IG arm keypoints) is rebuilt from both arms' chains: 'aggregate' (node-wise midpoint, paper eq.
        two_arms), 'left' or 'right'. Only for two-arm banks (:meth:`require_two_arm`)."""
        if chain not in TWO_ARM_CHOICES:
            raise ValueError(f"chain must be one of {TWO_ARM_CHOICES}, got {chain!r}")
        self.require_two_arm(what=f"the {chain} chain")
        arm = self.arm_chain_nodes.astype(np.float64)
        if chain == "aggregate":
            nodes = aggregate_chains(arm[:, 0], arm[:, 1])
            contact = (self.arm_contact > 0.5).any(axis=1)
        else:
            a = ARM_LEFT if chain == "left" else ARM_RIGHT
            nodes, contact = arm[:, a], self.arm_contact[:, a] > 0.5
        ig = self.ig_agent_kp.astype(np.float64).copy()
        ig[:, 1], ig[:, 2], ig[:, 3] = nodes[:, 4], nodes[:, 3], nodes[:, 1]
        path = np.linalg.norm(np.diff(nodes[:, 1:], axis=1), axis=-1).sum(axis=1)
        scale = np.array([np.median(path[self.clip_slice(c)]) for c in range(self.num_clips)], dtype=np.float32)
        out = dataclasses.replace(
            self, two_arm=chain, chain_nodes=_f32(nodes),
            chain_dirs=_f32(chain_dirs_from_nodes(nodes, self.obj_heading.astype(np.float64))),
            hand_pos=_f32(nodes[:, 1]), contact=_f32(contact), ig_agent_kp=_f32(ig), ig_scale=scale,
            active_arm=np.full(self.num_clips, ARM_BOTH if chain == "aggregate" else
                               (ARM_LEFT if chain == "left" else ARM_RIGHT), dtype=np.int32))
        out.validate()
        return out

    def clip_slice(self, clip: int) -> slice:
        """Rows of clip ``clip`` in the per-frame arrays."""
        s = int(self.clip_start[clip])
        return slice(s, s + int(self.clip_length[clip]))

    def split(self, which: str, *, every: int = HOLDOUT_EVERY) -> np.ndarray:
        """Clip indices of a fixed train / evaluation split, sorted.

        ``which``: ``"eval"`` holds out every ``every``-th clip in name order (1 in 5 by default:
        10 of the 50 chair clips), ``"train"`` is the rest, ``"all"`` every clip. The split depends
        on the clip names only, so it is the same in every process, run and file order, and a bank
        with fewer than ``every`` clips keeps them all for training (and evaluates on them too).
        """
        n = len(self.clip_names)
        if which == "all":
            return np.arange(n)
        if which not in ("train", "eval"):
            raise ValueError(f"clip split must be 'train', 'eval' or 'all', got {which!r}")
        order = sorted(range(n), key=lambda i: self.clip_names[i])
        held = np.array(sorted(order[every - 1::every]), dtype=np.int64)
        if len(held) == 0:
            return np.arange(n)
        if which == "eval":
            return held
        return np.setdiff1d(np.arange(n), held)

    def clip_index(self, name: str) -> int:
        """Index of the clip called ``name``."""
        try:
            return self.clip_names.index(name)
        except ValueError:
            raise KeyError(f"no clip named {name!r} in the bank") from None

    def clip(self, clip: int) -> dict[str, np.ndarray]:
        """Views of one clip's per-frame arrays, keyed by field name."""
        sl = self.clip_slice(clip)
        return {f: getattr(self, f)[sl] for f in BANK_FRAME_FIELDS}

    def frame_arrays(self) -> dict[str, np.ndarray]:
        """All per-frame and per-clip arrays, keyed by field name (for upload or storage)."""
        out = {f: getattr(self, f) for f in BANK_FRAME_FIELDS}
        out.update({f: getattr(self, f) for f in BANK_CLIP_FIELDS})
        return out

    def validate(self, *, unit_tol: float = 1e-3) -> None:
        """Check shapes, dtypes, contiguity, finiteness, clip layout and unit norms.

        Raises:
            ValueError: naming the field and, where it applies, the first bad clip and frame.
        """
        c = len(self.clip_names)
        for f, dtype in BANK_CLIP_FIELDS.items():
            a = getattr(self, f)
            if not isinstance(a, np.ndarray) or a.shape != (c,) or a.dtype != np.dtype(dtype):
                raise ValueError(f"reference bank: field {f!r} must be a {dtype} array of shape [{c}], got "
                                 f"{getattr(a, 'dtype', type(a).__name__)} {list(getattr(a, 'shape', []))}")
        if c == 0:
            raise ValueError("reference bank: no clips")
        if len(self.clip_object_names) != c:
            raise ValueError(f"reference bank: clip_object_names has {len(self.clip_object_names)} entries "
                             f"for {c} clips")
        if len(set(self.clip_names)) != c:
            raise ValueError("reference bank: clip names are not unique")
        if np.any(self.clip_length < 2):
            i = int(np.argmax(self.clip_length < 2))
            raise ValueError(f"reference bank: clip {self.clip_names[i]!r} has {self.clip_length[i]} frames (< 2)")
        expected_start = np.concatenate([[0], np.cumsum(self.clip_length)[:-1]])
        if not np.array_equal(self.clip_start, expected_start):
            i = int(np.argmax(self.clip_start != expected_start))
            raise ValueError(f"reference bank: clip_start[{i}] = {self.clip_start[i]}, expected {expected_start[i]} "
                             "(clips must be packed back to back)")
        n = int(self.clip_length.sum())
        if not np.all(np.isin(self.active_arm, (ARM_LEFT, ARM_RIGHT, ARM_BOTH))):
            raise ValueError("reference bank: active_arm values must be 0, 1 or 2")
        if not (np.all(np.isfinite(self.ig_scale)) and np.all(self.ig_scale > 0)):
            raise ValueError("reference bank: ig_scale must be finite and > 0")
        if not self.dt > 0:
            raise ValueError(f"reference bank: dt must be > 0, got {self.dt}")
        if not np.all(np.isin(self.two_arm_style, range(len(TWO_ARM_STYLES)))):
            raise ValueError(f"reference bank: two_arm_style values must be codes of {TWO_ARM_STYLES}")
        if self.two_arm not in TWO_ARM_CHOICES:
            raise ValueError(f"reference bank: two_arm must be one of {TWO_ARM_CHOICES}, got {self.two_arm!r}")

        def where(row: int) -> str:
            ci = int(np.searchsorted(self.clip_start, row, side="right") - 1)
            return f"clip {self.clip_names[ci]!r} frame {row - int(self.clip_start[ci])}"

        for f, tail in BANK_FRAME_FIELDS.items():
            a = getattr(self, f)
            if not isinstance(a, np.ndarray) or a.dtype != np.float32:
                got = getattr(a, "dtype", type(a).__name__)
                raise ValueError(f"reference bank: field {f!r} must be float32, got {got}")
            if a.shape != (n,) + tail:
                raise ValueError(f"reference bank: field {f!r} has shape {list(a.shape)}, expected {[n, *tail]}")
            if not a.flags.c_contiguous:
                raise ValueError(f"reference bank: field {f!r} is not C-contiguous")
            bad = ~np.isfinite(a)
            if bad.any():
                row = int(np.argmax(bad.reshape(n, -1).any(1)))
                raise ValueError(f"reference bank: field {f!r}: non-finite value at {where(row)}")

        def unit(f: str, a: np.ndarray) -> None:
            norm = np.linalg.norm(a.astype(np.float64), axis=-1).reshape(n, -1)
            bad = np.abs(norm - 1.0) > unit_tol
            if bad.any():
                row = int(np.argmax(bad.any(1)))
                value = norm[row][bad[row]][0]
                raise ValueError(f"reference bank: field {f!r}: norm {value:.4g} is not 1 at {where(row)}")

        unit("obj_quat", self.obj_quat)
        unit("chain_dirs", self.chain_dirs)
        unit("arm_chain_dirs", self.arm_chain_dirs)
        for f in ("contact", "arm_contact"):
            a = getattr(self, f)
            bad = (a != 0.0) & (a != 1.0)
            if bad.any():
                row = int(np.argmax(bad.reshape(n, -1).any(1)))
                raise ValueError(f"reference bank: field {f!r}: values must be 0 or 1, at {where(row)}")

    def summary(self) -> str:
        """One line: clips, frames, duration, category."""
        return (f"ReferenceBank({self.category}/{self.object_name}: {self.num_clips} clips, {self.num_frames} frames, "
                f"{self.num_frames * self.dt / 60.0:.1f} min at {1.0 / self.dt:g} Hz)")

    def __repr__(self) -> str:
        return self.summary()


def _f32(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float32))


def build_reference_bank(demos, *, two_arm: str = "aggregate", dt: float = CONTROL_DT) -> ReferenceBank:
    """Process demonstrations of one category and pack them into a :class:`ReferenceBank`.

    Args:
        demos: :class:`Demonstration` s (or :class:`ProcessedClip` s) of a single category.
        two_arm: chain of two-arm clips: 'aggregate', 'left' or 'right'.
        dt: control period [s].

    Returns:
        A validated bank.

    Raises:
        ValueError: for an empty list, mixed categories or duplicate clip names.
    """
    demos = list(demos)
    if not demos:
        raise ValueError("build_reference_bank: no demonstrations given")
    if two_arm not in TWO_ARM_CHOICES:
        raise ValueError(f"two_arm must be one of {TWO_ARM_CHOICES}, got {two_arm!r}")
    cats = sorted({d.category for d in demos})
    if len(cats) > 1:
        raise ValueError(f"build_reference_bank: demonstrations span categories {', '.join(cats)}; "
                         "a bank holds one category (train one policy per category)")
    names = [d.name for d in demos]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"build_reference_bank: duplicate clip names: {', '.join(dup[:5])}")
    clips = [d if isinstance(d, ProcessedClip) else process_demo(d, dt=dt, two_arm=two_arm) for d in demos]
    lengths = np.array([c.num_frames for c in clips], dtype=np.int32)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int32)
    objects = [c.object_name for c in clips]
    uniq = sorted(set(objects))
    arrays = {f: _f32(np.concatenate([getattr(c, f) for c in clips], axis=0)) for f in BANK_FRAME_FIELDS}
    bank = ReferenceBank(
        clip_start=starts, clip_length=lengths, clip_names=names, clip_object_names=objects, category=cats[0],
        object_name=uniq[0] if len(uniq) == 1 else ",".join(uniq), dt=float(dt), two_arm=two_arm,
        ig_scale=np.array([c.ig_scale for c in clips], dtype=np.float32),
        active_arm=np.array([c.active_arm for c in clips], dtype=np.int32),
        two_arm_style=np.array([c.two_arm_style for c in clips], dtype=np.int32),
        **arrays,
    )
    bank.validate()
    return bank


def regrasp_clips(bank: ReferenceBank, object_name: str, category: str) -> np.ndarray:
    """The clips :func:`regrasp_bank` re-anchors for an object: those of another object when the
    object's ``category`` is not the bank's (the trash cart on chair clips), bool [C]."""
    if category == bank.category:
        return np.zeros(bank.num_clips, dtype=bool)
    return np.array([n != object_name for n in bank.clip_object_names], dtype=bool)


def regrasp_bank(bank: ReferenceBank, object_name: str, category: str, grasp_pos) -> ReferenceBank:
    """The bank with the clips of another category's object re-anchored on ``object_name``'s grasp.

    A clip's object track belongs to the object that was demonstrated: put another object (the
    trash cart on chair clips) at that pose and its own grasp is not where the demonstrator's hand
    was (the cart's handle lands 0.66 m behind and 0.40 m above the chair's backrest top). Here
    each such clip (:func:`regrasp_clips`) is made a clip of ``object_name`` held where the
    demonstrator held: its root moves, rigidly with the demonstrated object's heading, so that its
    grasp ``grasp_pos`` (object frame [m]) is horizontally at the demonstrator's hand (the hand's
    mean position in the object-plane frame over the clip's contact frames), on the floor and
    upright (heading kept). The velocity references, the chains' first node (the object root)
    and their directions follow; the human, the hand and ``clip_object_names`` (what was
    demonstrated) stay. A bank of the object's own category comes back unchanged, and so does one
    already re-anchored for ``object_name``.
    """
    clips = np.flatnonzero(regrasp_clips(bank, object_name, category))
    if len(clips) == 0 or bank.regrasped_for == object_name:
        return bank
    if bank.regrasped_for is not None:
        raise ValueError(f"reference bank: already re-anchored for {bank.regrasped_for!r}, not for {object_name!r}")
    g = np.asarray(grasp_pos, dtype=np.float64)
    out = {f: np.array(getattr(bank, f), dtype=np.float64) for f in
           ("obj_pos", "obj_quat", "obj_lin_vel", "obj_ang_vel", "target_vel", "chain_nodes", "chain_dirs",
            "arm_chain_nodes", "arm_chain_dirs")}
    for c in clips:
        sl = bank.clip_slice(int(c))
        pos, heading = out["obj_pos"][sl], bank.obj_heading[sl].astype(np.float64)
        hand = to_object_plane(bank.hand_pos[sl].astype(np.float64) - pos, heading)
        held = bank.contact[sl] > 0.5
        anchor = hand[held].mean(axis=0) if held.any() else hand.mean(axis=0)
        r = np.array([anchor[0] - g[0], anchor[1] - g[1], 0.0])  # new root from the old, object-plane frame
        r_w = rotate_z(np.broadcast_to(r, pos.shape), heading)
        new_pos = pos + r_w
        new_pos[:, 2] = 0.0
        w = out["obj_ang_vel"][sl, 2]
        lin = out["obj_lin_vel"][sl]
        out["obj_lin_vel"][sl] = np.stack([lin[:, 0] - w * r_w[:, 1], lin[:, 1] + w * r_w[:, 0], 0.0 * w], axis=-1)
        out["obj_ang_vel"][sl] = np.stack([0.0 * w, 0.0 * w, w], axis=-1)
        tv = out["target_vel"][sl]
        out["target_vel"][sl] = np.stack([tv[:, 0] - tv[:, 2] * r[1], tv[:, 1] + tv[:, 2] * r[0], tv[:, 2]], axis=-1)
        out["obj_pos"][sl] = new_pos
        out["obj_quat"][sl] = quat_from_yaw(heading)
        out["chain_nodes"][sl, 0] = new_pos
        out["chain_dirs"][sl] = chain_dirs_from_nodes(out["chain_nodes"][sl], heading)
        out["arm_chain_nodes"][sl, :, 0] = new_pos[:, None]
        out["arm_chain_dirs"][sl] = chain_dirs_from_nodes(out["arm_chain_nodes"][sl], heading[:, None])
    new = dataclasses.replace(bank, regrasped_for=object_name, **{f: _f32(a) for f, a in out.items()})
    new.validate()
    return new
