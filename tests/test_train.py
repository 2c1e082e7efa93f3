"""The trainer: run folder, atomic checkpoints, resume, evaluation, export, comparison (CPU, tiny)."""

from __future__ import annotations

import dataclasses
import json
import pathlib
import re
import time

import numpy as np
import pytest
import torch

from robotmover.cli import main
from robotmover.config import EnvConfig
from robotmover.errors import ConfigError
from robotmover.train.checkpoint import CheckpointError, Run, load_checkpoint
from robotmover.train.config import PPOConfig, TrainConfig
from robotmover.train.runner import train


def _cfg(tmp_path, name="run", iterations=2, method="robotmover", **env):
    from robotmover.config import RewardConfig

    e = EnvConfig(num_envs=env.pop("num_envs", 4), device="cpu", reward=RewardConfig(method=method), **env)
    ppo = PPOConfig(num_steps_per_env=4, hidden_dims=(32, 32), num_learning_epochs=1, num_mini_batches=1,
                    save_interval=1)
    return TrainConfig(env=e, ppo=ppo, iterations=iterations, run_dir=str(tmp_path / name), eval_clips=2,
                       rollout_seconds=0.5)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny run shared by the read-only tests below."""
    tmp = tmp_path_factory.mktemp("trained")
    run = train(_cfg(tmp, iterations=3), log=lambda line: None)
    return run


def test_a_run_leaves_checkpoint_curve_summary_and_rollout(trained):
    d = trained.dir
    for name in ("config.json", "progress.csv", "curve.png", "summary.json", "rollout.usda"):
        assert (d / name).is_file(), f"{name} missing from the run folder"
    assert trained.latest.is_file() and (trained.checkpoints / "model_2.pt").is_file()
    rows = trained.read_progress()
    assert [r["iteration"] for r in rows] == [0, 1, 2]
    assert all(r["steps_per_s"] > 0 for r in rows)
    summary = json.loads((d / "summary.json").read_text())
    assert summary["episodes"] == 2 and 0.0 <= summary["tracking_score_mean"] <= 1.0
    from pxr import Usd

    from robotmover.usd import validate_stage

    stage = Usd.Stage.Open(str(d / "rollout.usda"))
    assert stage.GetPrimAtPath("/World/chains/human") and stage.GetPrimAtPath("/World/chains/robot")
    assert stage.GetEndTimeCode() >= 5
    assert validate_stage(stage) == []


def test_checkpoint_holds_everything_resume_needs(trained):
    data = load_checkpoint(trained.latest)
    alg = data["alg"]
    assert {"actor_state_dict", "critic_state_dict", "optimizer_state_dict"} <= set(alg)
    actor = alg["actor_state_dict"]
    assert "std_param" in "".join(actor), "the action noise is saved"
    assert int(actor["obs_normalizer.count"]) > 0, "the observation normalizer's statistics are saved"
    assert data["iteration"] == 2 and {"torch", "numpy", "python"} <= set(data["rng"])
    assert not list(trained.checkpoints.glob(".*tmp*")), "no temporary files left behind"


def test_resume_continues_the_curve(tmp_path):
    cfg = _cfg(tmp_path, iterations=3)
    run = train(cfg, log=lambda line: None, evaluate_at_end=False)
    before = run.read_progress()
    saved = load_checkpoint(run.latest)
    std_saved = saved["alg"]["actor_state_dict"]["distribution.std_param"].clone()
    run = train(cfg.with_changes(iterations=5), resume=str(run.dir), log=lambda line: None, evaluate_at_end=False)
    rows = run.read_progress()
    assert [r["iteration"] for r in rows] == [0, 1, 2, 3, 4], "resume continues the iteration count"
    assert rows[3]["wall_s"] >= before[-1]["wall_s"], "wall time continues too"
    # The resumed policy starts from the saved one, not from scratch: the learned action noise
    # moves by one iteration's update from where it stopped, far less than its drift from the start.
    init = PPOConfig().init_noise_std
    std_resumed_first = load_checkpoint(run.checkpoints / "model_3.pt")["alg"]["actor_state_dict"][
        "distribution.std_param"]
    assert torch.all(std_saved != init)
    assert (std_resumed_first - std_saved).abs().max() <= (std_saved - init).abs().max() + 1e-6
    assert rows[3]["learning_rate"] == pytest.approx(rows[2]["learning_rate"], rel=2.0), \
        "the adaptive learning rate continues from its last value"


def test_time_budget_checkpoints_and_stops(tmp_path):
    run = train(_cfg(tmp_path, iterations=50), max_minutes=1e-6, log=lambda line: None)
    rows = run.read_progress()
    assert len(rows) == 1 and run.latest.is_file()
    assert load_checkpoint(run.latest)["iteration"] == 0


def test_stop_by_is_a_wall_clock_end_that_the_build_counts_against(tmp_path):
    # a deadline that has passed by the time the worlds are built: one iteration, checkpointed
    # (--max-minutes would only start counting there and run on)
    run = train(_cfg(tmp_path, iterations=50), stop_by=time.time() + 0.5, log=lambda line: None)
    rows = run.read_progress()
    assert len(rows) == 1 and load_checkpoint(run.latest)["iteration"] == 0
    with pytest.raises(ConfigError, match="stop_by .*must be a future wall-clock time"):
        train(_cfg(tmp_path / "b", iterations=5), stop_by=time.time() - 1, log=lambda line: None)


def test_missing_and_corrupt_checkpoints_fail_clearly(tmp_path, trained):
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "nope.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(trained.latest.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(bad)
    other = tmp_path / "other.pt"
    torch.save({"weights": 1}, other)
    with pytest.raises(CheckpointError, match="not a robotmover checkpoint"):
        load_checkpoint(other)
    with pytest.raises(CheckpointError, match="not a run folder"):
        train(_cfg(tmp_path), resume=str(tmp_path / "empty"), log=lambda line: None)
    assert main(["eval", "--checkpoint", str(bad)]) == 2


def test_existing_run_folder_is_not_overwritten(trained):
    with pytest.raises(FileExistsError, match="--resume"):
        train(_cfg(trained.dir.parent, name=trained.dir.name), log=lambda line: None)


def test_export_reproduces_the_policy(trained, tmp_path):
    """TorchScript and ONNX (rsl-rl exporters, normalizer inside) give the torch policy's actions."""
    import onnxruntime as ort
    from rsl_rl.models import MLPModel
    from tensordict import TensorDict

    from robotmover.train.config import runner_config

    assert main(["export", "--checkpoint", str(trained.latest), "--out", str(tmp_path / "exp")]) == 0
    meta = json.loads((tmp_path / "exp" / "policy.json").read_text())
    assert meta["observation"]["dim"] == 47 and meta["action"]["dim"] == 13 and len(meta["joints"]) == 19
    data = load_checkpoint(trained.latest)
    cfg = runner_config(PPOConfig(hidden_dims=(32, 32)))
    actor_cfg = {k: v for k, v in cfg["actor"].items() if k != "class_name"}
    obs = TensorDict({"policy": torch.zeros(1, 47), "critic": torch.zeros(1, 61)}, batch_size=[1])
    actor = MLPModel(obs, cfg["obs_groups"], "actor", 13, **actor_cfg)
    actor.load_state_dict(data["alg"]["actor_state_dict"])
    actor.eval()
    x = torch.randn(64, 47) * 2.0
    with torch.no_grad():
        want = actor(TensorDict({"policy": x, "critic": torch.zeros(64, 61)}, batch_size=[64])).numpy()
    ts = torch.jit.load(str(tmp_path / "exp" / "policy.pt"))
    np.testing.assert_allclose(ts(x).detach().numpy(), want, atol=1e-4, rtol=1e-4)
    sess = ort.InferenceSession(str(tmp_path / "exp" / "policy.onnx"))
    got = sess.run(["actions"], {"obs": x.numpy()})[0]
    np.testing.assert_allclose(got, want, atol=1e-4, rtol=1e-4)
    assert np.abs(want).max() > 1e-3, "the comparison is on non-trivial actions"


def test_eval_and_compare_cli(trained, tmp_path, capsys):
    assert main(["eval", "--checkpoint", str(trained.dir), "--clips", "2", "--seeds", "2"]) == 0
    ev = json.loads((trained.dir / "eval.json").read_text())
    assert ev["episodes"] == 4 and len(ev["per_seed_mean"]) == 2
    assert all(0.0 <= e["score"] <= 1.0 for e in ev["episodes_detail"])
    assert sum(ev["ended_by"].values()) >= 1
    # a second "method" to compare against
    other = tmp_path / "rl-run"
    other.mkdir()
    (other / "summary.json").write_text(json.dumps({**ev, "method": "rl", "tracking_score_mean": 0.2}))
    out = tmp_path / "cmp.png"
    assert main(["compare", str(trained.dir), str(other), "--out", str(out)]) == 2, "eval.json vs summary.json"
    assert "rl-run" in capsys.readouterr().err
    assert main(["compare", str(trained.dir), str(other), "--out", str(out), "--allow-mixed"]) == 0
    text = capsys.readouterr().out
    assert "RobotMover" in text and "RL " in text and out.is_file()
    assert "eval.json" in text and "summary.json" in text, "the table says where each score came from"
    assert main(["compare", str(tmp_path / "nothing")]) == 2


def test_eval_on_another_demonstration_file_scores_its_clips_and_keeps_the_runs_own_eval(trained, tmp_path, capsys):
    """`eval --demos FILE` scores the checkpoint on FILE's clips (here another generator seed: clips it
    never trained on, all of them with --split all), writes eval-<stem>.json beside, not over, the run's
    own eval.json, and names a missing file or another category's."""
    from robotmover.demos import default_reference_bank, load_reference_bank

    unseen = tmp_path / "unseen.npz"
    assert main(["demos", "generate", "--count", "3", "--seed", "7", "--out", str(unseen)]) == 0
    bank, own = load_reference_bank(unseen), default_reference_bank("chair")
    assert bank.clip_names[0] == own.clip_names[0], "the names repeat across seeds: only the file tells them apart"
    assert not np.allclose(bank.obj_pos[bank.clip_slice(0)][:50], own.obj_pos[own.clip_slice(0)][:50]), \
        "the other seed's first clip differs from the training set's"
    out = tmp_path / "ev"
    assert main(["eval", "--checkpoint", str(trained.dir), "--demos", str(unseen), "--split", "all",
                 "--clips", "3", "--seeds", "1", "--out", str(out)]) == 0
    assert not (out / "eval.json").exists()
    ev = json.loads((out / "eval-unseen.json").read_text())
    assert ev["demos"] == str(unseen) and ev["split"] == "all" and ev["episodes"] == 3
    assert sorted(e["clip"] for e in ev["episodes_detail"]) == sorted(bank.clip_names)
    assert ev["distinct_clips"] == 3
    capsys.readouterr()
    # more clips than the file has: every clip, then repeats (their own worlds and reset noise), and said so
    assert main(["eval", "--checkpoint", str(trained.dir), "--demos", str(unseen), "--split", "all",
                 "--clips", "5", "--seeds", "1", "--out", str(out)]) == 0
    ev = json.loads((out / "eval-unseen.json").read_text())
    assert ev["clips"] == 5 and ev["distinct_clips"] == 3 and ev["episodes"] == 5
    assert "the all split has 3 clips, so 2 per seed repeat one" in capsys.readouterr().out
    assert main(["eval", "--checkpoint", str(trained.dir), "--demos", str(tmp_path / "none.npz"),
                 "--device", "cpu", "--out", str(out)]) == 2
    assert "none.npz" in capsys.readouterr().err
    table = tmp_path / "table.npz"
    assert main(["demos", "generate", "--object", "table", "--count", "2", "--out", str(table)]) == 0
    assert main(["eval", "--checkpoint", str(trained.dir), "--demos", str(table), "--out", str(out)]) == 2
    assert "table demonstrations" in capsys.readouterr().err


def test_eval_set_on_a_checkpoint_scores_a_perturbed_env_beside_the_runs_own(trained, tmp_path, capsys):
    """`eval --checkpoint RUN --set KEY=VALUE --out DIR` scores the policy in its own env with the override
    (here the base's acceleration limit), records it, and leaves the run's eval.json alone; without --out, with
    the run folder as --out, or with a key the evaluation sets itself it is refused by name; --mode still goes
    with --agent only."""
    own = trained.dir / "eval.json"
    before = own.read_text() if own.exists() else None
    out = tmp_path / "accel"
    sets = ["action.base_accel=0.5", "termination.episode_length_s=1.0"]
    assert main(["eval", "--checkpoint", str(trained.dir), "--clips", "2", "--seeds", "1", "--set", sets[0],
                 "--set", sets[1], "--out", str(out)]) == 0
    ev = json.loads((out / "eval.json").read_text())
    assert ev["env_overrides"] == sets and ev["episodes"] == 2
    plain = tmp_path / "plain"
    assert main(["eval", "--checkpoint", str(trained.dir), "--clips", "2", "--seeds", "1", "--out", str(plain)]) == 0
    ev0 = json.loads((plain / "eval.json").read_text())
    assert "env_overrides" not in ev0
    assert all(e["steps"] == 20 for e in ev["episodes_detail"]), "the overrides reach the env: 1 s episodes"
    assert all(e["steps"] > 20 for e in ev0["episodes_detail"])
    assert (own.read_text() if own.exists() else None) == before
    capsys.readouterr()
    for argv, msg in ((["--set", "action.base_accel=2"], "--out folder other than the run folder"),
                      (["--set", "action.base_accel=2", "--out", str(trained.dir)], "other than the run folder"),
                      (["--set", "num_envs=3", "--out", str(tmp_path / "x")], "num_envs=3: the evaluation sets"),
                      (["--set", "action.nope=1", "--out", str(tmp_path / "y")], "nope"),
                      (["--mode", "fd"], "--mode goes with --agent")):
        assert main(["eval", "--checkpoint", str(trained.dir), "--clips", "1", "--seeds", "1", *argv]) == 2, argv
        assert msg in capsys.readouterr().err, argv


def test_compare_draws_time_to_score_curves_from_the_reported_runs(trained, tmp_path, capsys, monkeypatch):
    """`compare --curves` plots each run's held-out quick evaluations (progress.csv's eval_score) against
    steps and wall time, reading each progress.csv once for the curves and the budgets; a run that never
    made one is refused by name, before any image is written."""
    from robotmover.train.checkpoint import Run

    reads, real = [], Run.read_progress
    monkeypatch.setattr(Run, "read_progress", lambda self: reads.append(self.dir.name) or real(self))
    reported = pathlib.Path(__file__).resolve().parent.parent / "docs/results/h100-2026-12-15"
    runs = [str(reported / "chair-sd-rm"), str(reported / "chair-sd-rl")]
    curves, bars = tmp_path / "curves.png", tmp_path / "bars.png"
    assert main(["compare", *runs, "--out", str(bars), "--curves", str(curves)]) == 0
    out = capsys.readouterr().out
    assert curves.is_file() and bars.is_file() and "curves.png" in out
    assert sorted(reads) == ["chair-sd-rl", "chair-sd-rm"], reads
    wall = {n: float(real(Run(reported / n))[-1]["wall_s"]) / 60 for n in ("chair-sd-rm", "chair-sd-rl")}
    for n, m in wall.items():  # the budgets still come from those rows
        assert re.search(rf"{m:.1f} min, [0-9.]+ M +{n}\b", out), out
    late, b2 = tmp_path / "late.png", tmp_path / "b2.png"
    assert main(["compare", runs[0], str(trained.dir), "--allow-mixed", "--out", str(b2), "--curves", str(late)]) == 2
    err = capsys.readouterr().err
    assert "no held-out evaluation" in err and trained.dir.name in err and not late.exists() and not b2.exists()


def test_compare_curves_name_the_clips_the_quick_evaluations_scored(tmp_path, monkeypatch, capsys):
    """A run whose best.pt was chosen on a validation set (best_eval_demos) has quick evaluations on that
    set, not on its held-out clips: the curves' title says which, for every run drawn."""
    import shutil

    from robotmover.train import plots

    reported = pathlib.Path(__file__).resolve().parent.parent / "docs/results/h100-2026-12-15"
    runs = []
    for name, demos in (("chair-sd-rm", None), ("chair-sd-rl", "chair-seed2")):
        d = tmp_path / name
        shutil.copytree(reported / name, d, ignore=shutil.ignore_patterns("*.pt", "metrics", "*.png"))
        cfg = json.loads((d / "config.json").read_text())
        cfg["best_eval_demos"] = demos
        (d / "config.json").write_text(json.dumps(cfg))
        runs.append(str(d))
    titles = []
    monkeypatch.setattr(plots, "plot_time_to_score", lambda runs, out, *, title="": titles.append(title) or out)
    assert main(["compare", *runs, "--out", str(tmp_path / "b.png"), "--curves", str(tmp_path / "c.png")]) == 0
    assert titles == ["quick-evaluation score during training (held-out clips, validation set chair-seed2)"]
    assert main(["compare", runs[1], "--out", str(tmp_path / "b1.png"), "--curves", str(tmp_path / "c1.png")]) == 0
    assert titles[-1] == "quick-evaluation score during training (validation set chair-seed2)"
    capsys.readouterr()


def test_compare_draws_another_evaluation_file_and_names_a_missing_one(tmp_path, capsys):
    """`compare --eval eval-seed1.json` compares the runs' scores on the unseen clips; a run without that
    file is refused by name (no fallback to another file), and a path instead of a file name is refused."""
    reported = pathlib.Path(__file__).resolve().parent.parent / "docs/results/h100-2026-12-21"
    runs = [str(reported / "chair-sd-rm-4096-s0"), str(reported / "chair-sd-rl-4096-s0")]
    assert main(["compare", *runs, "--eval", "eval-seed1.json", "--out", str(tmp_path / "b.png")]) == 0
    out = capsys.readouterr().out
    rm = json.loads((reported / "chair-sd-rm-4096-s0" / "eval-seed1.json").read_text())
    assert f"{rm['tracking_score_mean']:6.3f}" in out and "eval-seed1.json" in out and "50x2" in out
    assert main(["compare", *runs, "--eval", "eval-nothing.json", "--out", str(tmp_path / "c.png")]) == 2
    assert "eval-nothing.json" in capsys.readouterr().err and not (tmp_path / "c.png").exists()
    assert main(["compare", *runs, "--eval", "../eval.json", "--out", str(tmp_path / "d.png")]) == 2
    assert "--eval" in capsys.readouterr().err


def test_play_with_a_target_velocity_writes_a_rollout(trained, tmp_path):
    from pxr import Usd

    out = tmp_path / "play.usda"
    assert main(["play", "--checkpoint", str(trained.latest), "--target-velocity", "0.3", "0", "0",
                 "--seconds", "0.5", "--out", str(out)]) == 0
    stage = Usd.Stage.Open(str(out))
    assert stage.GetPrimAtPath("/World/chains/robot")
    assert main(["play", "--checkpoint", str(trained.latest), "--demo", "no-such-clip", "--out", str(out)]) == 2


def test_default_training_config_is_cpu_sized_without_a_gpu():
    import argparse

    from robotmover.train.cli import CPU_DEFAULT, build_train_config

    args = argparse.Namespace(object="chair", mode="sd", method="robotmover", num_envs=None, iterations=None,
                              device="cpu", seed=0, demos=None, run_dir=None, set=["ppo.learning_rate=3e-4"])
    cfg = build_train_config(args)
    assert cfg.env.num_envs == CPU_DEFAULT["num_envs"] and cfg.iterations == CPU_DEFAULT["iterations"]
    assert cfg.ppo.learning_rate == pytest.approx(3e-4)
    assert cfg.ppo.hidden_dims == (512, 256, 128), "the paper's network"


# ------------------------------------------------------------------ issue 18: files, locks, resume
def test_checkpoint_loads_with_stock_rsl_rl_and_weights_only(trained):
    """A checkpoint is rsl-rl's own format (its keys at the top) and holds nothing but tensors and plain data."""
    from contextlib import redirect_stdout
    from io import StringIO

    from rsl_rl.runners import OnPolicyRunner
    from train_helpers import ZeroEnv

    from robotmover.train.config import runner_config

    raw = torch.load(trained.latest, weights_only=True)  # torch's default allow-list: no extra globals needed
    assert {"actor_state_dict", "critic_state_dict", "optimizer_state_dict", "iter", "infos"} <= set(raw)
    assert raw["robotmover"]["format"] == 2 and raw["iter"] == 2
    with redirect_stdout(StringIO()):
        runner = OnPolicyRunner(ZeroEnv(num_envs=4), runner_config(PPOConfig(hidden_dims=(32, 32))), log_dir=None,
                                device="cpu")
    assert runner.load(str(trained.latest)) is None  # rsl-rl returns the checkpoint's infos
    assert runner.current_learning_iteration == 2
    for k, v in raw["actor_state_dict"].items():
        torch.testing.assert_close(runner.alg.get_policy().state_dict()[k], v, msg=f"{k} not loaded by rsl-rl")


class _Evil:
    """Unpickling this runs ``exec``: it creates ``marker``."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').close()",)


def test_a_crafted_checkpoint_is_refused_before_it_runs(tmp_path, trained):
    """A checkpoint whose pickle calls a function is refused with a clear error; the function never runs."""
    marker = tmp_path / "pwned"
    raw = torch.load(trained.latest, weights_only=True)
    raw["infos"] = _Evil(marker)  # everything else is a genuine checkpoint
    evil = tmp_path / "evil.pt"
    torch.save(raw, evil)
    with pytest.raises(CheckpointError, match="refused: it names exec, and checkpoints may hold only tensors"):
        load_checkpoint(evil)
    assert main(["eval", "--checkpoint", str(evil), "--clips", "1", "--seeds", "1", "--out", str(tmp_path)]) == 2
    assert main(["export", "--checkpoint", str(evil), "--out", str(tmp_path / "exp")]) == 2
    assert not marker.exists(), "the crafted checkpoint ran code"
    assert not (tmp_path / "exp").exists() and not list(tmp_path.glob("eval*"))


def test_resume_after_sigkill_has_each_iteration_once(tmp_path, trained):
    """SIGKILL a CPU training at a random point, resume it: the curve has each iteration exactly once.

    Bit-identical to the uninterrupted run (``trained``, same config): every row up to the checkpoint
    resumed from, because until then it is the same process state. Not identical: the rows after
    it, because a resumed run rebuilds its worlds (physics state, episode progress and the
    environment's noise generator are not checkpointed), and the wall-clock columns.
    """
    import os
    import random
    import signal
    import subprocess
    import sys
    import time

    cfg = _cfg(tmp_path, iterations=8)
    cfg = cfg.with_changes(ppo=dataclasses.replace(cfg.ppo, save_interval=2))  # rows run ahead of checkpoints
    (tmp_path / "cfg.json").write_text(json.dumps(dataclasses.asdict(cfg)))
    script = ("import json, sys; from robotmover.train.config import config_from_dict; "
              "from robotmover.train.runner import train; "
              "train(config_from_dict(json.load(open(sys.argv[1]))), evaluate_at_end=False)")
    rows_at_kill = random.randint(2, 5)  # at least 2: the first checkpoint is complete; at most 5: 3 to go
    delay = random.uniform(0.0, 0.4)  # lands in a step, a row write or a checkpoint save
    proc = subprocess.Popen([sys.executable, "-c", script, str(tmp_path / "cfg.json")], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=dict(os.environ, OMP_NUM_THREADS="1"))
    run = Run(tmp_path / "run")
    deadline = time.time() + 300
    while len(run.read_progress()) < rows_at_kill and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(delay)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, f"training ended before the kill: {proc.stderr.read()[-2000:]}"
    killed_rows = run.read_progress()
    resumed_from = load_checkpoint(run.latest)["iteration"]  # atomic saves: latest.pt survives any kill
    lines = []
    run = train(None, resume=str(run.dir), log=lines.append, evaluate_at_end=False)  # the saved total: 8
    rows = run.read_progress()
    where = f"(killed after {rows_at_kill} rows + {delay:.2f} s, {len(killed_rows)} rows then; log: {lines})"
    assert [r["iteration"] for r in rows] == list(range(8)), f"each iteration once {where}"
    assert resumed_from % 2 == 0 and len(killed_rows) >= resumed_from + 1, where
    reference = trained.read_progress()
    for i in range(min(resumed_from, len(reference) - 1) + 1):
        for k in ("mean_reward", "tracking_score", "learning_rate", "action_std", "nan_resets"):
            a, b = rows[i][k], reference[i][k]
            assert a == b or (np.isnan(a) and np.isnan(b)), f"iteration {i} {k}: {a} != {b} {where}"
    assert all(r["wall_s"] >= rows[i]["wall_s"] for i, r in enumerate(rows[1:])), "wall time keeps growing"
    assert load_checkpoint(run.latest)["iteration"] == 7


def test_corrupt_latest_falls_back_to_the_newest_readable_checkpoint(tmp_path, trained):
    """latest.pt and model_2.pt truncated: resume says so, continues from model_1.pt and trims the curve to it."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(trained.dir, copy)
    for name in ("latest.pt", "model_2.pt"):
        p = copy / "checkpoints" / name
        p.write_bytes(p.read_bytes()[:500])
    lines = []
    run = train(None, resume=str(copy), iterations=4, log=lines.append, evaluate_at_end=False)
    text = "\n".join(lines)
    assert "latest.pt is corrupt" in text and "resuming from model_1.pt" in text, text
    assert [r["iteration"] for r in run.read_progress()] == [0, 1, 2, 3]
    assert load_checkpoint(run.latest)["iteration"] == 3
    assert json.loads((copy / "config.json").read_text())["iterations"] == 4, "the new total is the run's"


def test_progress_csv_tolerates_a_torn_row_and_is_trimmed_to_the_checkpoint(tmp_path):
    from robotmover.train.checkpoint import PROGRESS_FIELDS

    run = Run(tmp_path)
    full = [",".join(str(i if k == "iteration" else 0.5) for k in PROGRESS_FIELDS) for i in range(4)]
    run.progress.write_text(",".join(PROGRESS_FIELDS) + "\n" + "\n".join(full) + "\n" + full[0][:7])
    assert [r["iteration"] for r in run.read_progress()] == [0, 1, 2, 3], "the torn last row is dropped"
    assert run.trim_progress(1) == 3  # rows 2, 3 and the torn one
    assert run.progress.read_text().endswith("\n") and [r["iteration"] for r in run.read_progress()] == [0, 1]
    run.progress.write_text(",".join(PROGRESS_FIELDS) + "\nbroken\n" + full[1] + "\n")
    with pytest.raises(CheckpointError, match="line 2 is malformed"):
        run.read_progress()


def test_resume_checks_iterations_and_refuses_changes(trained, capsys):
    """--iterations on resume is the new total and may not undercut the run; run-defining flags are refused."""
    before = {p.name: p.stat().st_mtime_ns for p in trained.dir.rglob("*") if p.is_file()}
    with pytest.raises(ConfigError, match="below the 3 iterations"):
        train(None, resume=str(trained.dir), iterations=2, log=lambda line: None)
    lines = []
    train(None, resume=str(trained.dir), log=lines.append)  # the saved total is reached: nothing to do
    assert any("already run 3 of 3" in line for line in lines)
    with pytest.raises(ConfigError, match=r"env\.seed \(saved 0, given 7\)"):
        other = _cfg(trained.dir.parent, name=trained.dir.name, iterations=5, seed=7)
        train(other, resume=str(trained.dir), log=lambda line: None)
    for flag, value in (("--seed", "1"), ("--num-envs", "2"), ("--set", "ppo.gamma=0.9"), ("--demos", "x.npz"),
                        ("--object", "table"), ("--mode", "fd"), ("--method", "rl")):
        assert main(["train", "--resume", str(trained.dir), flag, value]) == 2
        err = capsys.readouterr().err
        assert flag in err and "would change the run" in err and len(err.strip().splitlines()) == 1
    after = {p.name: p.stat().st_mtime_ns for p in trained.dir.rglob("*") if p.is_file()}
    assert after == before, "a refused resume writes nothing"


def test_a_second_writer_is_refused_and_a_stale_lock_is_taken_over(tmp_path):
    """Another live process holding the run folder: a clear error naming it; once it is killed, its lock is stale."""
    import subprocess
    import sys

    from robotmover.train.checkpoint import RunInUseError, RunLock

    folder = tmp_path / "run"
    folder.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from robotmover.train.checkpoint import "
                               "RunLock; RunLock(sys.argv[1]).acquire(); print('held', flush=True); time.sleep(300)",
                               str(folder)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunInUseError, match=f"in use by another training \\(pid {holder.pid} on .*started"):
            train(_cfg(tmp_path), log=lambda line: None)
        with pytest.raises(RunInUseError, match=f"pid {holder.pid}"):
            RunLock(folder).acquire()
    finally:
        holder.kill()
        holder.wait()
    assert folder.is_dir() and [p.name for p in folder.iterdir()] == [".lock"], "nothing written, nothing removed"
    lock = RunLock(folder).acquire()
    assert lock.stale is not None and lock.stale["pid"] == holder.pid
    lock.release()
    assert not (folder / ".lock").exists()


def test_default_run_names_do_not_collide(tmp_path, monkeypatch):
    from robotmover.train.checkpoint import claim_run_dir, default_run_dir

    monkeypatch.chdir(tmp_path)
    cfg = _cfg(tmp_path)
    a, b = claim_run_dir(default_run_dir(cfg)), claim_run_dir(default_run_dir(cfg))  # the same second, usually
    assert a != b and a.is_dir() and b.is_dir()


def test_a_failed_start_leaves_no_run_folder(tmp_path):
    """Demonstrations of another category fail after the folder is made: the folder goes again."""
    assert main(["demos", "generate", "--object", "table", "--count", "2", "--out", str(tmp_path / "t.npz")]) == 0
    with pytest.raises(ValueError, match="holds table demonstrations.*env.demo_category=table"):
        train(_cfg(tmp_path, demos=str(tmp_path / "t.npz")), log=lambda line: None)
    assert not (tmp_path / "run").exists()


def test_growing_nan_resets_are_shown_and_stop_the_run(tmp_path, monkeypatch):
    """Past TrainConfig.nan_reset_share_max of one iteration's world-steps the run stops (RunFailure, exit 1).

    From the second iteration on, two of the four worlds get a NaN object velocity before every
    step (as test_env's planted NaN): the env's NaN guard resets them, 8 of 16 world-steps."""
    from robotmover.env import MoveEnv
    from robotmover.errors import RunFailure

    real_step = MoveEnv.step
    steps = {"n": 0}

    def step(self, actions):
        steps["n"] += 1
        if steps["n"] > 4:  # iteration 0 is 4 steps (num_steps_per_env)
            ix = self.index
            qd = self.state0.joint_qd.numpy()
            for world in (1, 3):
                qd[world * ix.dof_count + ix.object.dof] = np.nan
            self.state0.joint_qd.assign(qd)
        return real_step(self, actions)

    monkeypatch.setattr(MoveEnv, "step", step)
    cfg = _cfg(tmp_path, iterations=5).with_changes(nan_reset_share_max=0.25)
    lines = []
    with pytest.raises(RunFailure, match=r"iteration 2: 8 of 16 world-steps \(50%\).*nan_reset_share_max=0.25"):
        train(cfg, log=lines.append, evaluate_at_end=False)
    its = [line for line in lines if line.startswith("it ")]
    assert "NaN resets" not in its[0] and "NaN resets 8 (+8)" in its[1], lines
    run = Run(tmp_path / "run")
    assert [r["nan_resets"] for r in run.read_progress()] == [0, 8], "the row of the failing iteration is kept"
    assert load_checkpoint(run.latest)["iteration"] == 0, "no checkpoint of the diverged iteration"


def test_progress_rows_count_every_episode_ending_and_keep_the_best_checkpoint(tmp_path, monkeypatch):
    """progress.csv's per-iteration endings add up to the env's own counters (each ended episode once,
    each reason where it applied), and with a quick held-out evaluation every iteration, best.pt holds
    the iteration whose held-out score is the highest."""
    import robotmover.train.runner as runner_mod
    from robotmover.train.checkpoint import PROGRESS_REASONS

    counters = {}
    real_close = runner_mod._Progress.close

    def close(self):  # the training env's counters when the run ends
        counters.update(self.env.diagnostics())
        real_close(self)

    monkeypatch.setattr(runner_mod._Progress, "close", close)
    cfg = _cfg(tmp_path, iterations=3, num_envs=4).with_changes(best_eval_interval=1, best_eval_clips=2,
                                                                best_eval_seconds=1.0)
    cfg = cfg.with_changes(ppo=dataclasses.replace(cfg.ppo, num_steps_per_env=30))  # long enough for endings
    run = train(cfg, log=lambda line: None, evaluate_at_end=False)
    rows = run.read_progress()
    assert [int(r["iteration"]) for r in rows] == [0, 1, 2]
    assert sum(r["episodes"] for r in rows) == counters["episodes"] > 0, "90 steps with noise: some end"
    for reason in PROGRESS_REASONS:
        assert sum(r[f"ended_{reason}"] for r in rows) == counters["terminations"][reason], reason
    lost = [r["contact_lost_share"] for r in rows if r["contact_lost_share"] == r["contact_lost_share"]]
    assert lost and all(0.0 <= x <= 1.0 for x in lost), "the ended episodes' share of steps without contact"
    scores = [r["eval_score"] for r in rows]
    assert all(0.0 <= s <= 1.0 for s in scores)
    best = load_checkpoint(run.best)
    assert best["iteration"] == int(np.argmax(scores)) and best["infos"]["eval_score"] == pytest.approx(max(scores))


def test_a_fresh_policy_starts_holding_still(tmp_path):
    """The actor's output layer starts scaled by ppo.actor_head_init_scale: the first mean action is
    ~0 (the zero agent, which keeps the grasp) rather than PyTorch's O(0.5) random offsets."""
    from robotmover.env import MoveEnv
    from robotmover.train.runner import make_runner

    env = MoveEnv(EnvConfig(num_envs=4, device="cpu"))
    obs = env.get_observations()
    small = make_runner(env, PPOConfig(), log_dir=str(tmp_path / "a"), device="cpu").alg.actor
    default = make_runner(env, PPOConfig(actor_head_init_scale=1.0), log_dir=str(tmp_path / "b"), device="cpu").alg.actor
    with torch.inference_mode():
        assert small(obs).abs().max() < 0.05
        assert default(obs).abs().max() > 0.1, "the default init is far from zero (what the scale fixes)"


def test_a_slim_checkpoint_evaluates_and_refuses_to_resume(trained, tmp_path):
    """docs/results keeps slim checkpoints: the actor scores the same as the full checkpoint's, and a
    resume from one is refused with a clear error (it has no optimizer)."""
    from robotmover.train.checkpoint import slim_checkpoint
    from robotmover.train.evaluate import evaluate

    slim = slim_checkpoint(trained.latest, tmp_path / "policy.pt")
    assert slim.stat().st_size < trained.latest.stat().st_size / 2
    a = evaluate(trained.latest, clips=2, seeds=1, device="cpu")
    b = evaluate(slim, clips=2, seeds=1, device="cpu")
    assert a["tracking_score_mean"] == b["tracking_score_mean"] and a["iteration"] == b["iteration"]
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(trained.dir, copy)
    shutil.copy(slim, copy / "checkpoints" / "latest.pt")
    for old in (copy / "checkpoints").glob("model_*.pt"):
        old.unlink()
    (copy / ".lock").unlink(missing_ok=True)
    with pytest.raises(CheckpointError, match="slim checkpoint"):
        train(None, resume=str(copy), log=lambda line: None, evaluate_at_end=False)


def test_eval_of_slim_policies_writes_beside_each_one_not_in_their_shared_parent(trained, tmp_path, capsys):
    """docs/results/<date>/<run>/policy.pt: `eval --checkpoint` of two such files writes each run's eval.json
    in its own folder (it once wrote both to <date>/, the second over the first); a file in a run's
    checkpoints/ still scores into the run."""
    from robotmover.train.checkpoint import slim_checkpoint
    from robotmover.train.cli_common import run_dir_of

    runs = [tmp_path / "date" / name for name in ("run-a", "run-b")]
    for run in runs:
        slim_checkpoint(trained.latest, run / "policy.pt")
        assert main(["eval", "--checkpoint", str(run / "policy.pt"), "--clips", "1", "--seeds", "1", "--device", "cpu"]) == 0
        assert str(run / "eval.json") in capsys.readouterr().out
    assert all(json.loads((run / "eval.json").read_text())["episodes"] == 1 for run in runs)
    assert not (tmp_path / "date" / "eval.json").exists()
    assert run_dir_of(trained.latest) == trained.dir and trained.latest.parent.name == "checkpoints"
    assert run_dir_of(trained.dir) == trained.dir


def test_resume_from_a_chosen_checkpoint_cuts_the_curve_back_to_it(tmp_path):
    """--resume RUN --checkpoint model_N.pt continues from iteration N+1: progress.csv keeps rows up
    to N, the run then has each iteration once; a checkpoint of another folder is refused."""
    run = train(_cfg(tmp_path, iterations=3), log=lambda line: None, evaluate_at_end=False)
    assert (run.checkpoints / "model_0.pt").is_file()
    lines = []
    train(None, resume=str(run.dir), checkpoint="model_0.pt", iterations=4, log=lines.append, evaluate_at_end=False)
    assert any("dropped 2 row(s)" in line for line in lines), lines
    assert [int(r["iteration"]) for r in run.read_progress()] == [0, 1, 2, 3]
    assert load_checkpoint(run.latest)["iteration"] == 3
    assert main(["train", "--resume", str(run.dir), "--checkpoint", str(tmp_path / "elsewhere" / "model_0.pt")]) == 2
    assert main(["train", "--checkpoint", "model_0.pt", "--device", "cpu"]) == 2


@pytest.mark.parametrize("schedule", ["adaptive", "fixed"])
def test_progress_records_each_updates_mean_rate_and_how_far_it_moved_the_policy(tmp_path, schedule):
    """UpdateWatch: ``learning_rate_mean`` is the mean rate of the update's optimizer steps (the
    adaptive schedule changes it at every minibatch); ``policy_kl`` is KL(rollout policy || updated
    policy) over the rollout batch, checked against a float64 numpy KL of the same batch."""
    from robotmover.env import MoveEnv
    from robotmover.train.runner import make_runner

    env = MoveEnv(EnvConfig(num_envs=4, device="cpu", seed=int(np.random.default_rng().integers(1000))))
    ppo = PPOConfig(num_steps_per_env=6, hidden_dims=(32, 32), num_learning_epochs=3, num_mini_batches=2,
                    schedule=schedule, learning_rate=3e-3, obs_normalization=False)
    runner = make_runner(env, ppo, log_dir=str(tmp_path), device="cpu")
    applied = []
    runner.alg.optimizer.register_step_pre_hook(lambda opt, a, k: applied.append(opt.param_groups[0]["lr"]))
    runner.learn(num_learning_iterations=1)
    got = runner.update_watch.take()
    assert len(applied) == 6
    assert got["lrs"] == applied and got["lr_mean"] == pytest.approx(np.mean(applied), rel=1e-12)
    if schedule == "fixed":
        assert applied == [3e-3] * 6
    st, actor = runner.alg.storage, runner.alg.actor
    old_mean, old_std = (p.flatten(0, 1).double().numpy() for p in st.distribution_params)
    with torch.inference_mode():
        obs = st.observations.flatten(0, 1)
        new_mean = actor.mlp(actor.get_latent(obs)).double().numpy()
        new_std = np.broadcast_to(actor.output_std.double().numpy(), new_mean.shape)  # a parameter: state-free
    kl = (np.log(new_std / old_std) + (old_std ** 2 + (old_mean - new_mean) ** 2) / (2 * new_std ** 2) - 0.5).sum(-1)
    assert kl.mean() > 0, "the update moved the policy"
    assert got["kl"] == pytest.approx(kl.mean(), rel=1e-4, abs=1e-9)
    assert np.isnan(runner.update_watch.take()["kl"]), "taken once"


def test_progress_rows_carry_the_update_figures(trained):
    rows = trained.read_progress()
    assert all(np.isfinite(r["learning_rate_mean"]) and r["policy_kl"] >= 0 for r in rows), rows


def test_the_quick_evaluation_can_select_best_on_a_validation_set(tmp_path):
    """best_eval_demos moves best.pt's quick evaluation off the held-out clips it is reported on: its
    env scores every clip of the named set (here another generator seed's), and a missing or
    other-category set is refused before training starts."""
    from robotmover.demos import default_reference_bank, named_reference_bank
    from robotmover.train.runner import _preflight, _QuickEval

    env_cfg = EnvConfig(device="cpu")
    held = set(default_reference_bank("chair").split("eval").tolist())
    q = _QuickEval(Run(tmp_path / "a"), TrainConfig(best_eval_clips=3), env_cfg)
    env, clip = q.build()
    try:
        assert env.num_envs == 3 and set(clip.tolist()) <= held
    finally:
        env.close()
    q = _QuickEval(Run(tmp_path / "b"), TrainConfig(best_eval_clips=3, best_eval_demos="chair-n4-seed2"), env_cfg)
    env, clip = q.build()
    try:
        val = named_reference_bank("chair-n4-seed2")
        assert env.bank.num_clips == 4 and len(set(clip.tolist())) == 3, "all of the set's clips, 3 of 4 here"
        np.testing.assert_array_equal(env.bank.obj_pos, val.obj_pos)
    finally:
        env.close()
    with pytest.raises(FileNotFoundError, match="best_eval_demos"):
        _preflight(TrainConfig(env=env_cfg, best_eval_demos="no-such.npz"))
    with pytest.raises(ValueError, match="best_eval_demos.*table"):
        _preflight(TrainConfig(env=env_cfg, best_eval_demos="table-n2"))
    with pytest.raises(ConfigError):
        TrainConfig(best_eval_demos=" ")


def test_the_quick_evaluation_scores_each_clip_under_several_noise_seeds(tmp_path):
    """best_eval_seeds: clips x seeds worlds, world s * clips + k plays clip k, and the copies of a clip
    see different noise (ten single episodes did not select a better best.pt, docs/results.md "Nine
    minutes alone"); fewer than one seed is refused."""
    from robotmover.train.evaluate import run_episodes
    from robotmover.train.runner import _QuickEval

    cfg = TrainConfig(best_eval_clips=3, best_eval_seeds=2, best_eval_seconds=1.0)
    env, clip = _QuickEval(Run(tmp_path / "a"), cfg, EnvConfig(device="cpu")).build()
    try:
        assert env.num_envs == 6 and len(set(clip[:3].tolist())) == 3
        np.testing.assert_array_equal(clip[:3], clip[3:])
        stats = run_episodes(env, lambda obs: torch.full((env.num_envs, env.num_actions), 0.3), clip)
        assert np.isfinite(stats["score"]).all()
        assert not np.allclose(stats["score"][:3], stats["score"][3:]), "the second seed repeats the first"
    finally:
        env.close()
    with pytest.raises(ConfigError, match="best_eval_seeds"):
        TrainConfig(best_eval_seeds=0)
