"""Distributed training on two CPU ranks (gloo): synced weights, rank-0-only logging and checkpoints."""

from __future__ import annotations

import os
import subprocess
import sys

import torch


def test_two_ranks_train_in_sync(tmp_path):
    run = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "robotmover.cli", "train", "--nproc", "2", "--device", "cpu", "--num-envs", "2",
           "--iterations", "2", "--run-dir", str(run), "--no-eval",
           "--set", "ppo.num_steps_per_env=4", "--set", "ppo.hidden_dims=32,32", "--set", "ppo.num_mini_batches=1",
           "--set", "ppo.num_learning_epochs=1"]
    env = dict(os.environ, ROBOTMOVER_DDP_CHECK="1", OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    rows = (run / "progress.csv").read_text().strip().splitlines()
    assert len(rows) == 3, "one header and one row per iteration, written by rank 0 only"
    assert (run / "checkpoints" / "latest.pt").is_file()
    a = torch.load(run / "ddp_rank0.pt", weights_only=False)
    b = torch.load(run / "ddp_rank1.pt", weights_only=False)
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], msg=f"{k} differs between ranks: gradients were not all-reduced")
    assert proc.stdout.count("steps/s") == 2, "only rank 0 prints progress"
