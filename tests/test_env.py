"""The vectorized environment on CPU with 2-8 worlds: the VecEnv contract, physics, resets, guards."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from robotmover.config import ActionConfig, EnvConfig, ResetConfig, override
from robotmover.env import MoveEnv
from robotmover.kernels.reward import TERMS

W = 4


def _env(**kw) -> MoveEnv:
    return MoveEnv(EnvConfig(num_envs=kw.pop("num_envs", W), device="cpu", **kw))


@pytest.fixture(scope="module")
def sd_env():
    return _env(mode="sd")


@pytest.fixture(scope="module")
def fd_env():
    return _env(mode="fd")


def _zero(env):
    return torch.zeros(env.num_envs, env.num_actions)


@pytest.mark.parametrize("mode", ["sd", "fd"])
def test_vecenv_shapes_and_dtypes(mode, sd_env, fd_env):
    env = sd_env if mode == "sd" else fd_env
    assert env.num_actions == (13 if mode == "sd" else 19)
    obs = env.get_observations()
    assert obs["policy"].shape == (W, 47) and obs["critic"].shape == (W, 61)
    obs, rew, done, extras = env.step(_zero(env))
    for t in (obs["policy"], obs["critic"], rew, done, extras["time_outs"]):
        assert t.dtype == torch.float32 and t.device.type == "cpu"
        assert torch.isfinite(t).all()
    assert rew.shape == (W,) and done.shape == (W,) and extras["time_outs"].shape == (W,)
    assert env.episode_length_buf.shape == (W,)
    log = extras["log"]
    assert {f"Episode_Reward/{t}" for t in TERMS} <= set(log) and "Metrics/tracking_score" in log
    assert all(isinstance(v, torch.Tensor) and v.ndim == 0 for v in log.values())
    # the policy sees no object state: the critic's extra 14 columns are the object's
    torch.testing.assert_close(obs["critic"][:, :47], obs["policy"])


def test_observations_are_zero_copy_views(sd_env):
    """The tensors returned are views of the Warp buffers: two observation sets alternate, the
    reward buffer is always the same."""
    obs1, rew1, _, _ = sd_env.step(_zero(sd_env))
    assert obs1["policy"].data_ptr() in (sd_env.observation.policy[0].ptr, sd_env.observation.policy[1].ptr)
    assert rew1.data_ptr() == sd_env.rewards.reward.ptr
    obs2, rew2, _, _ = sd_env.step(_zero(sd_env))
    obs3, rew3, _, _ = sd_env.step(_zero(sd_env))
    assert obs3["policy"].data_ptr() == obs1["policy"].data_ptr() != obs2["policy"].data_ptr()
    assert rew3.data_ptr() == rew2.data_ptr() == rew1.data_ptr()


def test_an_observation_survives_the_next_step(sd_env):
    """rsl-rl computes an action from obs_t, steps, then stores obs_t: the step must not overwrite it."""
    obs, *_ = sd_env.step(_zero(sd_env))
    kept = obs["critic"].clone()
    a = _zero(sd_env)
    a[:, 0] = 0.5  # the next step changes the state
    nxt, *_ = sd_env.step(a)
    torch.testing.assert_close(obs["critic"], kept)
    assert not torch.equal(nxt["critic"], kept)
    assert sd_env.get_observations() is nxt


def test_reset_puts_the_gripper_on_the_grasp_point(sd_env):
    """IK at reset: the jaw point sits on the object's grasp (jaw side), closed on the material."""
    sd_env.reset()
    snap = sd_env.snapshot()
    ix = sd_env.index
    spec = sd_env.object_spec
    g = spec.grasp
    body_q = snap["body_q"]
    from reference import qrot, tpoint

    jaw = tpoint(body_q[:, ix.robot.gripper_body], np.asarray(ix.robot.gripper_offset))
    obj = body_q[:, ix.object.body]
    z = qrot(np.asarray(g.quat), np.array([0.0, 0.0, 1.0]))
    target = obj[:, :3] + qrot(obj[:, 3:], np.asarray(g.pos) - 0.5 * g.thickness * z)
    np.testing.assert_allclose(jaw, target, atol=5e-3)
    assert sd_env.diagnostics()["ik_residual_max"] < 1e-3
    finger = snap["joint_q"][:, ix.robot.motor_coord[18]]
    assert np.all(finger < -0.05), "the finger starts open by the material's thickness"


# The policy's gripper offset only modulates the squeeze (it cannot open the hand); these tests
# open it on purpose, so they widen that one scale.
OPENABLE = dataclasses.replace(ActionConfig(), sd_scale=ActionConfig().sd_scale[:12] + (0.6,))


def test_scripted_drag_moves_the_chair_and_reward_follows_contact():
    """Hold the grasp, move the base backward at 0.25 m/s: the chair follows at the robot's speed,
    tilted back by less than 30 degrees (the tipping limit is 52; it no longer swings back about
    the pinch), in contact,
    with a positive imitation reward; then open the gripper and lift the arm: contact and reward go
    to zero."""
    env = _env(mode="sd", num_envs=2, action=OPENABLE)
    ix = env.index
    start = env.snapshot()["body_q"][:, ix.object.body, :2].copy()
    drag = _zero(env)
    drag[:, 0] = -0.25 / env.config.action.sd_scale[0]
    track = []
    for _ in range(50):  # 2.5 s
        _, _, done, _ = env.step(drag)
        assert not done.any(), env.diagnostics()["terminations"]
        snap = env.snapshot()
        assert np.all(snap["gripper_contact"] == 1), "the grasp holds while dragging"
        assert np.all(snap["terms"][:, TERMS.index("imitation")] > 0.0)
        track.append(snap["body_q"][:, ix.object.body, 0].copy())
        assert np.degrees(env.object_tilt()).max() < 30.0, np.degrees(env.object_tilt())
    moved = track[-1] - start[:, 0]
    assert np.all(moved < -0.15), f"the chair should have come back with the robot, moved {moved}"
    speed = (track[-1] - track[-11]) / 0.5  # over the last 0.5 s
    np.testing.assert_allclose(speed, -0.25, atol=0.08, err_msg="the chair follows the robot")
    _release(env, expect="released")


def _release_action(env):
    """Gripper open, arm lifted (sh1), everything else zero."""
    release = _zero(env)
    release[:, 12] = -1.0  # gripper open
    release[:, 7] = -1.0  # sh1: lift the arm
    return release


def test_gated_rl_is_robotmover_without_its_chain():
    """``reward.gate_baselines=true`` with the chain weights at zero: RL's track term and RobotMover's
    imitation term are the same number on every step, in contact, sliding or released (the chain needs
    a contact, the gate the gripper's): RL with the gate is RobotMover without its chain at
    ``method_weight=1`` (docs/results.md, "The baselines at three seeds")."""
    env = MoveEnv(override(EnvConfig(num_envs=2, device="cpu", mode="sd", action=OPENABLE),
                           ["reward.gate_baselines=true", "reward.chain_weights=0,0,0,0,0"]))
    gen = torch.Generator().manual_seed(11)
    release = _release_action(env)
    seen = set()
    for k in range(30):
        act = torch.rand(env.num_envs, env.num_actions, generator=gen) * 0.6 - 0.3 if k < 10 else release
        _, _, done, _ = env.step(act)
        snap = env.snapshot()
        t = snap["terms"]
        np.testing.assert_allclose(t[:, TERMS.index("imitation")], t[:, TERMS.index("track")], rtol=1e-6, atol=0)
        seen |= set(snap["gripper_contact"].tolist())
    assert seen == {0, 1}, "the steps must include contact and its loss"


def _release(env, expect):
    """Open the gripper and lift the arm; the imitation reward is zero whenever contact is gone."""
    release = _release_action(env)
    no_contact = np.zeros(env.num_envs, dtype=bool)
    ended = np.zeros(env.num_envs, dtype=bool)
    for _ in range(40):
        _, _, done, _ = env.step(release)
        snap = env.snapshot()
        free = (snap["gripper_contact"] == 0) & ~ended
        assert np.all(snap["terms"][free, TERMS.index("imitation")] == 0.0)
        no_contact |= free
        ended |= done.numpy() > 0
        if ended.all():
            break
    assert no_contact.all(), "opening and lifting must release the object"
    if expect == "dropped":
        assert ended.all(), env.diagnostics()["terminations"]
        assert env.diagnostics()["terminations"]["dropped"] >= env.num_envs, env.diagnostics()["terminations"]


def test_forced_release_ends_the_episode_as_dropped():
    """Released at rest, the chair stays upright: after drop_time without contact the episode ends."""
    env = _env(mode="sd", num_envs=2, termination=dataclasses.replace(EnvConfig().termination, drop_time=1.0),
               action=OPENABLE)
    _release(env, expect="dropped")
    # the dropped episodes' share of steps without gripper contact: at least the drop_time in a row
    stats = env.episode.stats
    share, length = stats.contact_lost.numpy(), stats.length.numpy()
    assert np.all(share * length >= round(1.0 / env.dt) - 1e-3) and np.all(share <= 1.0), (share, length)
    assert float(env._log()["Metrics/contact_lost_share"]) == pytest.approx(float(share.mean()), rel=1e-6)


def test_reset_masks_reset_exactly_the_masked_worlds(sd_env):
    sd_env.reset()
    for _ in range(3):
        sd_env.step(_zero(sd_env))
    before = sd_env.snapshot()
    mask = np.array([True, False, True, False])
    sd_env.reset(mask)
    after = sd_env.snapshot()
    keep = ~mask
    for k in ("joint_q", "body_q", "episode_length", "clip", "frame"):
        np.testing.assert_array_equal(after[k][keep], before[k][keep], err_msg=f"{k} changed in an unmasked world")
    assert np.all(after["episode_length"][mask] == 0)
    c = sd_env.index.robot.root_coord
    np.testing.assert_allclose(after["joint_q"][mask][:, c:c + 2], 0.0, atol=1e-6)


def _rollout(seed, steps=6):
    env = _env(mode="sd", num_envs=3, seed=seed)
    rng = np.random.default_rng(0)
    out = []
    for _ in range(steps):
        a = torch.as_tensor(rng.uniform(-0.5, 0.5, (3, env.num_actions)), dtype=torch.float32)
        obs, rew, _, _ = env.step(a)
        out.append(np.concatenate([obs["critic"].numpy().ravel(), rew.numpy()]))
    return np.stack(out), env


def test_same_seed_same_rollout_other_seed_other_rollout():
    a, env_a = _rollout(3)
    b, _ = _rollout(3)
    c, env_c = _rollout(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(env_a.resets.drawn_mass.numpy(), env_c.resets.drawn_mass.numpy())
    assert np.abs(a - c).max() > 1e-3


def test_randomized_mass_and_friction_land_in_the_solver(sd_env):
    sd_env.reset()
    ix = sd_env.index
    mass = sd_env.resets.drawn_mass.numpy()
    mu = sd_env.resets.drawn_friction.numpy()
    nominal = sd_env.resets.draw.nominal_mass
    lo, hi = sd_env.config.reset.mass_scale
    assert np.all((mass >= lo * nominal - 1e-5) & (mass <= hi * nominal + 1e-5)) and np.ptp(mass) > 0
    solver = sd_env.solver
    mj_body = solver.mjc_body_to_newton.numpy()  # [world, mj body] -> newton body
    mj_mass = solver.mjw_model.body_mass.numpy()
    mj_geom = solver.mjc_geom_to_newton_shape.numpy()
    mj_friction = solver.mjw_model.geom_friction.numpy()
    for w in range(W):
        b = int(np.flatnonzero(mj_body[w] == w * ix.body_count + ix.object.body)[0])
        assert mj_mass[w % mj_mass.shape[0], b] == pytest.approx(mass[w], rel=1e-5)
        first = w * ix.shape_count + sd_env.resets.draw.shape_first
        g = int(np.flatnonzero(mj_geom[w] == first)[0])
        assert mj_friction[w % mj_friction.shape[0], g, 0] == pytest.approx(mu[w], rel=1e-5)


def test_exact_mass_constants_give_the_same_masses():
    """'exact' (MuJoCo's set_const) and 'fast' put the same drawn masses into the solver."""
    envs = [_env(mode="sd", num_envs=2, reset=ResetConfig(mass_constants=m)) for m in ("fast", "exact")]
    masses = [e.solver.mjw_model.body_mass.numpy() for e in envs]
    np.testing.assert_allclose(envs[0].resets.drawn_mass.numpy(), envs[1].resets.drawn_mass.numpy())
    np.testing.assert_allclose(masses[0], masses[1], rtol=1e-6)
    with pytest.raises(ValueError, match="mass_constants"):
        ResetConfig(mass_constants="slow")


def test_planted_nan_resets_that_world_only(sd_env):
    sd_env.reset()
    sd_env.step(_zero(sd_env))
    nan0 = sd_env.diagnostics()["nan_resets"]
    ix = sd_env.index
    qd = sd_env.state0.joint_qd.numpy()
    qd[1 * ix.dof_count + ix.object.dof] = np.nan
    sd_env.state0.joint_qd.assign(qd)
    before = sd_env.snapshot()["episode_length"]
    _, rew, done, extras = sd_env.step(_zero(sd_env))
    after = sd_env.snapshot()
    assert sd_env.diagnostics()["nan_resets"] == nan0 + 1
    assert done[1] == 1.0 and extras["time_outs"][1] == 0.0 and rew[1] == 0.0
    others = np.array([0, 2, 3])
    assert np.all(done.numpy()[others] == 0.0)
    np.testing.assert_array_equal(after["episode_length"][others], before[others] + 1)
    assert after["episode_length"][1] == 0
    assert np.all(np.isfinite(sd_env.state0.joint_q.numpy())) and np.all(np.isfinite(sd_env.state0.joint_qd.numpy()))


def test_clip_end_is_a_time_out():
    env = _env(mode="sd", num_envs=2, reset=ResetConfig(min_episode_s=0.25))
    # three frames before the last one of their clips: the second step reaches it
    lengths = env.bank.clip_length[env.episode.ep.clip.numpy()]
    env.episode.ep.frame.assign((lengths - 3).astype(np.int32))
    outs = []
    for _ in range(2):
        _, _, done, extras = env.step(_zero(env))
        outs.append((done.numpy().copy(), extras["time_outs"].numpy().copy()))
    assert np.all(outs[0][0] == 0.0)
    done, time_out = outs[1]
    assert np.all(done == 1.0) and np.all(time_out == 1.0)
    assert env.diagnostics()["terminations"]["time_out"] >= 2


def test_tipped_object_ends_the_episode(fd_env):
    fd_env.reset()
    ix = fd_env.index
    q = fd_env.state0.joint_q.numpy()
    c = 0 * ix.coord_count + ix.object.coord
    q[c + 2] += 0.3
    q[c + 3:c + 7] = [np.sin(0.6), 0.0, 0.0, np.cos(0.6)]  # 69 degrees about x
    fd_env.state0.joint_q.assign(q)
    _, _, done, extras = fd_env.step(_zero(fd_env))
    assert done[0] == 1.0 and extras["time_outs"][0] == 0.0


def test_capacities_hold_in_normal_operation(fd_env):
    """nconmax / njmax are sized from the scene: a few seconds of holding the grasp never overflow."""
    fd_env.reset()
    before = fd_env.diagnostics()["overflow_steps"]
    for _ in range(10):
        fd_env.step(_zero(fd_env))
    assert fd_env.diagnostics()["overflow_steps"] == before
    assert fd_env.nconmax >= 40 and fd_env.njmax >= 4 * 40


def test_command_mode_feeds_the_users_target_velocity(sd_env):
    sd_env.reset()
    sd_env.set_command([0.3, -0.1, 0.2])
    obs, *_ = sd_env.step(_zero(sd_env))
    torch.testing.assert_close(obs["policy"][:, :3], torch.tensor([[0.3, -0.1, 0.2]] * W))
    sd_env.set_command(None)
    obs, *_ = sd_env.step(_zero(sd_env))
    assert not torch.allclose(obs["policy"][:, :3], torch.tensor([[0.3, -0.1, 0.2]] * W))


def test_bad_configuration_fails_clearly():
    with pytest.raises(KeyError, match="known objects"):
        EnvConfig(object="sofa")
    with pytest.raises(ValueError, match="unknown mode"):
        EnvConfig(mode="xd")
    with pytest.raises(ValueError, match="unknown method"):
        override(EnvConfig(), ["reward.method=rl_xx"])
    with pytest.raises(ValueError, match="has no field 'substep'"):
        override(EnvConfig(), ["solver.substep=3"])
    cfg = override(EnvConfig(), ["solver.substeps=4", "reward.chain_weights=2,1,1,1,1", "mode=fd"])
    assert cfg.solver.substeps == 4 and cfg.reward.chain_weights == (2.0, 1.0, 1.0, 1.0, 1.0) and cfg.mode == "fd"


def test_rsl_rl_ppo_trains_a_few_iterations(tmp_path):
    from rsl_rl.runners import OnPolicyRunner

    from robotmover.train.config import PPOConfig, runner_config

    env = _env(mode="sd", num_envs=4)
    cfg = runner_config(PPOConfig(num_steps_per_env=6, hidden_dims=(32, 32), num_learning_epochs=1,
                                  num_mini_batches=1))
    runner = OnPolicyRunner(env, cfg, log_dir=str(tmp_path), device="cpu")
    runner.learn(num_learning_iterations=2)
    assert runner.current_learning_iteration == 1
    assert any(p.name.startswith("model_") for p in tmp_path.iterdir())


def test_sd_welds_the_legs_and_observes_them_at_home(sd_env, fd_env):
    """SD's legs have no DOF in the solver; the observation keeps its 18 joints, the legs at home."""
    r = sd_env.robot
    assert r.welded_motors == r.leg_motors and fd_env.robot.welded_motors == ()
    assert sd_env.index.dof_count == fd_env.index.dof_count - len(r.leg_motors)
    assert sd_env.get_observations()["policy"].shape[1] == fd_env.get_observations()["policy"].shape[1]
    gen = torch.Generator().manual_seed(3)
    for _ in range(4):
        obs, _, _, _ = sd_env.step(torch.rand(sd_env.num_envs, sd_env.num_actions, generator=gen) * 2 - 1)
    J, legs = len(r.observed_motors), list(r.leg_motors)
    policy = obs["policy"].numpy()
    home = np.asarray(r.home, dtype=np.float32)[legs]
    np.testing.assert_array_equal(policy[:, 9:9 + len(legs)], np.broadcast_to(home, (sd_env.num_envs, len(legs))))
    assert np.all(policy[:, 9 + J:9 + J + len(legs)] == 0.0)
    assert np.any(policy[:, 9 + len(legs):9 + J] != np.asarray(r.home, dtype=np.float32)[len(legs):J]), \
        "the arm's joints are read from the simulation"
    sd_env.reset()
    jointed = _env(mode="sd", num_envs=2, weld_legs=False)
    assert jointed.robot.welded_motors == () and jointed.index.dof_count == fd_env.index.dof_count
