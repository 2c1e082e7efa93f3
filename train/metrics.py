"""The paper's six hardware metrics, in simulation: capability, robustness, controllability.

Every metric drives the policy (a checkpoint's actor or a scripted agent, :mod:`robotmover.agents`)
by constant or piecewise-constant object target velocities through ``MoveEnv.set_command``, from
the default contact pose (the object straight ahead, grasped at the reset reach; see
:func:`robotmover.commands.command_bank`), with each world's mass and friction drawn as in
training. A *trial* is one world's first episode. The definitions, thresholds and their reasons
are in ``docs/metrics.md``; in short:

- A trial **sustains** a command when its episode does not end for ``seconds`` (8 s: the object is
  not dropped, does not touch a robot body other than the gripper, does not tip, the robot does not
  fall, the state stays finite) *and* the object moves as asked: its mean velocity after the first
  ``settle`` seconds (2 s) is within ``tolerance`` (10 %) of the command, for the linear part
  |v - v_cmd| <= 0.1 |v_cmd| and for the yaw rate |w - w_cmd| <= 0.1 |w_cmd| (parts that are zero
  are not checked).
- **LIN-CAP / ANG-CAP**: the largest command ``(v, 0, 0)`` / ``(0, 0, w)`` sustained in at least 4 of
  5 trials: start at 0.5, step by +-0.05 until the outcome changes (:func:`capacity_search`).
- **DIV-ROB**: the share of 10 trials per diverse variant of the policy's category (the paper's
  seven objects) that sustain the medium command (0.3 m/s forward).
- **IC-ROB**: the share of 10 trials for each of 3 initial contact poses drawn near the default
  one that sustain the medium command.
- **STT-CON / MTT-CON**: the endpoint position [m] and heading [rad] error against the planned
  path (the command integrated from the start pose) of single-segment and multi-segment
  trajectories, over the trials that did not end early.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from robotmover.commands import Placement, Segment, planned_path, schedule
from robotmover.config import at_least, between, validate
from robotmover.errors import ConfigError

__all__ = [
    "DIVERSE_OBJECTS",
    "METRICS",
    "MTT_TRAJECTORIES",
    "Bench",
    "MetricsConfig",
    "STT_TRAJECTORIES",
    "capacity_search",
    "parse_metrics",
    "run_metrics",
    "sustained",
]

METRICS = ("LIN-CAP", "ANG-CAP", "DIV-ROB", "IC-ROB", "STT-CON", "MTT-CON")
"""The paper's six hardware metrics, in its order (capability, robustness, controllability)."""

DIVERSE_OBJECTS = {
    "chair": ("wood_chair", "heavy_chair", "thin_chair"),
    "table": ("coffee_table", "heavy_table"),
    "stick": ("standing_lamp", "standing_rack"),
}
"""The paper's diverse-object table (appendix), by the category whose policy moves them."""

STT_TRAJECTORIES = (
    ("straight", ((0.3, 0.0, 0.0), 1.0),),
    ("arc_left", ((0.3, 0.0, 0.3), 1.0),),
    ("arc_right", ((0.3, 0.0, -0.3), 1.0),),
    ("turn_in_place", ((0.0, 0.0, 0.4), 1.0),),
    ("sideways", ((0.0, 0.2, 0.0), 1.0),),
)
"""STT-CON's single trajectories: (name, (velocity, share of ``stt_seconds``))."""

MTT_TRAJECTORIES = (
    ("s_curve", ((0.3, 0.0, 0.3), 0.375), ((0.3, 0.0, -0.3), 0.375), ((0.3, 0.0, 0.0), 0.25)),
    ("go_turn_go", ((0.4, 0.0, 0.0), 0.375), ((0.0, 0.0, 0.4), 0.25), ((0.3, 0.0, 0.2), 0.375)),
    ("zigzag", ((0.3, 0.15, 0.0), 0.25), ((0.3, -0.15, 0.0), 0.25), ((0.3, 0.15, 0.0), 0.25),
     ((0.0, 0.0, -0.3), 0.25)),
)
"""MTT-CON's sequences of segments: (name, (velocity, share of ``mtt_seconds``), ...)."""


@dataclass(frozen=True, kw_only=True)
class MetricsConfig:
    """The protocol of the six metrics; the defaults are the paper's where it gives a number."""

    seconds: float = 8.0
    """How long a trial must last to sustain its command [s] (the paper's 8 s)."""
    settle: float = 2.0
    """Start-up left out of the tracking check [s]: the object starts at rest."""
    tolerance: float = 0.1
    """Largest relative error of the mean achieved velocity against the command. A robot whose speed
    saturates at v_max still passes levels up to v_max / (1 - tolerance) (1.11 v_max at 0.1)."""
    cap_start: float = 0.5
    """First level of LIN-CAP [m/s] and ANG-CAP [rad/s]."""
    cap_step: float = 0.05
    """Step between levels."""
    cap_max: float = 2.0
    """Highest level tried (the search stops there and says so)."""
    cap_trials: int = 5
    """Trials per level."""
    cap_need: int = 4
    """Trials of a level that must sustain it."""
    medium_speed: float = 0.3
    """DIV-ROB's and IC-ROB's "medium speed": the command (medium_speed, 0, 0) [m/s]."""
    div_trials: int = 10
    """DIV-ROB trials per object."""
    ic_poses: int = 3
    """IC-ROB's perturbed initial contact poses."""
    ic_trials: int = 10
    """IC-ROB trials per pose."""
    ic_lateral: float = 0.08
    """IC-ROB: largest lateral grasp offset [m] (robot frame, before the env retargets the grasp to the
    reach distance, which keeps about 2/3 of it); each pose draws a magnitude in [1/2, 1] of this."""
    ic_yaw: float = 0.15
    """IC-ROB: largest object yaw offset [rad]; each pose draws a magnitude in [1/2, 1] of this."""
    con_trials: int = 5
    """STT-CON / MTT-CON trials per trajectory."""
    stt_seconds: float = 5.0
    """Length of each STT-CON trajectory [s]."""
    mtt_seconds: float = 8.0
    """Length of each MTT-CON sequence [s]."""
    seed: int = 1000
    """Seed of the worlds' mass and friction draws and of the IC-ROB poses."""

    def __post_init__(self):
        pos = at_least(0.0, strict=True)
        validate(self, seconds=pos, settle=at_least(0.0), tolerance=pos, cap_start=pos, cap_step=pos, cap_max=pos,
                 cap_trials=at_least(1), cap_need=at_least(1), medium_speed=pos, div_trials=at_least(1),
                 ic_poses=at_least(1), ic_trials=at_least(1), ic_lateral=at_least(0.0),
                 ic_yaw=between(0.0, math.pi), con_trials=at_least(1), stt_seconds=pos, mtt_seconds=pos,
                 seed=between(0, 2**31 - 1))

    def check(self) -> MetricsConfig:
        """The relations between fields (after every ``--set`` is applied, so their order does not matter)."""
        if self.cap_need > self.cap_trials:
            raise ConfigError(f"MetricsConfig.cap_need ({self.cap_need}) must not exceed cap_trials ({self.cap_trials})")
        if self.settle >= self.seconds:
            raise ConfigError(f"MetricsConfig.settle ({self.settle} s) must be shorter than seconds ({self.seconds} s)")
        if self.cap_start > self.cap_max:
            raise ConfigError(f"MetricsConfig.cap_start ({self.cap_start}) must not exceed cap_max ({self.cap_max})")
        return self

    @property
    def horizon(self) -> float:
        """The longest trial of any metric [s]."""
        return max(self.seconds, self.stt_seconds, self.mtt_seconds)


def parse_metrics(text: str) -> list[str]:
    """Metric names from ``--metric``: ``all`` or comma-separated names (case and ``-``/``_`` ignored)."""
    wanted = [t.strip() for t in str(text).split(",") if t.strip()]
    if not wanted:
        raise ConfigError("--metric needs a metric name or 'all'")
    by_key = {m.replace("-", "").lower(): m for m in METRICS}
    out = []
    for w in wanted:
        if w.lower() == "all":
            return list(METRICS)
        key = w.replace("-", "").replace("_", "").lower()
        if key not in by_key:
            raise ConfigError(f"unknown metric {w!r}; choose one of {', '.join(METRICS)} or all")
        if by_key[key] not in out:
            out.append(by_key[key])
    return out


# ---------------------------------------------------------------------------------------- trials
def sustained(poses: np.ndarray, command, dt: float, *, settle: float, tolerance: float) -> tuple[bool, np.ndarray]:
    """Whether the object path ``poses`` [steps + 1, 3] (x, y, unwrapped heading) of a trial that lasted
    tracked the constant ``command`` (vx, vy, yaw rate): its mean velocity in the object-plane frame
    over the steps after ``settle`` is within ``tolerance`` of the command (linear part and yaw rate
    each, relative, where non-zero). Returns (ok, the mean achieved (vx, vy, yaw rate))."""
    c = np.asarray(command, dtype=np.float64)
    steps = len(poses) - 1
    k0 = min(int(round(settle / dt)), steps - 1)
    p = np.asarray(poses[k0:], dtype=np.float64)
    d = p[1:, :2] - p[:-1, :2]
    mid = 0.5 * (p[:-1, 2] + p[1:, 2])  # a step's chord points along its mid-step heading
    cs, sn = np.cos(mid), np.sin(mid)
    local = np.stack([cs * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + cs * d[:, 1]], axis=1)
    span = (steps - k0) * dt
    achieved = np.array([*(local.sum(axis=0) / span), (p[-1, 2] - p[0, 2]) / span])
    ok = bool(np.all(np.isfinite(achieved)))
    lin = np.linalg.norm(c[:2])
    if lin > 0.0:
        ok &= bool(np.linalg.norm(achieved[:2] - c[:2]) <= tolerance * lin)
    if c[2] != 0.0:
        ok &= bool(abs(achieved[2] - c[2]) <= tolerance * abs(c[2]))
    return ok, achieved


@dataclass(frozen=True)
class Trial:
    """One world's episode: a start placement (index into the bench's placements) and a command per step."""

    placement: int
    commands: np.ndarray


@dataclass
class Outcome:
    """What became of a trial."""

    completed: bool
    """The episode lasted the whole trial."""
    ended_by: list[str]
    """Why it ended early (termination reasons), empty if it lasted."""
    seconds: float
    """How long it lasted [s]."""
    poses: np.ndarray
    """Object (x, y, unwrapped heading) at every step it lived, [steps lived + 1, 3]."""
    max_tilt: float
    """Largest object tilt [rad]."""
    start_body_q: np.ndarray
    """Every body's pose at the start, [bodies, 7]."""


class Bench:
    """One action source (checkpoint or scripted agent) and the envs its trials run in.

    An env is built per (object, placements) on first use, with ``worlds`` worlds and the time
    limit of ``horizon`` seconds; trials run in waves of ``worlds``. The source's object sets the
    category; ``object_name`` may pick another object of that category (a checkpoint refuses an
    object of another category). ``env_changes`` (e.g. ``device``) apply to every env.
    """

    def __init__(self, *, checkpoint=None, agent: str | None = None, object_name: str | None = None,
                 mode: str | None = None, worlds: int = 10, horizon: float = 8.0, seed: int = 1000,
                 device: str | None = None, env_overrides=()):
        from robotmover.agents import AGENTS
        from robotmover.config import EnvConfig, override
        from robotmover.scenes.objects import get_object

        from .checkpoint import env_config_of, load_checkpoint

        if (checkpoint is None) == (agent is None):
            raise ValueError("metrics need a checkpoint or an agent (one of them)")
        if worlds < 1:
            raise ConfigError(f"--worlds must be at least 1, got {worlds}")
        self.data = load_checkpoint(checkpoint) if checkpoint is not None else None
        if self.data is not None:
            if mode is not None or env_overrides:
                raise ConfigError("--mode and --set env.* go with --agent; a checkpoint runs in its own configuration")
            base = env_config_of(self.data)
            trained = get_object(base.object)
            if object_name is not None:
                spec = get_object(object_name)
                if spec.category != trained.category:
                    raise ConfigError(f"checkpoint {checkpoint} was trained on {trained.name!r} ({trained.category} "
                                      f"category); --object {object_name!r} is a {spec.category}: pick an object "
                                      f"of the {trained.category} category or a checkpoint trained on "
                                      f"{spec.category}s")
                base = dataclasses.replace(base, object=object_name)
            self.method = base.method
            self.source = {"checkpoint": str(checkpoint), "iteration": int(self.data["iteration"])}
        else:
            if agent not in AGENTS:
                raise ConfigError(f"unknown agent {agent!r}; choose one of {', '.join(AGENTS)}")
            base = override(EnvConfig(object=object_name or "chair", mode=mode or "sd"), list(env_overrides))
            self.method = agent
            self.source = {"agent": agent}
        if device is not None:
            base = dataclasses.replace(base, device=device)
        self.base = dataclasses.replace(base, seed=int(seed))
        self.agent = agent
        self.object = base.object
        self.category = get_object(base.object).category
        self.worlds = int(worlds)
        self.horizon = float(horizon)
        self._envs: dict = {}

    def env(self, object_name: str, placements: tuple[Placement, ...]):
        """The env (and its policy) for trials on ``object_name`` from ``placements``."""
        key = (object_name, placements)
        if key not in self._envs:
            from robotmover.commands import command_env

            env = command_env(self.base, seconds=self.horizon, num_envs=self.worlds, placements=placements,
                              object=object_name)
            self._envs[key] = (env, self._policy(env))
        return self._envs[key]

    def _policy(self, env):
        from .checkpoint import policy_for

        return policy_for(env, self.data, self.agent, seed=self.base.seed)

    @property
    def device(self) -> str:
        env = next(iter(self._envs.values()))[0] if self._envs else None
        return env.wp_device if env is not None else str(self.base.device or "default")

    def run(self, object_name: str, placements: tuple[Placement, ...], trials: list[Trial]) -> list[Outcome]:
        """Run ``trials`` (in waves of ``worlds``) and say how each went."""
        from robotmover.commands import drive, reason_names

        env, policy = self.env(object_name, placements)
        W = env.num_envs
        out: list[Outcome] = []
        for first in range(0, len(trials), W):
            wave = trials[first:first + W]
            steps = max(len(t.commands) for t in wave)
            cmds = np.zeros((steps, W, 3))
            clips = np.zeros(W, dtype=np.int64)
            for w in range(W):  # spare worlds repeat the wave's first trial and are not read
                t = wave[w] if w < len(wave) else wave[0]
                cmds[:len(t.commands), w] = t.commands
                clips[w] = t.placement
            result = drive(env, policy, steps, lambda k, p: cmds[k], clips=clips)
            for w, t in enumerate(wave):
                n = len(t.commands)
                lived = int(min(result.alive_steps[w], n))
                ok = lived >= n
                out.append(Outcome(completed=ok, ended_by=[] if ok else reason_names(int(result.reason[w])),
                                   seconds=lived * env.dt, poses=result.poses[:lived + 1, w].copy(),
                                   max_tilt=float(result.max_tilt[w]), start_body_q=result.start_body_q[w]))
        return out

    def close(self):
        for env, _ in self._envs.values():
            env.close()
        self._envs.clear()


def _ended_by(outcomes) -> dict[str, int]:
    counts: dict[str, int] = {}
    for o in outcomes:
        for r in o.ended_by:
            counts[r] = counts.get(r, 0) + 1
    return counts


DEFAULT_PLACEMENT = (Placement("default"),)


# ------------------------------------------------------------------------------------ capability
def _level(start: float, step: float, k: int) -> float:
    return round(start + k * step, 6)


def capacity_search(run_levels, *, start: float, step: float, max_level: float, need: int, batch: int = 1):
    """The paper's search for the largest sustained level: start at ``start``; while a level succeeds
    step up by ``step`` (to ``max_level``), else step down (to ``step``) until one succeeds.

    ``run_levels(levels)`` runs the trials of several levels at once and returns, per level, the
    number of trials that sustained it (or a dict with ``successes``); a level succeeds with at least
    ``need``. Up to ``batch`` levels are run per call: the next ones the search may need, so a wave of
    worlds is used fully; the visited sequence and the result are those of the one-at-a-time search.

    Returns ``(value, visited, capped)``: the largest successful level (0.0 if even ``step`` fails),
    the visited levels in order as ``(level, result)`` pairs, and whether the search stopped at
    ``max_level`` still succeeding. Speculation costs at most ``batch - 1`` levels in the first call
    (it does not know the direction yet) and ``batch - 1`` in the last.
    """
    if batch < 1:
        raise ValueError(f"batch must be at least 1, got {batch}")
    ups = list(range(1, int(math.floor((max_level - start) / step + 1e-6)) + 1))
    downs = [-k for k in range(1, int(math.floor((start - step) / step + 1e-6)) + 1)]
    results: dict[int, object] = {}

    def successes(r) -> int:
        return int(r["successes"] if isinstance(r, dict) else r)

    def get(k: int, ahead: list[int]):
        if k not in results:
            wave = [k] + [j for j in ahead if j not in results and j != k][:batch - 1]
            got = run_levels([_level(start, step, j) for j in wave])
            if len(got) != len(wave):
                raise RuntimeError(f"run_levels returned {len(got)} results for {len(wave)} levels")
            results.update(zip(wave, got))
        return results[k]

    interleaved = [j for pair in zip(ups, downs) for j in pair] + ups[len(downs):] + downs[len(ups):]
    first = get(0, interleaved)
    visited = [(_level(start, step, 0), first)]
    ok = successes(first) >= need
    best = _level(start, step, 0) if ok else 0.0
    walk = ups if ok else downs
    capped = ok and not ups
    for i, k in enumerate(walk):
        r = get(k, walk[i + 1:])
        visited.append((_level(start, step, k), r))
        if ok:  # going up: stop at the first failure
            if successes(r) < need:
                break
            best = _level(start, step, k)
            capped = i == len(walk) - 1
        elif successes(r) >= need:  # going down: stop at the first success
            best = _level(start, step, k)
            break
    return best, visited, capped


def _capacity(bench: Bench, cfg: MetricsConfig, name: str) -> dict:
    angular = name == "ANG-CAP"
    dt = bench.base.control_dt

    def command(level):
        return (0.0, 0.0, level) if angular else (level, 0.0, 0.0)

    def run_levels(levels):
        trials = [Trial(0, schedule([Segment(command(v), cfg.seconds)], dt)) for v in levels
                  for _ in range(cfg.cap_trials)]
        outs = bench.run(bench.object, DEFAULT_PLACEMENT, trials)
        rows = []
        for i, v in enumerate(levels):
            group = outs[i * cfg.cap_trials:(i + 1) * cfg.cap_trials]
            checks = [sustained(o.poses, command(v), dt, settle=cfg.settle, tolerance=cfg.tolerance) if o.completed
                      else (False, None) for o in group]
            achieved = [c[1][2 if angular else 0] for c in checks if c[1] is not None]
            rows.append({"level": v, "trials": len(group), "successes": sum(ok for ok, _ in checks),
                         "lasted": sum(o.completed for o in group), "ended_by": _ended_by(group),
                         "achieved_mean": float(np.mean(achieved)) if achieved else None})
        return rows

    batch = max(1, bench.worlds // cfg.cap_trials)
    value, visited, capped = capacity_search(run_levels, start=cfg.cap_start, step=cfg.cap_step, max_level=cfg.cap_max,
                                             need=cfg.cap_need, batch=batch)
    levels = [dict(r, sustained=r["successes"] >= cfg.cap_need) for _, r in visited]
    return {"value": value, "unit": "rad/s" if angular else "m/s", "capped": capped,
            "command": "(0, 0, w)" if angular else "(v, 0, 0)", "start": cfg.cap_start, "step": cfg.cap_step,
            "trials_per_level": cfg.cap_trials, "need": cfg.cap_need, "seconds": cfg.seconds, "levels": levels}


# ------------------------------------------------------------------------------------ robustness
def _success_rows(outs, command, dt, cfg):
    """Trials, successes, how many lasted and why the others ended, and ``achieved_mean``: the mean over the
    trials that lasted of the object's mean (vx, vy, yaw rate) after the settle (``sustained``'s measure),
    which tells a trial that lasted but missed the speed by how much (None when none lasted)."""
    judged = [sustained(o.poses, command, dt, settle=cfg.settle, tolerance=cfg.tolerance) if o.completed else None
              for o in outs]
    ok = [j is not None and j[0] for j in judged]
    achieved = [j[1] for j in judged if j is not None]
    mean = [round(float(v), 4) for v in np.mean(achieved, axis=0)] if achieved else None
    return {"trials": len(outs), "successes": int(sum(ok)), "lasted": int(sum(o.completed for o in outs)),
            "ended_by": _ended_by(outs), "achieved_mean": mean}


def _div_rob(bench: Bench, cfg: MetricsConfig) -> dict:
    dt = bench.base.control_dt
    objects = DIVERSE_OBJECTS[bench.category]  # run_metrics refused other categories before any work
    command = (cfg.medium_speed, 0.0, 0.0)
    trials = [Trial(0, schedule([Segment(command, cfg.seconds)], dt)) for _ in range(cfg.div_trials)]
    rows = []
    for name in objects:
        rows.append({"object": name, **_success_rows(bench.run(name, DEFAULT_PLACEMENT, trials), command, dt, cfg)})
    total = sum(r["trials"] for r in rows)
    return {"value": sum(r["successes"] for r in rows) / total, "unit": "success rate", "command": list(command),
            "seconds": cfg.seconds, "trials_per_object": cfg.div_trials, "objects": rows}


def ic_placements(cfg: MetricsConfig) -> tuple[Placement, ...]:
    """The default placement and IC-ROB's ``ic_poses`` perturbed ones (seeded by ``cfg.seed``): each
    offset has a magnitude drawn in [1/2, 1] of its range and a random sign, so that no pose is close
    to the default by chance."""
    rng = np.random.default_rng(cfg.seed)
    draws = rng.uniform(0.5, 1.0, size=(cfg.ic_poses, 2)) * rng.choice([-1.0, 1.0], size=(cfg.ic_poses, 2))
    return DEFAULT_PLACEMENT + tuple(Placement(f"ic{i + 1}", lateral=round(float(d[0] * cfg.ic_lateral), 4),
                                               yaw=round(float(d[1] * cfg.ic_yaw), 4)) for i, d in enumerate(draws))


def _contact_offset(env, body_q: np.ndarray, ref_q: np.ndarray) -> dict:
    """How the gripper's start pose in the base frame differs from the default one: position offset
    (x, y, z) [m] and the angle of the relative rotation [rad]."""
    from scipy.spatial.transform import Rotation

    rb, gb = env.index.robot.root_body, env.index.robot.gripper_body

    def local(q):
        base = Rotation.from_quat(q[rb, 3:])
        return base.apply(q[gb, :3] - q[rb, :3], inverse=True), base.inv() * Rotation.from_quat(q[gb, 3:])

    (p, r), (p0, r0) = local(body_q), local(ref_q)
    angle = float((r0.inv() * r).magnitude())
    return {"x_m": round(float(p[0] - p0[0]), 4), "y_m": round(float(p[1] - p0[1]), 4),
            "z_m": round(float(p[2] - p0[2]), 4), "rotation_rad": round(angle, 4)}


def _ic_rob(bench: Bench, cfg: MetricsConfig) -> dict:
    dt = bench.base.control_dt
    placements = ic_placements(cfg)
    command = (cfg.medium_speed, 0.0, 0.0)
    cmds = schedule([Segment(command, cfg.seconds)], dt)
    # one default trial to measure the default contact pose, then ic_trials per perturbed pose
    trials = [Trial(0, cmds)] + [Trial(k, cmds) for k in range(1, len(placements)) for _ in range(cfg.ic_trials)]
    outs = bench.run(bench.object, placements, trials)
    env, _ = bench.env(bench.object, placements)
    rows = []
    for k, p in enumerate(placements[1:]):
        group = outs[1 + k * cfg.ic_trials:1 + (k + 1) * cfg.ic_trials]
        rows.append({"pose": p.name, "lateral_m": p.lateral, "yaw_rad": p.yaw,
                     "gripper_offset": _contact_offset(env, group[0].start_body_q, outs[0].start_body_q),
                     **_success_rows(group, command, dt, cfg)})
    total = sum(r["trials"] for r in rows)
    return {"value": sum(r["successes"] for r in rows) / total, "unit": "success rate", "command": list(command),
            "seconds": cfg.seconds, "trials_per_pose": cfg.ic_trials, "lateral_range_m": cfg.ic_lateral,
            "yaw_range_rad": cfg.ic_yaw, "default_lasted": outs[0].completed, "poses": rows}


# ------------------------------------------------------------------------------- controllability
def _segments(spec, seconds: float) -> list[Segment]:
    return [Segment(tuple(v), share * seconds) for v, share in spec]


def _controllability(bench: Bench, cfg: MetricsConfig, name: str) -> dict:
    dt = bench.base.control_dt
    single = name == "STT-CON"
    table, seconds = (STT_TRAJECTORIES, cfg.stt_seconds) if single else (MTT_TRAJECTORIES, cfg.mtt_seconds)
    plans = [(traj[0], _segments(traj[1:], seconds)) for traj in table]
    trials = [Trial(0, schedule(segs, dt)) for _, segs in plans for _ in range(cfg.con_trials)]
    outs = bench.run(bench.object, DEFAULT_PLACEMENT, trials)
    rows, pos_all, yaw_all = [], [], []
    for i, (traj, segs) in enumerate(plans):
        group = outs[i * cfg.con_trials:(i + 1) * cfg.con_trials]
        pos, yaw = [], []
        for o, t in zip(group, trials[i * cfg.con_trials:(i + 1) * cfg.con_trials]):
            if not o.completed:
                continue
            end = planned_path(t.commands, o.poses[0], dt)[-1]
            pos.append(float(np.linalg.norm(o.poses[-1, :2] - end[:2])))
            yaw.append(float(abs((o.poses[-1, 2] - end[2] + math.pi) % (2 * math.pi) - math.pi)))
        pos_all += pos
        yaw_all += yaw
        rows.append({"trajectory": traj, "segments": [{"velocity": list(s.velocity), "seconds": s.seconds} for s in segs],
                     "trials": len(group), "completed": len(pos), "ended_by": _ended_by(group),
                     "position_error_m": pos, "heading_error_rad": yaw,
                     "position_error_mean_m": float(np.mean(pos)) if pos else None,
                     "heading_error_mean_rad": float(np.mean(yaw)) if yaw else None})
    return {"value": float(np.mean(pos_all)) if pos_all else None, "unit": "m",
            "heading_error_rad": float(np.mean(yaw_all)) if yaw_all else None,
            "completed": len(pos_all), "trials": len(outs), "seconds": seconds,
            "trials_per_trajectory": cfg.con_trials, "trajectories": rows}


_RUNNERS = {
    "LIN-CAP": lambda b, c: _capacity(b, c, "LIN-CAP"),
    "ANG-CAP": lambda b, c: _capacity(b, c, "ANG-CAP"),
    "DIV-ROB": _div_rob,
    "IC-ROB": _ic_rob,
    "STT-CON": lambda b, c: _controllability(b, c, "STT-CON"),
    "MTT-CON": lambda b, c: _controllability(b, c, "MTT-CON"),
}


def run_metrics(metrics, *, checkpoint=None, agent: str | None = None, object_name: str | None = None,
                mode: str | None = None, config: MetricsConfig | None = None, worlds: int = 10,
                device: str | None = None, env_overrides=(), log=print) -> dict:
    """Run the named ``metrics`` (see :data:`METRICS`) for a checkpoint or a scripted agent.

    Returns the JSON-ready summary: the source, object, category, mode, device, the protocol
    (:class:`MetricsConfig` as a dict) and, per metric, its ``value`` (and ``unit``) with the
    details it was computed from (levels visited, per-object or per-pose successes, per-trajectory
    errors) and the wall time it took.
    """
    cfg = (config or MetricsConfig()).check()
    names = parse_metrics(",".join(metrics)) if not isinstance(metrics, str) else parse_metrics(metrics)
    say = log or (lambda line: None)
    bench = Bench(checkpoint=checkpoint, agent=agent, object_name=object_name, mode=mode, worlds=worlds,
                  horizon=cfg.horizon, seed=cfg.seed, device=device, env_overrides=env_overrides)
    if "DIV-ROB" in names and bench.category not in DIVERSE_OBJECTS:
        raise ConfigError(f"DIV-ROB has no diverse objects for the {bench.category} category "
                          f"(it has: {', '.join(DIVERSE_OBJECTS)})")
    results = {}
    try:
        for name in names:
            started = time.time()
            say(f"{name} ...")
            results[name] = _RUNNERS[name](bench, cfg)
            results[name]["wall_s"] = round(time.time() - started, 1)
            say(f"{name}: {format_value(name, results[name])} ({results[name]['wall_s']} s)")
        device_name = bench.device
    finally:
        bench.close()
    return {"method": bench.method, **bench.source, "object": bench.object, "category": bench.category,
            "mode": bench.base.mode, "device": device_name, "worlds": bench.worlds,
            "protocol": dataclasses.asdict(cfg), "metrics": results}


def format_value(name: str, result: dict) -> str:
    """A metric's value as the table shows it (e.g. ``0.65 m/s``, ``80 %``, ``0.12 m / 0.20 rad``)."""
    v = result.get("value")
    if name.endswith("CAP"):
        return f"{v:.2f} {result['unit']}" + (" (capped)" if result.get("capped") else "")
    if name.endswith("ROB"):
        return f"{100 * v:.0f} %"
    if v is None:
        return f"n/a (no trial of {result['trials']} lasted)"
    return f"{v:.3f} m / {result['heading_error_rad']:.3f} rad ({result['completed']}/{result['trials']} lasted)"


def metrics_table(summaries: list[dict]) -> str:
    """A markdown table: one row per metric, one column per summary, headed by its method; where a method
    heads more than one column, each checkpoint's column adds its run folder's name so they can be told apart."""
    from .cli_common import run_dir_of

    methods = [s.get("method", "?") for s in summaries]
    heads = [f"{m} ({run_dir_of(s['checkpoint']).name})" if methods.count(m) > 1 and s.get("checkpoint") else m
             for m, s in zip(methods, summaries)]
    names = [m for m in METRICS if any(m in s["metrics"] for s in summaries)]
    lines = ["| metric | " + " | ".join(heads) + " |", "|---|" + "---:|" * len(heads)]
    for m in names:
        cells = [format_value(m, s["metrics"][m]) if m in s["metrics"] else "-" for s in summaries]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
