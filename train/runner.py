"""Training: rsl-rl's PPO loop on :class:`~robotmover.env.MoveEnv`, resumable, with progress and stopping rules.

The run folder and the checkpoint format are :mod:`robotmover.train.checkpoint`'s; evaluation is
:mod:`robotmover.train.evaluate`'s (this module calls it at the end of a run; it never calls back).

How robotmover plugs into rsl-rl 5.5.1, whose ``OnPolicyRunner.learn`` loop runs unchanged:

- **VecEnv** (rsl-rl's environment contract): :class:`RslRlEnv` presents MoveEnv with the
  attributes rsl-rl reads and tells the trainer when an iteration has ended (at the first step
  of the next one, or after ``learn`` returns).
- **LogWriter** (``cfg["logger"] = {"class_name": ...}``, rsl-rl's documented logging extension):
  :class:`ProgressWriter` writes the tensorboard events and hands each iteration's scalars to the
  trainer for progress.csv.
- **OnPolicyRunner.save / load** (public methods): the checkpoint format of
  :mod:`~robotmover.train.checkpoint`; a checkpoint is written only after the progress row of its
  iteration, so a killed run never has a checkpoint ahead of its curve.

Minimal adapters where rsl-rl 5.5.1 has no hook, kept here and only here:

- **Stopping early** (time budget): ``learn`` has no stop hook, so :class:`RslRlEnv` raises
  ``_Stop`` out of the first environment step of the next iteration, after the checkpoint of
  the last finished one is written; rsl-rl keeps no state across ``learn`` calls that this skips.
- **Multi-process on CPU**: ``OnPolicyRunner._configure_multi_gpu`` hard-codes NCCL and
  ``cuda:<local rank>``; :class:`RobotMoverRunner` overrides it with gloo when the device is the
  CPU (CUDA goes to rsl-rl's own).
- **rsl-rl's per-iteration report** is printed with ``print``; stdout is redirected while rsl-rl
  runs unless ``verbose``.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import math
import os
import pathlib
import random
import sys
import time

import numpy as np

from robotmover.errors import ConfigError, RunFailure
from robotmover.files import atomic_write, check_writable

from .checkpoint import (
    PROGRESS_FIELDS,
    PROGRESS_TERMS,
    CheckpointError,
    Run,
    RunLock,
    claim_run_dir,
    default_run_dir,
    load_checkpoint,
    load_resume_checkpoint,
    remove_failed_start,
    restore_rng_state,
    save_checkpoint,
)
from .config import PPOConfig, TrainConfig, runner_config

__all__ = ["ProgressWriter", "RobotMoverRunner", "RslRlEnv", "make_runner", "train"]


class _Stop(Exception):
    """Stop this invocation at an iteration boundary (the time budget is spent; checkpoint written)."""


# ------------------------------------------------------------------------------ rsl-rl interfaces
def _vec_env_base():
    from rsl_rl.env import VecEnv

    return VecEnv


class RslRlEnv(_vec_env_base()):
    """MoveEnv as an ``rsl_rl.env.VecEnv``; calls ``on_iteration_end()`` between iterations.

    Args:
        env: the MoveEnv.
        steps_per_iteration: rsl-rl's ``num_steps_per_env``.
        on_iteration_end: called before the first step of every iteration but the first one of a
            ``learn`` call (it may raise to stop training there).
    """

    def __init__(self, env, steps_per_iteration: int, on_iteration_end=None):
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = env.num_actions
        self.max_episode_length = env.max_episode_length
        self.device = env.device
        self.cfg = env.cfg
        self.steps_per_iteration = steps_per_iteration
        self.on_iteration_end = on_iteration_end
        self.steps = 0
        self.last_log: dict = {}
        """``extras["log"]`` of the latest step (device scalars)."""

    @property
    def episode_length_buf(self):
        return self.env.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value):  # rsl-rl's init_at_random_ep_len: write into the env's view
        self.env.episode_length_buf[:] = value

    def get_observations(self):
        return self.env.get_observations()

    def step(self, actions):
        if self.steps and self.steps % self.steps_per_iteration == 0 and self.on_iteration_end is not None:
            self.on_iteration_end()
        self.steps += 1
        obs, rewards, dones, extras = self.env.step(actions)
        self.last_log = extras.get("log", {})
        return obs, rewards, dones, extras


def _log_writer_base():
    from rsl_rl.utils.log_writer import LogWriter

    return LogWriter


class ProgressWriter(_log_writer_base()):
    """rsl-rl's log writer for robotmover runs: tensorboard events, and every scalar to ``sink``.

    Configured through ``cfg["logger"] = {"class_name": ProgressWriter, "sink": fn}``; rsl-rl
    constructs it with the run folder as ``log_dir``. ``sink(tag, value, iteration)`` gets floats.
    """

    def __init__(self, log_dir: str, sink=None):
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:  # a bare GPU image without tensorboard: progress.csv still has every number
            self.tensorboard = None
        else:
            self.tensorboard = SummaryWriter(log_dir=log_dir, flush_secs=10)
        self.sink = sink

    def add_scalar(self, tag: str, scalar_value, global_step: int) -> None:
        if self.tensorboard is not None:
            self.tensorboard.add_scalar(tag, scalar_value, global_step)
        if self.sink is not None:
            value = scalar_value.item() if hasattr(scalar_value, "item") else scalar_value
            self.sink(tag, float(value), int(global_step))

    def stop(self) -> None:
        if self.tensorboard is not None:
            self.tensorboard.close()


def _runner_base():
    from rsl_rl.runners import OnPolicyRunner

    return OnPolicyRunner


class RobotMoverRunner(_runner_base()):
    """rsl-rl's ``OnPolicyRunner`` with robotmover's checkpoints (and gloo for multi-process CPU runs)."""

    train_config: dict | None = None
    """The TrainConfig (as a dict) stored in every checkpoint."""
    checkpoint_dir: pathlib.Path | None = None
    """Where checkpoints go (rsl-rl names them model_<it>.pt in its log folder; we keep the name)."""
    before_save = None
    """Called with the iteration before its checkpoint is written (the trainer writes its progress row)."""
    saved_iteration: int | None = None

    def _configure_multi_gpu(self) -> None:
        """rsl-rl's multi-GPU set-up, with the gloo backend on CPU (rsl-rl assumes NCCL and CUDA).

        One process per device; torchrun sets WORLD_SIZE, RANK and LOCAL_RANK. Gradients and the
        observation normalizers are all-reduced by rsl-rl's PPO; only rank 0 logs and saves.
        """
        import torch

        world = int(os.getenv("WORLD_SIZE", "1"))
        if world <= 1 or str(self.device).startswith("cuda"):
            return super()._configure_multi_gpu()
        self.gpu_world_size = world
        self.is_distributed = True
        self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0"))
        self.gpu_global_rank = int(os.getenv("RANK", "0"))
        self.cfg["multi_gpu"] = {"global_rank": self.gpu_global_rank, "local_rank": self.gpu_local_rank,
                                 "world_size": world}
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(backend="gloo", rank=self.gpu_global_rank, world_size=world)

    def save(self, path: str, infos: dict | None = None) -> None:
        it = self.current_learning_iteration
        if self.saved_iteration == it:  # learn() saves the last iteration again at its end
            return
        if self.before_save is not None:
            self.before_save(it)
        path = pathlib.Path(path)
        if self.checkpoint_dir is not None:
            path = self.checkpoint_dir / path.name
        save_checkpoint([path, path.parent / "latest.pt"], alg=self.alg.save(), iteration=it,
                        config=self.train_config, infos=infos)
        self.saved_iteration = it
        self.logger.save_model(str(path), it)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location=None) -> dict:
        return self.load_data(load_checkpoint(path), load_cfg, strict)

    def load_data(self, data: dict, load_cfg: dict | None = None, strict: bool = True):
        """Continue from an already read checkpoint (see :func:`~robotmover.train.checkpoint.load_checkpoint`)."""
        self.alg.load(data["alg"], load_cfg, strict)
        self.current_learning_iteration = int(data["iteration"]) + 1
        self.saved_iteration = int(data["iteration"])
        restore_rng_state(data.get("rng") or {})
        return data.get("infos")


def make_runner(env, ppo: PPOConfig, log_dir: str | None, device: str, *, quiet: bool = True, sink=None,
                on_iteration_end=None, logger: str = "tensorboard", wandb_project: str = "robotmover"
                ) -> RobotMoverRunner:
    """A :class:`RobotMoverRunner` on ``env`` (a MoveEnv, wrapped in :class:`RslRlEnv`).

    Scalars go to tensorboard in ``log_dir`` (and to ``sink``); with ``logger="wandb"`` also to a
    Weights & Biases run of ``wandb_project`` (rsl-rl's W&B writer). ``quiet`` keeps rsl-rl's
    construction printout (model summaries) off the console.
    """
    vec = env if isinstance(env, RslRlEnv) else RslRlEnv(env, ppo.num_steps_per_env, on_iteration_end)
    cfg = runner_config(ppo)
    if logger == "wandb":
        import importlib.util

        if importlib.util.find_spec("wandb") is None:
            raise ConfigError("logger 'wandb' needs the wandb package: pip install 'robotmover[wandb]'")
        from .loggers import WandbWriter

        cfg["logger"] = {"class_name": WandbWriter, "project_name": wandb_project, "sink": sink}
    else:
        cfg["logger"] = {"class_name": ProgressWriter, "sink": sink}
    with contextlib.redirect_stdout(io.StringIO()) if quiet else contextlib.nullcontext():
        runner = RobotMoverRunner(vec, cfg, log_dir=log_dir, device=device)
    _scale_actor_head(runner.alg.actor, ppo.actor_head_init_scale)  # a resume overwrites it with its weights
    runner.update_watch = UpdateWatch(runner.alg)
    return runner


class UpdateWatch:
    """What one PPO update did to the policy, measured on the update's own batch (progress.csv).

    ``learning_rate``, as rsl-rl logs it, is the rate left after the update's last minibatch: the
    adaptive schedule changes the rate at every minibatch step, against the KL accumulated since the
    rollout, so within one update the rate rises while the policy is near the rollout's and falls once
    it has moved; the logged value is the low end of that saw-tooth. This records, per update:

    - ``lrs``: the learning rate of each of the update's optimizer steps, and ``lr_mean``, their mean;
    - ``kl``: the mean KL divergence KL(rollout policy || updated policy) over the whole rollout
      batch, after the last step: how far the update moved the policy, under either schedule.

    The KL is taken where PPO updates the observation normalizer (after its last step, before the
    normalizer changes), from the rollout's stored distribution parameters; the forward pass draws
    no random numbers.
    """

    def __init__(self, alg):
        self.alg = alg
        self.lrs: list[float] = []
        self.last_lrs: list[float] = []
        self.kl = float("nan")
        self.lr_mean = float("nan")
        # a captured update (ppo.capture_update) records its steps' rates itself: graph replays run no hook
        self._rates_of_alg = getattr(alg, "covered", False) and hasattr(alg, "step_rates")
        if not self._rates_of_alg:
            alg.optimizer.register_step_pre_hook(self._on_step)
        actor = alg.actor
        self._update_normalization = actor.update_normalization
        actor.update_normalization = self._on_update_end

    def _on_step(self, optimizer, args, kwargs) -> None:
        import torch

        lr = optimizer.param_groups[0]["lr"]
        # a device rate (ppo.device_update) is copied, not read: the update reads the device once, at its end
        self.lrs.append(lr.detach().clone() if torch.is_tensor(lr) else float(lr))

    def _on_update_end(self, obs) -> None:
        import torch

        alg, actor = self.alg, self.alg.actor
        if self._rates_of_alg:
            self.lrs = alg.step_rates().double().tolist()
        elif self.lrs and torch.is_tensor(self.lrs[0]):
            self.lrs = torch.stack(self.lrs).double().tolist()
        self.lr_mean = float(np.mean(self.lrs)) if self.lrs else float("nan")
        self.last_lrs, self.lrs = self.lrs, []
        old = alg.storage.distribution_params
        if old is not None:
            with torch.inference_mode():
                actor.distribution.update(actor.mlp(actor.get_latent(obs)))
                new = actor.output_distribution_params
                flat_old = tuple(p.flatten(0, 1) for p in old)
                self.kl = float(actor.get_kl_divergence(flat_old, new).mean())
        self._update_normalization(obs)

    def take(self) -> dict[str, float]:
        """The latest update's figures (then NaN until the next update)."""
        out = {"lr_mean": self.lr_mean, "kl": self.kl, "lrs": self.last_lrs}
        self.kl = self.lr_mean = float("nan")
        self.last_lrs = []
        return out


def _scale_actor_head(actor, scale: float) -> None:
    """Scale the actor's output layer (its last ``Linear``) by ``scale`` and zero its bias."""
    import torch

    if scale == 1.0:
        return
    last = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.weight.mul_(scale)
        last.bias.zero_()


# ------------------------------------------------------------------------------ quick evaluation
class _QuickEval:
    """Every ``cfg.best_eval_interval`` iterations: the training policy's tracking score on the
    held-out clips, or on every clip of ``cfg.best_eval_demos`` (``best_eval_seeds`` noise seeds, its
    mean action, episodes cut at ``best_eval_seconds``), in an env of its own built at the first use; the best so
    far is kept as checkpoints/best.pt."""

    def __init__(self, run: Run, cfg: TrainConfig, env_cfg):
        self.run, self.cfg, self.env_cfg = run, cfg, env_cfg
        self.env = None
        self.best = float("-inf")
        if run.best.exists():  # a resumed run keeps its best
            try:
                self.best = float((load_checkpoint(run.best).get("infos") or {}).get("eval_score", float("-inf")))
            except CheckpointError:
                pass

    def build(self):
        """The quick evaluation's env and its clips (one world per clip and noise seed)."""
        import dataclasses

        from robotmover.env import MoveEnv

        from .evaluate import eval_worlds

        e = self.env_cfg
        term = dataclasses.replace(e.termination, episode_length_s=self.cfg.best_eval_seconds)
        clips, seeds = self.cfg.best_eval_clips, self.cfg.best_eval_seeds
        changes = dict(num_envs=clips * seeds, seed=1000, termination=term)
        if self.cfg.best_eval_demos is not None:
            changes["demos"] = self.cfg.best_eval_demos
        env = MoveEnv(dataclasses.replace(e, **changes))
        split = "eval" if self.cfg.best_eval_demos is None else "all"
        return env, eval_worlds(env.bank, clips, seeds, split)

    def due(self, it: int) -> bool:
        n = self.cfg.best_eval_interval
        return n > 0 and (it + 1) % n == 0

    def __call__(self, it: int, runner) -> float:
        import dataclasses

        from .evaluate import run_episodes

        if self.env is None:
            self.env, self.clip = self.build()
        runner.alg.eval_mode()
        try:
            stats = run_episodes(self.env, runner.alg.get_policy(), self.clip)
        finally:
            runner.alg.train_mode()
        score = float(stats["score"].mean())
        if score > self.best:
            self.best = score
            save_checkpoint([self.run.best], alg=runner.alg.save(), iteration=it,
                            config=dataclasses.asdict(self.cfg), infos={"eval_score": score})
        return score

    def close(self) -> None:
        if self.env is not None:
            self.env.close()


# ---------------------------------------------------------------------------------- the progress
class _Progress:
    """progress.csv, the console line, the NaN-reset rule and the time budget of one invocation."""

    def __init__(self, *, run: Run, cfg: TrainConfig, env, vec: RslRlEnv, main_rank: bool, world: int, log,
                 budget_s: float | None, start_it: int, total_it: int, on_iteration=None,
                 stop_by: float | None = None):
        from robotmover.progress import progress

        self.run, self.cfg, self.env, self.vec = run, cfg, env, vec
        self.on_iteration = on_iteration
        self.quick = _QuickEval(run, cfg, env.config) if main_rank and cfg.best_eval_interval > 0 else None
        self.bar = progress(total=total_it - start_it, desc="train", unit="it", disable=not main_rank)
        self.main_rank, self.world, self.log = main_rank, world, log
        self.budget_s, self.start_it, self.total_it = budget_s, start_it, total_it
        self.stop_by = stop_by
        self.runner: RobotMoverRunner | None = None
        self.started = time.time()
        previous = run.read_progress() if main_rank else []
        self.elapsed_before = previous[-1]["wall_s"] if previous else 0.0
        self.scalars: dict[int, dict[str, float]] = {}
        self.done_through = start_it - 1
        self.nan_seen = 0
        self._kinds = None  # each clip's kind, for the curriculum's per-kind shares (reset.clip_curriculum)
        first = env.diagnostics()
        self.ended_seen = {**first["terminations"], "episodes": first["episodes"]}
        self.steps_per_iter = env.num_envs * cfg.ppo.num_steps_per_env
        self.file = None
        if main_rank:
            new = not run.progress.exists()
            if not new:
                run.upgrade_progress()  # a run from before a column was added
            self.file = run.progress.open("a", newline="")
            self.csv = csv.DictWriter(self.file, fieldnames=PROGRESS_FIELDS, lineterminator="\n")
            if new:
                self.csv.writeheader()

    def scalar(self, tag: str, value: float, step: int) -> None:
        self.scalars.setdefault(step, {})[tag] = value

    def end_of_iteration(self, it: int) -> None:
        """Write iteration ``it``'s row and console line once; stop the run when NaN resets pile up."""
        if it <= self.done_through:
            return
        self.done_through = it
        diag = self.env.diagnostics()
        if getattr(self.env, "clip_curriculum", None) is not None:
            self._update_curriculum(it)
        nan_new = diag["nan_resets"] - self.nan_seen
        self.nan_seen = diag["nan_resets"]
        if self.main_rank:
            score = self.quick(it, self.runner) if self.quick is not None and self.quick.due(it) else float("nan")
            self._write_row(it, diag, nan_new, score)
            self.bar.update(1)
            if self.on_iteration is not None:
                writer = self.runner.logger.writer if self.runner is not None else None
                self.on_iteration(it, env=self.env, writer=getattr(writer, "tensorboard", writer), run_dir=self.run.dir)
        share = nan_new / max(self.steps_per_iter, 1)
        if share > self.cfg.nan_reset_share_max:
            raise RunFailure(
                f"training stopped at iteration {it + 1}: {nan_new} of {self.steps_per_iter} world-steps "
                f"({share:.0%}) were reset by the NaN guard, above TrainConfig.nan_reset_share_max="
                f"{self.cfg.nan_reset_share_max:g}; the policy or the physics diverged (check the reward weights and "
                f"env.solver); the last checkpoint in {self.run.checkpoints} is from before this iteration")

    def _update_curriculum(self, it: int) -> None:
        """``reset.clip_curriculum``: the pool of the next iteration from this one's finished episodes;
        the run folder's ``curriculum.json`` and TensorBoard's ``Curriculum/<kind>`` (pool share) show it."""
        from robotmover.demos.kinds import bank_kinds
        from robotmover.files import write_json

        self.env.update_clip_curriculum()
        if not self.main_rank:
            return
        if self._kinds is None:
            self._kinds = bank_kinds(self.env.bank)
        summary = {"iteration": it, **self.env.clip_curriculum.summary(self._kinds)}
        write_json(self.run.dir / "curriculum.json", summary)
        writer = self.runner.logger.writer if self.runner is not None else None
        writer = getattr(writer, "tensorboard", writer)
        if writer is not None:
            for kind, v in summary["kinds"].items():
                writer.add_scalar(f"Curriculum/{kind}", v["pool_share"], it)

    def _write_row(self, it: int, diag: dict, nan_new: int, eval_score: float) -> None:
        s = self.scalars.pop(it, {})
        for old in [k for k in self.scalars if k < it]:
            del self.scalars[old]
        collect, learn = s.get("Perf/collection_time", float("nan")), s.get("Perf/learning_time", float("nan"))
        logged = self.vec.last_log

        def value(key):
            v = logged.get(key)
            return float(v.item()) if hasattr(v, "item") else float("nan")

        track = value("Metrics/tracking_score")
        now = {**diag["terminations"], "episodes": diag["episodes"]}
        ended = {k: v - self.ended_seen.get(k, 0) for k, v in now.items()}
        self.ended_seen = now
        episodes = ended.pop("episodes")
        upd = self.runner.update_watch.take()  # the runner is set before the first iteration ends
        row = {
            "iteration": it, "wall_s": round(self.elapsed_before + time.time() - self.started, 2),
            "steps_per_s": round(self.steps_per_iter * self.world / max(collect + learn, 1e-9), 1),
            "collect_s": round(collect, 4), "learn_s": round(learn, 4),
            "mean_reward": s.get("Train/mean_reward", float("nan")),
            "episode_length_s": s.get("Train/mean_episode_length", float("nan")) * self.env.dt,
            "tracking_score": track, "tracking_score_alive": value("Metrics/tracking_score_alive"),
            "contact_lost_share": value("Metrics/contact_lost_share"),
            "learning_rate": s.get("Loss/learning_rate", float("nan")),
            "learning_rate_mean": upd["lr_mean"], "policy_kl": upd["kl"],
            "action_std": s.get("Policy/mean_std", float("nan")),
            "nan_resets": diag["nan_resets"], "overflow_steps": diag["overflow_steps"],
            "episodes": episodes, **{f"ended_{k}": v for k, v in ended.items()},
            **{f"rew_{t}": value(f"Episode_Reward/{t}") for t in PROGRESS_TERMS},
            "eval_score": eval_score,
        }
        self.csv.writerow(row)
        self.file.flush()
        writer = self.runner.logger.writer if self.runner is not None else None
        if writer is not None and self.main_rank:
            writer.add_scalar("Metrics/tracking_score_iteration", track, it)
            for k, v in ended.items():
                writer.add_scalar(f"Episode_Termination/{k}", v / max(episodes, 1), it)
            writer.add_scalar("Loss/learning_rate_mean", upd["lr_mean"], it)
            writer.add_scalar("Policy/kl", upd["kl"], it)
            writer.add_scalar("Env/nan_resets", diag["nan_resets"], it)
            writer.add_scalar("Env/overflow_steps", diag["overflow_steps"], it)
        done_here = it + 1 - self.start_it
        eta = (time.time() - self.started) / done_here * (self.total_it - it - 1)
        nan = f" | NaN resets {diag['nan_resets']} (+{nan_new})" if diag["nan_resets"] else ""
        if math.isfinite(eval_score):
            nan += f" | held-out {eval_score:.3f} (best {self.quick.best:.3f})"
            if writer is not None:
                writer.add_scalar("Metrics/held_out_tracking_score", eval_score, it)
        self.log(f"it {it + 1:>5}/{self.total_it} | {row['steps_per_s']:>10,.0f} steps/s | reward "
                 f"{row['mean_reward']:7.3f} | track {track:.3f} | episode {row['episode_length_s']:5.1f} s | "
                 f"ETA {_fmt_s(eta)}{nan}")

    def before_save(self, it: int) -> None:
        self.end_of_iteration(it)
        if self.file is not None:
            os.fsync(self.file.fileno())  # the row is on disk before its checkpoint

    def between_iterations(self) -> None:
        """At the first step of an iteration: finish the previous one; stop when the budget is spent."""
        import torch

        it = self.runner.current_learning_iteration
        self.end_of_iteration(it)
        now = time.time()
        spent = (self.budget_s is not None and now - self.started > self.budget_s) or (
            self.stop_by is not None and now > self.stop_by)
        if self.world > 1:  # every rank stops at the same iteration: rank 0 decides
            flag = torch.tensor([float(spent)], device=self.env.torch_device)
            torch.distributed.broadcast(flag, src=0)
            spent = bool(flag.item() > 0)
        if spent and it + 1 < self.total_it:
            if self.main_rank:
                self.runner.save(str(self.run.checkpoints / f"model_{it}.pt"))
            raise _Stop()

    def close(self) -> None:
        self.bar.close()
        if self.quick is not None:
            self.quick.close()
        if self.file is not None:
            self.file.close()


# ------------------------------------------------------------------------------------- training
def _seed_everything(seed: int) -> None:
    import torch

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


_RUN_FIELDS = ("iterations", "run_dir")
"""TrainConfig fields a resume may change: the total, and where the folder was when it started."""


def _diff(a, b, prefix="") -> list[str]:
    out = []
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(x):
            out += _diff(x, y, f"{prefix}{f.name}.")
        elif x != y:
            out.append(f"{prefix}{f.name} (saved {x!r}, given {y!r})")
    return out


def _resume_config(saved: TrainConfig, given: TrainConfig | None, iterations: int | None, device: str | None,
                   log) -> TrainConfig:
    """The saved config with the changes a resume allows: the total iterations and the device."""
    cfg = saved
    if given is not None:
        same = dataclasses.replace(given, **{k: getattr(saved, k) for k in _RUN_FIELDS},
                                   env=dataclasses.replace(given.env, device=saved.env.device))
        changed = _diff(saved, same)
        if changed:
            raise ConfigError("a resumed run keeps its configuration; these differ from the saved one: "
                              + "; ".join(changed) + ". Start a new run to change them")
        cfg = dataclasses.replace(cfg, iterations=given.iterations)
        device = device or given.env.device
    if iterations is not None:
        cfg = dataclasses.replace(cfg, iterations=iterations)
    if cfg.iterations != saved.iterations:
        log(f"note: the run's total changes from {saved.iterations} to {cfg.iterations} iterations")
    if device is not None and device != saved.env.device:
        log(f"note: resuming on {device} (the run started on {saved.env.device})")
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, device=device))
    return cfg


def _preflight(cfg: TrainConfig) -> None:
    """Fail on missing inputs and devices before a run folder is made."""
    from robotmover.runtime import init_warp

    from robotmover.demos.storage import named_set

    for demos, where in ((cfg.env.demos, "EnvConfig.demos / --demos"), (cfg.best_eval_demos, "TrainConfig.best_eval_demos")):
        if demos is not None and named_set(demos) is None and not pathlib.Path(demos).is_file():
            raise FileNotFoundError(f"demonstration file not found: {demos} ({where})")
    if cfg.best_eval_demos is not None:  # another category's clips would fail at the first quick evaluation
        import dataclasses

        from robotmover.env import MoveEnv

        try:
            MoveEnv._load_bank(dataclasses.replace(cfg.env, demos=cfg.best_eval_demos))
        except ValueError as e:
            raise ValueError(f"TrainConfig.best_eval_demos: {e}") from None
    init_warp(cfg.env.device)


def _open_new_run(cfg: TrainConfig, main_rank: bool) -> tuple[Run, bool]:
    """The folder of a new run, created (rank 0) and checked: (run, whether this process made it)."""
    if cfg.run_dir is None:
        return Run(claim_run_dir(default_run_dir(cfg))), True
    path = pathlib.Path(cfg.run_dir)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(20, "run folder is a file", str(path))
    check_writable(path, what="run folder")
    existed = path.is_dir()
    content = [p.name for p in path.iterdir() if p.name != ".lock"] if existed else []
    if main_rank:
        path.mkdir(parents=True, exist_ok=True)
    return Run(path), not content


def train(cfg: TrainConfig | None = None, *, resume: str | None = None, iterations: int | None = None,
          device: str | None = None, max_minutes: float | None = None, stop_by: float | None = None,
          verbose: bool = False, evaluate_at_end: bool = True, log=None, on_iteration=None,
          checkpoint: str | None = None) -> Run:
    """Train a policy; returns the run. With ``resume`` (a run folder), continue that run; with
    ``checkpoint`` (one of its checkpoints, e.g. ``model_200.pt``) from that one instead of the latest:
    progress.csv is cut back to it and the later checkpoints are overwritten as training passes them.

    A run is ``cfg.iterations`` long in total. On resume the saved configuration is used as it was;
    ``iterations`` (or ``cfg.iterations``) is the run's new total, ``device`` may move it to another
    device, and a ``cfg`` that differs in anything else is refused. ``max_minutes`` bounds this
    invocation's wall time: when it is spent the run is checkpointed and the function returns
    (resume continues it), so long trainings fit limited sessions; its clock starts once the worlds are
    built and the kernels compiled. ``stop_by`` (seconds since the epoch) does the same at a wall-clock
    time that everything counts against, the build included: the hard end of a device call.
    ``on_iteration(iteration, env=..., writer=..., run_dir=...)`` is called on rank 0 after each
    iteration's progress row (e.g. :class:`robotmover.train.video.VideoRecorder`); ``writer`` is the
    tensorboard writer.

    Raises:
        ConfigError, CheckpointError, OSError, DeviceError: bad input, before any training.
        RunInUseError: another process is writing the run folder.
        RunFailure: the run diverged (NaN resets above ``cfg.nan_reset_share_max``).
    """
    rank, world = int(os.getenv("RANK", "0")), int(os.getenv("WORLD_SIZE", "1"))
    main_rank = rank == 0
    if log is None:
        from tqdm import tqdm

        out = sys.stdout
        log = lambda line: tqdm.write(line, file=out)  # noqa: E731  (keeps a progress bar intact)
    if not main_rank:
        log = lambda line: None  # noqa: E731  (rank 0 speaks for all)
    if max_minutes is not None and not (math.isfinite(max_minutes) and max_minutes > 0):
        raise ConfigError(f"max_minutes (--max-minutes) must be a positive number, got {max_minutes}")
    if stop_by is not None and not (math.isfinite(stop_by) and stop_by > time.time()):
        raise ConfigError(f"stop_by (--stop-by) must be a future wall-clock time in seconds since the epoch, got "
                          f"{stop_by} (now is {time.time():.0f})")
    if iterations is not None and iterations < 1:
        raise ConfigError(f"iterations (--iterations) must be at least 1, got {iterations}")
    if checkpoint is not None and resume is None:
        raise ConfigError("--checkpoint picks the checkpoint a --resume continues from; give --resume RUN too")
    if resume is None and cfg is None:
        raise ConfigError("train() needs a TrainConfig, or resume= a run folder")

    lock = RunLock(resume if resume is not None else ".")
    fresh = False
    if resume is not None:
        run = Run(pathlib.Path(resume))
        saved = run.read_config()
        cfg = _resume_config(saved, cfg, iterations, device, log)
        _preflight(cfg)
        if main_rank:
            lock.acquire()
    else:
        cfg = dataclasses.replace(cfg, **({"iterations": iterations} if iterations else {}))
        if device is not None:
            cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, device=device))
        if world > 1 and cfg.run_dir is None:
            raise ConfigError("distributed training needs an explicit run folder (--run-dir) shared by all ranks")
        _preflight(cfg)
        run, fresh = _open_new_run(cfg, main_rank)
        lock = RunLock(run.dir)
        if main_rank:
            lock.acquire()
    if lock.stale:
        log(f"note: took over the stale lock of {RunLock.describe(lock.stale)} in {run.dir}: that process is gone")
    try:
        return _train_locked(run, cfg, resume=resume is not None, fresh=fresh, main_rank=main_rank, rank=rank,
                             world=world, max_minutes=max_minutes, stop_by=stop_by, verbose=verbose,
                             evaluate_at_end=evaluate_at_end, log=log, on_iteration=on_iteration,
                             checkpoint=checkpoint)
    except BaseException:
        if fresh and main_rank and not run.has_checkpoint() and not run.read_progress():
            remove_failed_start(run)  # a failed start leaves no folder holding only config.json
        raise
    finally:
        lock.release()


def _train_locked(run: Run, cfg: TrainConfig, *, resume: bool, fresh: bool, main_rank: bool, rank: int, world: int,
                  max_minutes, verbose: bool, evaluate_at_end: bool, log, on_iteration=None, stop_by=None,
                  checkpoint: str | None = None) -> Run:
    import torch

    from robotmover.env import MoveEnv
    from robotmover.progress import stage

    ckpt = None
    if resume:
        ckpt = load_resume_checkpoint(run, log, checkpoint)
        if ckpt.get("slim"):
            raise CheckpointError(f"{ckpt['path']} is a slim checkpoint (no optimizer or critic): it can be evaluated, "
                                  "played and exported, not resumed")
        done = ckpt["iteration"] + 1
        if cfg.iterations < done:
            raise ConfigError(f"--iterations {cfg.iterations} is below the {done} iterations {run.dir} has already "
                              "run; on resume --iterations is the run's new total")
        if main_rank:
            dropped = run.trim_progress(ckpt["iteration"])
            if dropped:
                log(f"note: dropped {dropped} row(s) of progress.csv newer than the checkpoint (iteration {done})")
            if cfg != run.read_config():
                run.write_config(cfg)  # the new total (or device) is the run's from now on
        if cfg.iterations == done:
            log(f"{run.dir} has already run {done} of {cfg.iterations} iterations")
            return run
    else:
        if not fresh and main_rank:  # (the other ranks see the folder rank 0 is filling)
            what = "a run" if run.config_path.exists() or run.has_checkpoint() else "other files"
            hint = f"pass --resume {run.dir} to continue it" if what == "a run" else "choose an empty or new folder"
            if run.config_path.exists() and not run.has_checkpoint():
                hint = "it stopped before its first checkpoint; delete the folder or choose another --run-dir"
            raise FileExistsError(17, f"{run.dir} already holds {what}; {hint}", str(run.dir))
        if main_rank:
            run.write_config(cfg)
    start_iteration = 0 if ckpt is None else ckpt["iteration"] + 1

    env_cfg = cfg.env
    if world > 1:  # one process per device, each with its own worlds and its own noise
        dev = env_cfg.device or "cuda:0"
        if dev.startswith("cuda"):
            dev = f"cuda:{int(os.getenv('LOCAL_RANK', '0'))}"
            torch.cuda.set_device(dev)
        env_cfg = dataclasses.replace(env_cfg, device=dev, seed=env_cfg.seed + 1000 * rank)
    _seed_everything(env_cfg.seed + start_iteration)

    if main_rank:
        log(f"run folder: {run.dir}")
        log(plan_line(cfg, resume=resume))
    with stage(f"building {env_cfg.num_envs} worlds on {env_cfg.device or 'the default device'} and compiling "
               "kernels (cached after the first run)", log):
        env = MoveEnv(env_cfg)
    progress = None
    quiet = contextlib.redirect_stdout(io.StringIO()) if not verbose else contextlib.nullcontext()
    try:
        vec = RslRlEnv(env, cfg.ppo.num_steps_per_env)
        progress = _Progress(run=run, cfg=cfg, env=env, vec=vec, main_rank=main_rank, world=world, log=log,
                             budget_s=None if max_minutes is None else max_minutes * 60.0, stop_by=stop_by,
                             start_it=start_iteration, total_it=cfg.iterations, on_iteration=on_iteration)
        sink = progress.scalar
        runner = make_runner(vec, cfg.ppo, log_dir=str(run.dir), device=str(env.torch_device), quiet=not verbose,
                             sink=lambda tag, value, step: sink(tag, value, step), logger=cfg.logger,
                             wandb_project=cfg.wandb_project)
        progress.runner = runner
        vec.on_iteration_end = progress.between_iterations
        runner.before_save = progress.before_save
        runner.train_config = dataclasses.asdict(cfg)
        runner.checkpoint_dir = run.checkpoints
        if ckpt is not None:
            runner.load_data(ckpt)
            log(f"resuming {run.dir} at iteration {runner.current_learning_iteration + 1} of {cfg.iterations}")
        try:
            with quiet:
                runner.learn(num_learning_iterations=cfg.iterations - runner.current_learning_iteration)
            progress.end_of_iteration(runner.current_learning_iteration)
        except _Stop:
            budget = " / ".join(([f"{max_minutes} min"] if max_minutes is not None else [])
                                + ([f"--stop-by {stop_by:.0f}"] if stop_by is not None else []))
            log(f"time budget of {budget} spent at iteration {runner.current_learning_iteration + 1}; "
                f"checkpointed, continue with --resume {run.dir}")
            return run
        finally:
            runner.logger.stop_logging_writer()
            if world > 1 and os.getenv("ROBOTMOVER_DDP_CHECK"):  # diagnostic: every rank's final weights
                torch.save(runner.alg.save()["actor_state_dict"], run.dir / f"ddp_rank{rank}.pt")
    finally:
        if progress is not None:
            progress.close()
    if not main_rank:
        return run
    _finish(run, cfg, env, evaluate_at_end, log)
    return run


def _finish(run: Run, cfg: TrainConfig, env, evaluate_at_end: bool, log) -> None:
    """Curves, the final evaluation and the USD rollout of a finished run."""
    import json

    try:
        from .plots import plot_curves

        plot_curves(run.read_progress(), run.dir / "curve.png", title=run.dir.name)
    except ImportError as e:  # matplotlib missing (e.g. a bare GPU image): the CSV has the numbers
        log(f"curve.png not drawn: {e}")
    if not evaluate_at_end:
        return
    from .evaluate import evaluate, write_rollout

    env.close()
    summary = evaluate(run.latest, clips=cfg.eval_clips, seeds=1, device=cfg.env.device)
    text = json.dumps(summary, indent=2).encode()
    atomic_write(run.dir / "summary.json", lambda f: f.write(text))
    log(f"tracking score over {summary['episodes']} episodes: {summary['tracking_score_mean']:.3f} "
        f"+- {summary['tracking_score_std']:.3f}")
    try:
        path = write_rollout(run.latest, run.dir / "rollout.usda", seconds=cfg.rollout_seconds, device=cfg.env.device)
        log(f"wrote {path}")
    except ImportError as e:  # usd-core (pxr) is missing on this machine
        log(f"USD rollout not written: {e}; run `robotmover play --checkpoint {run.dir}` where usd-core is installed")


def plan_line(cfg: TrainConfig, *, resume: bool = False) -> str:
    """The one-line plan printed before a training starts."""
    from .plots import METHOD_LABEL

    e = cfg.env
    steps = cfg.iterations * e.num_envs * cfg.ppo.num_steps_per_env
    demos = e.demos or "default synthetic demos"
    if e.chain != "bank":
        demos += f", chain {e.chain.replace('_', '-')}" + (f" ({e.robot_count} robots per world)" if e.robot_count > 1 else "")
    what = f"resume to {cfg.iterations} iterations" if resume else f"{cfg.iterations} iterations"
    return (f"plan: {e.object}, {e.mode.upper()}, {METHOD_LABEL.get(e.method, e.method)}, {e.num_envs} worlds on "
            f"{e.device}, {what} ({steps:,} env steps), {demos}, seed {e.seed}, logger {cfg.logger}")


def _fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(s)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


# kept importable from here for callers of the old single-module trainer
__all__ += ["CheckpointError", "Run", "load_checkpoint"]
