"""The benchmarks run at CI size on the CPU (their GPU figures are reported in docs/, not asserted)."""

from __future__ import annotations

import importlib.util
import json
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_env_benchmark_runs_and_graph_matches_eager(tmp_path):
    out = tmp_path / "bench.json"
    assert _load("bench").main(["--device", "cpu", "--worlds", "2", "--modes", "sd", "--steps", "2", "--repeats", "1",
                                "--warmup", "1", "--check-graph", "--train-iterations", "2", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    row = res["rows"][0]
    assert row["full_steps_per_s"] > 0 and row["bare_steps_per_s"] > 0
    assert set(row["stages_ms"]) >= {"action+physics", "contact+chain+lookup", "reward+termination", "reset",
                                     "observation"}
    assert res["graph_checks"][0]["max_abs_obs_diff"] == 0.0, "on CPU both envs run eagerly: identical"
    t = res["training"][0]
    assert t["train_steps_per_s"] > 0 and 0.0 < t["update_share"] < 1.0


def test_kernel_benchmark_checks_torch_against_warp(tmp_path):
    out = tmp_path / "k.json"
    assert _load("bench_kernels").main(["--device", "cpu", "--worlds", "8", "--repeats", "1", "--inner", "1",
                                        "--out", str(out)]) == 0
    row = json.loads(out.read_text())["rows"][0]
    assert row["warp_ms"] > 0 and row["torch_ms"] > 0
    assert max(row["max_rel_error"].values()) < 2e-3
