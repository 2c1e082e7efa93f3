"""`ppo.device_update`: DevicePPO's update is rsl-rl's update, with the host reads taken out.

Both algorithms start from the same networks and optimizer and update on the same stored rollout
(random observations, rewards and episode ends, fresh per test), with the same minibatch order; the
adaptive rate is driven up, down and both ways within one update by the KL target.
"""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np
import pytest
import torch

rsl_rl = pytest.importorskip("rsl_rl")

from rsl_rl.algorithms import PPO  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from robotmover.train.config import PPOConfig, runner_config  # noqa: E402
from robotmover.train.ppo_device import CapturedPPO, DevicePPO  # noqa: E402
from robotmover.train.runner import UpdateWatch  # noqa: E402

N_ENVS, N_STEPS, N_OBS, N_CRITIC, N_ACT = 16, 6, 9, 11, 4


def _obs(gen):
    return TensorDict({"policy": torch.randn(N_ENVS, N_OBS, generator=gen) * 2.0,
                       "critic": torch.randn(N_ENVS, N_CRITIC, generator=gen)}, batch_size=[N_ENVS])


def _algorithm(cls, desired_kl, seed=0):
    """rsl-rl's PPO (or DevicePPO), built as the trainer's runner builds it: ``construct_algorithm`` on the
    ``runner_config`` of a ``PPOConfig``, whose ``device_update`` picks the class."""
    ppo = PPOConfig(hidden_dims=(32, 16), desired_kl=desired_kl, num_mini_batches=2, num_learning_epochs=3,
                    device_update=cls is DevicePPO, capture_update=cls is CapturedPPO)
    cfg = {**runner_config(ppo), "num_steps_per_env": N_STEPS, "multi_gpu": None}
    torch.manual_seed(seed)
    alg = PPO.construct_algorithm(_obs(torch.Generator().manual_seed(99)),
                                  SimpleNamespace(num_envs=N_ENVS, num_actions=N_ACT), cfg, "cpu")
    assert type(alg) is cls
    return alg


def _fill(alg, seed):
    """A rollout of random observations, rewards and episode ends into alg's storage."""
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    for _ in range(N_STEPS):
        obs = _obs(gen)
        alg.act(obs)
        rewards = torch.randn(N_ENVS, generator=gen)
        dones = (torch.rand(N_ENVS, generator=gen) < 0.1).long()
        alg.process_env_step(obs, rewards, dones, {"time_outs": (torch.rand(N_ENVS, generator=gen) < 0.05).float()})
    alg.compute_returns(_obs(gen))


def _pair(desired_kl, seed, cls=DevicePPO):
    ref, dev = _algorithm(PPO, desired_kl), _algorithm(cls, desired_kl)
    for a, b in zip(ref.actor.parameters(), dev.actor.parameters()):
        assert torch.equal(a, b)
    _fill(ref, seed)
    dev.storage = copy.deepcopy(ref.storage)
    return ref, dev


def _update(alg, watch, seed):
    torch.manual_seed(seed)  # the minibatch order (randperm)
    out = alg.update()
    return out, watch.take()


def _params(alg):
    return torch.cat([p.detach().flatten() for p in list(alg.actor.parameters()) + list(alg.critic.parameters())])


@pytest.mark.parametrize("cls", [DevicePPO, CapturedPPO], ids=["device", "captured"])
@pytest.mark.parametrize("desired_kl", [1e-7, 0.01, 10.0], ids=["rate-falls", "rate-moves", "rate-rises"])
def test_device_update_is_rsl_rl_update(desired_kl, cls):
    """Both DevicePPO and CapturedPPO (on the CPU: its buffered step, eagerly) update as rsl-rl does."""
    seed = int(np.random.SeedSequence().entropy % 2**31)
    ref, dev = _pair(desired_kl, seed, cls)
    watch_ref, watch_dev = UpdateWatch(ref), UpdateWatch(dev)
    for k in range(2):  # two updates: the second starts from Adam's moments and the moved rate
        if k:
            _fill(ref, seed + 1)
            dev.storage = copy.deepcopy(ref.storage)
            dev.actor.load_state_dict(ref.actor.state_dict())  # the normalizers, moved by the first update
            dev.critic.load_state_dict(ref.critic.state_dict())
        out_ref, w_ref = _update(ref, watch_ref, seed + 10 + k)
        rng_ref = torch.get_rng_state()
        out_dev, w_dev = _update(dev, watch_dev, seed + 10 + k)
        # DevicePPO draws the action sample rsl-rl draws and discards; CapturedPPO does not (a capture cannot)
        assert torch.equal(torch.get_rng_state(), rng_ref) == (cls is DevicePPO)
        assert isinstance(dev.learning_rate, float)
        np.testing.assert_allclose(w_dev["lrs"], w_ref["lrs"], rtol=1e-6)
        np.testing.assert_allclose(dev.learning_rate, ref.learning_rate, rtol=1e-6)
        for key in ("value", "surrogate", "entropy"):
            np.testing.assert_allclose(out_dev[key], out_ref[key], rtol=1e-4, atol=1e-7)
        torch.testing.assert_close(_params(dev), _params(ref), rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(w_dev["kl"], w_ref["kl"], rtol=1e-3, atol=1e-9)
    lrs = w_ref["lrs"]
    if desired_kl == 1e-7:
        assert lrs[-1] < lrs[0] and min(lrs) >= 1e-5 - 1e-12
    elif desired_kl == 10.0:
        assert lrs[-1] > lrs[0] and max(lrs) <= 1e-2 + 1e-9
    assert not np.allclose(_params(ref).numpy(), _params(_algorithm(PPO, desired_kl)).numpy()), "the update moved"


def test_device_update_checkpoints_are_rsl_rl_checkpoints():
    """A DevicePPO checkpoint loads into rsl-rl's PPO and back, and both go on updating alike."""
    seed = int(np.random.SeedSequence().entropy % 2**31)
    ref, dev = _pair(0.01, seed)
    _update(dev, UpdateWatch(dev), seed)
    saved = dev.save()
    groups = saved["optimizer_state_dict"]["param_groups"]
    assert all(isinstance(g["lr"], float) and not g["fused"] for g in groups)
    assert float(groups[0]["lr"]) == pytest.approx(dev.learning_rate)
    plain, again = _algorithm(PPO, 0.01), _algorithm(DevicePPO, 0.01)
    plain.load(copy.deepcopy(saved), None, True)
    again.load(copy.deepcopy(saved), None, True)
    assert torch.is_tensor(again.optimizer.param_groups[0]["lr"]) and again.learning_rate == plain.learning_rate
    _fill(plain, seed + 1)
    again.storage = copy.deepcopy(plain.storage)
    out_plain, _ = _update(plain, UpdateWatch(plain), seed + 2)
    out_again, _ = _update(again, UpdateWatch(again), seed + 2)
    torch.testing.assert_close(_params(again), _params(plain), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(again.learning_rate, plain.learning_rate, rtol=1e-6)


def test_device_update_is_chosen_by_the_config_and_refuses_another_optimizer():
    assert runner_config(PPOConfig())["algorithm"]["class_name"] == "PPO"
    assert runner_config(PPOConfig(device_update=True))["algorithm"]["class_name"] == "robotmover.train.ppo_device:DevicePPO"
    from rsl_rl.utils import resolve_callable

    assert resolve_callable("robotmover.train.ppo_device:DevicePPO") is DevicePPO
    name = runner_config(PPOConfig(capture_update=True))["algorithm"]["class_name"]
    assert name == "robotmover.train.ppo_device:CapturedPPO" and resolve_callable(name) is CapturedPPO
    assert issubclass(CapturedPPO, DevicePPO), "capture_update implies device_update"
    cfg = {**runner_config(PPOConfig(hidden_dims=(8,), device_update=True)), "multi_gpu": None}
    cfg["algorithm"]["optimizer"] = "sgd"
    with pytest.raises(ValueError, match="Adam"):
        PPO.construct_algorithm(_obs(torch.Generator().manual_seed(1)),
                                SimpleNamespace(num_envs=N_ENVS, num_actions=N_ACT), cfg, "cpu")


@pytest.mark.parametrize("capture", [False, True], ids=["device", "captured"])
def test_a_run_with_device_update_trains_logs_its_rates_and_resumes(tmp_path, capture):
    """The trainer's path: rsl-rl builds DevicePPO (CapturedPPO) from the config, progress.csv logs the
    rates of its optimizer steps, the checkpoint resumes."""
    from robotmover.config import EnvConfig
    from robotmover.train.checkpoint import load_checkpoint
    from robotmover.train.config import TrainConfig
    from robotmover.train.runner import train

    ppo = PPOConfig(num_steps_per_env=4, hidden_dims=(32, 32), num_learning_epochs=2, num_mini_batches=2,
                    save_interval=1, device_update=True, capture_update=capture)
    cfg = TrainConfig(env=EnvConfig(num_envs=2, device="cpu"), ppo=ppo, iterations=2,
                      run_dir=str(tmp_path / "run"), eval_clips=2, rollout_seconds=0.5)
    run = train(cfg, log=lambda line: None, evaluate_at_end=False)
    rows = run.read_progress()
    assert [r["iteration"] for r in rows] == [0, 1]
    assert all(np.isfinite(r["learning_rate_mean"]) and 1e-5 <= r["learning_rate"] <= 1e-2 for r in rows)
    groups = load_checkpoint(run.latest)["alg"]["optimizer_state_dict"]["param_groups"]
    assert isinstance(groups[0]["lr"], float) and groups[0]["lr"] == pytest.approx(rows[-1]["learning_rate"], rel=1e-6)
    run = train(cfg.with_changes(iterations=3), resume=str(run.dir), log=lambda line: None, evaluate_at_end=False)
    assert [r["iteration"] for r in run.read_progress()] == [0, 1, 2]


def test_the_update_benchmark_runs_and_reports_both_updates(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "bench.json"
    subprocess.run([sys.executable, "tools/ppo_update_bench.py", "--device", "cpu", "--envs", "8", "--steps", "4",
                    "--repeats", "1", "--json", str(out)], check=True, capture_output=True, text=True)
    r = json.loads(out.read_text())
    assert set(r["update_s"]) == {"rsl_rl", "device_update", "capture_update"} and r["optimizer_steps_per_update"] == 20
    for key in ("max_weight_difference_after_one_update", "max_weight_difference_after_one_update_captured"):
        assert r[key] < 1e-3 * max(r["max_weight_change_of_one_update"], 1e-9) + 1e-6, key
    assert r["graph_captured"] is False, "on the CPU the captured update runs its step eagerly"
    assert r["capture_error"] is None
    bad = subprocess.run([sys.executable, "tools/ppo_update_bench.py", "--device", "cpu", "--envs", "0"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--envs must be >= 1" in bad.stderr


class _HostReadingOps(torch.overrides.TorchFunctionMode):
    """Records the torch calls that read a CUDA tensor back to the host inside ATen, which the Python-level
    counters cannot see: an output sized by the data (nonzero, masked_select, unique, boolean indexing,
    repeat_interleave without output_size), a value check (normal's std >= 0, multinomial's
    probabilities), or a Python bool (equal, allclose)."""

    SIZED_BY_DATA = {torch.nonzero, torch.Tensor.nonzero, torch.argwhere, torch.masked_select,
                     torch.Tensor.masked_select, torch.unique, torch.Tensor.unique, torch.unique_consecutive,
                     torch.bincount, torch.Tensor.bincount}
    CHECKED = {torch.normal, torch.multinomial, torch.Tensor.multinomial, torch.equal, torch.allclose,
               torch.Tensor.allclose}
    INDEXING = {torch.Tensor.__getitem__, torch.Tensor.__setitem__, torch.Tensor.index_put_, torch.Tensor.index_put}

    def __init__(self):
        super().__init__()
        self.seen = []

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in self.SIZED_BY_DATA or func in self.CHECKED:
            self.seen.append(getattr(func, "__name__", str(func)))
        elif func in (torch.repeat_interleave, torch.Tensor.repeat_interleave) and kwargs.get("output_size") is None:
            self.seen.append("repeat_interleave without output_size")
        elif func in self.INDEXING and len(args) > 1:
            keys = args[1] if isinstance(args[1], (tuple, list)) else (args[1],)
            if any(torch.is_tensor(k) and k.dtype == torch.bool for k in keys):
                self.seen.append(f"{func.__name__} with a boolean mask")
        return func(*args, **kwargs)


def test_the_captured_step_reads_nothing_back_to_the_host(monkeypatch):
    """A CUDA graph cannot hold a host read: CapturedPPO's step (what it captures) makes none. On the CPU
    the step runs eagerly, so every tensor method that would synchronize a GPU is counted around it, and
    every torch op that reads the host inside ATen (``_HostReadingOps``) is recorded while it runs."""
    import sys

    seed = int(np.random.SeedSequence().entropy % 2**31)
    _, alg = _pair(0.01, seed, CapturedPPO)
    _update(alg, UpdateWatch(alg), seed)  # buffers allocated, the step run once
    alg._fill_buffers()  # a fresh rollout's copy into them is device work too
    reads, inside = [], []

    def counted(name, real):
        def read(self, *a, **k):
            if inside:  # _HostReadingOps dispatching this same read: counted once, by its caller
                return real(self, *a, **k)
            f = sys._getframe(1)
            # torch.optim's _get_value: the CPU's single-tensor Adam reads its step counts (host tensors);
            # fused, capturable Adam on CUDA keeps them on the device, so those reads are not the captured step's
            if not f.f_code.co_filename.endswith("torch/optim/optimizer.py"):
                reads.append(f"{name} at {f.f_code.co_filename.split('/')[-1]}:{f.f_lineno}")
            inside.append(name)
            try:
                return real(self, *a, **k)
            finally:
                inside.pop()
        return read

    for name in ("item", "cpu", "numpy", "tolist", "nonzero", "__bool__", "__int__", "__float__"):
        monkeypatch.setattr(torch.Tensor, name, counted(name, getattr(torch.Tensor, name)))
    alg._buffers["idx"].copy_(torch.randperm(alg._buffers["n"])[:alg._buffers["mb"]])
    alg._buffers["k"].zero_()  # the update's start sets the rate slot
    alg.optimizer.zero_grad()
    rng = torch.get_rng_state()
    with _HostReadingOps() as ops:
        alg._buffered_step()
    assert reads == [], f"host reads in the captured step: {reads}"
    assert ops.seen == [], f"ops that read the host inside ATen on a GPU, in the captured step: {ops.seen}"
    # nor a random draw: rsl-rl's discarded action sample (torch.normal checks std >= 0 with a host read
    # inside ATen, which only _HostReadingOps sees; it broke the capture on an H100, 2026-12-24)
    assert torch.equal(torch.get_rng_state(), rng), "the captured step draws random numbers"
    alg._finish(alg._buffers["sums"])  # the counter does see one: the update ends with its single read
    assert any(r.startswith("tolist at ppo_device.py") for r in reads), reads


def test_the_capture_starts_with_no_autograd_graph_of_an_earlier_step_alive():
    """Before its warm-up steps and its capture on a GPU, CapturedPPO drops the last eager step's autograd
    graph (which the actor's distribution keeps alive through its mean): torch warns that gradient
    accumulators kept from another stream synchronize a later backward, which can break the capture. On
    the CPU: the step leaves a graph behind, the release takes it, and the next step runs as before."""
    seed = int(np.random.SeedSequence().entropy % 2**31)
    _, alg = _pair(0.01, seed, CapturedPPO)
    _update(alg, UpdateWatch(alg), seed)  # buffers allocated (UpdateWatch's KL then reads the rollout, no graph)

    def step():
        alg._buffers["k"].zero_()
        alg.optimizer.zero_grad()
        alg._buffered_step()

    step()
    assert alg.actor.distribution._distribution.mean.grad_fn is not None, "an eager step leaves its graph alive"
    alg._release_autograd_graph()
    assert alg.actor.distribution._distribution is None
    step()
    assert torch.isfinite(alg._buffers["sums"]).all() and alg.actor.distribution._distribution is not None
