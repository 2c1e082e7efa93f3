"""Figures: training curves, evaluation bars, the method comparison (the paper's bar plot)."""

from __future__ import annotations

import pathlib

import numpy as np

__all__ = ["plot_comparison", "plot_curves", "plot_evaluation"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(rows: list[dict], out, *, title: str = "") -> pathlib.Path:
    """Mean episode reward and tracking score against iterations and against wall time."""
    plt = _plt()
    out = pathlib.Path(out)
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), constrained_layout=True)
    if rows:
        it = np.array([r["iteration"] for r in rows]) + 1
        wall = np.array([r["wall_s"] for r in rows]) / 60.0
        for col, (x, label) in enumerate(((it, "iteration"), (wall, "wall time [min]"))):
            axes[0, col].plot(x, [r["mean_reward"] for r in rows], color="tab:blue")
            axes[0, col].set_ylabel("mean episode reward")
            axes[1, col].plot(x, [r["tracking_score"] for r in rows], color="tab:green")
            axes[1, col].set_ylabel("tracking score")
            axes[1, col].set_ylim(0.0, 1.0)
            axes[1, col].set_xlabel(label)
            for ax in axes[:, col]:
                ax.grid(alpha=0.3)
    fig.suptitle(title or "training")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_evaluation(summary: dict, out) -> pathlib.Path:
    """Per-clip tracking scores of one evaluation."""
    plt = _plt()
    out = pathlib.Path(out)
    detail = summary["episodes_detail"]
    clips = sorted({d["clip"] for d in detail})
    means = [np.mean([d["score"] for d in detail if d["clip"] == c]) for c in clips]
    stds = [np.std([d["score"] for d in detail if d["clip"] == c]) for c in clips]
    fig, ax = plt.subplots(figsize=(max(6, 0.6 * len(clips)), 4), constrained_layout=True)
    ax.bar(range(len(clips)), means, yerr=stds, color="tab:green", capsize=3)
    ax.set_xticks(range(len(clips)), clips, rotation=60, ha="right", fontsize=7)
    ax.set_ylim(0, 1)
    ax.set_ylabel("tracking score")
    ax.set_title(f"{summary['object']} {summary['mode'].upper()} {summary['method']}: "
                 f"{summary['tracking_score_mean']:.3f} +- {summary['tracking_score_std']:.3f} "
                 f"({summary['clips']} clips x {summary['seeds']} seeds)")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


METHOD_ORDER = ("robotmover", "rl", "rl_ee", "rl_ik", "rl_ig")
METHOD_LABEL = {"robotmover": "RobotMover", "rl": "RL", "rl_ee": "RL-EE", "rl_ik": "RL-IK", "rl_ig": "RL-IG"}


def plot_comparison(groups: dict, out) -> pathlib.Path:
    """Bars of tracking score per (object, mode), one bar per method: mean and std over runs.

    ``groups`` maps (object, mode) -> method -> list of per-run mean scores.
    """
    plt = _plt()
    out = pathlib.Path(out)
    keys = sorted(groups)
    methods = [m for m in METHOD_ORDER if any(m in groups[k] for k in keys)]
    width = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(max(6, 2.2 * len(keys)), 4), constrained_layout=True)
    for j, m in enumerate(methods):
        xs, ys, es = [], [], []
        for i, k in enumerate(keys):
            if m in groups[k]:
                xs.append(i + (j - (len(methods) - 1) / 2) * width)
                ys.append(np.mean(groups[k][m]))
                es.append(np.std(groups[k][m]))
        ax.bar(xs, ys, width=width, yerr=es, capsize=3, label=METHOD_LABEL.get(m, m))
    ax.set_xticks(range(len(keys)), [f"{o} {md.upper()}" for o, md in keys])
    ax.set_ylim(0, 1)
    ax.set_ylabel("tracking score")
    ax.legend(ncol=len(methods), fontsize=8, loc="upper center")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
