"""The open start (reset.start='open', the paper's blind-contact set-up) on CPU with 2-4 worlds:
the arm starts short of the grasp with the gripper open, the gripper's action spans open to the
holding squeeze, an episode that never touches the object ends as dropped after grasp_time, and
the scripted tracker reaches, closes and holds."""

from __future__ import annotations

import dataclasses

import newton
import numpy as np
import pytest
import torch

from robotmover.agents import ScriptedAgent, make_agent
from robotmover.config import EnvConfig, ResetConfig, TerminationConfig
from robotmover.env import MoveEnv
from robotmover.geometry import quat_rotate

OPEN = ResetConfig(start="open")


@pytest.fixture(scope="module")
def open_env():
    return MoveEnv(EnvConfig(num_envs=3, device="cpu", reset=OPEN))


def _jaw_points(env):
    """World positions of the gripper's jaw point and of the jaw point on the grasp, the grasp's approach
    axis and the jaw's normal toward the material, [W, 3] each."""
    snap, r, g = env.snapshot(), env.robot, env.object_spec.grasp
    Xg = snap["body_q"][:, r.gripper_body]
    tool = Xg[:, :3] + quat_rotate(Xg[:, 3:], np.asarray(r.gripper_offset))
    Xo = snap["body_q"][:, env.index.object.body]
    z = quat_rotate(g.quat, [0.0, 0.0, 1.0])
    grasp = Xo[:, :3] + quat_rotate(Xo[:, 3:], np.asarray(g.pos) - 0.5 * g.thickness * z)
    axis = lambda v: quat_rotate(Xo[:, 3:], np.broadcast_to(quat_rotate(g.quat, v), (env.num_envs, 3)))  # noqa: E731
    return tool, grasp, axis([1.0, 0.0, 0.0]), axis([0.0, 0.0, 1.0])


def _hold_open(env):
    a = torch.zeros(env.num_envs, env.num_actions)
    a[:, env.robot.motor_action("sd")[env.robot.gripper_motor]] = -1.0
    return a


def test_open_start_begins_open_and_short_of_the_grasp(open_env):
    env, spec = open_env, open_env.robot_spec
    env.reset()
    gc = env.index.coord_count
    g = env.robot.motor_coord[env.robot.gripper_motor]
    q = env.snapshot()["joint_q"].reshape(env.num_envs, gc)
    np.testing.assert_allclose(q[:, g], spec.gripper_open, atol=1e-6)
    assert np.all(env.gripper_contact.numpy() == 0), "nothing is held before the first step"
    hold = env.index.grip.hold_target(spec.grip_torque, spec.gripper_closed)
    col = env.robot.motor_action("sd")[env.robot.gripper_motor]
    scale = env.action_scale()[col]
    nominal = env.act.nominal.numpy()[:, env.robot.gripper_motor]
    # the column spans open (-1) .. the holding squeeze (+1)
    np.testing.assert_allclose(nominal - scale, spec.gripper_open, atol=1e-6)
    np.testing.assert_allclose(nominal + scale, hold, atol=1e-6)
    assert env.resets.ik_residual.numpy().max() < 0.01 and env.resets.grasp_residual.numpy().max() < 0.01
    # where the reset put the jaw (forward kinematics of the written coordinates, before any step)
    newton.eval_fk(env.model, env.state0.joint_q, env.state0.joint_qd, env.state0)
    tool, grasp, approach, normal = _jaw_points(env)
    back = np.einsum("wi,wi->w", grasp - tool, approach)  # how far short of the grasp, along the approach
    off = np.einsum("wi,wi->w", grasp - tool, normal)  # how far off the material's face
    np.testing.assert_allclose(back, OPEN.standoff, atol=0.01)
    np.testing.assert_allclose(off, OPEN.clearance, atol=0.01)
    assert np.linalg.norm(grasp - tool - back[:, None] * approach - off[:, None] * normal, axis=1).max() < 0.01


def test_an_episode_that_never_touches_ends_dropped_after_grasp_time():
    term = TerminationConfig(drop_time=0.25, grasp_time=0.6)
    env = MoveEnv(EnvConfig(num_envs=2, device="cpu", reset=OPEN, termination=term))
    a = _hold_open(env)
    a[:, 0] = -1.0  # back away, the arm lifted: no contact at all
    a[:, 7] = -1.0
    lengths = []
    for _ in range(20):
        _, _, done, _ = env.step(a)
        assert np.all(env.gripper_contact.numpy() == 0)
        if done.any():
            lengths.append((env.episode.ep.length.numpy()[done.numpy() > 0]))
            break
    assert lengths, "an episode without contact must end"
    assert env.diagnostics()["terminations"]["dropped"] == 2
    assert env.dt * (env.episode.stats.length.numpy()) == pytest.approx([0.6, 0.6]), "grasp_time, not drop_time"


def test_scripted_tracker_reaches_closes_and_holds(open_env):
    env = open_env
    env.reset()
    agent = make_agent("scripted", env)
    assert isinstance(agent, ScriptedAgent) and agent.open_start
    obs = env.get_observations()
    held = np.zeros(env.num_envs, dtype=int)
    for step in range(40):
        obs, _, done, _ = env.step(agent(obs))
        assert not done.any(), (env.diagnostics()["terminations"], env.episode.ep.reason.numpy())
        held += (env.gripper_contact.numpy() > 0) & (step >= 40 - 15)
    assert np.all(held >= 12), held
    assert np.degrees(env.object_tilt()).max() < 20.0
    g = env.robot.motor_coord[env.robot.gripper_motor]
    q = env.snapshot()["joint_q"].reshape(env.num_envs, env.index.coord_count)[:, g]
    np.testing.assert_allclose(q, env.index.grip.contact_angle, atol=0.1, err_msg="the finger rests on the material")


def test_open_start_refuses_what_it_does_not_support(open_env):
    with pytest.raises(ValueError, match="start"):
        ResetConfig(start="ajar")
    with pytest.raises(ValueError, match="standoff"):
        ResetConfig(standoff=-0.1)
    for name in ("teleop_root", "teleop_root_arm"):
        with pytest.raises(ValueError, match="made grasp"):
            make_agent(name, open_env)
    with pytest.raises(ValueError, match="cannot start 0.25 m short"):
        MoveEnv(EnvConfig(num_envs=1, device="cpu", reset=dataclasses.replace(OPEN, standoff=0.25)))
    with pytest.raises(ValueError, match="one robot per world"):
        MoveEnv(EnvConfig(num_envs=2, device="cpu", object="coffee_table", reset=OPEN,
                          chain="per_robot", demos="two-arm-symmetric"))


def test_exported_metadata_states_the_start_and_the_gripper_scale_the_env_applies(open_env):
    from robotmover.train.export import policy_metadata

    meta = policy_metadata(EnvConfig(num_envs=2, device="cpu", reset=OPEN), {"iteration": 0})
    col = open_env.robot.motor_action("sd")[open_env.robot.gripper_motor]
    assert meta["start"]["mode"] == "open" and meta["start"]["standoff"] == OPEN.standoff
    assert meta["action"]["scale"][col] == pytest.approx(open_env.action_scale()[col])
    assert meta["action"]["scale"][col] != EnvConfig().action.sd_scale[col]
    assert meta["nominal_pose"]["arm_f1x"] == pytest.approx(float(open_env.act.nominal.numpy()[0, open_env.robot.gripper_motor]))
