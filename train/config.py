"""Training configuration: PPO hyperparameters and the rsl-rl runner dict built from them.

Defaults follow the paper (actor and critic MLPs [512, 256, 128] with ELU, asymmetric critic)
and legged_gym-style PPO settings for 4096 worlds. rsl-rl pops keys out of the dict it is given,
so :func:`runner_config` builds a fresh one on every call.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from robotmover.config import EnvConfig, at_least, between, from_dict, one_of, validate
from robotmover.errors import ConfigError

__all__ = ["ACTIVATIONS", "LOGGERS", "PPOConfig", "TrainConfig", "config_from_dict", "runner_config"]

ACTIVATIONS = ("elu", "selu", "relu", "crelu", "lrelu", "tanh", "sigmoid", "softplus", "gelu", "swish", "mish",
               "identity")
"""rsl-rl 5.5's activation names (``rsl_rl.utils.resolve_nn_activation``)."""

LOGGERS = ("tensorboard", "wandb")
"""Scalar loggers a run can use (rsl-rl's writers)."""


@dataclass(frozen=True, kw_only=True)
class PPOConfig:
    """PPO hyperparameters and the actor-critic networks (rsl-rl)."""

    num_steps_per_env: int = 24
    """Rollout length per iteration [control steps]."""
    num_learning_epochs: int = 5
    """Passes over each rollout."""
    num_mini_batches: int = 4
    """Mini-batches per pass."""
    learning_rate: float = 1.0e-3
    """Adam's (initial) learning rate."""
    schedule: str = "adaptive"
    """'adaptive' (KL-driven learning rate) or 'fixed'."""
    desired_kl: float = 0.01
    """Target KL divergence of the adaptive schedule."""
    gamma: float = 0.99
    """Discount factor per control step, in [0, 1]."""
    lam: float = 0.95
    """GAE lambda, in [0, 1]."""
    clip_param: float = 0.2
    """PPO ratio clip."""
    entropy_coef: float = 0.005
    """Entropy bonus weight."""
    value_loss_coef: float = 1.0
    """Value loss weight."""
    max_grad_norm: float = 1.0
    """Gradient norm clip."""
    init_noise_std: float = 0.3
    """Initial action noise (std, in action units). At 0.6, arm and gripper noise broke the grasp in 80 of
    109 episodes of a zero-mean policy within ~1 s; at 0.3 in 2 of 22 (docs/results.md)."""
    actor_head_init_scale: float = 0.01
    """The actor's output layer starts scaled by this (bias zero), so the first policy's mean action is
    ~0: hold still and keep the grasp (the zero agent), with ``init_noise_std`` around it. With
    PyTorch's default init the first mean actions were O(0.5) and one Adam step at lr 1e-3 moved the
    policy by a KL of 3.7, which drove the adaptive learning rate to its 1e-5 floor for good
    (docs/results.md); 0.01 follows the common PPO practice. 1.0 leaves the default init."""
    hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Actor and critic hidden layers (the paper's [512, 256, 128])."""
    activation: str = "elu"
    """Hidden-layer activation of actor and critic (torch.nn name, lower case)."""
    obs_normalization: bool = True
    """Empirical observation normalizers inside actor and critic (folded into exported policies)."""
    save_interval: int = 50
    """Iterations between checkpoints."""
    device_update: bool = False
    """PPO's update without a host read per optimizer step (``train/ppo_device.py``: the adaptive rate
    and the logged losses stay on the device, fused Adam on CUDA): the same update as rsl-rl's, meant to
    make its time independent of the host's latency. Off: on an H200 it measured 149.1 ms per update
    against rsl-rl's 152.8 (1.02x; docs/measurements.md, docs/results.md section 3)."""
    capture_update: bool = False
    """``device_update`` with each optimizer step replayed from one CUDA graph (``train/ppo_device.py``:
    ``CapturedPPO``), against the update's per-step kernel launches, which bound it on the GPU (two
    minibatches halve its time, docs/measurements.md). Implies ``device_update``. On the CPU the same
    step runs eagerly. Off: not yet measured on a GPU."""

    def __post_init__(self):
        pos = at_least(0.0, strict=True)
        validate(self, num_steps_per_env=at_least(1), num_learning_epochs=at_least(1), num_mini_batches=at_least(1),
                 learning_rate=pos, schedule=one_of("adaptive", "fixed"), desired_kl=pos, gamma=between(0.0, 1.0),
                 lam=between(0.0, 1.0), clip_param=pos, entropy_coef=at_least(0.0), value_loss_coef=at_least(0.0),
                 max_grad_norm=pos, init_noise_std=pos, hidden_dims=at_least(1), activation=one_of(*ACTIVATIONS),
                 save_interval=at_least(1), actor_head_init_scale=pos)
        if isinstance(self.hidden_dims, tuple) and not self.hidden_dims:
            raise ConfigError("PPOConfig.hidden_dims needs at least one layer")


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """One training run: the environment, PPO, and the run's bookkeeping."""

    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    iterations: int = 1500
    """PPO iterations of the whole run (a resumed run continues to this total)."""
    run_dir: str | None = None
    """Run folder; None: runs/<object>-<mode>-<method>-s<seed>-<timestamp>[-<n>], never an existing one."""
    rollout_seconds: float = 8.0
    """Length of the USD rollout written at the end [s]."""
    eval_clips: int = 10
    """Reference clips of the final tracking-score evaluation."""
    best_eval_interval: int = 0
    """Every this many iterations, score the current policy on the held-out clips (``best_eval_clips``
    clips x ``best_eval_seeds`` noise seeds, the policy's mean action) and keep the best as checkpoints/best.pt;
    0: never. The CLI's GPU default is 50."""
    best_eval_clips: int = 10
    """Held-out clips of that quick evaluation."""
    best_eval_seeds: int = 1
    """Noise seeds per clip of that quick evaluation (``best_eval_clips x best_eval_seeds`` worlds, as
    ``robotmover eval --seeds``). With one, ten 12-s episodes did not select: on the H100 runs of
    2026-12-22 (docs/results.md, "Nine minutes alone") the best of ten such checks scored 0.763 held-out
    against the latest checkpoint's 0.788. Its worlds step in parallel, so on a GPU more of them should
    cost the check little time (not yet measured)."""
    best_eval_demos: str | None = None
    """Demonstrations of that quick evaluation, all of their clips: a named set or a file
    (``EnvConfig.demos``), e.g. ``chair-seed2``, a validation set apart from both the training and
    the held-out clips, so that best.pt is not chosen on the clips it is then scored on; None: the
    held-out clips of the training bank (best.pt's held-out score is then biased upwards)."""
    best_eval_seconds: float = 12.0
    """Its episodes are cut at this length [s] (the tracking score is over the cut horizon)."""
    nan_reset_share_max: float = 0.05
    """The run stops (exit code 1) when, in one iteration, more than this share of the world-steps
    were reset by the NaN guard: the policy or the physics has diverged. 1.0 never stops."""
    logger: str = "tensorboard"
    """Scalar logger: 'tensorboard', or 'wandb' (rsl-rl's WandbLogWriter: tensorboard events plus a W&B run;
    WANDB_MODE=offline keeps it on this machine for a later `wandb sync`)."""
    wandb_project: str = "robotmover"
    """W&B project of the run (logger 'wandb')."""

    def __post_init__(self):
        validate(self, iterations=at_least(1), rollout_seconds=at_least(0.0, strict=True), eval_clips=at_least(1),
                 nan_reset_share_max=between(0.0, 1.0), logger=one_of(*LOGGERS), best_eval_interval=at_least(0),
                 best_eval_clips=at_least(1), best_eval_seeds=at_least(1),
                 best_eval_seconds=at_least(0.0, strict=True))
        if self.best_eval_demos is not None and not self.best_eval_demos.strip():
            raise ConfigError("TrainConfig.best_eval_demos must be a set name, a file or None, got an empty string")
        if self.run_dir is not None and not self.run_dir.strip():
            raise ConfigError("TrainConfig.run_dir must be a folder name or None, got an empty string")

    def with_changes(self, **kw) -> TrainConfig:
        return dataclasses.replace(self, **kw)


def config_from_dict(data, *, where: str = "") -> TrainConfig:
    """A :class:`TrainConfig` from its ``dataclasses.asdict`` form (config.json, a checkpoint), validated.

    A stored config is complete (``asdict`` writes every field), so one whose ``env`` lacks
    ``weld_legs`` was written before the SD legs were welded (2026-12-18): it gets
    ``weld_legs=False``, the jointed legs it was trained with, so that re-evaluating a reported
    run reproduces its numbers instead of silently switching to the new default.
    """
    env = data.get("env") if isinstance(data, dict) else None
    if isinstance(env, dict) and "weld_legs" not in env:
        data = {**data, "env": {**env, "weld_legs": False}}
    return from_dict(TrainConfig, data, where=where)


def runner_config(ppo: PPOConfig | None = None, *, run_name: str = "") -> dict:
    """A fresh rsl-rl 5.x ``OnPolicyRunner`` configuration dict for ``ppo``."""
    p = ppo or PPOConfig()
    hidden = list(p.hidden_dims)
    return {
        "num_steps_per_env": p.num_steps_per_env,
        "save_interval": p.save_interval,
        "run_name": run_name,
        "logger": "tensorboard",
        # the environment has its own device-side NaN guard; rsl-rl's check reads every step back
        "check_for_nan": False,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "algorithm": {
            "class_name": ("robotmover.train.ppo_device:CapturedPPO" if p.capture_update
                           else "robotmover.train.ppo_device:DevicePPO" if p.device_update else "PPO"),
            "num_learning_epochs": p.num_learning_epochs,
            "num_mini_batches": p.num_mini_batches,
            "learning_rate": p.learning_rate,
            "schedule": p.schedule,
            "desired_kl": p.desired_kl,
            "gamma": p.gamma,
            "lam": p.lam,
            "clip_param": p.clip_param,
            "entropy_coef": p.entropy_coef,
            "value_loss_coef": p.value_loss_coef,
            "max_grad_norm": p.max_grad_norm,
            "use_clipped_value_loss": True,
        },
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": hidden,
            "activation": p.activation,
            "obs_normalization": p.obs_normalization,
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": p.init_noise_std,
                                 "std_type": "scalar"},
        },
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": list(hidden),
            "activation": p.activation,
            "obs_normalization": p.obs_normalization,
        },
    }
