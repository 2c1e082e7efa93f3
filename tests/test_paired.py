"""`robotmover compare --paired`: run-minus-reference differences paired over clips."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robotmover.cli import main
from train.paired import paired_differences


def _summary(scores: np.ndarray, clips, method="robotmover", order=None) -> dict:
    """An eval.json-like summary: ``scores[clip, seed]``; ``order`` permutes the episode list."""
    detail = [{"clip": c, "seed": s, "score": float(scores[i, s])} for i, c in enumerate(clips)
              for s in range(scores.shape[1])]
    if order is not None:
        detail = [detail[k] for k in order]
    return {"object": "chair", "mode": "sd", "method": method, "tracking_score_mean": float(scores.mean()),
            "tracking_score_std": float(scores.std()), "clips": len(clips), "seeds": scores.shape[1],
            "episodes_detail": detail}


def test_paired_differences_match_a_direct_per_clip_computation_on_random_scores():
    rng = np.random.default_rng()
    n, k = int(rng.integers(5, 30)), int(rng.integers(1, 4))
    clips = [f"clip_{i:03d}" for i in rng.permutation(n)]
    ref_a, ref_b, run = (rng.uniform(0, 1, (n, k)) for _ in range(3))
    out = paired_differences([("a", _summary(ref_a, clips)), ("b", _summary(ref_b, clips))],
                             [("run", _summary(run, clips, "rl", order=rng.permutation(n * k)))])
    d = run.mean(1) - 0.5 * (ref_a.mean(1) + ref_b.mean(1))  # float64, per clip
    r = out["runs"][0]
    assert out["clips"] == n and out["seeds"] == k and out["reference"] == ["a", "b"]
    assert r["diff_mean"] == pytest.approx(d.mean(), abs=1e-12)
    assert r["diff_stderr"] == pytest.approx(d.std(ddof=1) / np.sqrt(n), abs=1e-12)
    assert (r["higher"], r["lower"]) == (int((d > 0).sum()), int((d < 0).sum()))
    assert r["mean"] == pytest.approx(run.mean(), abs=1e-12)
    assert out["reference_mean"] == pytest.approx(0.5 * (ref_a.mean() + ref_b.mean()), abs=1e-12)


def test_paired_differences_refuse_runs_scored_on_other_episodes():
    clips = ["c0", "c1", "c2"]
    a = _summary(np.full((3, 2), 0.5), clips)
    other_clip = _summary(np.full((3, 2), 0.5), ["c0", "c1", "c9"])
    one_seed = _summary(np.full((3, 1), 0.5), clips)
    with pytest.raises(ValueError, match="same .clip, seed. episodes.*c2"):
        paired_differences([("a", a)], [("b", other_clip)])
    with pytest.raises(ValueError, match="same .clip, seed. episodes"):
        paired_differences([("a", a)], [("b", one_seed)])
    with pytest.raises(ValueError, match="episodes_detail"):
        paired_differences([("a", a)], [("b", {k: v for k, v in a.items() if k != "episodes_detail"})])
    # one more repeat of an episode than the reference has: a different layout, refused, naming the repeat
    twice = dict(a, episodes_detail=a["episodes_detail"] + a["episodes_detail"][:1])
    with pytest.raises(ValueError, match="same .clip, seed. episodes.*clip c0, seed 0, repeat 1"):
        paired_differences([("a", a)], [("b", twice)])


def test_paired_differences_pair_the_repeats_of_a_split_smaller_than_clips():
    """A held-out split of 3 clips scored with --clips 5 repeats 2 clips per seed (each in its own world, with
    its own reset noise): the k-th repeat pairs with the k-th, a clip's mean averages its repeats and seeds,
    and the seed count is the seeds', not episodes / clips."""
    names = ["c0", "c1", "c2", "c0", "c1"]  # eval_clips' np.resize of the split's order
    rng = np.random.default_rng()
    ref, run = rng.uniform(0, 1, (2, 5, 2))  # [slot, seed]
    mk = lambda sc: {"object": "chair", "mode": "sd", "method": "rl", "tracking_score_mean": float(sc.mean()),  # noqa: E731
                     "tracking_score_std": 0.0, "clips": 5, "seeds": 2,
                     "episodes_detail": [{"clip": names[i], "seed": s, "score": float(sc[i, s])}
                                         for s in range(2) for i in range(5)]}
    out = paired_differences([("ref", mk(ref))], [("run", mk(run))])
    assert out["clips"] == 3 and out["seeds"] == 2 and out["episodes"] == 10
    per_clip = lambda sc: np.array([sc[[i for i, n in enumerate(names) if n == c]].mean() for c in ("c0", "c1", "c2")])  # noqa: E731
    d = per_clip(run) - per_clip(ref)
    assert out["runs"][0]["diff_mean"] == pytest.approx(d.mean(), abs=1e-12)
    assert out["runs"][0]["diff_stderr"] == pytest.approx(d.std(ddof=1) / np.sqrt(3), abs=1e-12)


def test_compare_paired_prints_each_run_against_the_reference(tmp_path, capsys):
    clips = [f"c{i}" for i in range(4)]
    ref = np.array([[0.5, 0.6], [0.7, 0.7], [0.2, 0.4], [0.9, 0.8]])
    runs = {"rm-s0": (ref, "robotmover"), "rl-s0": (ref + np.array([[0.1], [0.1], [-0.1], [0.1]]), "rl")}
    for name, (scores, method) in runs.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "eval.json").write_text(json.dumps(_summary(scores, clips, method)))
    rm, rl = str(tmp_path / "rm-s0"), str(tmp_path / "rl-s0")
    assert main(["compare", rm, rl, "--paired", rm, "--out", str(tmp_path / "c.png")]) == 0
    text = capsys.readouterr().out
    assert "paired over 4 clips x 2 seeds" in text and "rl-s0" in text
    assert "+0.050 +- 0.050" in text and "higher on 3, lower on 1 of 4 clips" in text
    # the reference alone: nothing to compare; a reference without the evaluation file: named
    assert main(["compare", rm, "--paired", rm, "--out", str(tmp_path / "c.png")]) == 2
    assert "at least one other run" in capsys.readouterr().err
    assert main(["compare", rm, rl, "--paired", str(tmp_path / "none"), "--out", str(tmp_path / "c.png")]) == 2
    assert "none" in capsys.readouterr().err


def test_compare_draws_scripted_agents_beside_methods_and_pairs_them(tmp_path, capsys, monkeypatch):
    """`eval --agent` summaries carry the agent as their method (scripted, feedforward, ...): the comparison plot
    has a bar for each of them after the method table's (none is dropped; agents alone used to fail drawing an
    empty legend), and compare pairs one agent set-up against another."""
    import matplotlib.figure

    from robotmover.train.plots import METHOD_LABEL

    legends = []
    real = matplotlib.figure.Figure.savefig

    def keep_legend(fig, *a, **k):
        legends.append([t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()])
        return real(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep_legend)
    clips = ["c0", "c1", "c2"]
    base = np.array([[0.9, 0.8], [0.95, 0.9], [0.3, 0.5]])
    runs = {"scripted-a0": (base, "scripted"), "scripted-a2": (base + 0.02, "scripted"),
            "ff-a0": (base - 0.05, "feedforward"), "rm-s0": (base - 0.3, "robotmover")}
    for name, (scores, method) in runs.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "eval.json").write_text(json.dumps(_summary(scores, clips, method)))
    a0, a2 = str(tmp_path / "scripted-a0"), str(tmp_path / "scripted-a2")
    assert main(["compare", a0, a2, "--paired", a0, "--out", str(tmp_path / "agents.png")]) == 0
    assert "+0.020 +- 0.000" in capsys.readouterr().out and (tmp_path / "agents.png").stat().st_size > 0
    assert legends[-1] == ["scripted"]
    assert main(["compare", *(str(tmp_path / n) for n in runs), "--out", str(tmp_path / "all.png")]) == 0
    assert legends[-1] == [METHOD_LABEL["robotmover"], "feedforward", "scripted"]
