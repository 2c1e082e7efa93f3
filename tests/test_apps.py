"""The paper's evaluation and applications (issue 15): the six metrics' protocols, the teleoperation
baselines, the heuristic planner and chair rearrangement, the trash cart and its cookbook."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import sys

import numpy as np
import pytest
import torch

from train_helpers import tiny_config, write_checkpoint

from robotmover.agents import AGENTS, ScriptedAgent, TeleopAgent, make_agent
from robotmover.cart import COOKBOOK, PAPER_ROUTE, Entry, interactive, parse_route, path_errors, pivot_x
from robotmover.cli import main
from robotmover.commands import Segment, command_env, drive, planned_path, schedule
from robotmover.config import EnvConfig
from robotmover.env import MoveEnv
from robotmover.errors import ConfigError
from robotmover.planner import HeuristicPlanner, PlannerConfig, Room, parse_goals, unreachable_reason
from robotmover.scenes.objects import get_object
from robotmover.train import metrics as M

# A protocol small enough for a CPU test: the paper's structure, shorter trials, fewer of them and coarser
# capability levels (at most two levels per search: 0.5, then 0.75 or 0.25).
TINY = ["seconds=0.4", "settle=0.1", "cap_trials=2", "cap_need=2", "cap_step=0.25", "cap_max=0.75", "div_trials=1",
        "ic_poses=1", "ic_trials=1", "con_trials=1", "stt_seconds=0.3", "mtt_seconds=0.4"]


def _cmd_env(obj="chair", worlds=2, seconds=2.0):
    return command_env(EnvConfig(device="cpu"), seconds=seconds, num_envs=worlds, object=obj)


# ------------------------------------------------------------------------------------- protocols
def test_metric_defaults_are_the_papers_protocol():
    c = M.MetricsConfig()
    assert (c.cap_start, c.cap_step, c.seconds, c.cap_trials, c.cap_need) == (0.5, 0.05, 8.0, 5, 4)
    assert (c.div_trials, c.ic_poses, c.ic_trials) == (10, 3, 10)
    assert sum(len(v) for v in M.DIVERSE_OBJECTS.values()) == 7, "the paper's seven diverse objects"
    for names in M.DIVERSE_OBJECTS.values():
        assert len({get_object(n).category for n in names}) == 1
    assert M.parse_metrics("all") == list(M.METRICS) and M.parse_metrics("lin_cap, MTT-CON") == ["LIN-CAP", "MTT-CON"]
    with pytest.raises(ConfigError, match="unknown metric 'speed'"):
        M.parse_metrics("LIN-CAP,speed")
    with pytest.raises(ConfigError, match="cap_need"):
        M.MetricsConfig(cap_trials=3, cap_need=4).check()


@pytest.mark.parametrize("threshold, top, value, visited", [
    (0.72, 2.0, 0.7, [0.5, 0.55, 0.6, 0.65, 0.7, 0.75]),  # up until the first failure
    (0.31, 2.0, 0.3, [0.5, 0.45, 0.4, 0.35, 0.3]),         # down until the first success
    (0.0, 2.0, 0.0, [0.5] + [round(0.5 - 0.05 * k, 2) for k in range(1, 10)]),  # nothing sustained: down to 0.05
    (9.0, 0.6, 0.6, [0.5, 0.55, 0.6]),                      # capped at max_level
])
@pytest.mark.parametrize("batch", [1, 3, 8])
def test_capacity_search_steps_like_the_paper_whatever_the_batch(threshold, top, value, visited, batch):
    calls = []

    def run_levels(levels):
        calls.append(list(levels))
        assert 1 <= len(levels) <= batch
        return [{"successes": 5 if v <= threshold + 1e-9 else 3} for v in levels]

    got, seen, capped = M.capacity_search(run_levels, start=0.5, step=0.05, max_level=top, need=4, batch=batch)
    assert got == value and [v for v, _ in seen] == visited
    assert capped == (threshold > top)
    evaluated = sorted({round(v, 6) for c in calls for v in c})
    assert set(visited) <= set(evaluated) and len(evaluated) <= len(visited) + 2 * (batch - 1), "little speculation"


class FakeBench:
    """A bench whose trials are judged by a rule: what _capacity asks for and how it scores it."""

    def __init__(self, limit, worlds=10):
        self.object, self.worlds, self.limit, self.waves = "chair", worlds, limit, []
        self.base = EnvConfig()

    def run(self, obj, placements, trials):
        self.waves.append(trials)
        out = []
        for i, t in enumerate(trials):
            v = t.commands[0, 0]
            achieved = v if v <= self.limit else 0.5 * v  # above the limit the object lags behind
            n = len(t.commands)
            x = np.arange(n + 1) * achieved * 0.05
            poses = np.stack([x, np.zeros(n + 1), np.zeros(n + 1)], axis=1)
            lasted = not (v > self.limit and i % 5 == 0)  # and one trial of five is dropped
            out.append(M.Outcome(completed=lasted, ended_by=[] if lasted else ["dropped"], seconds=n * 0.05,
                                 poses=poses if lasted else poses[:3], max_tilt=0.0, start_body_q=np.zeros((1, 7))))
        return out


def test_lin_cap_runs_five_eight_second_trials_per_level_and_needs_four():
    bench = FakeBench(limit=0.62)
    result = M._capacity(bench, M.MetricsConfig(), "LIN-CAP")
    assert result["value"] == 0.6 and [r["level"] for r in result["levels"]] == [0.5, 0.55, 0.6, 0.65]
    assert [r["sustained"] for r in result["levels"]] == [True, True, True, False]
    assert result["levels"][-1]["successes"] == 0 and result["levels"][-1]["ended_by"] == {"dropped": 1}
    trials = [t for wave in bench.waves for t in wave]
    assert len(trials) % 5 == 0 and all(len(t.commands) == 160 for t in trials), "8 s at 20 Hz"
    first = bench.waves[0]
    assert len(first) == 10, "10 worlds: two levels of five trials per wave"
    np.testing.assert_allclose(first[0].commands[0], [0.5, 0.0, 0.0])
    json.dumps(result)  # JSON-ready


def test_sustained_needs_the_commanded_velocity_within_the_tolerance():
    dt, n = 0.05, 40
    t = np.arange(n + 1) * dt
    turning = np.stack([np.zeros(n + 1), np.zeros(n + 1), 0.5 * t], axis=1)
    assert M.sustained(turning, (0, 0, 0.5), dt, settle=0.5, tolerance=0.25)[0]
    assert not M.sustained(turning * [1, 1, 0.7], (0, 0, 0.5), dt, settle=0.5, tolerance=0.25)[0]
    path = planned_path(schedule([Segment((0.4, 0.0, 0.3), n * dt)], dt), (1.0, 2.0, 0.5), dt)
    ok, achieved = M.sustained(path, (0.4, 0.0, 0.3), dt, settle=0.5, tolerance=0.01)
    assert ok and np.allclose(achieved, [0.4, 0.0, 0.3], atol=2e-3)
    still = np.zeros((n + 1, 3))
    assert not M.sustained(still, (0.4, 0, 0), dt, settle=0.5, tolerance=0.25)[0], "standing still sustains nothing"


def test_success_rows_count_the_sustained_trials_and_say_how_fast_the_lasting_ones_went():
    """DIV-ROB / IC-ROB rows: a trial that lasted and moved at the command succeeds, one that lasted at 80 %
    of it does not, one that ended early does not; achieved_mean averages the two that lasted (float64)."""
    dt, n, c = 0.05, 40, (0.3, 0.0, 0.0)
    t = np.arange(n + 1) * dt
    cfg = M.MetricsConfig(settle=0.5, tolerance=0.1)

    def moving(v):
        return np.stack([v * t, np.zeros(n + 1), np.zeros(n + 1)], axis=1)

    def out(completed, poses, ended=()):
        return M.Outcome(completed=completed, ended_by=list(ended), seconds=n * dt, poses=poses, max_tilt=0.0,
                         start_body_q=np.zeros((1, 7)))

    rows = M._success_rows([out(True, moving(0.3)), out(True, moving(0.24)), out(False, moving(0.3)[:10], ["tipped"])],
                           c, dt, cfg)
    assert (rows["trials"], rows["successes"], rows["lasted"], rows["ended_by"]) == (3, 1, 2, {"tipped": 1})
    np.testing.assert_allclose(rows["achieved_mean"], [0.27, 0.0, 0.0], atol=1e-4)
    assert M._success_rows([out(False, moving(0.3)[:5], ["dropped"])], c, dt, cfg)["achieved_mean"] is None


def test_planned_path_integrates_arcs_exactly():
    v, w, T, dt = 0.4, 0.5, 3.0, 0.05
    p = planned_path(schedule([Segment((v, 0.0, w), T)], dt), (0.0, 0.0, 0.0), dt)
    r = v / w  # a circle of radius v / w about (0, r)
    np.testing.assert_allclose(p[-1], [r * math.sin(w * T), r * (1 - math.cos(w * T)), w * T], atol=1e-9)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1] - r), r, atol=1e-9)


# ----------------------------------------------------------------------------- env-based metrics
def test_metrics_cli_runs_every_metric_on_a_teleop_baseline(tmp_path):
    out = tmp_path / "m"
    args = ["metrics", "--agent", "teleop_root", "--metric", "all", "--worlds", "2", "--device", "cpu",
            "--out", str(out)]
    for s in TINY:
        args += ["--set", s]
    assert main(args) == 0
    s = json.loads((out / "metrics.json").read_text())
    assert s["method"] == "teleop_root" and s["category"] == "chair" and set(s["metrics"]) == set(M.METRICS)
    assert s["protocol"]["seconds"] == 0.4 and s["protocol"]["cap_step"] == 0.25
    for cap in ("LIN-CAP", "ANG-CAP"):
        r = s["metrics"][cap]
        levels = [row["level"] for row in r["levels"]]
        assert levels in ([0.5, 0.75], [0.5, 0.25]) and all(row["trials"] == 2 for row in r["levels"])
        ok = [row["sustained"] for row in r["levels"]]
        assert r["value"] == {(True, True): 0.75, (True, False): 0.5, (False, True): 0.25, (False, False): 0.0}[
            tuple(ok)] and r["capped"] == (ok == [True, True])
    div = s["metrics"]["DIV-ROB"]
    assert [r["object"] for r in div["objects"]] == list(M.DIVERSE_OBJECTS["chair"])
    assert 0.0 <= div["value"] <= 1.0 and all(r["trials"] == 1 for r in div["objects"])
    ic = s["metrics"]["IC-ROB"]["poses"]
    assert len(ic) == 1 and 0.04 <= abs(ic[0]["lateral_m"]) <= 0.08 and 0.075 <= abs(ic[0]["yaw_rad"]) <= 0.15
    offset = ic[0]["gripper_offset"]
    assert offset["rotation_rad"] > 0.05 and abs(offset["y_m"]) > 0.01, "the robot holds the object from elsewhere"
    stt = s["metrics"]["STT-CON"]
    assert [r["trajectory"] for r in stt["trajectories"]] == [t[0] for t in M.STT_TRAJECTORIES]
    assert stt["trials"] == len(M.STT_TRAJECTORIES) and all(len(r["position_error_m"]) == r["completed"]
                                                              for r in stt["trajectories"])
    assert len(s["metrics"]["MTT-CON"]["trajectories"][0]["segments"]) == 3
    for name in M.METRICS:
        assert (out / f"{name}.png").stat().st_size > 1000
    table = (out / "metrics.md").read_text()
    assert all(f"| {name} |" in table for name in M.METRICS)
    cmp = tmp_path / "cmp.md"
    assert main(["metrics", "--compare", str(out / "metrics.json"), str(out / "metrics.json"), "--out", str(cmp)]) == 0
    assert cmp.read_text().splitlines()[0] == "| metric | teleop_root | teleop_root |"


def test_metrics_on_a_checkpoint_and_its_bad_inputs(tmp_path, capsys):
    ckpt = write_checkpoint(tmp_path / "model.pt")
    out = tmp_path / "m"
    args = ["metrics", "--checkpoint", str(ckpt), "--metric", "STT-CON", "--worlds", "3", "--device", "cpu",
            "--out", str(out), "--set", "con_trials=1", "--set", "stt_seconds=0.2"]
    assert main(args) == 0
    s = json.loads((out / "metrics.json").read_text())
    assert s["method"] == "robotmover" and s["checkpoint"] == str(ckpt) and list(s["metrics"]) == ["STT-CON"]
    assert s["metrics"]["STT-CON"]["trials"] == 5
    capsys.readouterr()
    for bad, message in ((["--object", "coffee_table"], "trained on 'chair' (chair category); --object 'coffee_table' is a table"),
                         (["--metric", "SPEED"], "unknown metric 'SPEED'"),
                         (["--set", "cap_trial=3"], "did you mean cap_trials"),
                         (["--mode", "fd"], "--mode goes with --agent")):
        assert main(args + bad) == 2
        assert message in capsys.readouterr().err


# ----------------------------------------------------------------------------------------- agents
def test_teleop_baselines_drive_the_root_and_differ_in_the_arm():
    assert {"teleop_root", "teleop_root_arm"} <= set(AGENTS)
    env = _cmd_env(worlds=2)
    env.start_episodes(0, 0)
    env.set_command([0.3, 0.1, 0.2])
    obs = env.reset(np.zeros(2, dtype=bool))  # observe the command (no world is reset)
    root, arm = make_agent("teleop_root", env), make_agent("teleop_root_arm", env)
    assert isinstance(root, TeleopAgent) and root.compliance == 0.9 and arm.compliance == 0.0
    scale = env.config.action.sd_scale
    a = arm(obs).clone()
    np.testing.assert_allclose(a[:, [0, 1, 5]].numpy(), np.tile([0.3 / scale[0], 0.1 / scale[1], 0.2 / scale[5]], (2, 1)),
                               rtol=1e-6)
    assert torch.count_nonzero(a[:, 6:]) == 0, "Teleop-Root-Arm holds the initial contact pose"
    offsets = []
    for _ in range(9):
        act = root(obs)
        offsets.append(act[:, 6:12].abs().max().item())
        obs, *_ = env.step(act)
    assert max(offsets[:6]) == 0.0, "the compliant arm is stiff while it settles"
    assert max(offsets[6:]) > 0.0, "then its target follows the arm's deflection"
    with pytest.raises(ValueError, match="SD mode"):
        TeleopAgent(MoveEnv(EnvConfig(device="cpu", num_envs=1, mode="fd")))


# ------------------------------------------------------------------------------------------ cart
def test_trash_cart_starts_in_the_grasp_and_rolls_on_its_wheels():
    """The cart from the default contact pose: the reset IK reaches the handle, the chain runs through
    the gripper (6 nodes), nothing collides, and dragged back its wheels roll (angle = distance / radius)."""
    env = _cmd_env("trash_cart", worlds=1, seconds=1.5)
    assert env.diagnostics()["ik_residual_max"] < 0.01
    spec = env.object_spec
    labels = env.model.joint_label[:env.index.joint_count]
    axles = [i for i, n in enumerate(labels) if n.endswith("_axle")]
    assert len(axles) == 4
    q_start = env.model.joint_q_start.numpy()[axles]
    agent = ScriptedAgent(env)
    seen = {"nodes": set(), "grip": []}

    def watch(k):
        if k > 0:
            snap = env.snapshot()
            seen["nodes"].add(int(snap["robot_node_count"][0]))
            seen["grip"].append(float(snap["gripper_force"][0]))

    cmds = schedule([Segment((-0.4, 0.0, 0.0), 0.6)], env.dt)
    r = drive(env, agent, len(cmds), lambda k, p: cmds[k], on_frame=watch)
    assert r.completed[0] and seen["nodes"] == {6}, "held through the gripper all along"
    assert env.diagnostics()["terminations"]["collision"] == 0 and min(seen["grip"]) > 50.0
    moved = r.poses[0, 0, 0] - r.poses[-1, 0, 0]
    assert 0.2 < moved < 0.26
    turned = env.state0.joint_q.numpy()[q_start]
    radius = spec.wheels[0].radius
    fixed = [abs(turned[i]) for i, w in enumerate(spec.wheels) if not w.caster]
    np.testing.assert_allclose(fixed, moved / radius, rtol=0.1)
    assert pivot_x(spec) == pytest.approx(0.7) and [w.caster for w in spec.wheels] == [False, False, True, True]


def test_trash_cart_episodes_from_chair_clips_start_in_the_grasp():
    """Clip-driven cart episodes (the chair clips, as the cart trains and plays on them): the reset reaches
    the handle (IK < 1 cm), the chain runs through the gripper (6 nodes), nothing collides at the first
    step, and the reference object starts at the cart. Before the fix the cart stood at the chair's pose:
    its handle 0.66 m behind the demonstrator's hand, behind the robot's shoulder, so the retargeting
    pulled the cart into the robot (IK error 0.24-0.91 m, 3-node chains, every world ended by a collision
    at its first step)."""
    env = MoveEnv(EnvConfig(object="trash_cart", num_envs=4, device="cpu", seed=0))
    assert env.diagnostics()["ik_residual_max"] < 0.01
    obs, _, done, _ = env.step(torch.zeros(env.num_envs, env.num_actions))
    snap = env.snapshot()
    assert not done.any() and env.diagnostics()["terminations"]["collision"] == 0
    assert snap["robot_node_count"].tolist() == [6] * 4 and (snap["gripper_force"] > 20.0).all()
    cart = snap["body_q"][:, env.index.object.body]
    # only the placement noise (reset.pos_noise 3 cm per axis) apart
    assert np.linalg.norm(snap["ref_obj_pos"] - cart[:, :3], axis=1).max() < 0.06
    # the bank: every clip's cart grasp horizontally at the demonstrator's hand, the cart upright on the floor
    from robotmover.demos.processing import regrasp_bank

    bank = env.bank
    assert bank.category == "chair" and env.regrasped_clips.all() and bank.regrasped_for == "trash_cart"
    g = np.array(env.object_spec.grasp.pos)
    from robotmover.geometry import quat_rotate

    grasp = bank.obj_pos + quat_rotate(bank.obj_quat, g)
    held = bank.contact > 0.5
    off = np.linalg.norm((grasp - bank.hand_pos)[:, :2], axis=1)
    for c in range(bank.num_clips):  # the hand's mean over the held frames; a tipped chair moves it a few cm
        sl = bank.clip_slice(c)
        assert np.linalg.norm((grasp - bank.hand_pos)[sl][held[sl], :2].mean(axis=0)) < 0.02
    assert off[held].max() < 0.1 and np.abs(bank.obj_pos[:, 2]).max() == 0.0
    assert regrasp_bank(bank, "trash_cart", "cart", g) is bank  # once only
    env.close()


def test_own_category_clips_are_not_regrasped():
    """The chair on chair clips (and the cart on its own command clips) keep the demonstrated object track."""
    from robotmover.demos import default_reference_bank
    from robotmover.demos.processing import regrasp_bank, regrasp_clips
    from robotmover.commands import command_bank

    chair = default_reference_bank("chair", seed=0)
    assert regrasp_bank(chair, "chair", "chair", (0.0, 0.0, 0.0)) is chair
    assert regrasp_bank(chair, "thin_chair", "chair", (0.0, 0.0, 0.0)) is chair
    own = command_bank("trash_cart", 1.0)
    assert not regrasp_clips(own, "trash_cart", "cart").any()


def test_cookbook_turns_pivot_about_the_fixed_axle_and_routes_parse():
    left = COOKBOOK["left"]
    (seg,) = left.segments(0.7)
    vx, vy, w = seg.velocity
    # the pivot (0.7, 0) of the cart moves along the cart's x only: root velocity + w x (pivot - root)
    assert (vx, vy + w * 0.7) == pytest.approx((left.speed, 0.0)) and w * seg.seconds == pytest.approx(math.pi / 4)
    assert PAPER_ROUTE == (("back", 10), ("left", 2), ("back", 3))
    assert sum(COOKBOOK[n].speed * COOKBOOK[n].seconds * k for n, k in PAPER_ROUTE if n == "back") == pytest.approx(-13)
    route = parse_route({"route": ["back", ["left", 2]], "cookbook": {"nudge": {"speed": -0.1, "yaw_rate": 0,
                                                                                 "seconds": 1, "key": "n"}}})
    assert [e.name for e in route.entries()] == ["back", "left", "left"] and "nudge" in route.cookbook
    for bad, message in (({"route": []}, "non-empty list"), ({"route": ["jump"]}, "unknown cookbook entry 'jump'"),
                         ({"route": [["back", 0]]}, "repeats >= 1"), ({"steps": []}, "'route' list"),
                         ({"route": ["back"], "cookbook": {"x2": {"speed": 1}}}, "must have speed"),
                         ({"route": ["back"], "cookbook": {"x2": {"speed": 0, "yaw_rate": 0, "seconds": 1,
                                                                  "key": "s"}}}, "share a key")):
        with pytest.raises(ConfigError, match=message):
            parse_route(bad)
    p = np.stack([np.linspace(0, 1, 11), np.zeros(11), np.zeros(11)], axis=1)
    e = path_errors(p + [0, 0.1, 0], p)
    assert e["cross_track_mean_m"] == pytest.approx(0.1) and e["end_position_error_m"] == pytest.approx(0.1)


def test_cart_route_cli_and_interactive_keys(tmp_path, capsys):
    route = tmp_path / "route.json"
    route.write_text(json.dumps({"cookbook": {"b": {"speed": -0.4, "yaw_rate": 0.0, "seconds": 0.4},
                                              "t": {"speed": -0.3, "yaw_rate": 0.3, "seconds": 0.4}},
                                 "route": [["b", 2], "t"]}))
    report = tmp_path / "cart.json"
    usd = tmp_path / "cart.usda"
    assert main(["cart", "--agent", "scripted", "--route", str(route), "--device", "cpu", "--out", str(usd),
                 "--report", str(report)]) == 0
    r = json.loads(report.read_text())
    assert r["entries"] == ["b", "b", "t"] and r["completed"] and r["seconds"] == pytest.approx(1.2)
    assert r["planned_length_m"] == pytest.approx(0.32 + 0.4 * math.hypot(0.3, 0.7 * 0.3), abs=0.005) and r["cross_track_max_m"] < 0.05
    assert usd.is_file() and "off the planned path" in capsys.readouterr().out
    lines = []
    book = {"pause": Entry("pause", "x", 0.0, 0.0, 0.2, "hold still 0.2 s")}
    got = interactive(lambda env: make_agent("scripted", env), EnvConfig(device="cpu"), keys=iter("x? hxzs"),
                      cookbook=book, out=lines.append)
    assert got["entries"] == ["pause", "pause"] and got["seconds"] == pytest.approx(0.4), \
        "keys after the quit key are not read"
    assert any("'?' is not in the cookbook" in line for line in lines)
    assert sum(line.startswith("keys:") for line in lines) == 2, "help at the start and on h"
    # the CLI reads keys from stdin (here a pipe: no terminal needed)
    stdin = sys.stdin
    sys.stdin = io.StringIO("x")
    try:
        assert main(["cart", "--agent", "zero", "--interactive", "--device", "cpu", "--report",
                     str(tmp_path / "i.json")]) == 0
    finally:
        sys.stdin = stdin
    assert json.loads((tmp_path / "i.json").read_text())["entries"] == ["wait"]
    table = write_checkpoint(tmp_path / "table.pt", dataclasses.replace(
        tiny_config(), env=EnvConfig(object="table", num_envs=2, device="cpu")))
    capsys.readouterr()
    assert main(["cart", "--checkpoint", str(table), "--device", "cpu"]) == 2
    assert "trained on 'table' (table category); cart moves with a chair policy" in capsys.readouterr().err


# --------------------------------------------------------------------------------------- planner
def test_heuristic_planner_is_algorithm_one():
    c = PlannerConfig()
    assert (c.speed, c.max_yaw_rate, c.rate_hz) == (0.4, 0.4, 2.0)
    p = HeuristicPlanner((2.0, 0.0, math.pi / 2))
    np.testing.assert_allclose(p.command((0.0, 0.0, 0.0)), [0.4, 0.0, 0.0])
    np.testing.assert_allclose(p.command((0.0, 0.0, 0.2)), [0.4, 0.0, -0.2]), "heading error to the goal, 1/s"
    np.testing.assert_allclose(p.command((0.0, 0.0, 1.5)), [0.4, 0.0, -0.4]), "clipped symmetrically"
    np.testing.assert_allclose(p.command((2.0, -1.0, 0.0)), [0.4, 0.0, 0.4])
    assert p.phase == "reaching"
    np.testing.assert_allclose(p.command((1.9, 0.05, 0.0)), [0.0, 0.0, 0.4]), "within 0.15 m: align"
    np.testing.assert_allclose(p.command((3.0, 3.0, math.pi / 2 - 0.3)), [0.0, 0.0, 0.3]), "aligning never goes back"
    assert p.phase == "aligning"
    np.testing.assert_allclose(p.command((3.0, 3.0, math.pi / 2 - 0.05)), [0.0, 0.0, 0.0])
    assert p.done
    room = Room()
    assert unreachable_reason((1, 2, 0), (1.5, 2.9, 0), room=room, planner=c, footprint=0.3), "inside the left turn"
    assert unreachable_reason((1, 2, 0), (1.5, 1.1, 0), room=room, planner=c, footprint=0.3), "inside the right turn"
    assert unreachable_reason((1, 2, 0), (4.0, 2.0, 0), room=room, planner=c, footprint=0.3) is None
    assert "fit" in unreachable_reason((1, 2, 0), (4.9, 2.0, 0), room=room, planner=c, footprint=0.3)


@pytest.mark.parametrize("doc, message", [
    ([], "must hold a JSON object"),
    ({"chairs": [{"goal": [3, 2, 0]}]}, "missing 'start'"),
    ({"start": [0.8, 2, 0], "chairs": []}, "non-empty list"),
    ({"start": [0.8, 2, 0], "chairs": [{"goal": [3, 2]}]}, r"chairs\[0\]: 'goal'"),
    ({"start": [0.8, 2, 0], "chairs": [{"goal": [3, 2, "north"]}]}, r"chairs\[0\]: 'goal'"),
    ({"start": [0.8, 2, 0], "chairs": [{"goal": [3, 2, 0], "speed": 1}]}, "unknown key"),
    ({"start": [0.8, 2, 0], "chairs": [{"goal": [3, 2, 0]}], "object": "table"}, "is a table"),
    ({"start": [0.8, 2, 0], "chairs": [{"goal": [3, 2, 0]}], "planner": {"speed": -1}}, "PlannerConfig.speed"),
    ({"start": [0.8, 2, 0], "chairs": [{"goal": [3, 2, 0]}], "planner": {"sped": 1}}, "no field"),
    ({"start": [0.8, 2, 0], "chairs": [{"name": "a", "goal": [1.3, 2.9, 0]}]}, "chair 'a'.*unreachable.*left turn"),
    ({"start": [0.8, 2, 0], "chairs": [{"goal": [6, 2, 0]}]}, "unreachable.*not fit in the 5 x 4 m room"),
    ({"room": [5, 4], "start": [0.1, 2, 0], "chairs": [{"goal": [3, 2, 0]}]}, "'start'.*outside"),
])
def test_goals_file_errors_name_the_problem(doc, message):
    with pytest.raises(ConfigError, match=message):
        parse_goals(doc, where="goals.json")


def test_play_planner_rearranges_chairs_and_writes_the_sequence(tmp_path, capsys):
    from pxr import Usd, UsdGeom

    goals = tmp_path / "goals.json"
    goals.write_text(json.dumps({"start": [1.0, 2.0, 0], "max_seconds": 2.5,
                                 "chairs": [{"name": "near", "goal": [1.45, 2.0, 0]},
                                            {"name": "turned", "goal": [1.45, 2.0, 15]}]}))
    usd = tmp_path / "rearr.usda"
    assert main(["play", "--agent", "scripted", "--planner", str(goals), "--device", "cpu", "--out", str(usd)]) == 0
    report = json.loads(usd.with_suffix(".json").read_text())
    assert [c["chair"] for c in report["chairs"]] == ["near", "turned"] and report["done"] == report["placed"] == 2
    for c in report["chairs"]:
        assert c["position_error_m"] < 0.15 and c["heading_error_rad"] < 0.1 and 0 < c["seconds"] <= 2.5
    assert report["chairs"][1]["turn_rad"] == pytest.approx(math.radians(15), abs=1e-3)
    assert "2 of 2 chairs moved by the planner to the end, 2 left within 0.15 m" in capsys.readouterr().out
    stage = Usd.Stage.Open(str(usd))
    ghost = stage.GetPrimAtPath("/World/placed/c0_near")
    assert ghost.IsValid() and UsdGeom.Imageable(ghost).ComputeVisibility(0) == UsdGeom.Tokens.invisible
    assert UsdGeom.Imageable(ghost).ComputeVisibility(stage.GetEndTimeCode()) == UsdGeom.Tokens.inherited
    bad = ["play", "--agent", "scripted", "--planner", str(goals), "--out", str(usd)]
    assert main(bad + ["--demo", "x"]) == 2 and "--demo do not apply" in capsys.readouterr().err
    table = write_checkpoint(tmp_path / "table.pt", dataclasses.replace(
        tiny_config(), env=EnvConfig(object="table", num_envs=2, device="cpu")))
    assert main(["play", "--checkpoint", str(table), "--planner", str(goals), "--out", str(usd)]) == 2
    assert "planner moves with a chair policy" in capsys.readouterr().err


def test_metrics_compare_tells_columns_of_one_method_apart():
    """Two checkpoints of one method head their columns with their run folders (a bare method name would
    leave the reader guessing which is which); a method that heads one column keeps its bare name."""
    from robotmover.train.metrics import metrics_table

    rows = {"LIN-CAP": {"value": 1.1, "unit": "m/s"}}
    table = metrics_table([{"method": "robotmover", "checkpoint": "docs/results/x/run-a/policy.pt", "metrics": rows},
                           {"method": "robotmover", "checkpoint": "runs/run-b/checkpoints/latest.pt", "metrics": rows},
                           {"method": "rl_ee", "checkpoint": "docs/results/x/run-c/policy.pt", "metrics": rows},
                           {"method": "scripted", "agent": "scripted", "metrics": rows}])
    assert table.splitlines()[0] == "| metric | robotmover (run-a) | robotmover (run-b) | rl_ee | scripted |"
