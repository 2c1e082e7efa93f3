"""Run folders and the checkpoint format: locking, atomic saves, safe loading, progress.csv.

A run folder holds::

    .lock               held (flock) by the one process writing this run: pid, host, start time
    config.json         the TrainConfig; ``iterations`` is the run's total (resume reads it back)
    checkpoints/        model_<iteration>.pt and latest.pt, written atomically (temp file + rename)
    progress.csv        one row per iteration: wall time, steps/s, reward, tracking score, ...
    events.out.tfevents.*   tensorboard (rsl-rl's scalars plus ours)
    curve.png           training curves against iterations and wall time
    summary.json        the final tracking-score evaluation
    rollout.usda        a time-sampled USD rollout with both Interaction Chains

Checkpoint format 2 is a ``torch.save`` dict that stock rsl-rl's ``OnPolicyRunner.load`` reads
as its own: the algorithm's state at the top (``actor_state_dict``, ``critic_state_dict``,
``optimizer_state_dict``), ``iter`` (the last finished iteration) and ``infos``; robotmover's
extras under ``robotmover``: ``format``, ``iteration``, ``config`` (the TrainConfig as a dict) and
``rng`` (torch, CUDA, numpy and Python generator states, stored as tensors, ints and lists).

Nothing in it needs a Python class to rebuild, so checkpoints load with
``torch.load(weights_only=True)``: a file that names any other global (a crafted ``__reduce__``,
a numpy object) is refused before anything in it runs.
"""

from __future__ import annotations

import csv
import dataclasses
import fcntl
import io
import json
import math
import os
import pathlib
import pickle
import random
import re
import shutil
import socket
import time

import numpy as np

from robotmover.files import atomic_write

from .config import TrainConfig, config_from_dict, runner_config

__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "PROGRESS_FIELDS",
    "Run",
    "RunInUseError",
    "SAFE_GLOBALS",
    "actor_from_checkpoint",
    "policy_for",
    "claim_run_dir",
    "config_from_json",
    "default_run_dir",
    "env_config_of",
    "load_checkpoint",
    "load_resume_checkpoint",
    "restore_rng_state",
    "rng_state",
    "save_checkpoint",
    "slim_checkpoint",
]

CHECKPOINT_FORMAT = 2
"""2: rsl-rl's keys at the top, robotmover's under ``robotmover``, loadable with ``weights_only=True``.
(1 held numpy RNG state and needed ``weights_only=False``; such files are refused.)"""

SAFE_GLOBALS: tuple = ()
"""Globals allowed in a checkpoint beyond torch's weights-only set (tensors, storages, ordered
dicts, plain Python data). robotmover's checkpoints need none: RNG states are stored as tensors
and lists. Keep this empty unless a new field truly needs a class, and then name it here."""

def _names():
    from robotmover.kernels.episode import REASON_BITS
    from robotmover.kernels.reward import TERMS

    return tuple(REASON_BITS), tuple(t for t in TERMS if t != "chain_error")


PROGRESS_REASONS, PROGRESS_TERMS = _names()
"""Termination reasons and reward terms that progress.csv has a column for."""
PROGRESS_FIELDS = ("iteration", "wall_s", "steps_per_s", "collect_s", "learn_s", "mean_reward", "episode_length_s",
                   "tracking_score", "tracking_score_alive", "contact_lost_share", "learning_rate",
                   "learning_rate_mean", "policy_kl", "action_std", "nan_resets",
                   "overflow_steps", "episodes", *(f"ended_{r}" for r in PROGRESS_REASONS),
                   *(f"rew_{t}" for t in PROGRESS_TERMS), "eval_score")
"""progress.csv's columns. ``tracking_score``: the paper's score of the episodes that ended lately
(over each one's full horizon, so an early end counts as zero for the rest); ``tracking_score_alive``:
their mean per-step score while they lasted. ``contact_lost_share``: the share of their steps without
gripper contact (two robots: where either gripper has none), where RobotMover's imitation term
(gated, and without a chain) pays nothing and the baselines' terms still pay unless
``reward.gate_baselines``; one episode can lose and regain contact many times before
``termination.drop_time`` of loss in a row ends it. ``learning_rate``: the rate after the iteration's
PPO update (rsl-rl's; the adaptive schedule's low point within the update); ``learning_rate_mean``: the
mean rate of the update's optimizer steps; ``policy_kl``: KL(rollout policy || updated policy) over the
rollout batch, how far the update moved the policy (``UpdateWatch``). ``episodes``, ``ended_<reason>``: episodes that ended in
the iteration and why (one episode can have several reasons). ``rew_<term>``: each reward term's
weighted sum per second of episode, averaged over the episodes that ended lately. ``eval_score``: the
quick held-out evaluation of the iteration's policy (empty where none ran; TrainConfig.best_eval_interval)."""
_INT_FIELDS = ("iteration", "nan_resets", "overflow_steps", "episodes", *(f"ended_{r}" for r in PROGRESS_REASONS))


class CheckpointError(ValueError):
    """A checkpoint or run folder is missing, unreadable, unsafe, or not robotmover's."""


class RunInUseError(CheckpointError):
    """Another live process holds the run folder's lock."""


# ------------------------------------------------------------------------------------------ runs
@dataclasses.dataclass
class Run:
    dir: pathlib.Path

    def __post_init__(self):
        self.dir = pathlib.Path(self.dir)

    @property
    def checkpoints(self) -> pathlib.Path:
        return self.dir / "checkpoints"

    @property
    def best(self) -> pathlib.Path:
        """checkpoints/best.pt: the policy that scored best in the quick held-out evaluations."""
        return self.checkpoints / "best.pt"

    @property
    def latest(self) -> pathlib.Path:
        return self.checkpoints / "latest.pt"

    @property
    def progress(self) -> pathlib.Path:
        return self.dir / "progress.csv"

    @property
    def config_path(self) -> pathlib.Path:
        return self.dir / "config.json"

    def model_checkpoints(self) -> list[pathlib.Path]:
        """``model_<N>.pt`` files, newest (largest N) first."""
        found = []
        for p in self.checkpoints.glob("model_*.pt"):
            m = re.fullmatch(r"model_(\d+)\.pt", p.name)
            if m:
                found.append((int(m.group(1)), p))
        return [p for _, p in sorted(found, reverse=True)]

    def has_checkpoint(self) -> bool:
        return self.latest.is_file() or bool(self.model_checkpoints())

    def read_config(self) -> TrainConfig:
        try:
            text = self.config_path.read_text()
        except FileNotFoundError:
            raise CheckpointError(f"{self.dir} is not a run folder: {self.config_path.name} is missing") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise CheckpointError(f"{self.config_path} is not valid JSON: {e}") from None
        return config_from_dict(data, where=str(self.config_path))

    def write_config(self, cfg: TrainConfig) -> None:
        text = json.dumps(dataclasses.asdict(cfg), indent=2).encode()
        atomic_write(self.config_path, lambda f: f.write(text))

    def read_progress(self) -> list[dict]:
        """The rows of progress.csv as floats; a torn last row (a process killed mid-write) is dropped."""
        return _read_progress(self.progress)[0]

    def upgrade_progress(self) -> bool:
        """Rewrite progress.csv with today's columns (:data:`PROGRESS_FIELDS`) when its header is
        older; new columns are empty in old rows. Returns whether it rewrote."""
        if not self.progress.exists():
            return False
        with self.progress.open() as f:
            header = next(csv.reader([f.readline()]), [])
        if tuple(header) == PROGRESS_FIELDS:
            return False
        _write_progress(self.progress, _read_progress(self.progress)[0])
        return True

    def trim_progress(self, last_iteration: int) -> int:
        """Keep only the rows up to ``last_iteration`` (those a checkpoint covers), rewriting the file
        atomically with a clean last line. Returns how many rows were dropped (a torn row included)."""
        rows, torn = _read_progress(self.progress)
        keep = [r for r in rows if r["iteration"] <= last_iteration]
        if len(keep) == len(rows) and not torn:
            return 0
        _write_progress(self.progress, keep)
        return len(rows) - len(keep) + int(torn)


def _write_progress(path: pathlib.Path, rows: list[dict]) -> None:
    """progress.csv with :data:`PROGRESS_FIELDS` as its header and ``rows``, atomically (columns a
    row lacks are empty)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=PROGRESS_FIELDS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _csv_value(k, v) for k, v in r.items()})
    data = buf.getvalue().encode()
    atomic_write(path, lambda f: f.write(data))


def _csv_value(key: str, v: float):
    return int(v) if key in _INT_FIELDS and math.isfinite(v) else v


def _read_progress(path: pathlib.Path) -> tuple[list[dict], bool]:
    """(rows, whether a torn last row was dropped)."""
    if not path.exists():
        return [], False
    text = path.read_text()
    lines = text.splitlines()
    if not lines:
        return [], False
    header = next(csv.reader([lines[0]]))
    rows, torn = [], False
    for n, line in enumerate(lines[1:], start=2):
        last = n == len(lines)
        values = next(csv.reader([line]), [])
        ok = len(values) == len(header)
        row = {}
        if ok:
            try:
                row = {k: float(v) if v != "" else float("nan") for k, v in zip(header, values)}
            except ValueError:
                ok = False
        if ok and "iteration" in row and last and not text.endswith("\n"):
            ok = False  # the last line was cut short: its numbers may be too
        if not ok:
            if last:
                torn = True
                break
            raise CheckpointError(f"{path}: line {n} is malformed: {line[:80]!r}")
        rows.append(row)
    return rows, torn


# ---------------------------------------------------------------------------------------- naming
def default_run_dir(cfg: TrainConfig) -> pathlib.Path:
    """``runs/<object>-<mode>-<method>[-<chain>]-s<seed>-<time>`` (the chain when it is not the bank's);
    :func:`claim_run_dir` makes it unique."""
    e = cfg.env
    stamp = time.strftime("%Y%m%d-%H%M%S")
    chain = "" if e.chain == "bank" else f"-{e.chain.replace('_', '-')}"
    return pathlib.Path("runs") / f"{e.object}-{e.mode}-{e.method}{chain}-s{e.seed}-{stamp}"


def claim_run_dir(base: pathlib.Path) -> pathlib.Path:
    """Create ``base`` (or ``base-2``, ``base-3``, ...) exclusively: two runs started in the same
    second get different folders."""
    base = pathlib.Path(base)
    base.parent.mkdir(parents=True, exist_ok=True)
    for n in range(1, 1000):
        path = base if n == 1 else base.with_name(f"{base.name}-{n}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise FileExistsError(f"no free run folder name next to {base}")


# ------------------------------------------------------------------------------------------ lock
class RunLock:
    """An exclusive ``flock`` on ``<run>/.lock`` for the life of a run.

    The file records who holds it (pid, host, start time). The kernel drops the lock when its
    process dies, however it dies, so a lock file whose lock can be taken is stale by
    construction: its previous holder is gone. (flock over NFS depends on the server; keep run
    folders on a local disk or a file system with working locks.)
    """

    def __init__(self, run_dir):
        self.path = pathlib.Path(run_dir) / ".lock"
        self._fd: int | None = None
        self.stale: dict | None = None
        """The record of a stale lock this one took over, if any."""

    @staticmethod
    def _read(fd) -> dict:
        os.lseek(fd, 0, os.SEEK_SET)
        raw = os.read(fd, 4096)
        try:
            rec = json.loads(raw.decode() or "{}")
        except (UnicodeDecodeError, json.JSONDecodeError):
            rec = {}
        return rec if isinstance(rec, dict) else {}

    @staticmethod
    def describe(rec: dict) -> str:
        return (f"pid {rec.get('pid', '?')} on {rec.get('host', '?')}, started "
                f"{rec.get('started', '?')}")

    def acquire(self) -> RunLock:
        """Take the lock or raise :class:`RunInUseError` naming its holder."""
        for _ in range(10):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                rec = self._read(fd)
                os.close(fd)
                raise RunInUseError(f"{self.path.parent} is in use by another training ({self.describe(rec)}); "
                                    "wait for it to end or stop it, or use another --run-dir") from None
            # the file may have been unlinked by its previous holder between our open and flock
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            rec = self._read(fd)
            self.stale = rec or None
            mine = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                               "started": time.strftime("%Y-%m-%d %H:%M:%S %z")}).encode()
            os.ftruncate(fd, 0)
            os.pwrite(fd, mine, 0)
            self._fd = fd
            return self
        raise RunInUseError(f"{self.path.parent}: could not take the run lock (it keeps changing hands)")

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass
        os.close(self._fd)
        self._fd = None


# ----------------------------------------------------------------------------------- checkpoints
def rng_state() -> dict:
    """torch, CUDA, numpy and Python generator states as tensors, ints and lists (weights-only safe)."""
    import torch

    _, keys, pos, has_gauss, cached = np.random.get_state()
    version, internal, gauss_next = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "cuda": list(torch.cuda.get_rng_state_all()) if torch.cuda.is_available() else [],
        "numpy": {"keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)), "pos": int(pos),
                  "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "python": [int(version), [int(x) for x in internal], gauss_next],
    }


def restore_rng_state(rng: dict) -> None:
    """Set the generators back to :func:`rng_state`'s record (missing parts are left alone)."""
    import torch

    if rng.get("torch") is not None:
        torch.set_rng_state(rng["torch"])
    if rng.get("cuda") and torch.cuda.is_available() and len(rng["cuda"]) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(rng["cuda"])
    n = rng.get("numpy")
    if n:
        np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32), int(n["pos"]), int(n["has_gauss"]),
                             float(n["cached_gaussian"])))
    p = rng.get("python")
    if p:
        random.setstate((int(p[0]), tuple(int(x) for x in p[1]), p[2]))


def save_checkpoint(paths, *, alg: dict, iteration: int, config: dict, infos=None) -> None:
    """Write a format-2 checkpoint atomically to each of ``paths`` (e.g. model_<N>.pt and latest.pt)."""
    import torch

    data = {**alg, "iter": int(iteration), "infos": infos,
            "robotmover": {"format": CHECKPOINT_FORMAT, "iteration": int(iteration), "config": config,
                           "rng": rng_state()}}
    for path in paths:
        atomic_write(path, lambda f: torch.save(data, f))


def load_checkpoint(path) -> dict:
    """Read a robotmover checkpoint (a file, or a run folder for its latest.pt) without running any of it.

    Returns the in-memory view: ``alg`` (rsl-rl's model and optimizer state dicts), ``iteration``
    (the last finished one), ``config`` (the TrainConfig as a dict), ``rng``, ``infos``, ``path``.

    Raises:
        CheckpointError: missing, truncated, of another format, or holding anything but tensors and
            plain data (refused before it runs: a crafted file cannot execute code).
    """
    import torch

    path = pathlib.Path(path)
    if path.is_dir():
        path = Run(path).latest
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        with torch.serialization.safe_globals(list(SAFE_GLOBALS)):
            raw = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(e))
        if found or "Weights only load failed" in str(e) and "Unsupported" in str(e):
            what = found.group(1) if found else "a Python object"
            raise CheckpointError(f"checkpoint {path} was refused: it names {what}, and checkpoints may hold only "
                                  "tensors and plain data (robotmover never runs code from a file; format-1 "
                                  "checkpoints, with numpy state inside, are refused too)") from None
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable: {_first_line(e)}") from None
    except Exception as e:  # torch raises several types for truncated / foreign files
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable: {type(e).__name__}: "
                              f"{_first_line(e)}") from None
    extras = raw.get("robotmover") if isinstance(raw, dict) else None
    if not isinstance(extras, dict) or extras.get("format") != CHECKPOINT_FORMAT or "actor_state_dict" not in raw:
        raise CheckpointError(f"{path} is not a robotmover checkpoint (format {CHECKPOINT_FORMAT})")
    it = extras.get("iteration")
    if not isinstance(it, int) or it < 0 or not isinstance(extras.get("config"), dict):
        raise CheckpointError(f"{path}: robotmover.iteration or robotmover.config is missing or malformed")
    config_from_dict(extras["config"], where=f"{path} (robotmover.config)")  # fails naming the field
    alg = {k: v for k, v in raw.items() if k not in ("iter", "infos", "robotmover")}
    return {"format": CHECKPOINT_FORMAT, "iteration": it, "config": extras["config"], "rng": extras.get("rng") or {},
            "alg": alg, "infos": raw.get("infos"), "path": path, "slim": bool(extras.get("slim"))}


def slim_checkpoint(src, dst) -> pathlib.Path:
    """Write ``src``'s checkpoint without what only training needs (the optimizer, the critic, the RNG
    states): the actor with its observation normalizer, the config and the iteration, all that
    ``robotmover eval``, ``play`` and ``export`` read (about a sixth of the size). It cannot resume.

    Raises:
        CheckpointError: ``src`` is not a readable robotmover checkpoint.
    """
    import torch

    data = load_checkpoint(src)
    path = pathlib.Path(dst)
    path.parent.mkdir(parents=True, exist_ok=True)
    slim = {"actor_state_dict": data["alg"]["actor_state_dict"], "iter": data["iteration"], "infos": data["infos"],
            "robotmover": {"format": CHECKPOINT_FORMAT, "iteration": data["iteration"], "config": data["config"],
                           "slim": True}}
    atomic_write(path, lambda f: torch.save(slim, f))
    return path


def _first_line(e: BaseException) -> str:
    return (str(e).strip().splitlines() or [type(e).__name__])[0]


def load_resume_checkpoint(run: Run, log=print, checkpoint: str | None = None) -> dict:
    """The checkpoint to resume ``run`` from: ``checkpoint`` (a file name in the run's checkpoints/,
    e.g. ``model_200.pt``) when given, else latest.pt, or when that is unreadable the newest readable
    model_<N>.pt (said on ``log``).

    Raises:
        CheckpointError: no readable checkpoint at all, or ``checkpoint`` is not one of the run's.
    """
    if checkpoint is not None:
        path = run.checkpoints / pathlib.Path(checkpoint).name
        if pathlib.Path(checkpoint).name != str(checkpoint) and pathlib.Path(checkpoint).resolve() != path.resolve():
            raise CheckpointError(f"--checkpoint {checkpoint} is not in {run.checkpoints}: a run resumes from its own")
        return load_checkpoint(path)
    try:
        return load_checkpoint(run.latest)
    except CheckpointError as e:
        first = e
    for path in run.model_checkpoints():
        try:
            data = load_checkpoint(path)
        except CheckpointError as e:
            log(f"warning: {e}")
            continue
        log(f"warning: {first}; resuming from {path.name} (iteration {data['iteration'] + 1}) instead")
        return data
    if not run.has_checkpoint():
        raise CheckpointError(f"{run.dir} has no checkpoint to resume from (checkpoints/ is empty)")
    raise CheckpointError(f"{first}, and no model_<N>.pt in {run.checkpoints} is readable either")


def remove_failed_start(run: Run) -> None:
    """Delete a run folder that this process created and that never reached its first checkpoint."""
    shutil.rmtree(run.dir, ignore_errors=True)


# --------------------------------------------------------------------------- what checkpoints hold
def config_from_json(path) -> TrainConfig:
    """The TrainConfig of a run folder's config.json."""
    return Run(pathlib.Path(path).parent).read_config()


def env_config_of(checkpoint: dict | None, *, fallback=None, **changes):
    """The EnvConfig a checkpoint was trained with, with ``changes`` applied. Without a checkpoint (a
    scripted agent drives the env) it is ``fallback`` (default: ``EnvConfig()``) with the changes."""
    if checkpoint is None:
        from robotmover.config import EnvConfig

        cfg = fallback if fallback is not None else EnvConfig()
    else:
        cfg = config_from_dict(checkpoint["config"]).env
    return dataclasses.replace(cfg, **changes)


def actor_from_checkpoint(checkpoint: dict, obs, num_actions: int):
    """rsl-rl's actor (``MLPModel``) of ``checkpoint`` in eval mode, on ``obs``' device.

    ``obs`` is an example TensorDict with the ``policy`` and ``critic`` groups. Calling the actor on
    observations gives its deterministic action (the Gaussian's mean); no runner is built.
    """
    from rsl_rl.models import MLPModel

    cfg = config_from_dict(checkpoint["config"])
    rc = runner_config(cfg.ppo)
    actor_cfg = {k: v for k, v in rc["actor"].items() if k != "class_name"}
    actor = MLPModel(obs, rc["obs_groups"], "actor", num_actions, **actor_cfg)
    try:
        actor.load_state_dict(checkpoint["alg"]["actor_state_dict"])
    except RuntimeError as e:  # shapes of another network or observation layout
        raise CheckpointError(f"{checkpoint.get('path', 'checkpoint')}: its actor does not fit this policy layout: "
                              f"{_first_line(e)}") from None
    return actor.to(obs.device).eval()


def policy_for(env, checkpoint: dict | None = None, agent: str | None = None, *, seed: int = 0):
    """The controller that drives ``env``: the deterministic actor of a loaded ``checkpoint``
    (:func:`actor_from_checkpoint`), or the scripted agent named ``agent`` (``robotmover.agents``)."""
    if (checkpoint is None) == (agent is None):
        raise ValueError("policy_for needs a checkpoint or an agent (one of them)")
    if checkpoint is not None:
        return actor_from_checkpoint(checkpoint, env.get_observations(), env.num_actions)
    from robotmover.agents import make_agent

    return make_agent(agent, env, seed=seed)
