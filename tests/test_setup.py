"""The task set-up (issue 11): a grasp that holds, a scripted ceiling, an evaluation that scores the
right episode, the train/eval clip split, and the tracking score of finished episodes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import warp as wp

from robotmover.agents import AGENTS, RandomAgent, ScriptedAgent, ZeroAgent, make_agent
from robotmover.config import EnvConfig
from robotmover.env import MoveEnv
from robotmover.errors import ConfigError
from robotmover.kernels.episode import REASON_BITS, EpisodeStats, Episodes, finish_episodes
from robotmover.scenes.builder import WorldSpec, build_template
from robotmover.train.evaluate import eval_clips, run_episodes

from test_kernels import A, filled


def _env(**kw) -> MoveEnv:
    return MoveEnv(EnvConfig(device="cpu", **kw))


# ---------------------------------------------------------------------------------------- split
def test_clip_repeat_draws_the_named_kinds_more_often_and_refuses_bad_values():
    """reset.clip_repeat: each training clip of a named kind stands N times in the pool the reset draws
    from uniformly (the reset's own array too); a malformed value or a kind the split lacks is refused."""
    from robotmover.config import ResetConfig
    from robotmover.demos.kinds import KINDS, bank_kinds

    env = _env(num_envs=2, reset=ResetConfig(clip_repeat="sideways=3, turn=2"))
    try:
        train = env.bank.split("train")
        kinds = bank_kinds(env.bank)
        assert {"sideways", "turn"} <= {kinds[c] for c in train}
        count = np.bincount(env.clip_pool_ids, minlength=env.bank.num_clips)
        want = {"sideways": 3, "turn": 2}
        for c in range(env.bank.num_clips):
            assert count[c] == (want.get(kinds[c], 1) if c in train else 0), (env.bank.clip_names[c], kinds[c])
        np.testing.assert_array_equal(env.resets.clip_pool.numpy(), env.clip_pool_ids)
    finally:
        env.close()
    for bad in ("sideways", "sideways=0", "sideways=x", "sideway=2", "sideways=2,sideways=3"):
        with pytest.raises(ConfigError, match="clip_repeat"):
            ResetConfig(clip_repeat=bad)
    absent = [k for k in KINDS if k not in {kinds[c] for c in train}]
    if absent:
        with pytest.raises(ConfigError, match=f"no {absent[0]} clip"):  # named, with the kinds there are
            _env(num_envs=2, reset=ResetConfig(clip_repeat=f"{absent[0]}=2"))


def test_clip_split_is_disjoint_stable_and_every_fifth_by_name():
    env = _env(num_envs=2)
    bank = env.bank
    train, held = bank.split("train"), bank.split("eval")
    assert len(np.intersect1d(train, held)) == 0 and len(train) + len(held) == bank.num_clips
    names = sorted(bank.clip_names)
    assert sorted(bank.clip_names[i] for i in held) == names[4::5], "every 5th clip in name order is held out"
    assert len(held) == 10 and bank.num_clips == 50, "10 of the 50 chair clips (the paper's count)"
    np.testing.assert_array_equal(bank.split("eval"), held)  # stable
    assert set(env.clip_pool_ids.tolist()) == set(train.tolist()), "training draws from the training split"
    with pytest.raises(ValueError, match="clip split"):
        bank.split("test")
    clips = eval_clips(bank, 12)
    assert set(clips.tolist()) == set(held.tolist()) and len(clips) == 12, "fewer held-out clips than asked: all, repeated"


def test_training_resets_draw_only_training_clips():
    env = _env(num_envs=8)
    held = set(env.bank.split("eval").tolist())
    seen = set()
    for _ in range(4):
        env.reset()
        seen |= set(env.episode.ep.clip.numpy().tolist())
    assert seen and not (seen & held), f"held-out clips drawn in training: {seen & held}"


# ------------------------------------------------------------------------------ episode statistics
def _finish_reference(mask, dt, clip, frame, clip_length, max_len, length, sums, track, lost):
    n = np.maximum(length, 1)
    start = frame - length
    horizon = np.maximum(np.minimum(clip_length[clip] - 1 - start, max_len), n)
    return (sums / (n[:, None] * dt), track / horizon, track / n, n.astype(float), horizon.astype(float),
            lost / n)


def test_finish_episodes_matches_reference(device):
    """The tracking score of a finished episode is over its full horizon (start frame to its clip's
    end, or the time limit): an early end scores zero for the steps it did not live."""
    rng = np.random.default_rng(7)
    W, C, K = 9, 4, 5
    clip_length = rng.integers(40, 200, size=C).astype(np.int32)
    clip = rng.integers(0, C, size=W).astype(np.int32)
    length = rng.integers(0, 60, size=W).astype(np.int32)
    start = np.array([rng.integers(0, clip_length[c] - 30) for c in clip], dtype=np.int32)
    frame = (start + length).astype(np.int32)
    sums = rng.normal(size=(W, K)).astype(np.float32)
    track = (rng.random(W) * length).astype(np.float32)
    lost = rng.integers(0, length + 1).astype(np.int32)  # steps without gripper contact, at most all of them
    mask = rng.random(W) < 0.7
    mask[0] = True
    max_len = 50
    ep = Episodes()
    ep.reset, ep.clip, ep.frame, ep.length = (A(mask, wp.bool, device), A(clip, wp.int32, device),
                                              A(frame, wp.int32, device), A(length, wp.int32, device))
    ep.lost_steps = A(lost, wp.int32, device)
    stats = EpisodeStats()
    stats.sums = filled((W, K), float, device)
    stats.track, stats.track_alive, stats.length, stats.horizon, stats.contact_lost = (
        filled(W, float, device) for _ in range(5))
    wp.launch(finish_episodes, dim=W, device=device,
              inputs=[ep, A(clip_length, wp.int32, device), max_len, 0.05, A(sums, float, device),
                      A(track, float, device)], outputs=[stats])
    ref = _finish_reference(mask, 0.05, clip, frame, clip_length, max_len, length.astype(np.int64),
                            sums.astype(np.float64), track.astype(np.float64), lost.astype(np.float64))
    got = [stats.sums.numpy(), *(getattr(stats, k).numpy()
                                 for k in ("track", "track_alive", "length", "horizon", "contact_lost"))]
    for g, r in zip(got, ref):
        np.testing.assert_allclose(g[mask], r[mask], rtol=1e-5)
        assert np.all(g[~mask] == -12345.0), "unmasked worlds are left alone"


# ----------------------------------------------------------------------------------- evaluation
def test_evaluation_scores_each_worlds_own_first_episode():
    """World 0's first episode ends at step 3 (its state is made non-finite: the NaN guard ends it);
    the env restarts it on a random clip and that later episode must not replace the score. World 1
    runs its clip to the end."""
    env = _env(num_envs=2)
    clip = env.bank.split("eval")[:2]
    zero = ZeroAgent(env)
    calls = {"n": 0}

    def policy(obs):
        calls["n"] += 1
        if calls["n"] == 3:
            qd = env.state0.joint_qd.numpy()
            qd[env.index.object.dof] = np.nan  # world 0's object
            env.state0.joint_qd.assign(qd)
        return zero(obs)

    stats = run_episodes(env, policy, clip)
    horizon = np.minimum(env.bank.clip_length[clip] - 1, env.max_episode_length)
    assert stats["reason"][0] == REASON_BITS["nan"] and stats["steps"][0] == 3
    assert stats["horizon"][0] == horizon[0] and 0.0 < stats["score"][0] <= 2.0 / horizon[0], \
        "two good steps over the clip's horizon; the non-finite step scores nothing"
    assert stats["reason"][1] == REASON_BITS["time_out"] and stats["steps"][1] == horizon[1]
    assert 0.0 < stats["score"][1] <= 1.0
    # the statistics of world 0's *later* episode (still running or ended) are not what was recorded
    assert calls["n"] == horizon[1], "the rollout lasted until the last world's first episode ended"


# ------------------------------------------------------------------------------------------ agents
def test_agents_act_within_the_action_range():
    env = _env(num_envs=3)
    obs = env.get_observations()
    assert set(AGENTS) == {"zero", "scripted", "feedforward", "random", "teleop_root", "teleop_root_arm"}
    assert torch.count_nonzero(make_agent("zero", env)(obs)) == 0
    r = RandomAgent(env, seed=3)(obs)
    assert r.shape == (3, 13) and r.abs().max() <= 1.0 and torch.equal(r, RandomAgent(env, seed=3)(obs))
    with pytest.raises(ValueError, match="unknown agent"):
        make_agent("teleop", env)
    with pytest.raises(ValueError, match="SD mode"):
        ScriptedAgent(_env(num_envs=1, mode="fd"))


def test_scripted_agent_turns_the_objects_twist_into_the_base_twist():
    """Rigid-body kinematics: with the object at the reference, the base moves with the reference's
    velocity plus the yaw rate times the lever from the object to the base, in the robot's frame."""
    env = _env(num_envs=2)
    agent = ScriptedAgent(env, gain_pos=0.0, gain_yaw=0.0)
    W, B = env.num_envs, env.index.body_count
    bq = env.state0.body_q.numpy().reshape(W, B, 7)
    p_o = bq[:, env.index.object.body, :2]
    p_b = bq[:, env.index.robot.root_body, :2]
    v = np.array([[0.3, -0.1, 0.0], [0.0, 0.2, 0.0]], dtype=np.float32)
    w = np.array([[0.0, 0.0, 0.4], [0.0, 0.0, -0.2]], dtype=np.float32)
    env.reference.frame.obj_lin_vel.assign(v)
    env.reference.frame.obj_ang_vel.assign(w)
    twist = agent.base_twist().numpy()
    r = p_b - p_o
    vb = v[:, :2] + np.stack([-w[:, 2] * r[:, 1], w[:, 2] * r[:, 0]], axis=-1)
    yaw = np.array([np.arctan2(2 * (q[0] * q[1] + q[3] * q[2]), 1 - 2 * (q[1] ** 2 + q[2] ** 2))
                    for q in bq[:, env.index.robot.root_body, 3:]])
    local = np.stack([np.cos(yaw) * vb[:, 0] + np.sin(yaw) * vb[:, 1],
                      -np.sin(yaw) * vb[:, 0] + np.cos(yaw) * vb[:, 1]], axis=-1)
    np.testing.assert_allclose(twist[:, :2], local, atol=1e-5)
    np.testing.assert_allclose(twist[:, 2], w[:, 2], atol=1e-6)


def test_feedforward_agent_is_the_scripted_tracker_without_its_feedback():
    """Moving the reference's pose away from the object changes the full tracker's command and not the
    feed-forward agent's: it acts on the reference velocity (what the policy observes) alone."""
    env = _env(num_envs=2)
    ff, full = make_agent("feedforward", env), make_agent("scripted", env)
    assert isinstance(ff, ScriptedAgent) and ff.gain_pos == 0.0 and ff.gain_yaw == 0.0
    env.reference.frame.obj_lin_vel.assign(np.array([[0.3, -0.1, 0.0], [0.0, 0.2, 0.0]], dtype=np.float32))
    ff0, full0 = ff.base_twist().clone(), full.base_twist().clone()
    ref = env.reference.frame.obj_pos.numpy()
    ref[:, :2] += np.array([0.5, -0.3], dtype=np.float32)
    env.reference.frame.obj_pos.assign(ref)
    torch.testing.assert_close(ff.base_twist(), ff0)
    assert (full.base_twist() - full0).abs().max() > 0.1


def test_object_frame_base_action_makes_copying_the_target_velocity_the_feed_forward_tracker():
    """ActionConfig.base_frame='object': a policy that copies its observed target velocity into the base
    columns moves the base as the feed-forward agent does in the default frame (the lever arm is in the
    env, the object's pose carried with the hand), and tracks as well; in the default frame the same
    copy is not that tracker. Bad combinations are refused by name."""
    from robotmover.config import ActionConfig
    from robotmover.errors import ConfigError
    from robotmover.train.evaluate import evaluate

    scores, first = {}, {}
    for frame in ("object", "robot"):
        env = _env(num_envs=2, seed=1000, demos="chair-n8", action=ActionConfig(base_frame=frame))  # evaluate()'s noise
        clip = eval_clips(env.bank, 2, split="all")
        scale = torch.tensor(env.config.action.sd_scale)
        cols = [0, 1, 5]

        ff = make_agent("feedforward", env)
        commands, wants = [], []
        if frame == "object":
            with pytest.raises(ValueError, match="base_frame='object'"):
                make_agent("teleop_root_arm", env)

        def copy(obs):
            wants.append(ff.base_twist(frame="robot").clone().numpy())  # the lever-arm map, on the same state
            a = torch.zeros(env.num_envs, env.num_actions)
            a[:, cols] = obs["policy"][:, :3] / scale[cols]
            if frame == "object":  # there the feed-forward agent sends the object's twist: the copy
                torch.testing.assert_close(ff(obs)[:, cols], a[:, cols], atol=1e-5, rtol=0)
            return a

        def step(a, d, live):
            commands.append(env.act.base_command.numpy()[:, [0, 1, 5]].copy())

        scores[frame] = run_episodes(env, copy, clip, on_step=step)["score"]
        first[frame] = (np.asarray(commands[:40]), np.asarray(wants[:40]))  # clips start at rest
        env.close()
    got, want = first["object"]
    assert np.abs(want).max() > 0.1
    # exact while the grasp is as recorded; later the chair slips a little in the hand
    np.testing.assert_allclose(got[:10], want[:10], atol=1e-3)
    np.testing.assert_allclose(got, want, atol=0.03)
    assert np.abs(got - want).mean() < 0.005
    assert np.abs(first["robot"][0] - first["robot"][1]).max() > 0.05
    ff_score = evaluate(agent="feedforward", clips=2, seeds=1, device="cpu", demos="chair-n8", split="all")
    assert abs(scores["object"].mean() - ff_score["tracking_score_mean"]) < 0.03
    assert scores["object"].mean() > scores["robot"].mean() + 0.05
    with pytest.raises(ConfigError, match="base_frame"):
        ActionConfig(base_frame="world")
    with pytest.raises(ValueError, match="base_frame='object'"):
        _env(num_envs=1, mode="fd", action=ActionConfig(base_frame="object"))


# ------------------------------------------------------------------------------------------- grasp
@pytest.mark.parametrize("obj", ["chair", "table", "stick", "thin_chair", "trash_cart"])
def test_finger_pad_lies_flat_on_the_grasped_material_at_the_contact_angle(obj):
    """fit_grip: at the contact angle the re-posed pad's inner face is parallel to the jaw and at the
    material's surface; the servo target squeezes past it by grip_torque / kp."""
    import newton

    from robotmover.geometry import axis_angle_to_matrix, quat_rotate

    b, _, robot, obj_h, grip = build_template(WorldSpec(object=obj))
    spec = WorldSpec(object=obj).object_spec()
    pad = next(s for s in robot.gripper_shapes if b.shape_body[s] == robot.finger_body
               and b.shape_type[s] == int(newton.GeoType.BOX))
    X = np.asarray(b.shape_transform[pad], dtype=np.float64)
    half = np.asarray(b.shape_scale[pad], dtype=np.float64)
    joint = next(j for j in range(len(b.joint_type)) if b.joint_child[j] == robot.finger_body)
    pivot = np.asarray(b.joint_X_p[joint], dtype=np.float64)[:3]
    face = np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)]) * half
    pts = (axis_angle_to_matrix([0.0, grip.contact_angle, 0.0]) @ (quat_rotate(X[3:], face) + X[:3]).T).T + pivot
    jaw_z = -0.017  # RobotSpec.gripper_offset z: the fixed jaw's surface in the wrist frame
    np.testing.assert_allclose(pts[:, 2], jaw_z + spec.grasp.thickness, atol=1e-6)
    assert grip.pad_conformed and -1.57 <= grip.contact_angle < 0.0
    from robotmover.scenes.robot import RobotSpec

    target = grip.hold_target(RobotSpec().grip_torque, 0.0)
    assert target == pytest.approx(grip.contact_angle + RobotSpec().grip_torque / grip.finger_kp)


def _rotation_in_gripper(env, start_rel):
    bq = env.state0.body_q.numpy().reshape(env.num_envs, env.index.body_count, 7)
    g, o = bq[:, env.index.robot.gripper_body, 3:], bq[:, env.index.object.body, 3:]
    from reference import qmul

    inv = g * np.array([-1, -1, -1, 1])
    rel = np.array([qmul(a, b) for a, b in zip(inv, o)])
    d = np.array([qmul(r, s * np.array([-1, -1, -1, 1])) for r, s in zip(rel, start_rel)])
    return 2.0 * np.arccos(np.clip(np.abs(d[:, 3]), 0.0, 1.0)), rel


def test_scripted_tracker_drags_the_chair_without_tipping_it_on_held_out_clips():
    """The ceiling (issue 11): the full-knowledge tracker on 3 of the held-out chair clips, default
    set-up (friction, masses, noise drawn as in training). Measured 0.98 on all 10 held-out clips with
    none tipped; this asserts >= 0.8 and no tipping, and that the chair turns less than 10 degrees
    inside the gripper (it swung 46-54 degrees when the grasp was a hinge)."""
    env = _env(num_envs=3, seed=1000)
    clip = eval_clips(env.bank, 3)
    agent = ScriptedAgent(env)
    state = {"start": None, "prev": np.zeros(3), "over": np.zeros(3, dtype=bool)}
    max_rot = np.zeros(3)

    def policy(obs):  # called before each step: measure the grasp while each world's first episode lasts
        if state["start"] is None:
            _, state["start"] = _rotation_in_gripper(env, np.tile([0, 0, 0, 1.0], (3, 1)))
        length = env.episode.ep.length.numpy()
        state["over"] |= length < state["prev"]
        state["prev"] = length
        rot, _ = _rotation_in_gripper(env, state["start"])
        max_rot[:] = np.where(state["over"], max_rot, np.maximum(max_rot, rot))
        return agent(obs)

    stats = run_episodes(env, policy, clip)
    assert not np.any(stats["reason"] & REASON_BITS["tipped"]), stats["reason"]
    assert np.all(stats["reason"] == REASON_BITS["time_out"]), stats["reason"]
    assert stats["score"].mean() >= 0.8, stats["score"]
    assert np.degrees(stats["max_tilt"]).max() < 10.0
    assert np.degrees(max_rot).max() < 10.0, np.degrees(max_rot)
