"""Interop and the play command on a tiny trained checkpoint: ONNX metadata, policy.json, play --video (CPU)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robotmover.cli import main
from robotmover.config import EnvConfig
from robotmover.render import gl_backend
from robotmover.scenes.robot import MOTOR_JOINTS
from robotmover.train.config import PPOConfig, TrainConfig
from robotmover.train.runner import train

BACKEND, WHY = gl_backend()


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("interop")
    ppo = PPOConfig(num_steps_per_env=4, hidden_dims=(16, 16), num_learning_epochs=1, num_mini_batches=1)
    cfg = TrainConfig(env=EnvConfig(num_envs=2, device="cpu"), ppo=ppo, iterations=1, run_dir=str(tmp / "run"))
    return train(cfg, log=lambda line: None, evaluate_at_end=False)


def test_policy_json_is_enough_to_write_a_controller(run, tmp_path):
    import onnx

    assert main(["export", "--checkpoint", str(run.dir), "--out", str(tmp_path / "exp")]) == 0
    meta = json.loads((tmp_path / "exp" / "policy.json").read_text())
    import robotmover

    assert meta["robotmover_version"] == robotmover.__version__
    # the gains the simulation uses (scenes/robots/spot_arm.xml: legs 500/40, wrist 300/20, finger 400/2)
    assert meta["pd"]["kp"]["fl_kn"] == 500.0 and meta["pd"]["kd"]["fl_kn"] == 40.0
    assert meta["pd"]["kp"]["arm_wr0"] == 300.0 and meta["pd"]["kd"]["arm_f1x"] == 2.0
    assert meta["pd"]["effort_limit"]["arm_f1x"] == 20.0
    assert list(meta["nominal_pose"])[:19] == list(MOTOR_JOINTS)
    assert meta["nominal_pose"]["fl_hy"] == pytest.approx(1.04), "legs at home"
    assert meta["welded_in_simulation"]["joints"] == (list(MOTOR_JOINTS[:12]) if meta["mode"] == "sd" else [])
    assert meta["nominal_pose"]["arm_el0"] != 0.0, "the arm at its grasp configuration, not zero"
    lo, hi = meta["joint_limits"]["lower"], meta["joint_limits"]["upper"]
    assert all(lo[j] <= meta["nominal_pose"][j] <= hi[j] for j in MOTOR_JOINTS)
    assert meta["control_rate_hz"] == 20.0 and meta["physics"]["substeps"] * meta["physics"]["dt"] == pytest.approx(0.05)
    assert len(meta["action"]["scale"]) == meta["action"]["dim"] == 13
    props = {p.key: p.value for p in onnx.load(str(tmp_path / "exp" / "policy.onnx")).metadata_props}
    assert json.loads(props["robotmover_policy"]) == meta
    assert props["joint_names"].split(",") == list(MOTOR_JOINTS)
    assert np.allclose([float(v) for v in props["joint_stiffness"].split(",")], [meta["pd"]["kp"][j] for j in MOTOR_JOINTS])
    assert np.allclose([float(v) for v in props["default_joint_pos"].split(",")],
                       [meta["nominal_pose"][j] for j in MOTOR_JOINTS], atol=1e-5)
    assert props["observation_dim"] == "47" and props["action_dim"] == "13"


@pytest.mark.skipif(BACKEND is None, reason=WHY)
def test_play_cli_writes_video_gif_and_usd_and_reports_endings(run, tmp_path, capsys):
    import imageio.v3 as iio

    video, gif, usd = tmp_path / "p.mp4", tmp_path / "p.gif", tmp_path / "p.usda"
    assert main(["play", "--checkpoint", str(run.dir), "--seconds", "0.3", "--video", str(video), "--gif", str(gif),
                 "--out", str(usd), "--size", "96", "64", "--worlds", "2"]) == 0
    out = capsys.readouterr().out
    assert f"wrote {video} (video)" in out and f"wrote {gif} (gif)" in out and f"wrote {usd}" in out
    assert iio.imread(video, index=None).shape == (7, 64, 192, 3)
    assert main(["play", "--checkpoint", str(run.dir), "--video", str(tmp_path / "x.avi"), "--seconds", "0.1"]) == 2
    assert "x.avi: the file name must end in .mp4" in capsys.readouterr().err, "refused before any work"
