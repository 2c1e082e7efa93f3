"""Figures: training curves against env steps and wall time, evaluation bars with their spread."""

from __future__ import annotations

import numpy as np
import pytest

from robotmover.train.plots import _env_steps, _termination_columns, plot_curves, plot_evaluation


def _rows(n=5, terms=False):
    rows = []
    for i in range(n):
        r = {"iteration": i, "wall_s": 10.0 * (i + 1), "steps_per_s": 100.0, "collect_s": 0.6, "learn_s": 0.4,
             "mean_reward": 0.1 * i, "episode_length_s": 1.0 + i, "tracking_score": 0.1 * i}
        if terms:
            r.update(term_time_out=i, term_dropped=2.0, term_collision=0.0)
        rows.append(r)
    return rows


def test_env_steps_accumulate_each_iteration():
    assert _env_steps(_rows(3)).tolist() == [100.0, 200.0, 300.0], "100 steps/s x 1 s per iteration"
    assert _env_steps([{**r, "env_steps": 7.0 * k} for k, r in enumerate(_rows(2))]).tolist() == [0.0, 7.0]


def test_curves_add_a_termination_row_only_when_progress_has_the_columns(tmp_path):
    import imageio.v3 as iio

    assert _termination_columns(_rows(2)) == {}
    assert _termination_columns(_rows(2, terms=True)) == {"time_out": "term_time_out", "dropped": "term_dropped",
                                                          "collision": "term_collision"}
    plain = iio.imread(plot_curves(_rows(), tmp_path / "a.png"))
    with_terms = iio.imread(plot_curves(_rows(terms=True), tmp_path / "b.png"))
    assert with_terms.shape[0] > plain.shape[0] * 1.2, "a fourth row of plots"
    plot_curves([], tmp_path / "empty.png")  # a run with no finished iteration still gets a figure


def test_curve_axes_are_labelled_once(tmp_path, monkeypatch):
    import matplotlib.figure

    saved = {}
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: saved.setdefault("fig", fig))
    plot_curves(_rows(terms=True), tmp_path / "c.png")
    axes = np.array(saved["fig"].axes[:8]).reshape(4, 2)
    assert [a.get_ylabel() for a in axes[:, 1]] == [""] * 4, "the right column shares the left one's y labels"
    assert [a.get_xlabel() for a in axes[:-1].ravel()] == [""] * 6
    assert (axes[-1, 0].get_xlabel(), axes[-1, 1].get_xlabel()) == ("environment steps", "wall time [min]")


def test_evaluation_plot_title_has_mean_plus_minus_std(tmp_path, monkeypatch):
    import matplotlib.figure

    detail = [{"clip": f"c{k % 3}", "seed": k // 3, "score": 0.1 * k, "steps": 10, "clip_steps": 10} for k in range(6)]
    summary = {"object": "chair", "mode": "sd", "method": "robotmover", "clips": 3, "seeds": 2,
               "tracking_score_mean": 0.25, "tracking_score_std": 0.17, "success_rate": 0.5, "episodes_detail": detail}
    saved = {}
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: saved.setdefault("fig", fig))
    plot_evaluation(summary, tmp_path / "e.png")
    ax = saved["fig"].axes[0]
    assert "0.250 \u00b1 0.170" in ax.get_title() and "RobotMover" in ax.get_title()
    bars = ax.patches
    assert len(bars) == 3 and bars[0].get_width() == pytest.approx(0.7)
    assert sum(len(c.get_offsets()) for c in ax.collections if hasattr(c, "get_offsets")) >= 6, "every episode drawn"


def test_time_to_score_draws_no_two_runs_alike(tmp_path, monkeypatch):
    """Past ten runs matplotlib's default cycle repeats its colours (the twelfth and thirteenth sessions'
    11-run comparison drew two runs in one blue): every run gets its own colour and line style."""
    import matplotlib.figure

    from robotmover.train.plots import plot_time_to_score

    looks = []
    real = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: (looks.append(
        [(l.get_color() if isinstance(l.get_color(), str) else tuple(l.get_color()), l.get_linestyle())
         for l in fig.axes[0].get_lines()]), real(fig, *a, **k))[1])
    rng = np.random.default_rng()
    runs = {}
    for n in range(23):
        rows = [{"iteration": i, "wall_s": 10.0 * (i + 1), "steps_per_s": 1000.0, "collect_s": 8.0, "learn_s": 2.0,
                 "eval_score": float(rng.uniform()) if i % 2 else float("nan")} for i in range(6)]
        runs[f"run{n}"] = rows
    for count in (3, 11, 23):
        plot_time_to_score(dict(list(runs.items())[:count]), tmp_path / f"t{count}.png")
        assert len(looks[-1]) == count and len(set(looks[-1])) == count, looks[-1]
