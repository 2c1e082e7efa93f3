"""`robotmover compare --paired`: run-minus-reference differences paired over clips."""

from __future__ import annotations

import dataclasses
import json
import pathlib
import re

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


def _write_run(d: pathlib.Path, scores, clips, method, sets=None, seed=0):
    """A run folder: eval.json and (``sets`` not None) a config.json of the defaults with ``sets`` applied."""
    from robotmover.config import override
    from robotmover.train.checkpoint import Run
    from robotmover.train.config import TrainConfig

    d.mkdir()
    (d / "eval.json").write_text(json.dumps(_summary(scores, clips, method)))
    if sets is not None:
        cfg = TrainConfig()
        cfg = dataclasses.replace(cfg, env=override(cfg.env, [f"reward.method={method}", f"seed={seed}", *sets]),
                                  run_dir=str(d))
        Run(d).write_config(cfg)
    return str(d)


def test_compare_gives_each_set_up_variant_of_a_method_its_own_bar(tmp_path, capsys, monkeypatch):
    """Runs of one method trained with other settings (here RL with and without the contact gate) are not
    seeds of one set-up: each variant gets its bar, labelled by the settings that differ, while runs that
    differ only by seed and run folder share one; a run without config.json among configured ones is its
    own bar; an older config without a newer key is read with that key's default, so it is no variant."""
    import matplotlib.figure
    from matplotlib.container import ErrorbarContainer

    legends, heights, errors = [], [], []
    real = matplotlib.figure.Figure.savefig

    def keep(fig, *a, **k):
        legends.append([t.get_text() for t in (fig.legends[0].get_texts() if fig.legends else
                                                fig.axes[0].get_legend().get_texts())])
        heights.append([round(p.get_height(), 6) for p in fig.axes[0].patches])
        errors.append([(seg[1][1] - seg[0][1]) / 2 for c in fig.axes[0].containers
                       if isinstance(c, ErrorbarContainer) for seg in c.lines[2][0].get_segments()])
        return real(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    rng = np.random.default_rng()
    clips = ["c0", "c1", "c2"]
    sc = {n: rng.uniform(0.2, 0.9, (3, 2)) for n in ("rm0", "rm1", "rl0", "rl1", "gate0", "bare")}
    runs = [_write_run(tmp_path / "rm0", sc["rm0"], clips, "robotmover", [], seed=0),
            _write_run(tmp_path / "rm1", sc["rm1"], clips, "robotmover", [], seed=1),
            _write_run(tmp_path / "rl0", sc["rl0"], clips, "rl", [], seed=0),
            _write_run(tmp_path / "rl1", sc["rl1"], clips, "rl", [], seed=1),
            _write_run(tmp_path / "gate0", sc["gate0"], clips, "rl", ["reward.gate_baselines=true"]),
            _write_run(tmp_path / "bare", sc["bare"], clips, "rl")]
    # rm1 written before ppo.device_update existed: read with its default, still a seed of rm0's set-up
    cfg = json.loads((tmp_path / "rm1" / "config.json").read_text())
    del cfg["ppo"]["device_update"]
    (tmp_path / "rm1" / "config.json").write_text(json.dumps(cfg))
    assert main(["compare", *runs, "--out", str(tmp_path / "v.png")]) == 0
    out = capsys.readouterr().out
    assert legends[-1] == ["RobotMover", "RL (config.json=absent)", "RL (reward.gate_baselines=False)",
                           "RL (reward.gate_baselines=True)"]
    mean = lambda *n: np.mean([sc[k].mean() for k in n])  # noqa: E731
    assert heights[-1] == [round(mean("rm0", "rm1"), 6), round(mean("bare"), 6), round(mean("rl0", "rl1"), 6),
                           round(mean("gate0"), 6)], "each bar the mean of its own variant's runs"
    assert errors[-1] == pytest.approx([np.std([sc["rm0"].mean(), sc["rm1"].mean()], ddof=1),
                                        np.std([sc["rl0"].mean(), sc["rl1"].mean()], ddof=1)]), \
        "error bars: the runs' sample std, as the results tables give it; none on the one-run bars"
    assert "gate0  [reward.gate_baselines=True]" in out and "rl1  [reward.gate_baselines=False]" in out
    assert "rm1  [" not in out, "seeds of one set-up carry no variant"
    # the same run twice would count twice in its bar's mean: refused by name
    assert main(["compare", runs[0], runs[1], runs[0], "--out", str(tmp_path / "w.png")]) == 2
    assert "rm0 is given twice" in capsys.readouterr().err


def _record_legends(monkeypatch) -> list:
    """A list that gets each saved figure's legend entries (the figure's legend, else its first axes'), in
    the order the figures are saved; the figures are still written."""
    import matplotlib.figure

    legends = []
    real = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: (legends.append(
        [t.get_text() for t in (fig.legends[0] if fig.legends else fig.axes[0].get_legend()).get_texts()]),
        real(fig, *a, **k))[1])
    return legends


def test_compare_tells_agents_scored_in_other_set_ups_apart(tmp_path, capsys, monkeypatch):
    """`eval --agent NAME --set ...` records its overrides (as a checkpoint's evaluation does), and compare
    draws the agent in each set-up as a bar of its own instead of averaging them."""
    legends = _record_legends(monkeypatch)
    short, plain = tmp_path / "short", tmp_path / "plain"
    common = ["eval", "--agent", "zero", "--device", "cpu", "--clips", "1", "--seeds", "1"]
    assert main([*common, "--set", "termination.episode_length_s=1.0", "--out", str(short)]) == 0
    assert main([*common, "--set", "termination.episode_length_s=1.5", "--out", str(plain)]) == 0
    ev = json.loads((short / "eval.json").read_text())
    assert ev["env_overrides"] == ["termination.episode_length_s=1.0"]
    assert all(e["steps"] <= 20 for e in ev["episodes_detail"])
    capsys.readouterr()
    assert main(["compare", str(short), str(plain), "--out", str(tmp_path / "a.png")]) == 0
    assert legends[-1] == ["zero (eval --set=termination.episode_length_s=1.0)",
                           "zero (eval --set=termination.episode_length_s=1.5)"]


def _write_progress(d: pathlib.Path, minutes: float, iterations: int = 4, rate: float = 1000.0):
    """A progress.csv of ``iterations`` rows ending at ``minutes`` of wall time, ``rate`` env-steps/s."""
    per = minutes * 60.0 / iterations
    lines = ["iteration,wall_s,steps_per_s,collect_s,learn_s"]
    lines += [f"{i},{per * (i + 1):.2f},{rate},{per * 0.8:.4f},{per * 0.2:.4f}" for i in range(iterations)]
    (d / "progress.csv").write_text("\n".join(lines) + "\n")


def test_compare_tells_runs_trained_for_other_wall_times_apart(tmp_path, capsys, monkeypatch):
    """`--max-minutes` is not in config.json, so a 3.5- and an 8-minute run of one set-up read as seeds of
    it: compare reads each run's budget from its progress.csv, gives runs of one method more than 10 %
    apart a bar per budget, prints the budget of every run, and notes a plot whose bars are not at one
    budget; runs within 10 % (8.0 and 8.6 min) stay seeds of one bar."""
    import matplotlib.figure

    legends, heights, counts, errorbars = [], [], [], []
    real = matplotlib.figure.Figure.savefig

    def keep(fig, *a, **k):
        legends.append([t.get_text() for t in (fig.legends[0] if fig.legends else fig.axes[0].get_legend()).get_texts()])
        heights.append([round(p.get_height(), 6) for p in fig.axes[0].patches])
        counts.append([t.get_text() for t in fig.axes[0].texts])
        errorbars.append(sum(len(c.get_segments()) for c in fig.axes[0].collections))
        return real(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    rng = np.random.default_rng()
    clips = ["c0", "c1"]
    minutes = {"short0": 3.5, "short1": 3.6, "long0": 8.0, "long1": 8.6, "rl0": 3.5}
    sc = {n: rng.uniform(0.2, 0.9, (2, 2)) for n in minutes}
    runs = {}
    for k, (n, m) in enumerate(minutes.items()):
        runs[n] = _write_run(tmp_path / n, sc[n], clips, "rl" if n.startswith("rl") else "robotmover", [], seed=k)
        _write_progress(tmp_path / n, m)
    assert main(["compare", *runs.values(), "--out", str(tmp_path / "b.png")]) == 0
    out = capsys.readouterr().out
    assert legends[-1] == ["RobotMover (trained 3.5-3.6 min, 0.2 M)", "RobotMover (trained 8.0-8.6 min, 0.5 M)", "RL"]
    mean = lambda *n: round(float(np.mean([sc[k].mean() for k in n])), 6)  # noqa: E731
    assert heights[-1] == [mean("short0", "short1"), mean("long0", "long1"), mean("rl0")]
    # each bar names its number of runs; the one-run bar has no error bar (its seed spread is unmeasured)
    assert counts[-1] == ["n=2", "n=2", "n=1"] and errorbars[-1] == 2
    assert re.search(r"8\.6 min, 0\.5 M +long1  \[trained 8\.0-8\.6 min, 0\.5 M\]", out), out
    assert "note: the chair sd runs trained for 0.2 to 0.5 M env-steps and 3.5 to 8.6 minutes" in out
    # one sample budget in less wall time (a faster card): a seed of the same bar, and a note that says so
    fast = _write_run(tmp_path / "fast", sc["long0"], clips, "robotmover", [], seed=9)
    _write_progress(tmp_path / "fast", 7.2, rate=1000.0 * 8.0 / 7.2)
    assert main(["compare", runs["long0"], runs["long1"], fast, runs["short0"], "--out", str(tmp_path / "f.png")]) == 0
    out = capsys.readouterr().out
    assert legends[-1] == ["RobotMover (trained 3.5 min, 0.2 M)", "RobotMover (trained 7.2-8.6 min, 0.5 M)"], out
    assert main(["compare", runs["long0"], fast, "--out", str(tmp_path / "g.png")]) == 0
    out = capsys.readouterr().out
    assert legends[-1] == ["RobotMover"]
    assert ("note: the chair sd runs trained for 0.5 to 0.5 M env-steps and 7.2 to 8.0 minutes of wall time "
            "(progress.csv): one budget by their env-steps, other wall times") in out
    # one wall time on a slower machine (0.8x the steps): a seed of the same bar, no note
    slow = _write_run(tmp_path / "slow", sc["short1"], clips, "robotmover", [], seed=8)
    _write_progress(tmp_path / "slow", 3.5, rate=800.0)
    assert main(["compare", runs["short0"], slow, "--out", str(tmp_path / "h.png")]) == 0
    out = capsys.readouterr().out
    assert legends[-1] == ["RobotMover"] and "note:" not in out, out
    assert main(["compare", runs["short0"], slow, runs["long0"], "--out", str(tmp_path / "i.png")]) == 0
    assert legends[-1] == ["RobotMover (trained 3.5 min, 0.2 M)", "RobotMover (trained 8.0 min, 0.5 M)"]
    capsys.readouterr()
    # one budget per method: no budget labels, no note; a run without progress.csv among timed ones is named
    assert main(["compare", runs["short0"], runs["short1"], runs["rl0"], "--out", str(tmp_path / "c.png")]) == 0
    out = capsys.readouterr().out
    assert legends[-1] == ["RobotMover", "RL"] and "note:" not in out
    (tmp_path / "short1" / "progress.csv").unlink()
    assert main(["compare", runs["short0"], runs["short1"], "--out", str(tmp_path / "d.png")]) == 0
    assert legends[-1] == ["RobotMover (trained 3.5 min, 0.2 M)", "RobotMover (trained ?)"]
    # a progress.csv of other columns: its budget is unknown (no wall_s) or its steps are (no rates)
    (tmp_path / "short1" / "progress.csv").write_text("iteration,mean_reward\n0,1.0\n")
    (tmp_path / "long0" / "progress.csv").write_text("iteration,wall_s\n0,480.0\n")
    capsys.readouterr()
    assert main(["compare", runs["short0"], runs["short1"], runs["long0"], "--out", str(tmp_path / "e.png")]) == 0
    out = capsys.readouterr().out
    assert legends[-1] == ["RobotMover (trained 3.5 min, 0.2 M)", "RobotMover (trained 8.0 min)", "RobotMover (trained ?)"]
    assert re.search(r"8\.0 min, \? M +long0", out), out


def test_compare_reads_the_iteration_cap_as_a_budget_not_a_set_up(tmp_path, capsys, monkeypatch):
    """`--iterations` caps a run as `--max-minutes` does: two runs that differ only by their cap are seeds of
    one bar when they trained at one budget (progress.csv), and bars of their own when they did not; another
    learning setting beside the cap still makes a variant."""
    legends = _record_legends(monkeypatch)
    rng = np.random.default_rng()
    clips = ["c0", "c1"]
    runs = {}
    for k, (name, cap, minutes, sets) in enumerate((("capped", 500, 7.5, []), ("timed", 100000, 8.0, []),
                                                     ("short", 100000, 3.5, []),
                                                     ("wpos", 500, 8.0, ["reward.w_pos=3.0"]))):
        runs[name] = _write_run(tmp_path / name, rng.uniform(0.2, 0.9, (2, 2)), clips, "rl", sets, seed=k)
        cfg = json.loads((tmp_path / name / "config.json").read_text())
        assert "iterations" in cfg, "the cap is in config.json: what this test is about"
        cfg["iterations"] = cap
        (tmp_path / name / "config.json").write_text(json.dumps(cfg))
        _write_progress(tmp_path / name, minutes)
    assert main(["compare", runs["capped"], runs["timed"], "--out", str(tmp_path / "a.png")]) == 0
    assert legends[-1] == ["RL"], "a 500-iteration cap and a wall-time stop at one budget: one set-up"
    assert "iterations=" not in capsys.readouterr().out
    assert main(["compare", runs["capped"], runs["timed"], runs["short"], "--out", str(tmp_path / "b.png")]) == 0
    assert legends[-1] == ["RL (trained 3.5 min, 0.2 M)", "RL (trained 7.5-8.0 min, 0.5 M)"]
    assert main(["compare", runs["capped"], runs["wpos"], "--out", str(tmp_path / "c.png")]) == 0
    assert legends[-1] == ["RL (reward.w_pos=1.0)", "RL (reward.w_pos=3.0)"], legends[-1]
    capsys.readouterr()


def test_compare_table_gives_each_bars_mean_and_seed_std_as_the_plot_draws_them(tmp_path, capsys, monkeypatch):
    """`compare --table FILE.md` writes the method x mean +- std table: per bar the runs' count, the mean of
    their mean scores and their sample std (n - 1; '-' for one run), and their training budget; the same
    bars are printed, and match the plotted heights. A --table that is not .md is refused before anything
    is written."""
    import matplotlib.figure

    heights = []
    real = matplotlib.figure.Figure.savefig

    def keep(fig, *a, **k):
        heights.append([p.get_height() for p in fig.axes[0].patches])
        return real(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    rng = np.random.default_rng()
    clips = ["c0", "c1", "c2"]
    n_rm = int(rng.integers(2, 5))
    names = [f"rm{k}" for k in range(n_rm)] + ["rlee0", "rlee1", "rl0"]
    sc = {n: rng.uniform(0.2, 0.9, (3, 2)) for n in names}
    runs, minutes = [], {}
    for k, n in enumerate(names):
        method = {"rm": "robotmover", "rl": "rl", "rle": "rl_ee"}[n[:3] if n.startswith("rle") else n[:2]]
        runs.append(_write_run(tmp_path / n, sc[n], clips, method, [], seed=k))
        if n != "rl0":  # rl0 has no progress.csv: its budget is unknown
            minutes[n] = round(float(rng.uniform(8.0, 8.6)), 1)
            _write_progress(tmp_path / n, minutes[n])
    table = tmp_path / "out" / "bars.md"  # folders that do not exist yet are made, for the plot and the table
    assert main(["compare", *runs, "--out", str(tmp_path / "img" / "t.png"), "--table", str(table)]) == 0
    assert (tmp_path / "img" / "t.png").is_file()
    out = capsys.readouterr().out
    rows = [line.split("|")[1:-1] for line in table.read_text().splitlines() if line.startswith("| chair")]
    want = {"RobotMover": [f"rm{k}" for k in range(n_rm)], "RL": ["rl0"], "RL-EE": ["rlee0", "rlee1"]}
    assert [r[2].strip() for r in rows] == ["RobotMover", "RL", "RL-EE"], "the plot's bar order"
    for r in rows:
        members = want[r[2].strip()]
        means = np.array([sc[n].mean() for n in members], dtype=np.float64)
        assert int(r[3]) == len(members)
        assert float(r[4]) == pytest.approx(means.mean(), abs=5e-4)
        if len(members) == 1:
            assert r[5].strip() == "-", "one run: its seed spread is not measured, not zero"
        else:
            assert float(r[5]) == pytest.approx(means.std(ddof=1), abs=5e-4)
        known = [minutes[n] for n in members if n in minutes]
        lo, hi = (f"{min(known):.1f}", f"{max(known):.1f}") if known else ("-", "-")
        span = lo if lo == hi else f"{lo}-{hi}"
        assert r[6].strip().startswith(span), (r, known)
    assert np.allclose(heights[-1], [float(r[4]) for r in rows], atol=5e-4), "the table's means are the bars' heights"
    for r in rows:
        assert re.search(rf"{re.escape(r[2].strip())} +n={int(r[3])} +{float(r[4]):.3f}", out), out
    # not a Markdown file: refused by name before the plot or the table is written
    table.unlink()
    assert main(["compare", *runs, "--out", str(tmp_path / "t.png"), "--table", str(tmp_path / "bars.txt")]) == 2
    assert "--table" in capsys.readouterr().err
    assert not (tmp_path / "t.png").exists() and not (tmp_path / "bars.txt").exists()
