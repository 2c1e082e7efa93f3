"""Clip curriculum: draw the training clips the policy tracks worst more often (``reset.clip_curriculum``).

Every finished training episode adds its tracking score to its clip's tally on the device
(``kernels.episode.tally_clip_scores``, inside the captured step). Once per training iteration the
host reads and zeroes the tallies, moves each clip's running score towards the mean of its new
episodes, and rewrites the pool the reset draws from (the same device array, so a captured graph
keeps it): a share ``1 - share`` of the pool is the static pool (the split, with ``reset.clip_repeat``
applied), the share ``share`` is spread over the same clips in proportion to their static count times
their shortfall ``max(1 - score, SHORTFALL_MIN)``. A clip with no finished episode yet counts with the
mean shortfall of those that have one (1 before any). The pool has ``POOL_FACTOR`` slots per static
entry, filled by largest remainder, so a clip's draw probability is within ``1 / pool size`` of its
share; no clip of the split is left out while ``share < 1``.

Its running scores start again on ``--resume`` (they are re-estimated within a few iterations;
a run folder's ``curriculum.json`` holds the last ones for inspection).
"""

from __future__ import annotations

import numpy as np

__all__ = ["ClipCurriculum", "curriculum_pool", "POOL_FACTOR", "SCORE_RATE", "SHORTFALL_MIN"]

POOL_FACTOR = 8
"""Pool slots per entry of the static pool."""
SCORE_RATE = 0.25
"""How far a clip's running score moves towards the mean of its newly finished episodes per update."""
SHORTFALL_MIN = 0.05
"""A clip tracked perfectly still weighs this much in the prioritized share."""


def curriculum_pool(static_counts: np.ndarray, shortfall: np.ndarray, share: float, size: int) -> np.ndarray:
    """The clip ids of a pool of ``size`` slots: per clip ``c``, about
    ``size * ((1 - share) * n_c / sum(n) + share * n_c d_c / sum(n d))`` slots (largest remainder),
    with ``n`` the static counts and ``d`` the shortfalls. Clips with ``n_c = 0`` get no slot."""
    n = np.asarray(static_counts, dtype=np.float64)
    d = np.asarray(shortfall, dtype=np.float64)
    if n.shape != d.shape or n.ndim != 1:
        raise ValueError(f"static_counts {n.shape} and shortfall {d.shape} must be equal 1-d arrays")
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"share must be in [0, 1], got {share}")
    if n.sum() <= 0 or np.any(n < 0) or np.any(d < 0) or not np.all(np.isfinite(d)):
        raise ValueError("static_counts must be >= 0 with a positive sum and shortfalls finite and >= 0")
    p = (1.0 - share) * n / n.sum()
    nd = n * d
    p = p + (share * nd / nd.sum() if nd.sum() > 0 else share * n / n.sum())
    want = p * size
    counts = np.floor(want).astype(np.int64)
    rest = size - int(counts.sum())
    if rest > 0:  # largest remainders first; ties to the lower clip id (stable)
        order = np.argsort(-(want - counts), kind="stable")
        counts[order[:rest]] += 1
    return np.repeat(np.arange(len(n), dtype=np.int32), counts)


class ClipCurriculum:
    """The device tallies and the host side of ``reset.clip_curriculum``.

    Args:
        static_pool: the pool without the curriculum (clip ids, repeats as ``reset.clip_repeat`` made them).
        clip_count: clips in the bank; ``share`` the prioritized share of the pool, in (0, 1].
    """

    def __init__(self, static_pool, clip_count: int, share: float, device):
        import warp as wp

        if not 0.0 < share <= 1.0:
            raise ValueError(f"reset.clip_curriculum must be in (0, 1] for a curriculum, got {share}")
        static_pool = np.asarray(static_pool, dtype=np.int64)
        self.static_counts = np.bincount(static_pool, minlength=clip_count).astype(np.int64)
        self.share, self.size = float(share), POOL_FACTOR * len(static_pool)
        self.scores = np.full(clip_count, np.nan)  # running tracking score per clip (NaN: none finished yet)
        self.episodes = np.zeros(clip_count, dtype=np.int64)  # finished episodes counted per clip
        self.score_sum = wp.zeros(clip_count, dtype=float, device=device)
        self.episode_count = wp.zeros(clip_count, dtype=wp.int32, device=device)
        self.pool = self.initial_pool()

    def initial_pool(self) -> np.ndarray:
        """Before any episode has finished: the static pool's proportions at the curriculum's size."""
        return curriculum_pool(self.static_counts, np.ones(len(self.static_counts)), self.share, self.size)

    def shortfall(self) -> np.ndarray:
        d = np.maximum(1.0 - self.scores, SHORTFALL_MIN)
        seen = np.isfinite(d)
        return np.where(seen, d, d[seen].mean() if seen.any() else 1.0)

    def update(self, pool_array, stream=None) -> np.ndarray:
        """Read and zero the tallies, update the running scores, write the new pool into
        ``pool_array`` (the reset's device array, same size); returns the pool (host)."""
        import contextlib

        import warp as wp

        ctx = wp.ScopedStream(stream) if stream is not None else contextlib.nullcontext()
        with ctx:
            sums, counts = self.score_sum.numpy().astype(np.float64), self.episode_count.numpy().astype(np.int64)
            self.score_sum.zero_()
            self.episode_count.zero_()
            got = counts > 0
            mean = np.divide(sums, counts, out=np.zeros_like(sums), where=got)
            fresh = got & ~np.isfinite(self.scores)
            self.scores[fresh] = mean[fresh]
            old = got & ~fresh
            self.scores[old] += SCORE_RATE * (mean[old] - self.scores[old])
            self.episodes += counts
            self.pool = curriculum_pool(self.static_counts, self.shortfall(), self.share, self.size)
            if pool_array.shape[0] != len(self.pool):
                raise ValueError(f"the reset's pool has {pool_array.shape[0]} slots, the curriculum {len(self.pool)}")
            pool_array.assign(self.pool)
        return self.pool

    def summary(self, kinds=None) -> dict:
        """The running scores, episode counts and pool slots per clip; given each clip's kind, also per
        kind: its clips, those with a score, episodes, mean running score, static and pool share."""
        slots = np.bincount(self.pool, minlength=len(self.scores))
        clips = np.flatnonzero(self.static_counts)
        out = {"share": self.share, "pool_size": int(self.size),
               "clips": {str(c): {"score": None if not np.isfinite(self.scores[c]) else float(self.scores[c]),
                                  "episodes": int(self.episodes[c]), "slots": int(slots[c])}
                         for c in clips}}
        if kinds is not None:
            per = {}
            for kind in dict.fromkeys(kinds[c] for c in clips):  # first-seen order
                of = np.array([c for c in clips if kinds[c] == kind])
                scored = of[np.isfinite(self.scores[of])]
                per[kind] = {"clips": len(of), "scored_clips": len(scored), "episodes": int(self.episodes[of].sum()),
                             "mean_score": float(self.scores[scored].mean()) if len(scored) else None,
                             "static_share": float(self.static_counts[of].sum() / self.static_counts.sum()),
                             "pool_share": float(slots[of].sum() / self.size)}
            out["kinds"] = per
        return out
