"""Paired comparison of evaluations on the same episodes (``robotmover compare --paired REF``).

Two policies scored on the same (clip, noise seed) episodes differ far less per clip than their
scores spread over clips: the clips' difficulty is shared. So the difference of two methods is read
per clip, not from the two means and their standard deviations. For each clip the runs' episode
scores are averaged over the noise seeds; the reference is the mean of one or more runs (e.g. two
training seeds) per clip; each other run's difference is ``run - reference`` per clip, reported as
its mean, the standard error of that mean over clips (sample std / sqrt(clips)), and how many clips
the run scored higher and lower on. Pure numpy on the ``episodes_detail`` of ``eval*.json``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["clip_means", "episode_scores", "paired_differences"]


def episode_scores(name: str, summary: dict) -> dict[tuple[str, int, int], float]:
    """Each episode's score keyed by (clip, seed, repeat). ``repeat`` counts the earlier episodes of the same
    clip and seed in the file: a split with fewer clips than ``--clips`` repeats its clips within a seed
    (``eval_clips``), each repeat in its own world with its own reset noise, and two evaluations with the
    same demos, split, clips and seeds lay their worlds out alike, so the k-th repeat pairs with the k-th."""
    detail = summary.get("episodes_detail") if isinstance(summary, dict) else None
    if not detail:
        raise ValueError(f"{name} has no per-episode scores (episodes_detail): a paired comparison needs the "
                         "eval.json that `robotmover eval` writes, not a training-end summary")
    out: dict[tuple[str, int, int], float] = {}
    seen: dict[tuple[str, int], int] = {}
    for e in detail:
        try:
            clip, seed, score = str(e["clip"]), int(e["seed"]), float(e["score"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"{name}: an entry of episodes_detail lacks its clip, seed or score: {e!r}") from None
        k = seen[clip, seed] = seen.get((clip, seed), -1) + 1
        out[clip, seed, k] = score
    return out


def clip_means(name: str, summary: dict) -> dict[str, float]:
    """Each clip's episode score averaged over the noise seeds (and repeats) it was scored with."""
    return _means(episode_scores(name, summary))


def _means(episodes: dict[tuple[str, int, int], float]) -> dict[str, float]:
    per: dict[str, list[float]] = {}
    for (clip, _, _), score in sorted(episodes.items()):
        per.setdefault(clip, []).append(score)
    return {c: float(np.mean(v)) for c, v in per.items()}


def paired_differences(reference: list[tuple[str, dict]], runs: list[tuple[str, dict]]) -> dict:
    """``run - reference`` per clip for each of ``runs`` (name, summary), against the per-clip mean of the
    ``reference`` runs. Every run must have scored exactly the same (clip, seed, repeat) episodes as the
    first reference run (a ValueError names the first that did not)."""
    if not reference:
        raise ValueError("a paired comparison needs at least one reference run")
    base_name, base = reference[0]
    base_episodes = episode_scores(base_name, base)
    keys = set(base_episodes)
    means = [_means(base_episodes)]  # each run's per-clip means, its episodes parsed once, in order
    for name, s in [*reference[1:], *runs]:
        episodes = episode_scores(name, s)
        other = set(episodes)
        if other != keys:
            only_a, only_b = sorted(keys - other), sorted(other - keys)
            first = lambda k: f"clip {k[0]}, seed {k[1]}" + (f", repeat {k[2]}" if k[2] else "")  # noqa: E731
            what = (f"{len(only_a)} of {base_name}'s episodes are not in it (first: {first(only_a[0])})" if only_a
                    else f"it has {len(only_b)} episodes {base_name} has not (first: {first(only_b[0])})")
            raise ValueError(f"{name} was not scored on the same (clip, seed) episodes as {base_name}: {what}; "
                             "score both with the same --demos, --split, --clips and --seeds")
        means.append(_means(episodes))
    clips = sorted(means[0])
    ref = np.mean([[m[c] for c in clips] for m in means[:len(reference)]], axis=0)
    out = {"reference": [n for n, _ in reference], "clips": len(clips),
           "seeds": len({k[1] for k in keys}), "episodes": len(keys), "reference_mean": float(ref.mean()), "runs": []}
    for (name, _), cm in zip(runs, means[len(reference):]):
        d = np.asarray([cm[c] for c in clips], dtype=np.float64) - ref
        se = float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else float("nan")
        out["runs"].append({"run": name, "mean": float(np.mean([cm[c] for c in clips])),
                            "diff_mean": float(d.mean()), "diff_stderr": se,
                            "higher": int((d > 0).sum()), "lower": int((d < 0).sum())})
    return out
