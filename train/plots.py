"""Figures: training curves, evaluation bars, the method comparison (the paper's bar plot)."""

from __future__ import annotations

import pathlib

import numpy as np

from robotmover.methods import METHODS

__all__ = ["comparison_bars", "plot_comparison", "plot_curves", "plot_evaluation", "plot_metric"]


def _save(fig, out: pathlib.Path) -> None:
    """Save a figure, creating its folder (check_writable accepts a path whose folders do not exist yet)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _env_steps(rows: list[dict]) -> np.ndarray:
    """Cumulative environment steps after each row: ``env_steps`` if logged, else steps/s x iteration time."""
    if rows and "env_steps" in rows[0]:
        return np.array([r["env_steps"] for r in rows], dtype=np.float64)
    per = [r["steps_per_s"] * (r["collect_s"] + r["learn_s"]) for r in rows]
    return np.cumsum(np.round(per))


def _termination_columns(rows: list[dict]) -> dict[str, str]:
    """``{reason: column}`` for per-iteration termination shares or counts, where progress.csv has them."""
    from robotmover.kernels.episode import REASON_BITS

    if not rows:
        return {}
    cols = {}
    for reason in REASON_BITS:
        for prefix in ("term_", "termination_", "terminations/", "ended_", "Episode_Termination/"):
            if f"{prefix}{reason}" in rows[0]:
                cols[reason] = f"{prefix}{reason}"
                break
    return cols


def plot_curves(rows: list[dict], out, *, title: str = "") -> pathlib.Path:
    """Training curves against environment steps (left) and wall time (right).

    Rows: tracking score, mean episode reward, episode length, and the share of each termination
    reason where ``progress.csv`` has those columns. Each row shares its y axis and each column
    its x axis, so every axis is labelled once.
    """
    plt = _plt()
    out = pathlib.Path(out)
    terms = _termination_columns(rows)
    metrics = [("tracking_score", "tracking score", "tab:green"), ("mean_reward", "mean episode\nreward", "tab:blue"),
               ("episode_length_s", "episode length [s]", "tab:purple")]
    n = len(metrics) + bool(terms)
    fig, axes = plt.subplots(n, 2, figsize=(10, 2.2 * n + 0.8), sharex="col", sharey="row", constrained_layout=True,
                             squeeze=False)
    if rows:
        steps = _env_steps(rows)
        wall = np.array([r["wall_s"] for r in rows]) / 60.0
        for col, x in enumerate((steps, wall)):
            for i, (key, label, color) in enumerate(metrics):
                ax = axes[i, col]
                ax.plot(x, [r.get(key, np.nan) for r in rows], color=color, label="training episodes")
                if col == 0:
                    ax.set_ylabel(label)
            held = held_out_rows(rows)
            if held.any():  # the periodic quick evaluation on held-out clips (what best.pt is chosen by)
                axes[0, col].plot(x[held], [rows[j]["eval_score"] for j in np.flatnonzero(held)], "o-", ms=3,
                                  color="tab:red", label="held-out clips")
                if col == 1:
                    axes[0, col].legend(fontsize=7, loc="lower right")
            if terms:
                ax = axes[-1, col]
                values = np.array([[r[c] for c in terms.values()] for r in rows], dtype=np.float64)
                total = values.sum(axis=1, keepdims=True)
                shares = np.divide(values, total, out=np.zeros_like(values), where=total > 0)
                ax.stackplot(x, shares.T, labels=list(terms), alpha=0.85)
                ax.set_ylim(0.0, 1.0)
                if col == 0:
                    ax.set_ylabel("episode ends")
                else:
                    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
        axes[0, 0].set_ylim(0.0, 1.0)
        axes[-1, 0].set_xlabel("environment steps")
        axes[-1, 1].set_xlabel("wall time [min]")
        for ax in axes.ravel():
            ax.grid(alpha=0.3)
    fig.suptitle(title or "training")
    _save(fig, out)
    plt.close(fig)
    return out


def held_out_rows(rows: list[dict]) -> np.ndarray:
    """Which rows carry a held-out quick evaluation (``eval_score`` a finite number; empty cells do not)."""
    def finite(v) -> bool:
        try:
            return bool(np.isfinite(float(v)))
        except (TypeError, ValueError):
            return False

    return np.array([finite(r.get("eval_score")) for r in rows], dtype=bool)


def plot_time_to_score(runs: dict[str, list[dict]], out, *, title: str = "") -> pathlib.Path:
    """Quick-evaluation tracking score against environment steps (left) and wall time (right), one line per run.

    ``runs`` maps a label to a run's ``progress.csv`` rows; the points are the periodic quick
    evaluations (``eval_score``) that training writes every ``best_eval_interval`` iterations, on the
    held-out clips or on the run's ``best_eval_demos`` validation set (say which in ``title``). Raises
    ValueError when a run has none."""
    plt = _plt()
    out = pathlib.Path(out)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True, constrained_layout=True)
    # no two runs drawn alike: tab10 (tab20 past ten runs), then the line styles, before a look repeats
    colors = plt.get_cmap("tab10" if len(runs) <= 10 else "tab20").colors
    styles = ("-", "--", ":", "-.")
    for n, (label, rows) in enumerate(runs.items()):
        held = held_out_rows(rows)
        if not held.any():
            raise ValueError(f"{label}: its progress.csv has no held-out evaluation (eval_score) to plot")
        idx = np.flatnonzero(held)
        score = [rows[j]["eval_score"] for j in idx]
        steps, wall = _env_steps(rows)[idx], np.array([rows[j]["wall_s"] for j in idx]) / 60.0
        look = dict(color=colors[n % len(colors)], ls=styles[(n // len(colors)) % len(styles)], marker="o", ms=3)
        axes[0].plot(steps, score, label=label, **look)
        axes[1].plot(wall, score, **look)
    axes[0].set_xlabel("environment steps")
    axes[1].set_xlabel("wall time [min]")
    axes[0].set_ylabel("tracking score, quick evaluation")
    axes[0].set_ylim(0.0, 1.0)
    axes[0].legend(fontsize=7, loc="lower right")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title or "time to score")
    _save(fig, out)
    plt.close(fig)
    return out


def plot_evaluation(summary: dict, out) -> pathlib.Path:
    """Per-clip tracking scores of one evaluation: a bar per clip (mean over seeds), its spread, every episode."""
    plt = _plt()
    out = pathlib.Path(out)
    detail = summary["episodes_detail"]
    clips = sorted({d["clip"] for d in detail})
    scores = [[d["score"] for d in detail if d["clip"] == c] for c in clips]
    means = [np.mean(v) for v in scores]
    stds = [np.std(v) for v in scores]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.55 * len(clips) + 2.0), 4.2), constrained_layout=True)
    x = np.arange(len(clips))
    ax.bar(x, means, width=0.7, yerr=stds, color="tab:green", alpha=0.8, capsize=3, ecolor="0.25",
           label="mean over seeds (± std)")
    for i, v in enumerate(scores):  # every episode as a dot, spread a little sideways
        ax.scatter(i + np.linspace(-0.18, 0.18, len(v)) if len(v) > 1 else [i], v, s=10, color="0.15", zorder=3,
                   label="episode" if i == 0 else None)
    ax.axhline(summary["tracking_score_mean"], color="tab:red", lw=1, ls="--", label="overall mean")
    ax.set_xticks(x, clips, rotation=60, ha="right", fontsize=7)
    ax.set_xlim(-0.6, len(clips) - 0.4)
    ax.set_ylim(0, 1)
    ax.set_ylabel("tracking score")
    label = METHOD_LABEL.get(summary["method"], summary["method"])
    success = f", success {summary['success_rate']:.0%}" if "success_rate" in summary else ""
    ax.set_title(f"{summary['object']} {summary['mode'].upper()} {label}: tracking score "
                 f"{summary['tracking_score_mean']:.3f} \u00b1 {summary['tracking_score_std']:.3f}\n"
                 f"{summary['clips']} clips \u00d7 {summary['seeds']} seeds{success}", fontsize=10)
    ax.legend(fontsize=7, loc="upper right")
    _save(fig, out)
    plt.close(fig)
    return out


METHOD_LABEL = {m.name: m.label for m in METHODS.values()}  # the method table's printed names


def _bar_order(groups: dict) -> list[tuple[str, str]]:
    """Every (method, variant) of ``groups``: the method table's order, then scripted agents (eval --agent)."""
    order = {m: i for i, m in enumerate(METHODS)}
    return sorted({b for k in groups for b in groups[k]}, key=lambda b: (order.get(b[0], len(order)), b[0], b[1]))


def _bar_label(method: str, variant: str) -> str:
    return METHOD_LABEL.get(method, method) + (f" ({variant})" if variant else "")


def comparison_bars(groups: dict) -> list[dict]:
    """The bars :func:`plot_comparison` draws, in its order within each (object, mode): one dict per bar with
    ``object``, ``mode``, ``method``, ``variant``, ``label`` ("method (variant)"), ``n`` (runs), ``mean``
    (of the runs' mean scores) and ``std`` (their sample std, n - 1; ``None`` for one run: the spread over
    training seeds is not measured, not zero). ``groups`` as :func:`plot_comparison` takes it."""
    bars = _bar_order(groups)
    out = []
    for o, md in sorted(groups):
        for meth, variant in bars:
            v = groups[(o, md)].get((meth, variant))
            if v:
                out.append({"object": o, "mode": md, "method": meth, "variant": variant,
                            "label": _bar_label(meth, variant),
                            "n": len(v), "mean": float(np.mean(v)),
                            "std": float(np.std(v, ddof=1)) if len(v) > 1 else None})
    return out


def plot_comparison(groups: dict, out) -> pathlib.Path:
    """Bars of tracking score per (object, mode), one bar per method and set-up variant: mean and sample
    std (n - 1) over runs, the number of runs written above each bar (a bar of one run has no error bar:
    its spread over training seeds is not measured, not zero).

    ``groups`` maps (object, mode) -> (method, variant) -> list of per-run mean scores (``variant`` from
    :func:`robotmover.train.variants.run_variants`, ``""`` for a method's only set-up); a variant's bar is
    labelled "method (variant)".
    """
    plt = _plt()
    out = pathlib.Path(out)
    keys = sorted(groups)
    bars = _bar_order(groups)
    labels = [_bar_label(m, v) for m, v in bars]
    at = {(b["object"], b["mode"], b["method"], b["variant"]): b for b in comparison_bars(groups)}
    width = 0.8 / max(len(bars), 1)
    long = max((len(t) for t in labels), default=0) > 24
    fig, ax = plt.subplots(figsize=(max(6, 2.2 * len(keys)), 4 + (0.22 * len(bars) if long else 0)),
                           constrained_layout=True)
    for j, (bar, label) in enumerate(zip(bars, labels)):
        xs, ys, es, ns = [], [], [], []
        for i, k in enumerate(keys):
            b = at.get((*k, *bar))
            if b:
                xs.append(i + (j - (len(bars) - 1) / 2) * width)
                ys.append(b["mean"])
                es.append(b["std"] or 0.0)  # the seeds' sample std, as the tables give
                ns.append(b["n"])
        ax.bar(xs, ys, width=width, label=label)
        multi = [i for i, n in enumerate(ns) if n > 1]
        if multi:
            ax.errorbar([xs[i] for i in multi], [ys[i] for i in multi], yerr=[es[i] for i in multi],
                        fmt="none", ecolor="black", capsize=3)
        for x, y, e, n in zip(xs, ys, es, ns):
            ax.text(x, min(y + e, 1.0) + 0.01, f"n={n}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(range(len(keys)), [f"{o} {md.upper()}" for o, md in keys])
    ax.set_ylim(0, 1)
    ax.set_ylabel("tracking score")
    if long:  # variant labels: one per line, below the axes
        fig.legend(ncol=1, fontsize=7, loc="outside lower center")
    else:
        ax.legend(ncol=max(len(bars), 1), fontsize=8, loc="upper center")
    _save(fig, out)
    plt.close(fig)
    return out


def plot_metric(name: str, result: dict, out, *, title: str = "") -> pathlib.Path:
    """One metric of ``robotmover metrics`` (:mod:`robotmover.train.metrics`) as a figure.

    LIN-CAP / ANG-CAP: successful trials of every visited level against the ``need`` line;
    DIV-ROB / IC-ROB: success rate per object / per initial contact pose; STT-CON / MTT-CON:
    endpoint position and heading error per trajectory (every trial a dot, the mean a bar).
    """
    from .metrics import format_value

    plt = _plt()
    out = pathlib.Path(out)
    head = f"{title}{': ' if title else ''}{name} = {format_value(name, result)}"
    if name.endswith("CON"):
        rows = result["trajectories"]
        fig, axes = plt.subplots(1, 2, figsize=(max(7.0, 1.3 * len(rows) + 3.0), 3.8), constrained_layout=True)
        x = np.arange(len(rows))
        for ax, key, label in ((axes[0], "position_error_m", "endpoint position error [m]"),
                               (axes[1], "heading_error_rad", "endpoint heading error [rad]")):
            means = [np.mean(r[key]) if r[key] else 0.0 for r in rows]
            ax.bar(x, means, width=0.6, color="tab:blue", alpha=0.7)
            for i, r in enumerate(rows):
                if r[key]:
                    ax.scatter(np.full(len(r[key]), i), r[key], s=10, color="0.15", zorder=3)
                else:
                    ax.text(i, 0.0, "none\nlasted", ha="center", va="bottom", fontsize=7)
            ax.set_xticks(x, [f"{r['trajectory']}\n{r['completed']}/{r['trials']}" for r in rows], fontsize=7)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3, axis="y")
        fig.suptitle(head, fontsize=10)
    else:
        fig, ax = plt.subplots(figsize=(7.0, 3.8), constrained_layout=True)
        if name.endswith("CAP"):
            levels = result["levels"]
            x = [r["level"] for r in levels]
            colors = ["tab:green" if r["sustained"] else "tab:red" for r in levels]
            ax.bar(x, [r["successes"] for r in levels], width=0.8 * result["step"], color=colors, alpha=0.8)
            ax.axhline(result["need"], color="0.3", ls="--", lw=1, label=f"need {result['need']} of "
                                                                          f"{result['trials_per_level']}")
            ax.set_xlabel(f"commanded level [{result['unit']}] (visited in order from {result['start']})")
            ax.set_ylabel("trials that sustained it")
            ax.set_ylim(0, result["trials_per_level"] + 0.5)
            ax.legend(fontsize=8)
        else:
            rows = result["objects"] if name == "DIV-ROB" else result["poses"]
            labels = [r["object"] if name == "DIV-ROB" else
                      f"{r['pose']}\n{r['lateral_m']:+.3f} m, {r['yaw_rad']:+.2f} rad" for r in rows]
            rates = [r["successes"] / r["trials"] for r in rows]
            ax.bar(np.arange(len(rows)), rates, width=0.6, color="tab:green", alpha=0.8)
            for i, (r, rate) in enumerate(zip(rows, rates)):
                ended = ", ".join(f"{k} {v}" for k, v in r["ended_by"].items())
                ax.text(i, min(rate, 0.8) + 0.03, f"{r['successes']}/{r['trials']}\n{r['lasted']} lasted"
                        + (f"\n({ended})" if ended else ""), ha="center", va="bottom", fontsize=7)
            ax.set_xticks(np.arange(len(rows)), labels, fontsize=8)
            ax.set_ylim(0, 1.05)
            ax.set_ylabel("success rate")
        ax.grid(alpha=0.3, axis="y")
        ax.set_title(head, fontsize=10)
    _save(fig, out)
    plt.close(fig)
    return out
