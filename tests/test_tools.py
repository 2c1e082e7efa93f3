"""The benchmarks run at CI size on the CPU (their GPU figures are reported in docs/, not asserted)."""

from __future__ import annotations

import importlib.util
import json
import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_env_benchmark_runs_and_graph_matches_eager(tmp_path):
    out = tmp_path / "bench.json"
    assert _load("bench").main(["--device", "cpu", "--worlds", "2", "--modes", "sd", "--steps", "2", "--repeats", "1",
                                "--warmup", "1", "--check-graph", "--train-iterations", "2", "--count-host-reads",
                                "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    row = res["rows"][0]
    assert row["full_steps_per_s"] > 0 and row["bare_steps_per_s"] > 0
    assert set(row["stages_ms"]) >= {"action+physics", "contact+chain+lookup", "reward+termination", "reset",
                                     "observation"}
    assert res["graph_checks"][0]["max_abs_obs_diff"] == 0.0, "on CPU both envs run eagerly: identical"
    t = res["training"][0]
    assert t["train_steps_per_s"] > 0 and 0.0 < t["update_share"] < 1.0
    reads = res["host_reads"][0]
    assert reads["env_step"] == 0, f"env.step reads the device on the host: {reads}"  # a GPU sync per step
    assert all("rsl_rl" in site or "utils/logger.py" in site for site in reads["rollout_sites_per_step"]), reads
    assert reads["update_log_per_iteration"] > 0  # the counter sees reads (PPO's loss items)


def test_env_benchmark_runs_variants_beside_the_plain_config(tmp_path, capsys):
    bench = _load("bench")
    out = tmp_path / "bench.json"
    assert bench.main(["--device", "cpu", "--worlds", "2", "--modes", "sd", "--steps", "1", "--repeats", "1",
                       "--warmup", "1", "--no-stages", "--variant", "jointed-legs:weld_legs=false",
                       "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["variant"] for r in rows] == ["", "jointed-legs"]
    assert "jointed-legs" in capsys.readouterr().out
    assert bench.parse_variant("a:x=1,y=2") == ("a", ["x=1", "y=2"])
    for bad in ("weld_legs=false", "a:", ":x=1", "a:x"):
        with pytest.raises(SystemExit, match="expected NAME:KEY=VALUE"):
            bench.parse_variant(bad)


def test_leg_probe_times_the_three_leg_models(tmp_path, capsys):
    probe = _load("leg_probe")
    out = tmp_path / "legs.json"
    assert probe.main(["--device", "cpu", "--worlds", "2", "--steps", "1", "--repeats", "1", "--warmup", "1",
                       "--out", str(out)]) == 0
    rows = {r["model"]: r for r in json.loads(out.read_text())["rows"]}
    assert set(rows) == {"jointed", "welded", "collapsed"}
    assert rows["jointed"]["dofs_per_world"] == rows["welded"]["dofs_per_world"] + 12
    assert rows["collapsed"]["dofs_per_world"] == rows["welded"]["dofs_per_world"]
    assert rows["collapsed"]["bodies_per_world"] == rows["welded"]["bodies_per_world"] - 12
    assert rows["welded"]["time_over_welded"] == 1.0 and all(r["substep_ms"] > 0 for r in rows.values())
    assert all(r["capacity_overflows"] == 0 for r in rows.values()), "the env's capacities hold for every model"
    assert "collapsed" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        probe.main(["--models", "welded,statue"])


def test_kernel_benchmark_checks_torch_against_warp(tmp_path):
    out = tmp_path / "k.json"
    assert _load("bench_kernels").main(["--device", "cpu", "--worlds", "8", "--repeats", "1", "--inner", "1",
                                        "--out", str(out)]) == 0
    row = json.loads(out.read_text())["rows"][0]
    assert row["warp_ms"] > 0 and row["torch_ms"] > 0
    assert max(row["max_rel_error"].values()) < 2e-3


def test_action_probe_counts_actions_at_the_bound_before_the_env_clips_them():
    """tools/action_probe.py: a column driven at 2x the bound reads at_bound 1 and mean |a| 2 (the
    policy's own output, not the clipped one); a column at half the bound, 0; the others zero."""
    import torch

    probe = _load("action_probe").probe

    def pushy(env):
        def policy(obs):
            a = torch.zeros(env.num_envs, env.num_actions, device=env.torch_device)
            a[:, 0] = 2.0 * env.config.action.clip  # base forward, far past the bound
            a[:, 1] = -0.5 * env.config.action.clip  # sideways, inside it
            return a
        return policy

    r = probe(agent=pushy, clips=2, seeds=1, steps=5)
    cols = {c["column"]: c for c in r["columns"]}
    assert r["steps_counted"] > 0 and len(cols) == 13 and r["agent"] == "pushy"
    assert cols["base_vx"]["at_bound"] == 1.0 and abs(cols["base_vx"]["mean_abs"] - 2.0) < 1e-6
    assert cols["base_vy"]["at_bound"] == 0.0 and abs(cols["base_vy"]["mean_abs"] - 0.5) < 1e-6
    assert all(cols[f"arm{j}"]["mean_abs"] == 0.0 for j in range(6))
    assert cols["base_vx"]["scale"] == 1.0 and cols["gripper"]["scale"] == 0.0325


def test_reward_probe_reweights_the_terms_as_the_env_pays_them(tmp_path):
    """tools/reward_probe.py --checkpoint: each method's reward is rebuilt from the per-step terms and
    RewardConfig.term_weights; for the method the policy was trained with it must equal what the env's
    step returned on the same steps, at every base scale."""
    import torch
    from train_helpers import write_checkpoint

    # the untrained policy's weights come from torch's global generator: without a seed they depend on
    # which tests ran before, and some draws end an episode for two reasons at once (two ended_by bits)
    torch.manual_seed(0)
    ckpt = write_checkpoint(tmp_path / "policy.pt")
    r = _load("reward_probe").scale_probe(ckpt, (1.0, 3.0), clips=2, methods=("robotmover", "rl"))
    assert r["trained_method"] == "robotmover" and set(r["scales"]) == {"1.0", "3.0"}
    for s in r["scales"].values():
        assert s["steps"] > 0 and sum(s["ended_by"].values()) <= 2
        assert abs(s["reward"]["robotmover"] - s["env_reward"]) < 1e-5 * max(1.0, abs(s["env_reward"]))
        assert s["reward"]["rl"] != s["reward"]["robotmover"]
        assert 0.0 <= s["contact_lost_share"] <= 1.0 and s["gate_flips_per_episode"] >= 0.0
        lr = s["contact_loss_runs"]
        assert lr["count"] >= 0 and 0.0 <= lr["short_share"] <= 1.0 and 0.0 <= lr["drop_length_share"] <= 1.0
        assert s["cv"]["track"] >= 0.0 and s["cv"]["imitation"] >= 0.0
    # one column scaled: x1 plays the same episodes as all columns at x1; an unknown column is refused
    one = _load("reward_probe").scale_probe(ckpt, (1.0, 3.0), clips=2, methods=("robotmover",), columns=("vy",))
    assert one["columns"] == ["vy"]
    assert one["scales"]["1.0"]["terms"] == r["scales"]["1.0"]["terms"]
    assert one["scales"]["3.0"]["terms"] != r["scales"]["3.0"]["terms"]
    with pytest.raises(ValueError, match="base columns are vx, vy"):
        _load("reward_probe").scale_probe(ckpt, (1.0,), clips=2, columns=("vq",))
    # exploration noise: other episodes than without it, the same draws on a rerun
    noisy = _load("reward_probe").scale_probe(ckpt, (1.0,), clips=2, methods=("robotmover",), noise=0.5)
    assert noisy["noise"] == 0.5 and noisy["scales"]["1.0"]["terms"] != r["scales"]["1.0"]["terms"]
    again = _load("reward_probe").scale_probe(ckpt, (1.0,), clips=2, methods=("robotmover",), noise=0.5)
    assert again["scales"]["1.0"]["terms"] == noisy["scales"]["1.0"]["terms"]
    with pytest.raises(ValueError, match="noise is an action standard deviation"):
        _load("reward_probe").scale_probe(ckpt, (1.0,), clips=2, noise=-0.1)


def test_reward_probe_counts_the_runs_of_lost_contact():
    """tools/reward_probe.py: runs of steps without gripper contact, per world, NaN (after the episode)
    neither contact nor loss."""
    import numpy as np

    nan = np.nan
    contact = np.array([[1, 0], [0, 0], [1, 0], [0, 1], [0, nan], [0, nan], [nan, nan]], dtype=float)
    r = _load("reward_probe")._loss_runs(contact, drop_steps=3)
    # world 0: runs 1 and 3; world 1: a run of 3 -> 3 runs, 7 lost steps
    assert r["count"] == 3 and r["median_steps"] == 3.0
    assert r["short_share"] == pytest.approx(1 / 7) and r["drop_length_share"] == pytest.approx(6 / 7)
    none = _load("reward_probe")._loss_runs(np.ones((4, 2)), drop_steps=3)
    assert none == {"count": 0, "median_steps": 0.0, "short_share": 0.0, "drop_length_share": 0.0}


def test_solver_sweep_applies_each_setting_and_reports_the_physics_checks(tmp_path):
    """tools/solver_sweep.py: a setting reaches the env (4 substeps of 12.5 ms), the drag and the scripted
    tracker run on it, and bad settings are refused by name."""
    sweep = _load("solver_sweep")
    assert sweep.parse_settings("10:10:10, 4:2:3") == [(10, 10, 10), (4, 2, 3)]
    for bad in ("10:10", "10:0:10", "a:b:c", ""):
        with pytest.raises(ValueError, match="SUBSTEPS:ITERATIONS:LS_ITERATIONS|empty"):
            sweep.parse_settings(bad)
    out = tmp_path / "sweep.json"
    assert sweep.main(["--device", "cpu", "--settings", "4:4:4", "--no-throughput", "--clips", "1",
                       "--drag-worlds", "2", "--variant", "two-iter:solver.iterations=2", "--out", str(out)]) == 0
    row, variant = json.loads(out.read_text())["rows"]
    assert row["setting"] == "4:4:4" and row["drag"]["substeps"] == 4 and abs(row["drag"]["sim_dt"] - 0.0125) < 1e-9
    assert row["drag"]["commanded_speed"] == 0.25 and row["drag"]["chair_speed_mean"] > 0.0
    assert row["scripted"]["episodes"] == 1 and sum(row["scripted"]["ended_by"].values()) >= 1
    assert "throughput" not in row
    it = row["scripted"]["solver_iterations"]  # the scripted episodes' solver work, per world and slowest world
    assert 0.0 < it["world_mean"] <= it["substep_max_mean"] <= 4 and len(it["world_hist"]) == 5
    # a variant's overrides come after the setting's: 2 iterations, the same 4 substeps
    assert variant["variant"] == "two-iter" and variant["overrides"] == ["solver.iterations=2"]
    assert variant["drag"]["substeps"] == 4 and len(variant["scripted"]["solver_iterations"]["world_hist"]) == 3


def test_critic_probe_returns_and_fit(tmp_path):
    cp = _load("critic_probe")
    rng = np.random.default_rng()
    r = rng.normal(size=(7, 3))
    d = (rng.uniform(size=(7, 3)) < 0.3).astype(np.float64)
    want = np.zeros_like(r)
    for w in range(3):  # the plain loop, per world
        g = 0.0
        for t in range(6, -1, -1):
            g = r[t, w] + 0.9 * (1.0 - d[t, w]) * g
            want[t, w] = g
    np.testing.assert_allclose(cp.returns(r, d, 0.9), want)
    # a target the features determine is fitted; noise is not
    x = rng.normal(size=(400, 3))
    y = x[:, 0] - 2.0 * x[:, 1] ** 2
    assert cp.fit_r2(x[:200], y[:200], x[200:], y[200:], seeds=(0,), epochs=300) > 0.8
    assert cp.fit_r2(x[:200], rng.normal(size=200), x[200:], rng.normal(size=200), seeds=(0,), epochs=50) < 0.2
    ckpt = ROOT / "docs/results/h200-2026-12-16/chair-sd-rm-s1/policy.pt"
    with pytest.raises(ValueError, match="horizon"):
        cp.probe(ckpt, worlds=2, steps=10, horizon=10)
    out = tmp_path / "c.json"
    assert cp.main(["--checkpoint", str(ckpt), "--worlds", "2", "--steps", "12", "--horizon", "4", "--epochs", "3",
                    "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["chain_columns"] == 15 and set(res["methods"]) == {"robotmover", "rl"}
    assert all({"r2_return_critic", "r2_return_critic_chain", "r2_reward_critic", "r2_reward_critic_chain",
                "return_mean"} <= set(m) for m in res["methods"].values())


def test_endings_shares_per_block_from_progress(tmp_path, capsys):
    endings = _load("endings")
    rng = np.random.default_rng()
    cols = ["iteration", "episodes", "episode_length_s", "tracking_score"] + [f"ended_{r}" for r in endings.REASONS]
    rows = []
    for it in range(7):
        counts = rng.integers(0, 9, len(endings.REASONS))
        rows.append([it, int(counts.sum()), rng.uniform(1, 20), rng.uniform(0, 1), *counts.tolist()])
    with open(tmp_path / "progress.csv", "w") as f:
        f.write(",".join(cols) + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    assert endings.main([str(tmp_path), "--block", "3", "--json", str(tmp_path / "e.json")]) == 0
    table = json.loads((tmp_path / "e.json").read_text())["runs"][str(tmp_path)]
    assert [(b["first"], b["last"]) for b in table] == [(0, 2), (3, 5), (6, 6)]
    for b, lo in zip(table, (0, 3, 6)):
        chunk = np.array([r[4:] for r in rows[lo:lo + 3]], dtype=float)
        assert b["episodes"] == chunk.sum()
        for k, reason in enumerate(endings.REASONS):
            assert b["share"][reason] == pytest.approx(chunk[:, k].sum() / chunk.sum())
        assert b["tracking_score"] == pytest.approx(np.mean([r[3] for r in rows[lo:lo + 3]]))
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "progress.csv").write_text("iteration,episodes\n0,3\n")
    with pytest.raises(SystemExit, match="lacks the columns"):
        endings.main([str(tmp_path / "bad")])


def test_aot_cache_writes_cubins_where_a_cuda_load_looks_and_skips_unlaunched_modules(tmp_path):
    """tools/warp_aot_cache.py: the CUDA binary of a module loaded on the CPU, named as Module.load names it."""
    import sys

    import warp as wp

    aot = _load("warp_aot_cache")
    # two fresh modules (random constants, so nothing cached can answer): one launched, one only defined
    scale = float(np.random.default_rng().uniform(1.0, 2.0))
    src = tmp_path / "aotmods.py"
    src.write_text(
        "import warp as wp\n"
        f"@wp.kernel\ndef launched(a: wp.array(dtype=float)):\n    a[wp.tid()] = a[wp.tid()] * {scale!r}\n")
    (tmp_path / "aotidle.py").write_text(
        "import warp as wp\n@wp.kernel\ndef idle(a: wp.array(dtype=float)):\n    a[wp.tid()] = 2.0\n")
    sys.path.insert(0, str(tmp_path))
    try:
        import aotidle
        import aotmods
    finally:
        sys.path.remove(str(tmp_path))
    a = wp.ones(4, dtype=float, device="cpu")
    wp.launch(aotmods.launched, dim=4, inputs=[a], device="cpu")
    assert np.allclose(a.numpy(), scale)
    launched, idle = wp.get_module(aotmods.__name__), wp.get_module(aotidle.__name__)
    done, skipped = aot.compile_loaded_modules(tmp_path / "cache", [90], print, modules=[launched, idle])
    assert (done, skipped) == (1, 0)
    ident = launched.get_module_identifier()  # the name Module.load gives the cache folder and files
    folder = tmp_path / "cache" / ident
    assert (folder / f"{ident}.sm90.cubin").stat().st_size > 0
    assert (folder / f"{ident}.meta").is_file()
    assert not (tmp_path / "cache" / idle.get_module_identifier()).exists()


def test_aot_cache_variants_add_envs_such_as_two_robots_on_top_of_the_product():
    """--variant: one more env per flag (the two-robot coffee table's modules differ from one robot's),
    with --set under its own overrides; a bad key is refused by name."""
    from robotmover.errors import ConfigError

    aot = _load("warp_aot_cache")
    args = aot._parse(["--modes", "sd", "--methods", "robotmover,rl", "--starts", "grasped", "--worlds", "3",
                       "--set", "action.base_frame=object",
                       "--variant", "object=coffee_table", "demos=two-arm-symmetric", "chain=per_robot"])
    configs = aot.env_configs(args)
    assert [label for label, _ in configs] == ["chair sd robotmover grasped", "chair sd rl grasped",
                                               "object=coffee_table demos=two-arm-symmetric chain=per_robot"]
    two = configs[-1][1]
    assert (two.object, two.chain, two.demos, two.num_envs, two.device) == ("coffee_table", "per_robot",
                                                                              "two-arm-symmetric", 3, "cpu")
    assert all(cfg.action.base_frame == "object" for _, cfg in configs)
    assert aot.env_configs(aot._parse([])) and not aot._parse([]).variant
    with pytest.raises(ConfigError, match="no_such_key"):
        aot.env_configs(aot._parse(["--variant", "no_such_key=1"]))


def test_aot_cache_merge_keeps_both_caches_modules_and_takes_a_shared_one_from_the_merged(tmp_path):
    """--merge: a device-packed cache's modules join the CPU-built ones in one packed cache, and --out
    may be the merged folder itself (its parts are read before they are replaced)."""
    import subprocess

    aot = _load("warp_aot_cache")

    def cache(root, modules):
        for name, text in modules.items():
            (root / "warpcache" / "1.19.0" / name).mkdir(parents=True)
            (root / "warpcache" / "1.19.0" / name / f"{name}.sm90.cubin").write_text(text)

    device, stage = tmp_path / "device", tmp_path / "stage"
    cache(device, {"wp_a": "device a", "wp_shared": "device shared"})
    cache(stage, {"wp_b": "cpu b", "wp_shared": "cpu shared"})
    packed = tmp_path / "packed"
    packed.mkdir()
    subprocess.run(["tar", "-czf", str(packed / "w.tgz"), "-C", str(device), "warpcache"], check=True)
    subprocess.run(["split", "-b", "200", "-d", str(packed / "w.tgz"), str(packed / "warpcache.tgz.part")], check=True)
    (packed / "w.tgz").unlink()
    assert len(list(packed.glob("warpcache.tgz.part*"))) >= 1
    assert aot.merge_packed_cache(packed, stage) == 3
    aot.pack(stage, packed, "200")
    back = tmp_path / "back"
    back.mkdir()
    data = b"".join(p.read_bytes() for p in sorted(packed.glob("warpcache.tgz.part*")))
    subprocess.run(["tar", "-xz", "-C", str(back)], input=data, check=True)
    got = {m.name: (m / f"{m.name}.sm90.cubin").read_text() for m in (back / "warpcache" / "1.19.0").iterdir()}
    assert got == {"wp_a": "device a", "wp_b": "cpu b", "wp_shared": "device shared"}
    with pytest.raises(SystemExit, match="no warpcache.tgz.part"):
        aot.merge_packed_cache(tmp_path / "empty", stage)


def test_physics_profile_splits_the_substep_into_mujoco_stages(tmp_path, capsys):
    """tools/physics_profile.py: the tree has Newton's step, MuJoCo-Warp's step, its collision and its solver;
    a child never takes longer than its parent; the CPU tracer leaves MuJoCo-Warp's warp module as it was."""
    from mujoco_warp._src import warp_util

    prof = _load("physics_profile")
    before = warp_util.wp
    out = tmp_path / "p.json"
    assert prof.main(["--device", "cpu", "--worlds", "2", "--steps", "1", "--warm", "1", "--out", str(out)]) == 0
    assert warp_util.wp is before
    res = json.loads(out.read_text())
    ms = {r["stage"]: r["ms"] for r in res["stages"]}
    assert {"newton", "newton/step", "newton/step/forward/solve", "newton/step/forward/fwd_position/collision"} <= set(ms)
    assert res["substep_ms"] == ms["newton"] > 0 and res["timing"] == "host clock"
    for path, t in ms.items():
        if "/" in path:
            assert t <= ms[path.rsplit("/", 1)[0]] * (1 + 1e-6) + 1e-6, path
    assert "collision" in capsys.readouterr().out


def test_kl_probe_records_the_adaptive_rule_step_by_step():
    """tools/kl_probe.py: one KL and one applied rate per minibatch step; each rate follows rsl-rl's
    adaptive rule from the one before and that step's KL (/1.5 above 2 x desired_kl, x1.5 below half
    of it, within [1e-5, 1e-2]); the update's mean rate and final KL are progress.csv's figures."""
    rows = _load("kl_probe").probe(4, 2, sets=["ppo.num_steps_per_env=6", "ppo.hidden_dims=32,32",
                                               "ppo.num_learning_epochs=3", "ppo.num_mini_batches=2",
                                               "ppo.learning_rate=3e-3", "ppo.desired_kl=0.002"])
    assert len(rows) == 2
    lr = 3e-3
    for r in rows:
        assert len(r["kl"]) == len(r["lr"]) == 6 and r["kl"][0] == 0.0, "the first step starts at the rollout's policy"
        for kl, applied in zip(r["kl"], r["lr"]):
            if kl > 2 * 0.002:
                lr = max(1e-5, lr / 1.5)
            elif 0.0 < kl < 0.002 / 2:
                lr = min(1e-2, lr * 1.5)
            assert applied == pytest.approx(lr, rel=1e-12), r
        assert r["lr_logged"] == pytest.approx(lr, rel=1e-9)
        assert r["lr_mean"] == pytest.approx(sum(r["lr"]) / 6, rel=1e-12) and r["policy_kl"] > 0


def test_score_by_mode_groups_each_episode_by_its_clips_motion_mode(tmp_path, capsys):
    """Every episode lands in the group of its clip's generator-recorded motion mode (clip i of seed s
    is MOTION_MODES[(i + s) % 8]); a numeric field is cut into tertiles; a clip the evaluation's
    demonstrations lack is refused."""
    from robotmover.demos.synthetic import MOTION_MODES

    by_mode = _load("score_by_mode")
    rng = np.random.default_rng()
    seed = int(rng.integers(0, 3))
    clips = [int(c) for c in rng.integers(0, 12, 30)]
    scores = rng.random(30)
    name = f"chair-n12-seed{seed}"
    ev = {"object": "chair", "demos": name,
          "episodes_detail": [{"clip": f"synthetic_chair_{c:03d}", "score": float(s)} for c, s in zip(clips, scores)]}
    f = tmp_path / "eval.json"
    f.write_text(json.dumps(ev))
    assert by_mode.main([str(f), "--json", str(tmp_path / "t.json")]) == 0
    table = json.loads((tmp_path / "t.json").read_text())["table"][str(f)]
    want: dict[str, list[float]] = {}
    for c, s in zip(clips, scores):
        want.setdefault(MOTION_MODES[(c + seed) % 8], []).append(s)
    assert set(table) == set(want)
    for mode, s in want.items():
        assert table[mode]["episodes"] == len(s) and abs(table[mode]["mean"] - np.mean(s)) < 1e-12
    assert by_mode.main([str(f), "--key", "tilt_max_deg", "--json", str(tmp_path / "t.json")]) == 0
    tert = json.loads((tmp_path / "t.json").read_text())["table"][str(f)]
    assert len(tert) <= 3 and sum(g["episodes"] for g in tert.values()) == 30
    assert abs(sum(g["mean"] * g["episodes"] for g in tert.values()) - scores.sum()) < 1e-9
    ev["demos"] = str(tmp_path / "gone" / f"{name}.npz")  # a recorded file no longer here: its set's name
    f.write_text(json.dumps(ev))
    assert by_mode.main([str(f), "--json", str(tmp_path / "t2.json")]) == 0
    assert json.loads((tmp_path / "t2.json").read_text())["table"][str(f)] == table
    assert "not here" in capsys.readouterr().err
    ev["demos"] = str(tmp_path / "gone" / "not-a-set.npz")
    f.write_text(json.dumps(ev))
    with pytest.raises(FileNotFoundError, match="not-a-set"):
        by_mode.main([str(f)])
    ev["demos"] = name
    ev["episodes_detail"].append({"clip": "synthetic_chair_040", "score": 0.5})
    f.write_text(json.dumps(ev))
    with pytest.raises(SystemExit, match="synthetic_chair_040"):
        by_mode.main([str(f)])


def test_pull_probe_splits_a_controllers_actions_and_endings_by_motion_mode():
    """Per mode: the base speed and squeeze asked (0 for the zero agent, exactly), contact shares in [0, 1],
    one episode per clip and seed; the full-knowledge tracker drives backward on backward clips and forward
    on forward ones; a mode the set lacks is refused, naming the modes it has."""
    probe = _load("pull_probe").probe
    zero = probe(agent="zero", demos="chair-n8", modes=("backward", "forward"), clips=1, seeds=2, steps=5)
    for m in ("backward", "forward"):
        row = zero["modes"][m]
        assert row["episodes"] == 2 and row["steps_mean"] == 5
        assert row["vx"] == 0.0 and row["squeeze"] == 0.0
        assert 0.0 <= row["contact"] <= 1.0 and row["lag"] >= 0.0 and np.isfinite(row["force"])
    tracked = probe(agent="scripted", demos="chair-n8", modes=("backward", "forward"), clips=1, steps=60)
    assert tracked["modes"]["backward"]["vx"] < -0.05 < 0.05 < tracked["modes"]["forward"]["vx"]
    with pytest.raises(ValueError, match="its modes are"):
        probe(agent="zero", demos="chair-n8", modes=("sideways",), clips=1, steps=2)


def test_gap_probe_scores_the_policy_against_the_feed_forward_tracker_on_the_same_episodes(tmp_path):
    """tools/gap_probe.py: the feed-forward row is `robotmover eval --agent feedforward` on the same clips
    and noise; the command statistics count exactly the steps of the policy's first episodes; slope, bias
    and correlation mean what their names say."""
    import torch
    from train_helpers import write_checkpoint

    from robotmover.train.evaluate import evaluate

    gap = _load("gap_probe")
    p = np.array([0.1, -0.3, 0.5, 0.2])
    c = gap._column_stats(0.5 * p + 0.1, p)
    assert abs(c["slope"] - 0.5) < 1e-12 and abs(c["corr"] - 1.0) < 1e-12
    assert abs(c["bias"] - np.mean(0.1 - 0.5 * p)) < 1e-12 and c["ff_mean_abs"] == np.abs(p).mean()
    torch.manual_seed(0)
    ckpt = write_checkpoint(tmp_path / "policy.pt")
    r = gap.probe(ckpt, demos="chair-n8", clips=2, seeds=1, rows=("feedforward", "policy"))
    assert list(r["rows"]) == ["feedforward", "policy"]
    ff = evaluate(agent="feedforward", clips=2, seeds=1, device="cpu", demos="chair-n8")
    assert abs(r["rows"]["feedforward"]["tracking_score_mean"] - ff["tracking_score_mean"]) < 1e-6
    pol = r["rows"]["policy"]
    assert pol["steps_counted"] == pol["episode_steps"] > 0
    assert set(pol["base_commands"]) == {"vx", "vy", "wz"}
    assert "base_commands" not in r["rows"]["feedforward"]
    for row in r["rows"].values():
        assert 0.0 <= row["tracking_score_mean"] <= 1.0
        # each method's reward rebuilt from the terms; the trained method's is what the env paid
        assert set(row["reward"]) == {"robotmover", "rl", "rl_ee", "rl_ik", "rl_ig"}
        assert abs(row["reward"][r["method"]] - row["env_reward"]) < 1e-5 * max(1.0, abs(row["env_reward"]))
        assert row["terms"]["track"] > 0.0 and row["reward"]["rl"] != row["reward"]["robotmover"]
        e = row["errors"]  # the tracking score's errors per live step
        assert set(e) == set(gap.ERRORS) and min(e.values()) >= 0.0
        assert max(e["along_m"], e["across_m"]) <= e["position_m"] <= e["along_m"] + e["across_m"] + 1e-12
    with pytest.raises(ValueError, match="unknown rollout"):
        gap.probe(ckpt, rows=("policy", "arm"))


def test_gap_probe_rebuilds_the_rewards_under_an_env_override_on_the_same_rollouts(tmp_path):
    """tools/gap_probe.py --set reward.w_pos=...: a reward weight leaves the rollout as it was (the
    policy's actions and the terminations do not read the reward) and changes the terms built from the
    object error (lower); the override is recorded; a bad key is refused."""
    import torch
    from train_helpers import write_checkpoint

    gap = _load("gap_probe")
    torch.manual_seed(0)
    ckpt = write_checkpoint(tmp_path / "policy.pt")
    kw = dict(demos="chair-n8", clips=2, seeds=1, rows=("policy",))
    base = gap.probe(ckpt, **kw)
    steep = gap.probe(ckpt, **kw, env_overrides=["reward.w_pos=3.0"])
    assert base["env_overrides"] == [] and steep["env_overrides"] == ["reward.w_pos=3.0"]
    b, s_ = base["rows"]["policy"], steep["rows"]["policy"]
    assert s_["tracking_score_mean"] == b["tracking_score_mean"] and s_["episode_steps"] == b["episode_steps"]
    assert s_["errors"] == b["errors"], "the same rollout"
    assert s_["terms"]["track"] < b["terms"]["track"] and s_["terms"]["imitation"] <= b["terms"]["imitation"]
    assert s_["terms"]["base_height"] == b["terms"]["base_height"], "terms without the object error stay"
    with pytest.raises(ValueError, match="w_nope"):
        gap.probe(ckpt, **kw, env_overrides=["reward.w_nope=1"])


def test_gap_probe_pose_errors_split_the_offset_along_and_across_the_reference_chair():
    """tools/gap_probe.py `_pose_errors` against float64 numbers built the other way round: a chair placed
    at (along, across) in the reference chair's own frame and turned by dpsi from it, fresh random."""
    gap = _load("gap_probe")
    rng = np.random.default_rng()
    W, B, ob = 6, 4, 2
    psi_h = rng.uniform(-np.pi, np.pi, W)
    along, across = rng.uniform(-0.5, 0.5, W), rng.uniform(-0.5, 0.5, W)
    dpsi = rng.uniform(-3.0, 3.0, W)
    ref_pos = np.concatenate([rng.uniform(-3, 3, (W, 2)), rng.uniform(0, 1, (W, 1))], axis=1)
    c, s_ = np.cos(psi_h), np.sin(psi_h)
    pos = ref_pos[:, :2] + np.stack([c * along - s_ * across, s_ * along + c * across], axis=1)
    def yaw(a):  # a heading as a quaternion (x, y, z, w)
        return np.stack([np.zeros(W), np.zeros(W), np.sin(a / 2), np.cos(a / 2)], axis=1)
    body_q = rng.normal(size=(W, B, 7))
    body_q[:, ob, :2], body_q[:, ob, 2], body_q[:, ob, 3:] = pos, 0.4, yaw(psi_h + dpsi)
    snap = {"body_q": body_q.astype(np.float32), "ref_obj_pos": ref_pos.astype(np.float32),
            "ref_obj_quat": yaw(psi_h).astype(np.float32)}
    got = gap._pose_errors(snap, ob)
    want = np.stack([np.hypot(along, across), np.abs(dpsi), np.abs(along), np.abs(across)], axis=1)
    assert got.shape == (W, 4) and np.allclose(got, want, atol=2e-5), (got, want)


def test_cart_probe_splits_the_policy_into_base_and_arm_and_its_policy_row_is_robotmover_cart(tmp_path):
    """tools/cart_probe.py: ``arm_held`` zeroes exactly the arm columns, ``ff_base`` takes exactly the planar
    base columns from the feed-forward agent; the ``policy`` row drives the route as `robotmover cart` does
    (same report), the ``feedforward`` row as `robotmover cart --agent feedforward`."""
    import torch
    from train_helpers import write_checkpoint

    from robotmover.cart import parse_route, run_route
    from robotmover.config import EnvConfig
    from robotmover.train.evaluate import load_policy

    cp = _load("cart_probe")
    g = torch.Generator().manual_seed(int(np.random.default_rng().integers(1 << 30)))
    a, s = torch.randn(3, 13, generator=g), torch.randn(3, 13, generator=g)
    arm = [6, 7, 8, 9, 10, 11]
    held = cp.mix("arm_held", a, s, arm)
    assert torch.equal(held[:, arm], torch.zeros(3, 6)) and torch.equal(held[:, 12], a[:, 12])
    assert torch.equal(held[:, :6], a[:, :6])
    ffb = cp.mix("ff_base", a, s, arm)
    rest = [2, 3, 4, *arm, 12]
    assert torch.equal(ffb[:, [0, 1, 5]], s[:, [0, 1, 5]]) and torch.equal(ffb[:, rest], a[:, rest])
    assert torch.equal(cp.mix("policy", a, s, arm), a) and not torch.equal(held, a)
    with pytest.raises(ValueError, match="no policy action"):
        cp.mix("feedforward", a, s, arm)

    torch.manual_seed(0)
    ckpt = write_checkpoint(tmp_path / "policy.pt")
    route = parse_route({"route": ["back"]})
    r = cp.probe(ckpt, route=route, rows=("policy", "feedforward"))
    assert list(r["rows"]) == ["policy", "feedforward"] and r["object"] == "trash_cart"
    want = run_route(route, lambda env: load_policy(ckpt, env)[0], EnvConfig(device="cpu"), log=None)
    assert r["rows"]["policy"] == {k: want[k] for k in cp.KEYS if k in want}
    from robotmover.agents import make_agent

    ff = run_route(route, lambda env: make_agent("feedforward", env), EnvConfig(device="cpu"), log=None)
    assert r["rows"]["feedforward"]["actual_length_m"] == ff["actual_length_m"]
    with pytest.raises(ValueError, match="unknown or no rollout"):
        cp.probe(ckpt, rows=("arm",))
    # the command line: a route file in, the same rows out as JSON (written atomically, robotmover.files)
    (tmp_path / "route.json").write_text(json.dumps({"route": ["back"]}))
    assert cp.main(["--checkpoint", str(ckpt), "--route", str(tmp_path / "route.json"), "--rows", "feedforward",
                    "--json", str(tmp_path / "probe.json")]) == 0
    assert json.loads((tmp_path / "probe.json").read_text())["rows"]["feedforward"] == r["rows"]["feedforward"]


def test_noise_probe_counts_every_ending_repeats_at_its_seed_and_noises_the_named_columns(capsys):
    """tools/noise_probe.py: the endings add up to the episodes; a run repeats exactly at its seed; noise on a
    column set reaches the env (the action-rate term pays for it), std 0 on any set is the zero policy; the
    command line passes the env seed through."""
    probe = _load("noise_probe").probe
    same = lambda a, b: json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # noqa: E731 (NaN lengths)
    still = probe(0.0, worlds=2, steps=4, seed=5)
    assert still["seed"] == 5 and still["dims"] == "all"
    assert still["episodes"] == sum(still["ended_by"].values())
    assert same(probe(0.0, worlds=2, steps=4, seed=5, dims=[12]), {**still, "dims": [12]})
    grip = probe(0.5, worlds=2, steps=4, seed=5, dims=[12])
    assert grip["reward_per_step"] < still["reward_per_step"]  # the action-rate penalty sees the noise
    assert same(probe(0.5, worlds=2, steps=4, seed=5, dims=[12]), grip)
    assert _load("noise_probe").main(["--std", "0", "--worlds", "2", "--steps", "2", "--seed", "7"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["seed"] == 7


def test_clip_kinds_groups_each_episode_by_its_clips_target_velocity(tmp_path, capsys):
    """tools/clip_kinds.py: the kind follows the documented mean-|velocity| thresholds (checked on made-up
    clips, at the boundaries too), and each run's per-kind means are those of its episodes (against a
    float64 grouping done here on a real clip set with random scores); bad input is named."""
    from robotmover.demos import named_reference_bank

    ck = _load("clip_kinds")
    T = 20
    row = lambda vx, vy, wz: np.tile([vx, vy, wz], (T, 1))  # noqa: E731
    assert ck.clip_kind(row(0.3, 0, 0)) == "forward" and ck.clip_kind(row(-0.3, 0, 0)) == "forward"
    assert ck.clip_kind(row(0, 0.3, 0)) == "sideways" and ck.clip_kind(row(0, 0, -0.3)) == "turn"
    assert ck.clip_kind(row(0.3, 0, 0.3)) == "forward+turn" and ck.clip_kind(row(0, 0, 0)) == "still"
    assert ck.clip_kind(row(0.1, 0.15, 0.15)) == "forward", ">= 0.1 forward; sideways and turn need more than 0.15"
    alternating = np.array([[0.4, 0, 0], [-0.4, 0, 0]] * 10)  # mean |vx|, not mean vx
    assert ck.clip_kind(alternating) == "forward"
    with pytest.raises(ValueError, match="target velocity"):
        ck.clip_kind(np.zeros((5, 2)))

    bank = named_reference_bank("chair-n8")
    rng = np.random.default_rng()
    episodes, expected = [], {}
    for k in range(bank.num_clips):
        tv = bank.target_vel[bank.clip_slice(k)].astype(np.float64)
        m = np.abs(tv).mean(axis=0)
        kind = "+".join(n for n, on in (("forward", m[0] >= 0.1), ("sideways", m[1] > 0.15), ("turn", m[2] > 0.15))
                        if on) or "still"
        for seed in range(2):
            score = float(rng.uniform())
            episodes.append({"clip": bank.clip_names[k], "seed": seed, "score": score})
            expected.setdefault(kind, []).append(score)
    f = tmp_path / "eval.json"
    f.write_text(json.dumps({"episodes_detail": episodes}))
    assert ck.main(["--demos", "chair-n8", f"a={f}", "--json", str(tmp_path / "k.json")]) == 0
    got = json.loads((tmp_path / "k.json").read_text())["runs"]["a"]
    assert set(got["by_kind"]) == set(expected)
    for kind, scores in expected.items():
        assert got["by_kind"][kind] == pytest.approx(np.mean(scores), abs=1e-12)
        assert got["episodes"][kind] == len(scores)
    assert got["all"] == pytest.approx(np.mean([e["score"] for e in episodes]), abs=1e-12)
    assert "| a |" in capsys.readouterr().out
    f.write_text(json.dumps({"episodes_detail": [{"clip": "no_such_clip", "seed": 0, "score": 0.5}]}))
    with pytest.raises(SystemExit, match="no_such_clip"):
        ck.main(["--demos", "chair-n8", str(f)])
    with pytest.raises(SystemExit, match="no evaluation file"):
        ck.main(["--demos", "chair-n8", str(tmp_path / "missing.json")])
    with pytest.raises(SystemExit, match="--demos"):
        ck.main(["--demos", str(tmp_path / "no-such.npz"), str(f)])

    # --subset: one kind's clips as a set of their own, the same reference clip by clip
    from robotmover.demos.storage import load_reference_bank

    kind = max(expected, key=lambda k: len(expected[k]))
    assert ck.main(["--demos", "chair-n8", "--subset", kind, str(tmp_path / "sub.npz")]) == 0
    sub = load_reference_bank(tmp_path / "sub.npz")
    names = [bank.clip_names[k] for k in range(bank.num_clips)
             if ck.clip_kind(bank.target_vel[bank.clip_slice(k)]) == kind]
    assert sub.clip_names == names and sub.num_clips == len(expected[kind]) // 2
    for k, name in enumerate(sub.clip_names):
        j = bank.clip_names.index(name)
        np.testing.assert_allclose(sub.chain_nodes[sub.clip_slice(k)], bank.chain_nodes[bank.clip_slice(j)], atol=1e-6)
    with pytest.raises(SystemExit, match="no 'no-such-kind' clip"):
        ck.main(["--demos", "chair-n8", "--subset", "no-such-kind", str(tmp_path / "x.npz")])


def test_curriculum_probe_reports_each_kinds_static_and_curriculum_share(tmp_path, capsys):
    """tools/curriculum_probe.py: episodes end (0.3-s episodes), every one is counted once under its
    clip's kind, the static shares are the training split's, the pool shares sum to one, and a clip the
    policy tracks clearly worse than the mean holds at least its static slots."""
    import dataclasses

    import torch
    from train_helpers import tiny_config, write_checkpoint

    from robotmover.config import TerminationConfig
    from robotmover.demos.kinds import bank_kinds
    from robotmover.env import MoveEnv

    cp = _load("curriculum_probe")
    cfg = tiny_config()
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, termination=TerminationConfig(episode_length_s=0.3)))
    torch.manual_seed(0)
    ckpt = write_checkpoint(tmp_path / "policy.pt", cfg)
    out = tmp_path / "probe.json"
    assert cp.main(["--checkpoint", str(ckpt), "--worlds", "4", "--steps", "24", "--update-every", "6",
                    "--json", str(out)]) == 0
    assert "static" in capsys.readouterr().out
    r = json.loads(out.read_text())
    env = MoveEnv(dataclasses.replace(cfg.env, num_envs=2))
    try:
        kinds = bank_kinds(env.bank)
        train = env.bank.split("train")
    finally:
        env.close()
    want = {}
    for c in train:
        want[kinds[c]] = want.get(kinds[c], 0) + 1 / len(train)
    assert {k: v["static_share"] for k, v in r["kinds"].items()} == pytest.approx(want)
    assert sum(v["pool_share"] for v in r["kinds"].values()) == pytest.approx(1.0)
    assert r["episodes"] == sum(v["episodes"] for v in r["kinds"].values()) == sum(
        c["episodes"] for c in r["clips"].values()) >= 4 * 3, "0.3-s episodes: at least 3 per world in 24 steps"
    scored = [c for c in r["clips"].values() if c["score"] is not None]
    mean_shortfall = np.mean([max(1 - c["score"], 0.05) for c in scored])
    for c in scored:  # a clip tracked worse than the mean holds more slots than its static 8, one better fewer
        short = max(1 - c["score"], 0.05)
        if short > mean_shortfall * 1.2:
            assert c["slots"] >= 8
    for bad in ({"share": 0.0}, {"update_every": 0}, {"steps": 5, "update_every": 6}):
        with pytest.raises(ValueError):
            cp.probe(ckpt, worlds=2, **bad)


def test_score_runs_writes_the_held_out_and_the_unseen_evaluation_of_each_run(tmp_path, capsys):
    """tools/score_runs.py runs `robotmover eval` on each folder's policy: eval.json on the held-out split of
    the held-out set, eval-seed1.json on all clips of the unseen set, the same score as evaluate() gives;
    a folder with no policy, or a policy of an object without named sets, stops it before any evaluation."""
    import dataclasses

    import torch
    from train_helpers import tiny_config, write_checkpoint

    from robotmover.train.evaluate import evaluate

    score = _load("score_runs")
    run = tmp_path / "run"
    run.mkdir()
    torch.manual_seed(0)
    write_checkpoint(run / "policy.pt")
    small = ["--heldout", "chair-n8", "--heldout-clips", "1", "--heldout-seeds", "1", "--unseen", "chair-n8-seed1",
             "--unseen-clips", "1", "--unseen-seeds", "1"]
    assert score.main([str(run), "--jobs", "2", *small]) == 0
    held, unseen = (json.loads((run / n).read_text()) for n in ("eval.json", "eval-seed1.json"))
    assert (held["demos"], held["split"], held["clips"], held["seeds"]) == ("chair-n8", "eval", 1, 1)
    assert (unseen["demos"], unseen["split"], unseen["clips"], unseen["seeds"]) == ("chair-n8-seed1", "all", 1, 1)
    ref = evaluate(run / "policy.pt", clips=1, seeds=1, device="cpu", demos="chair-n8-seed1", split="all")
    assert abs(unseen["tracking_score_mean"] - ref["tracking_score_mean"]) < 1e-6
    assert "eval-seed1.json: " in capsys.readouterr().out
    jobs = score.jobs_for(score._parse([str(run)]))  # the defaults: the object's own named sets
    assert [(j["out"].name, j["demos"], j["split"], j["clips"], j["seeds"]) for j in jobs] == [
        ("eval.json", "chair-n50", "eval", 10, 5), ("eval-seed1.json", "chair-seed1", "all", 50, 2)]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert score.main([str(run), str(empty), *small]) == 2
    assert "holds no policy.pt" in capsys.readouterr().err
    cart = tmp_path / "cart"
    cart.mkdir()
    cfg = tiny_config()
    write_checkpoint(cart / "policy.pt", dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, object="trash_cart")))
    assert score.main([str(cart)]) == 2
    assert "give --heldout and --unseen" in capsys.readouterr().err
