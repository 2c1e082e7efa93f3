"""Every verb turns a bad input into one line and exit code 2, before any work: nothing written, nothing lost.

The table is issue 18's list of inputs that gave tracebacks, silent defaults or late failures.
"""

from __future__ import annotations

import pytest

from robotmover.cli import main
from train_helpers import write_checkpoint

CPU_RUN = ["--device", "cpu", "--run-dir", "{tmp}/run"]

CASES = [
    ("train", ["--demos", "{tmp}/missing.npz", *CPU_RUN], "demonstration file not found: {tmp}/missing.npz"),
    ("train", ["--device", "cuda:7", "--run-dir", "{tmp}/run"], "device 'cuda:7' asked for"),
    ("train", ["--device", "tpu", "--run-dir", "{tmp}/run"], "unknown device 'tpu'"),
    ("train", ["--set", "env.solver.substeps=0", *CPU_RUN], "SolverConfig.substeps must be >= 1, got 0"),
    ("train", ["--num-envs", "0", *CPU_RUN], "--num-envs must be at least 1, got 0"),
    ("train", ["--iterations", "0", *CPU_RUN], "--iterations must be at least 1, got 0"),
    ("train", ["--iterations", "-3", *CPU_RUN], "--iterations must be at least 1, got -3"),
    ("train", ["--max-minutes", "0", *CPU_RUN], "--max-minutes must be a positive number"),
    ("train", ["--stop-by", "1000", *CPU_RUN], "--stop-by) must be a future wall-clock time"),
    ("train", ["--set", "env.reward.w_pos=nan", *CPU_RUN], "RewardConfig.w_pos must be a finite number, got nan"),
    ("train", ["--set", "ppo.learning_rate=inf", *CPU_RUN], "PPOConfig.learning_rate must be a finite number"),
    ("train", ["--set", "env.termination.drop_time=-1", *CPU_RUN], "TerminationConfig.drop_time must be > 0.0"),
    ("train", ["--set", "ppo.schedule=bogus", *CPU_RUN], "unknown schedule 'bogus' (PPOConfig.schedule)"),
    ("train", ["--set", "env.solver.substepz=3", *CPU_RUN], "SolverConfig has no field 'substepz'"),
    ("train", ["--device", "cpu", "--run-dir", "{blocker}/run"], "{blocker} is a file, not a folder"),
    ("play", ["--checkpoint", "{ckpt}", "--out", "{blocker}/x.usda"], "{blocker} is a file, not a folder"),
    ("play", ["--checkpoint", "{ckpt}", "--out", "{tmp}/x.usdz"], "must end in .usda or .usdc or .usd"),
    ("play", ["--checkpoint", "{tmp}/nope.pt", "--out", "{tmp}/x.usda"], "no checkpoint at {tmp}/nope.pt"),
    ("play", ["--checkpoint", "{ckpt}", "--out", "{tmp}/x.usda", "--seconds", "0"], "--seconds must be a positive"),
    ("eval", ["--checkpoint", "{ckpt}", "--clips", "0", "--out", "{tmp}/ev"], "--clips must be at least 1, got 0"),
    ("eval", ["--checkpoint", "{ckpt}", "--out", "{blocker}/ev"], "{blocker} is a file, not a folder"),
    ("eval", ["--checkpoint", "{ckpt}", "--device", "cuda:7", "--out", "{tmp}/ev"], "device 'cuda:7' asked for"),
    ("eval", ["--checkpoint", "{junk}", "--out", "{tmp}/ev"], "checkpoint {junk} is corrupt or unreadable"),
    ("export", ["--checkpoint", "{ckpt}", "--out", "{blocker}/exp"], "{blocker} is a file, not a folder"),
    ("export", ["--checkpoint", "{junk}", "--out", "{tmp}/exp"], "checkpoint {junk} is corrupt or unreadable"),
    ("compare", ["{tmp}/bad", "--out", "{blocker}/c.png"], "{blocker} is a file, not a folder"),
    ("compare", ["{tmp}/bad", "--out", "{tmp}/c.png"], "{tmp}/bad/eval.json is not valid JSON"),
    ("scene export", ["--robot", "{tmp}/bad.xml", "--out", "{tmp}/s.usda"], "robot MJCF {tmp}/bad.xml is not valid XML"),
    ("scene export", ["--out", "{tmp}/s.txt"], "must end in .usda or .usdc or .usd"),
    ("demos generate", ["--count", "1", "--out", "{blocker}/d.npz"], "{blocker} is a file, not a folder"),
    ("demos inspect", ["{tmp}/junk.npz"], "{tmp}/junk.npz: not a robotmover.demos .npz file (not a zip archive)"),
]


def _tree(root):
    """Every path under ``root`` with its size and modification time: what 'nothing written or lost' compares."""
    return {str(p.relative_to(root)): (p.is_dir(), p.stat().st_size if p.is_file() else 0, p.stat().st_mtime_ns)
            for p in root.rglob("*")}


@pytest.mark.parametrize("verb, args, words", CASES, ids=[f"{v}-{' '.join(a)[:40]}" for v, a, _ in CASES])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, monkeypatch, capsys, verb, args, words):
    monkeypatch.chdir(tmp_path)  # a default runs/ folder would show in the tree
    fmt = dict(tmp=tmp_path, blocker=tmp_path / "blocker", ckpt=tmp_path / "ckpt.pt", junk=tmp_path / "junk.pt")
    (tmp_path / "blocker").write_text("a file where a folder is needed")
    write_checkpoint(tmp_path / "ckpt.pt")
    (tmp_path / "junk.pt").write_bytes(b"PK\x03\x04 not really a zip")
    (tmp_path / "junk.npz").write_bytes(b"\x80\x04 a pickle, not a zip")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "eval.json").write_text("{not json")
    (tmp_path / "bad.xml").write_text("<mujoco><worldbody><body name='x'>")
    before = _tree(tmp_path)
    argv = [*verb.split(), *(a.format(**fmt) for a in args)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words.format(**fmt) in err, err
    assert len(err.splitlines()) == 1 and err.startswith(f"robotmover {verb}: error:"), err
    assert "Traceback" not in err and "allow_pickle" not in err and "weights_only" not in err
    assert _tree(tmp_path) == before, "a refused command wrote or removed files"


def test_a_gpu_checkpoint_on_a_cpu_only_machine_says_to_pass_device_cpu(tmp_path, capsys):
    """A reported run's policy (trained on cuda:0) keeps its device; where there is no GPU, the error says
    what to pass instead of leaving the user to guess."""
    import pathlib

    import warp as wp

    wp.init()
    if wp.is_cuda_available():
        pytest.skip("this machine has a GPU: the checkpoint's device exists")
    ckpt = pathlib.Path(__file__).resolve().parent.parent / "docs/results/h200-2026-12-16/chair-sd-rm-s1/policy.pt"
    assert main(["eval", "--checkpoint", str(ckpt), "--clips", "1", "--seeds", "1", "--out", str(tmp_path / "ev")]) == 2
    err = capsys.readouterr().err
    assert "'cuda:0' asked for" in err and "pass --device cpu" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "ev").exists()
