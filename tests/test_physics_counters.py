"""The physics stage's device counters against numpy: overflow bits and solver-iteration histograms."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from robotmover.kernels.physics import SOLVER_LIMIT_BITS, accumulate_overflow, fold_substep_max, iteration_summary


def test_overflow_and_iteration_counters_match_numpy():
    """Over a control step of random substeps: capacity / limit counts, the per-(world, substep) iteration
    histogram and the histogram of each substep's slowest world equal their numpy counts."""
    rng = np.random.default_rng()
    worlds, substeps, iterations = int(rng.integers(3, 9)), int(rng.integers(2, 6)), int(rng.integers(3, 12))
    bits = rng.choice([0, 1 << 9, 1 << 10, 1 << 2, (1 << 9) | (1 << 3), 1 << 0], size=(substeps, worlds))
    niter = rng.integers(0, iterations + 3, size=(substeps, worlds))  # beyond the limit: clamped to the last bin
    count = wp.zeros(2, dtype=wp.int32, device="cpu")
    hist = wp.zeros(iterations + 1, dtype=wp.int32, device="cpu")
    max_hist = wp.zeros(iterations + 1, dtype=wp.int32, device="cpu")
    scratch = wp.zeros(substeps, dtype=wp.int32, device="cpu")
    for _ in range(2):  # two control steps: the scratch is zeroed by the fold
        for s in range(substeps):
            wp.launch(accumulate_overflow, dim=worlds, device="cpu",
                      inputs=[wp.array(bits[s].astype(np.int32), device="cpu"),
                              wp.array(niter[s].astype(np.int32), device="cpu"), s],
                      outputs=[count, hist, scratch])
        wp.launch(fold_substep_max, dim=substeps, device="cpu", inputs=[scratch], outputs=[max_hist])
    assert not scratch.numpy().any()
    capacity = (bits & ~SOLVER_LIMIT_BITS) != 0
    limit = (bits & SOLVER_LIMIT_BITS) != 0
    np.testing.assert_array_equal(count.numpy(), [2 * capacity.sum(), 2 * limit.sum()])
    clamped = np.minimum(niter, iterations)
    np.testing.assert_array_equal(hist.numpy(), 2 * np.bincount(clamped.ravel(), minlength=iterations + 1))
    np.testing.assert_array_equal(max_hist.numpy(), 2 * np.bincount(clamped.max(axis=1), minlength=iterations + 1))
    summary = iteration_summary(hist.numpy(), max_hist.numpy())
    assert summary["world_mean"] == pytest.approx(clamped.astype(np.float64).mean())
    assert summary["substep_max_mean"] == pytest.approx(clamped.max(axis=1).astype(np.float64).mean())
    assert summary["substeps"] == 2 * substeps


def test_solver_options_reach_mujoco_and_the_env_counts_iterations():
    """solver.solver / tolerance / ls_tolerance land in MuJoCo-Warp's options; a step fills the histograms
    (every world, every substep) and a bad option is refused by name."""
    import mujoco_warp as mjw

    from robotmover.config import ConfigError, EnvConfig, override
    from robotmover.env import MoveEnv

    cfg = override(EnvConfig(device="cpu", num_envs=2), ["solver.solver=cg", "solver.tolerance=1e-5",
                                                        "solver.ls_tolerance=0.05", "solver.substeps=3"])
    env = MoveEnv(cfg)
    try:
        opt = env.physics.solver.mjw_model.opt
        assert int(opt.solver) == int(mjw.SolverType.CG)
        assert float(np.asarray(opt.tolerance.numpy()).ravel()[0]) == pytest.approx(1e-5)
        assert float(np.asarray(opt.ls_tolerance.numpy()).ravel()[0]) == pytest.approx(0.05)
        import torch

        env.physics.clear_counters()
        for _ in range(2):
            env.step(torch.zeros(env.num_envs, env.num_actions))
        it = env.diagnostics()["solver_iterations"]
        assert sum(it["world_hist"]) == 2 * 3 * env.num_envs and it["substeps"] == 2 * 3
        assert 0.0 < it["world_mean"] <= it["substep_max_mean"] <= cfg.solver.iterations
    finally:
        env.close()
    for bad in ("solver.solver=pgs", "solver.tolerance=0", "solver.ls_tolerance=2"):
        with pytest.raises(ConfigError, match="solver"):
            override(EnvConfig(device="cpu"), [bad])
