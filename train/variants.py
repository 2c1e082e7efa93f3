"""What tells compared runs of one method apart: their set-up variants (``robotmover compare``).

``robotmover compare`` draws one bar per method and (object, mode), the mean over its runs. Runs of
one method that were trained differently (another ``--set``: the contact gate on the RL baseline, a
smaller entropy bonus, another action scale) are not seeds of one set-up, and averaging them into one
bar would hide the difference the comparison is about. :func:`run_variants` finds, among the runs of
each (object, mode, method), the settings whose values differ between them: the training config
(``config.json`` in the run folder, flattened to dotted keys; the seed and the run's own bookkeeping
left out) and the evaluation's own overrides (``eval --set``, the summary's ``env_overrides``). Runs
that agree on every one of those are seeds of one variant; each variant gets its own bar, labelled by
its values of the differing settings.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib

__all__ = ["BUDGET_TOLERANCE", "IGNORED_KEYS", "budget_labels", "budget_note", "run_variants", "training_budget",
           "variant_label"]

IGNORED_KEYS = frozenset({
    "env.seed",  # what tells seeds of one set-up apart
    "run_dir", "logger", "wandb_project",  # where and how the run logs
    "eval_clips", "rollout_seconds", "nan_reset_share_max",  # the training-end evaluation, its rollout, a guard
    "best_eval_interval", "best_eval_clips", "best_eval_seeds", "best_eval_demos", "best_eval_seconds",
    "iterations",  # a cap on the budget, like --max-minutes: the budget is read from progress.csv instead
})
"""Config keys that differ between seeds of one set-up, or say where a run logs and how it picks and
checks checkpoints (the quick evaluations behind ``best.pt``), not what its policy learns from. The
iteration cap is one of them: nothing in training reads it but the stop, so a run capped at 500
iterations and one stopped by ``--max-minutes`` at 509 are seeds of one set-up, and what each trained
(wall time, env-steps) is compared by the budget clustering below, not by the cap."""

BUDGET_TOLERANCE = 1.1
"""Runs of one method whose training wall times and environment steps both differ by more than this factor
are trained at different budgets (``--max-minutes`` is not in ``config.json``: the budget is read from
``progress.csv``)."""


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _config_of(run_dir: pathlib.Path) -> dict | None:
    """The run's training config as dotted keys, or None without a ``config.json`` (an ``eval --agent``
    folder, a hand-made summary). Read as a checkpoint's is (:meth:`Run.read_config`): a config written
    before a setting existed gets that setting's default, the set-up it was trained with, so older runs
    are not told apart from newer ones by keys they could not have had; a bad file is named."""
    from .checkpoint import Run

    run = Run(pathlib.Path(run_dir))
    if not run.config_path.is_file():
        return None
    flat = _flatten(dataclasses.asdict(run.read_config()))
    return {k: v for k, v in flat.items() if k not in IGNORED_KEYS}


def _fmt(v) -> str:
    if isinstance(v, (list, tuple)):
        return ",".join(_fmt(x) for x in v)
    return str(v)


def _short(key: str) -> str:
    return key[4:] if key.startswith("env.") else key


def variant_label(parts: dict) -> str:
    """``{"reward.gate_baselines": True}`` -> ``"reward.gate_baselines=True"`` (``""`` for no parts)."""
    return ", ".join(f"{k}={v}" for k, v in parts.items())


def run_variants(runs: dict) -> dict[str, str]:
    """``{run_dir: summary}`` -> ``{run_dir: label}``: the settings that tell the run apart from the other
    runs of its (object, mode, method), as ``key=value`` text; ``""`` where every run of the group agrees
    (seeds of one set-up). A run without ``config.json`` among runs that have one is labelled
    ``config.json=absent`` (its set-up is unknown, so it is not taken for a seed of theirs)."""
    entries = []
    for d, s in runs.items():
        cfg = _config_of(pathlib.Path(d))
        over = tuple(str(x) for x in (s.get("env_overrides") or ()))
        entries.append((d, (s["object"], s["mode"], s["method"]), cfg, over))
    labels = {}
    for group in {g for _, g, _, _ in entries}:
        members = [e for e in entries if e[1] == group]
        known = [e[2] for e in members if e[2] is not None]
        keys = sorted(known[0]) if known else []  # read_config fills every field: each known config has them all
        differ = [k for k in keys if len({json.dumps(c[k], sort_keys=True) for c in known}) > 1]
        mixed_cfg = len(known) not in (0, len(members))
        mixed_eval = len({e[3] for e in members}) > 1
        for d, _, cfg, over in members:
            parts = {}
            if cfg is None and mixed_cfg:
                parts["config.json"] = "absent"
            elif cfg is not None:
                parts.update({_short(k): _fmt(cfg[k]) for k in differ})
            if mixed_eval:
                parts["eval --set"] = " ".join(over) if over else "none"
            labels[d] = variant_label(parts)
    return labels


def training_budget(run_dir, rows: list[dict] | None = None) -> tuple[float, float] | None:
    """(wall minutes, environment steps) of a run's training, from the last row of its ``progress.csv``
    (cumulative over resumed calls; ``rows``: those rows, already read); ``None`` for a folder without one
    (an ``eval --agent`` folder) or without a ``wall_s`` column; the steps are NaN where the file lacks the
    columns they come from."""
    from .checkpoint import Run
    from .plots import _env_steps

    if rows is None:
        run = Run(pathlib.Path(run_dir))
        rows = run.read_progress() if run.progress.is_file() else []
    if not rows or "wall_s" not in rows[-1]:
        return None
    try:
        steps = float(_env_steps(rows)[-1])
    except KeyError:
        steps = float("nan")
    return float(rows[-1]["wall_s"]) / 60.0, steps


def _same_budget(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Two runs' ``training_budget`` agree: their wall minutes within :data:`BUDGET_TOLERANCE` (one
    ``--max-minutes`` on machines of other throughput), or their environment steps where both are known
    (one sample budget on a faster card)."""
    (ma, sa), (mb, sb) = a, b
    if max(ma, mb) <= min(ma, mb) * BUDGET_TOLERANCE:
        return True
    return math.isfinite(sa) and math.isfinite(sb) and max(sa, sb) <= min(sa, sb) * BUDGET_TOLERANCE


def _budget_clusters(members: list, budgets: dict) -> list[list]:
    """The runs (with a budget) in groups that share one: a run joins every group it shares a budget with
    any member of (single linkage), in the order of their wall minutes."""
    clusters: list[list] = []
    for d in sorted(members, key=lambda d: (budgets[d][0], d)):
        joined = [c for c in clusters if any(_same_budget(budgets[d], budgets[e]) for e in c)]
        merged = [x for c in joined for x in c] + [d]
        clusters = [c for c in clusters if c not in joined] + [merged]
    return sorted(clusters, key=lambda c: min(budgets[d][0] for d in c))


def _range(values: list[float], fmt: str) -> str:
    lo, hi = fmt.format(min(values)), fmt.format(max(values))
    return lo if lo == hi else f"{lo}-{hi}"


def budget_range(budgets: list) -> str:
    """'8.0 min, 48.8-55.3 M' for a group of runs' :func:`training_budget` values; '-' where none is known (no
    progress.csv), and how many are unknown where only some are."""
    known = [b for b in budgets if b is not None]
    if not known:
        return "-"
    steps = [b[1] / 1e6 for b in known if math.isfinite(b[1])]
    text = _range([b[0] for b in known], "{:.1f}") + " min, " + (_range(steps, "{:.1f}") + " M" if steps else "? M")
    return text + (f" ({len(budgets) - len(known)} without progress.csv)" if len(known) < len(budgets) else "")


def budget_labels(runs: dict, budgets: dict) -> dict[str, str]:
    """``{run_dir: summary}``, ``{run_dir: training_budget or None}`` -> ``{run_dir: label}``: where the runs of
    one (object, mode, method) trained at other budgets (a 3.5- and an 8-minute run of one set-up are not
    seeds of it), each run is labelled by its budget group (``"trained 8.0-8.6 min, 48.4-52.1 M"``;
    ``"trained ?"`` without a progress.csv); ``""`` where the group trained at one budget. Two runs share
    a budget when their wall minutes or their environment steps are within :data:`BUDGET_TOLERANCE`
    (``_same_budget``): the same ``--max-minutes`` on a slower machine, or the same samples on a faster
    card, are seeds of one bar."""
    labels = {d: "" for d in runs}
    groups: dict = {}
    for d, s in runs.items():
        groups.setdefault((s["object"], s["mode"], s["method"]), []).append(d)
    for members in groups.values():
        clusters = _budget_clusters([d for d in members if budgets.get(d) is not None], budgets)
        untimed = [d for d in members if budgets.get(d) is None]
        if len(clusters) + bool(untimed) <= 1:
            continue
        for c in clusters:
            label = f"trained {_range([budgets[d][0] for d in c], '{:.1f}')} min"
            steps = [budgets[d][1] / 1e6 for d in c]
            if all(math.isfinite(x) for x in steps):
                label += f", {_range(steps, '{:.1f}')} M"
            for d in c:
                labels[d] = label
        for d in untimed:
            labels[d] = "trained ?"
    return labels


def budget_note(runs: dict, budgets: dict) -> list[str]:
    """One line per (object, mode) plot whose bars are not at one budget (its runs fall in more than one
    group of ``_budget_clusters``), or whose runs share one while their wall times are more than
    :data:`BUDGET_TOLERANCE` apart (linked by their environment steps: other cards), naming the ranges."""
    notes = []
    plots: dict = {}
    for d, s in runs.items():
        if budgets.get(d) is not None:
            plots.setdefault((s["object"], s["mode"]), []).append(d)
    for (o, m), members in sorted(plots.items()):
        minutes = [budgets[d][0] for d in members]
        steps = [budgets[d][1] for d in members]
        wall = f"{min(minutes):.1f} to {max(minutes):.1f} minutes of wall time"
        sam = (f"{min(steps) / 1e6:.1f} to {max(steps) / 1e6:.1f} M env-steps and "
               if all(math.isfinite(x) for x in steps) else "")
        if len(_budget_clusters(members, budgets)) > 1:
            notes.append(f"note: the {o} {m} runs trained for {sam}{wall} (progress.csv): its bars are not at "
                         "one budget")
        elif max(minutes) > min(minutes) * BUDGET_TOLERANCE:
            notes.append(f"note: the {o} {m} runs trained for {sam}{wall} (progress.csv): one budget by their "
                         "env-steps, other wall times (other cards or another throughput)")
    return notes
