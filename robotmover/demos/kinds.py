"""The kind of motion a reference clip asks for, from its target velocity.

A clip's kind is what its target velocity (the policy's observation ``[0:3]``: vx, vy [m/s] and yaw
rate [rad/s] in the object's plane frame) holds on average over the clip: *forward* when mean |vx| >=
``FORWARD_MIN``, *sideways* when mean |vy| > ``SIDEWAYS_MIN``, *turn* when mean |yaw rate| >
``TURN_MIN``, joined with "+" in that order (``forward+turn``); a clip with none of them is ``still``.
The thresholds split the synthetic generator's motion modes (forward, lateral, turn and their
mixes) on their velocity content, so they apply to imported clips too. Used by
``tools/clip_kinds.py`` (scores by kind) and ``ResetConfig.clip_repeat`` (sampling by kind).
"""

from __future__ import annotations

import itertools

import numpy as np

FORWARD_MIN = 0.1
"""Mean |vx| [m/s] from which a clip counts as moving forward (or backward)."""
SIDEWAYS_MIN = 0.15
"""Mean |vy| [m/s] above which a clip counts as moving sideways."""
TURN_MIN = 0.15
"""Mean |yaw rate| [rad/s] above which a clip counts as turning."""
_PARTS = ("forward", "sideways", "turn")
KINDS: tuple[str, ...] = ("still",) + tuple("+".join(c) for n in (1, 2, 3) for c in itertools.combinations(_PARTS, n))
"""Every kind a clip can have."""


def clip_kind(target_vel) -> str:
    """The kind of one clip from its target velocity rows (T, 3): vx, vy, yaw rate."""
    tv = np.asarray(target_vel, dtype=np.float64)
    if tv.ndim != 2 or tv.shape[1] < 3 or len(tv) == 0:
        raise ValueError(f"clip_kind: target velocity rows (T, 3) expected, got shape {tv.shape}")
    vx, vy, wz = np.abs(tv[:, :3]).mean(axis=0)
    on = (vx >= FORWARD_MIN, vy > SIDEWAYS_MIN, wz > TURN_MIN)
    return "+".join(p for p, o in zip(_PARTS, on, strict=True) if o) or "still"


def bank_kinds(bank) -> list[str]:
    """The kind of every clip of a ReferenceBank, by clip index."""
    return [clip_kind(bank.target_vel[bank.clip_slice(k)]) for k in range(bank.num_clips)]
