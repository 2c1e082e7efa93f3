"""Two-arm demonstrations (paper section "Two-Arm Demonstrations"), on CPU with 2 worlds.

Chain aggregation (one robot, the node-wise midpoint of the left and right chains), the labelled
symmetric / asymmetric sets, and two robots per world (one per arm, one centralized policy, the
reward summed over the robots), with the bad inputs of both.
"""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
import torch
from reference import chain_error, heading, object_error, object_frame_bases_reference, qrot, rotz

from robotmover.config import ActionConfig, EnvConfig
from robotmover.demos import NAMED_SETS, aggregate_chains, build_reference_bank, generate_demos, load_demos, save_demos
from robotmover.demos.processing import TWO_ARM_STYLES
from robotmover.demos.storage import load_reference_bank
from robotmover.env import MoveEnv
from robotmover.geometry import yaw_from_quat
from robotmover.kernels.reward import TERMS

W = 2


# ------------------------------------------------------------------------------------ aggregation
def test_aggregate_chains_is_the_nodewise_midpoint_and_keeps_both_endpoints():
    """Paper eq. two_arms on fresh random chains sharing their endpoints (object root, pelvis)."""
    rng = np.random.default_rng()
    T, K = 37, 6
    left, right = rng.normal(size=(T, K, 3)), rng.normal(size=(T, K, 3))
    right[:, 0], right[:, -1] = left[:, 0], left[:, -1]  # both chains run object root -> pelvis
    agg = aggregate_chains(left.astype(np.float32), right.astype(np.float32))
    mid = np.empty((T, K, 3))
    for t in range(T):  # float64 reference, node by node
        for i in range(K):
            mid[t, i] = [(float(left[t, i, c]) + float(right[t, i, c])) / 2.0 for c in range(3)]
    np.testing.assert_allclose(agg, mid, atol=1e-6)
    np.testing.assert_allclose(agg[:, 0], left[:, 0], atol=1e-6)
    np.testing.assert_allclose(agg[:, -1], left[:, -1], atol=1e-6)


@pytest.fixture(scope="module")
def two_arm_demos():
    return generate_demos("coffee_table", 4, seed=3, two_arm="both")  # symmetric, asymmetric, ...


def test_bank_with_aggregate_chain_is_the_midpoint_of_both_arms(two_arm_demos):
    """The bank chain rebuilt as the aggregate: nodes the midpoint, same endpoints, directions of the
    midpoint nodes in the object-plane frame (float64 reference)."""
    bank = build_reference_bank(two_arm_demos, two_arm="left").with_chain("aggregate")
    arm = bank.arm_chain_nodes.astype(np.float64)
    np.testing.assert_allclose(bank.chain_nodes, 0.5 * (arm[:, 0] + arm[:, 1]), atol=1e-6)
    np.testing.assert_allclose(bank.chain_nodes[:, 0], bank.obj_pos, atol=1e-6)  # object root
    np.testing.assert_allclose(bank.chain_nodes[:, -1], bank.pelvis_pos, atol=1e-6)  # pelvis
    seg = np.diff(0.5 * (arm[:, 0] + arm[:, 1]), axis=1)
    seg /= np.linalg.norm(seg, axis=-1, keepdims=True)
    np.testing.assert_allclose(bank.chain_dirs, rotz(seg, -bank.obj_heading.astype(np.float64)[:, None]), atol=1e-5)
    assert bank.two_arm == "aggregate" and set(bank.active_arm) == {2}


def test_aggregation_env_imitates_the_midpoint_chain():
    """`--chain aggregate`: the one robot's reference chain (device lookup of the rebuilt bank) is the
    midpoint of the two arms' chains at the same frame (a host computation from the bank)."""
    env = MoveEnv(EnvConfig(object="coffee_table", demos="two-arm-asymmetric", chain="aggregate", num_envs=W,
                            device="cpu"))
    assert env.robot_count == 1 and env.num_actions == 13
    env.step(torch.zeros(W, 13))
    snap = env.snapshot()
    mid = snap["ref_arm_nodes"].mean(axis=1)
    np.testing.assert_allclose(snap["ref_nodes"], mid, atol=1e-4)
    np.testing.assert_allclose(snap["ref_nodes"][:, 0], snap["ref_obj_pos"], atol=1e-4)


# ------------------------------------------------------------------------------------ labels
def test_two_arm_labels_survive_save_and_load(tmp_path, two_arm_demos):
    bank = build_reference_bank(two_arm_demos)
    styles = [TWO_ARM_STYLES[s] for s in bank.two_arm_style]
    assert styles == [d.meta["two_arm_style"] for d in two_arm_demos] == ["symmetric", "asymmetric"] * 2
    path = save_demos(tmp_path / "two.npz", two_arm_demos, bank)
    demos, loaded = load_demos(path)
    np.testing.assert_array_equal(loaded.two_arm_style, bank.two_arm_style)
    assert loaded.two_arm_set == "mixed"
    sym = [d for d in demos if d.meta["two_arm_style"] == "symmetric"]
    assert build_reference_bank(sym).two_arm_set == "symmetric"
    # a file written before banks stored the label: it is computed from the stored chains on read
    old = tmp_path / "old.npz"
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "bank_two_arm_style"}
    np.savez(old, **arrays)
    with zipfile.ZipFile(old) as zf:
        assert "bank_two_arm_style.npy" not in zf.namelist()
    np.testing.assert_array_equal(load_reference_bank(old).two_arm_style, bank.two_arm_style)


def test_unlabelled_two_arm_clips_are_classified_like_the_synthetic_labels(two_arm_demos):
    """OMOMO clips carry no label: the geometric classifier gives the synthetic clips their own labels."""
    unlabelled = [d.replace(meta={k: v for k, v in d.meta.items() if k != "two_arm_style"}) for d in two_arm_demos]
    bank = build_reference_bank(unlabelled)
    assert [TWO_ARM_STYLES[s] for s in bank.two_arm_style] == [d.meta["two_arm_style"] for d in two_arm_demos]
    one_arm = build_reference_bank(generate_demos("table", 2, seed=0))
    assert set(one_arm.two_arm_style) == {0} and one_arm.two_arm_set == "one-arm"


def test_demos_generate_two_arm_sets_are_labelled(tmp_path):
    from robotmover.cli import main

    for style in ("symmetric", "asymmetric"):
        out = tmp_path / f"{style}.npz"
        assert main(["demos", "generate", "--object", "coffee_table", "--two-arm", style, "--count", "3",
                     "--out", str(out)]) == 0
        bank = load_reference_bank(out)
        assert bank.two_arm_set == style and bank.num_clips == 3
        with np.load(out, allow_pickle=False) as z:
            assert json.loads(str(z["generator"]))["two_arm"] == style
    assert set(NAMED_SETS) == {"two-arm-symmetric", "two-arm-asymmetric", "two-arm-mixed"}


def test_import_omomo_two_arm_keeps_one_labelled_set(tmp_path, monkeypatch, two_arm_demos):
    """`import-omomo --two-arm symmetric` keeps the unlabelled two-arm clips the classifier calls symmetric
    (the OMOMO reader is replaced by synthetic clips stripped of their labels)."""
    import robotmover.demos.omomo as omomo
    from robotmover.cli import main

    unlabelled = [d.replace(meta={}, source=f"omomo:fake.p:{d.name}") for d in two_arm_demos]

    class Report:
        def format(self):
            return "fake OMOMO report"

    monkeypatch.setattr(omomo, "load_omomo", lambda *a, **k: (unlabelled, Report()))
    (tmp_path / "fake.p").write_bytes(b"")
    for style in ("symmetric", "asymmetric"):
        out = tmp_path / f"omomo_{style}.npz"
        assert main(["demos", "import-omomo", str(tmp_path / "fake.p"), "--objects", "table", "--two-arm", style,
                     "--out", str(out)]) == 0
        demos, bank = load_demos(out)
        assert bank.two_arm_set == style
        assert [d.name for d in demos] == [d.name for d in two_arm_demos if d.meta["two_arm_style"] == style]


# ------------------------------------------------------------------------------------ two robots
@pytest.fixture(scope="module")
def one_env():
    return MoveEnv(EnvConfig(object="coffee_table", demos="two-arm-symmetric", num_envs=W, device="cpu"))


@pytest.fixture(scope="module")
def two_env():
    return MoveEnv(EnvConfig(object="coffee_table", demos="two-arm-symmetric", chain="per_robot", num_envs=W,
                             device="cpu"))


def test_two_robot_sizes_are_twice_one_robot(one_env, two_env):
    """Centralized policy: observation and action are the two robots' concatenated (SD: 26 actions)."""
    assert two_env.robot_count == 2 and len(two_env.index.robots) == 2
    assert two_env.num_actions == 2 * one_env.num_actions == 26
    o1, o2 = one_env.get_observations(), two_env.get_observations()
    assert o2["policy"].shape == (W, 2 * o1["policy"].shape[1]) == (W, 94)
    assert o2["critic"].shape == (W, 2 * o1["critic"].shape[1]) == (W, 122)
    # robot r's block holds robot r's own joints (columns 9.. of a block: the observed joint angles)
    P = o1["policy"].shape[1]
    q = two_env.state0.joint_q.numpy().reshape(W, -1)
    for r, robot in enumerate(two_env.index.robots):
        assert robot.welded_motors == robot.leg_motors  # SD: each robot's legs welded, observed at home
        block = o2["policy"][:, r * P + 9:r * P + 9 + len(robot.observed_motors)].numpy()
        for col, k in enumerate(robot.observed_motors):
            want = robot.home[k] if k in robot.welded_motors else q[:, robot.motor_coord[k]]
            np.testing.assert_allclose(block[:, col], want, atol=1e-6)


def test_two_robot_world_builds_places_both_robots_and_holds(two_env):
    snap = two_env.snapshot()
    body_q = snap["body_q"]
    obj = body_q[:, two_env.index.object.body]
    for w in range(W):
        for r, robot in enumerate(two_env.index.robots):
            base = body_q[w, robot.root_body]
            rel = qrot(obj[w, 3:] * [-1, -1, -1, 1], base[:3] - obj[w, :3])  # base in the object frame
            assert rel[0] < -0.5, "both robots work from the object's -x side"
            assert np.sign(rel[1]) == (1 if r == 0 else -1), "robot 0 on the left hand's (+y) side"
    bases = body_q[:, [r.root_body for r in two_env.index.robots], :2]
    assert np.all(np.linalg.norm(bases[:, 0] - bases[:, 1], axis=-1) > 0.6), "the two bodies do not overlap"
    assert two_env.diagnostics()["ik_residual_max"] < 0.01
    for _ in range(5):
        _, rew, done, _ = two_env.step(torch.zeros(W, two_env.num_actions))
        assert torch.isfinite(rew).all() and not done.any()
    snap = two_env.snapshot()
    assert np.all(snap["robots_gripper_contact"] == 1), "both grippers hold the table"
    assert np.all(snap["robots_node_count"] == 6)
    d = two_env.diagnostics()
    assert d["overflow_steps"] == 0 and d["nan_resets"] == 0


def test_two_robot_actions_reach_their_own_robot(two_env):
    """Robot 1's block of action columns (its base's forward speed) moves robot 1 only."""
    two_env.reset()
    roots = [r.root_body for r in two_env.index.robots]
    before = two_env.snapshot()["body_q"][:, roots, :3]
    a = torch.zeros(W, two_env.num_actions)
    a[:, two_env.robot_actions + 0] = 0.5  # robot 1's vx
    two_env.step(a)
    moved = np.linalg.norm(two_env.snapshot()["body_q"][:, roots, :2] - before[:, :, :2], axis=-1)
    assert np.all(moved[:, 0] < 1e-4) and np.all(moved[:, 1] > 0.01), moved


def test_two_robot_reset_by_mask(two_env):
    two_env.reset()
    for _ in range(3):
        two_env.step(torch.zeros(W, two_env.num_actions))
    q_before = two_env.snapshot()["joint_q"]
    two_env.reset(mask=np.array([False, True]))
    snap = two_env.snapshot()
    np.testing.assert_array_equal(snap["joint_q"][0], q_before[0])  # the unmasked world is untouched
    assert snap["episode_length"].tolist() == [3, 0]
    assert np.all(snap["robots_gripper_contact"][1] == 1)


def _robot_reward(env, snap, r, body_qd, torque, actions, prev):
    """Robot r's single-robot RobotMover reward on this state (float64), against arm r's chain taken
    from the host bank at the world's (clip, frame)."""
    c = env.config.reward
    w = {k: getattr(c, k) for k in ("w_pos", "w_heading", "w_vel", "w_yaw_rate")}
    weights = c.term_weights()
    bank, robot, ix = env.bank, env.index.robots[r], env.index
    g = bank.clip_start[snap["clip"]] + np.minimum(snap["frame"], bank.clip_length[snap["clip"]] - 1)
    align = env.resets.placement.align.numpy().astype(np.float64)
    p_h = rotz(bank.obj_pos[g].astype(np.float64), align[:, 2]) + np.c_[align[:, :2], np.zeros(W)]
    psi_h = yaw_from_quat(bank.obj_quat[g].astype(np.float64)) + align[:, 2]
    v_h = rotz(bank.obj_lin_vel[g].astype(np.float64), align[:, 2])
    w_h = bank.obj_ang_vel[g][:, 2].astype(np.float64)
    Xo = snap["body_q"][:, ix.object.body].astype(np.float64)
    qd = body_qd[:, ix.object.body].astype(np.float64)
    com = env.model.body_com.numpy()[ix.object.body].astype(np.float64)
    v_r = qd[:, :3] - np.cross(qd[:, 3:], qrot(Xo[:, 3:], com))
    e_obj = object_error(p_h, psi_h, v_h, w_h, Xo[:, :3], yaw_from_quat(Xo[:, 3:]), v_r, qd[:, 5], w)
    dirs = env.chain.chains.dirs.numpy()[:, r].astype(np.float64)
    count = snap["robots_node_count"][:, r]
    e_c = e_obj + chain_error(bank.arm_chain_dirs[g, r].astype(np.float64), dirs, count, c.chain_weights)
    gate = snap["robots_gripper_force"][:, r] > c.force_min
    imitation = np.exp(-e_c) * gate * (count > 1)
    Xb = snap["body_q"][:, robot.root_body].astype(np.float64)
    g_b = qrot(Xb[:, 3:] * [-1, -1, -1, 1], np.array([0.0, 0.0, -1.0]))
    A = env.robot_actions
    a, ap = actions[:, r * A:(r + 1) * A], prev[:, r * A:(r + 1) * A]
    return (weights["imitation"] * imitation
            + weights["base_height"] * (Xb[:, 2] - env.robot_spec.stand_height) ** 2
            + weights["torque"] * (torque[:, [d for d in robot.motor_dof if d >= 0]] ** 2).sum(axis=1)  # welded: -1
            + weights["orientation"] * (g_b[:, 0] ** 2 + g_b[:, 1] ** 2)
            + weights["action_rate"] * ((a - ap) ** 2).sum(axis=1))


def test_two_robot_reward_is_the_sum_of_each_robots_single_robot_reward(two_env):
    """Reward of a 2-robot world = robot 0's reward against the left arm's chain + robot 1's against
    the right arm's, each recomputed here (numpy, float64) from the state after the step."""
    env = two_env
    env.reset()
    rng = np.random.default_rng()
    prev = np.zeros((W, env.num_actions))
    for _ in range(3):
        actions = rng.uniform(-0.2, 0.2, size=(W, env.num_actions))
        _, rew, done, _ = env.step(torch.as_tensor(actions, dtype=torch.float32))
        assert not done.any()
        snap = env.snapshot()
        body_qd = env.state0.body_qd.numpy().reshape(W, env.index.body_count, 6)
        torque = env.physics.joint_torque.numpy().reshape(W, env.index.dof_count)
        a32, p32 = actions.astype(np.float32).astype(np.float64), prev.astype(np.float32).astype(np.float64)
        per_robot = [_robot_reward(env, snap, r, body_qd, torque, a32, p32) for r in range(2)]
        np.testing.assert_allclose(rew.numpy(), per_robot[0] + per_robot[1], rtol=2e-4, atol=2e-5)
        assert not np.allclose(per_robot[0], per_robot[1]), "each robot has its own reward"
        imi = TERMS.index("imitation")
        assert np.all(snap["robots_terms"][:, :, imi] > 0.0), "both robots hold: both are rewarded"
        prev = actions


def test_scripted_agent_drives_each_robot_in_its_own_block(two_env):
    """The scripted ceiling moves both robots as if rigidly holding the object: robot r's base twist
    (columns 0, 1, 5 of its block) from its own lever arm, nothing else."""
    from robotmover.agents import make_agent

    two_env.reset()
    two_env.step(torch.zeros(W, two_env.num_actions))
    a = make_agent("scripted", two_env)(two_env.get_observations()).numpy()
    A = two_env.robot_actions
    for r in range(2):
        block = a[:, r * A:(r + 1) * A]
        twist = two_env.config.action.sd_scale
        np.testing.assert_allclose(block[:, [0, 1, 5]] * np.array(twist)[[0, 1, 5]],
                                   make_agent("scripted", two_env).base_twist(r).numpy(), rtol=1e-5, atol=1e-6)
        assert np.all(np.delete(block, [0, 1, 5], axis=1) == 0.0)
    assert not np.allclose(a[:, :A], a[:, A:]), "the two robots' lever arms differ"
    with pytest.raises(ValueError, match="teleop_root agent drives one robot"):
        make_agent("teleop_root", two_env)


# ------------------------------------------------------------ two robots, base_frame='object'
@pytest.fixture(scope="module")
def two_env_object():
    return MoveEnv(EnvConfig(object="coffee_table", demos="two-arm-symmetric", chain="per_robot", num_envs=W,
                             device="cpu", action=ActionConfig(base_frame="object")))


def _object_frame_inputs(env):
    """What the env's object-frame kernel reads before a step: body poses [W, B, 7], episode lengths,
    the hands' records of the object [W, R, 7]."""
    bq = env.state0.body_q.numpy().reshape(W, env.index.body_count, 7).astype(np.float64)
    return bq, env.episode.ep.length.numpy().copy(), env.object_frame.grasp.numpy().astype(np.float64)


def test_object_frame_two_robots_with_one_object_twist_move_as_each_robot_alone(two_env_object):
    """SD, base_frame='object', two robots: no longer refused. With the same object twist (vx, vy, wz) in
    both robots' columns (their vz, wx, wy differ), each base gets what the one-robot object frame gives
    it from its own grasp: exactly at the episode's first step, where both hands record the same object
    pose, and within 0.02 m/s a few steps on, where the two records drift apart by the grasps'
    compliance (a few mm/s measured within 5 steps at up to 0.6 m/s). Every step is the two-robot
    kernel's mean (float64 reference), both bases move with one rigid motion, and so the distance
    between them holds."""
    env = two_env_object
    assert env.robot_count == 2 and env.object_frame.robot_count == 2
    env.reset()
    rng = np.random.default_rng()
    A, R = env.robot_actions, env.robot_count
    roots = np.array([r.root_body for r in env.robots])
    hands = np.array([r.gripper_body for r in env.robots])
    ob = env.index.object.body
    a = np.zeros((W, env.num_actions))
    planar = rng.uniform(-0.4, 0.4, size=(W, 3))
    for k in range(R):
        a[:, k * A + np.array([0, 1, 5])] = planar
        a[:, k * A + np.array([2, 3, 4])] = rng.uniform(-0.2, 0.2, size=(W, 3))  # per robot, passed through
    gap0 = None
    for step in range(4):
        bq, length, grasp = _object_frame_inputs(env)
        if gap0 is None:
            gap0 = np.linalg.norm(bq[:, roots[1], :2] - bq[:, roots[0], :2], axis=-1)
        _, _, done, _ = env.step(torch.as_tensor(a, dtype=torch.float32))
        assert not done.any()
        assert np.all(length == step)
        out = env.object_frame.base_command.numpy().astype(np.float64)
        np.testing.assert_array_equal(out[:, 1], env.acts[1].base_command.numpy())  # robot 1's Actions read column 1
        cmd = np.stack([env.acts[k].processed.numpy()[:, :6] for k in range(R)], axis=1).astype(np.float64)
        want, _ = object_frame_bases_reference(bq, length, grasp, cmd, roots, hands, ob)
        np.testing.assert_allclose(out, want, atol=1e-5)
        for k in range(R):
            alone, _ = object_frame_bases_reference(bq, length, grasp[:, [k]], cmd[:, [k]], roots[[k]], hands[[k]], ob)
            np.testing.assert_allclose(out[:, k], alone[:, 0], atol=1e-5 if step == 0 else 0.02)
        v = rotz(np.concatenate([out[..., :2], np.zeros((W, R, 1))], -1), heading(bq[:, roots, 3:]))
        d, w = bq[:, roots[1], :3] - bq[:, roots[0], :3], out[:, 0, 5]
        np.testing.assert_allclose(v[:, 1, :2] - v[:, 0, :2], np.c_[-w * d[:, 1], w * d[:, 0]], atol=1e-5)
    gap = np.linalg.norm(env.state0.body_q.numpy().reshape(W, -1, 7)[:, roots[1], :2]
                         - env.state0.body_q.numpy().reshape(W, -1, 7)[:, roots[0], :2], axis=-1)
    # rigid: 1e-4 m measured after 4 steps (the passed-through tilts); the robot frame moves them ~1 cm a step
    assert np.abs(gap - gap0).max() < 1e-3, gap - gap0
    assert np.all(env.snapshot()["robots_gripper_contact"] == 1)


def test_scripted_agent_in_the_object_frame_sends_the_objects_twist_to_both_robots(two_env_object):
    """With base_frame='object' the scripted tracker writes the object's desired twist into both robots'
    columns, and the env turns it into each base's lever-arm twist: at the episode's first step the
    bases' commands are the robot-frame tracker's twists (each from its own lever arm)."""
    from robotmover.agents import make_agent

    env = two_env_object
    env.reset()
    agent = make_agent("scripted", env)
    a = agent(env.get_observations()).clone()
    A, scale = env.robot_actions, np.array(env.config.action.sd_scale)
    np.testing.assert_array_equal(a[:, :A].numpy(), a[:, A:].numpy())
    np.testing.assert_allclose(a[:, [0, 1, 5]].numpy() * scale[[0, 1, 5]], agent.base_twist(0, frame="object").numpy(),
                               rtol=1e-5, atol=1e-6)
    assert np.abs(a.numpy()).max() < 1.0  # inside the clip, so the env's command is the agent's
    robot_frame = [agent.base_twist(k, frame="robot").numpy() for k in range(2)]
    assert not np.allclose(robot_frame[0], robot_frame[1], atol=1e-3), "the two lever arms differ"
    env.step(a)
    out = env.object_frame.base_command.numpy()
    for k in range(2):
        np.testing.assert_allclose(out[:, k][:, [0, 1, 5]], robot_frame[k], atol=1e-4)


def test_object_frame_is_still_refused_in_fd_with_two_robots():
    """FD has no base columns: base_frame='object' is refused by name, before the worlds are built."""
    with pytest.raises(ValueError, match="base_frame='object'.*'fd' mode"):
        MoveEnv(EnvConfig(object="coffee_table", demos="two-arm-symmetric", chain="per_robot", num_envs=W,
                          device="cpu", mode="fd", action=ActionConfig(base_frame="object")))


@pytest.mark.parametrize("accel", [dict(base_accel=2.0), dict(base_ang_accel=1.0)])
def test_object_frame_with_two_robots_refuses_a_base_acceleration_limit(accel):
    """Each base's ramp clips its own twist change, which would bend the one rigid motion of the table that both
    bases follow: refused by name, before the worlds are built (one robot, or the robot frame, may ramp)."""
    with pytest.raises(ValueError, match="base_accel.*base_frame='object' and robot_count=2"):
        MoveEnv(EnvConfig(object="coffee_table", demos="two-arm-symmetric", chain="per_robot", num_envs=W,
                          device="cpu", action=ActionConfig(base_frame="object", **accel)))


def test_two_robot_rollout_chains_name_both_robots_and_both_arms(two_env):
    chains, valid = two_env.rollout_chains(two_env.snapshot(), 0)
    assert set(chains) == {"human", "human_left", "human_right", "robot", "robot_1"}
    assert valid["human_left"] and valid["human_right"] and not valid["human"]
    assert chains["robot_1"].shape == (6, 3)


def test_two_robot_video_frame_draws_both_robots_chains(two_env):
    """A rendered frame of a 2-robot world holds robot 1's chain colour (green) and robot 0's (blue)."""
    from robotmover.render import ROBOT_COLORS, RolloutRenderer, gl_backend

    backend, why = gl_backend()
    if backend is None:
        pytest.skip(why)
    two_env.reset()
    two_env.step(torch.zeros(W, two_env.num_actions))
    renderer = RolloutRenderer(two_env, worlds=[0], width=320, height=240, show_reference=False)
    try:
        img = renderer.render().astype(int)
    finally:
        renderer.close() if hasattr(renderer, "close") else None
    for color in ROBOT_COLORS:
        target = np.array(color[:3]) * 255
        near = np.abs(img - target).max(axis=-1) < 40
        assert near.sum() > 20, f"no pixels of chain colour {color}"


# ------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("chain", ["aggregate", "per_robot"])
def test_two_arm_training_on_a_one_arm_set_is_refused(chain):
    with pytest.raises(ValueError, match="needs clips with both hands' chains.*one-arm demonstration"):
        MoveEnv(EnvConfig(object="coffee_table", chain=chain, num_envs=W, device="cpu"))


def test_two_robots_on_an_object_too_small_for_two_grasps_is_refused():
    with pytest.raises(ValueError, match="two robots need two grasps 0.2 m apart on the standing_lamp"):
        MoveEnv(EnvConfig(object="standing_lamp", demos="two-arm-symmetric", demo_category="table", chain="per_robot",
                          num_envs=W, device="cpu"))


def test_train_cli_bad_two_arm_input_is_one_line(tmp_path, capsys):
    from robotmover.cli import main

    rc = main(["train", "--object", "coffee_table", "--chain", "per-robot", "--num-envs", "2", "--iterations", "1",
               "--device", "cpu", "--run-dir", str(tmp_path / "run"), "--no-eval"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and err[-1].startswith("robotmover train: error: two-robot training")
    assert not (tmp_path / "run").exists()
