"""``robotmover demos``: generate, import, inspect and plot demonstration files.

Sub-commands::

    robotmover demos generate --object chair --count 50 --seed 0 --out chair.npz
    robotmover demos generate --object coffee_table --two-arm symmetric --out two_arm_symmetric.npz
    robotmover demos import-omomo train_diffusion_manip_seq_joints24.p --objects table --two-arm asymmetric --out omomo_asym.npz
    robotmover demos import-omomo train_diffusion_manip_seq_joints24.p --out omomo_{category}.npz
    robotmover demos inspect chair.npz
    robotmover demos plot chair.npz --out chair.png

Every handler returns an exit code; bad input (a missing file, an unknown object, a malformed
file, an output that cannot be written) prints one ``robotmover demos <cmd>: error: ...`` line
to stderr and returns 2, without a traceback, before any work (:mod:`robotmover.errors`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from robotmover.errors import EXIT_USAGE, ConfigError, cli_handler
from robotmover.files import check_writable

__all__ = ["register"]

_USAGE_ERROR = EXIT_USAGE


class _UsageError(ConfigError):
    """Bad command-line input (exit code 2)."""


def _handler(command: str):
    """Wrap a handler so expected errors become a one-line message and an exit code."""
    return cli_handler(f"demos {command}")


# ------------------------------------------------------------------------------------------
# generate


@_handler("generate")
def _generate(args) -> int:
    from robotmover.demos.processing import TWO_ARM_CHOICES, build_reference_bank
    from robotmover.demos.storage import save_demos
    from robotmover.demos.synthetic import SYNTHETIC_OBJECTS, TWO_ARM_MODES, TWO_ARM_OBJECTS, generate_demos

    if args.object not in SYNTHETIC_OBJECTS:
        raise _UsageError(f"unknown object {args.object!r}; choose one of {', '.join(SYNTHETIC_OBJECTS)}")
    if args.two_arm not in TWO_ARM_MODES:
        raise _UsageError(f"--two-arm must be one of {', '.join(TWO_ARM_MODES)}, got {args.two_arm!r}")
    if args.bank_two_arm not in TWO_ARM_CHOICES:
        raise _UsageError(f"--bank-two-arm must be one of {', '.join(TWO_ARM_CHOICES)}, got {args.bank_two_arm!r}")
    if args.two_arm != "both" and args.object not in TWO_ARM_OBJECTS:
        raise _UsageError(f"--two-arm applies to two-arm objects ({', '.join(TWO_ARM_OBJECTS)}), not {args.object!r}")
    if args.count is not None and args.count < 1:
        raise _UsageError(f"--count must be >= 1, got {args.count}")
    if not args.fps > 0:
        raise _UsageError(f"--fps must be > 0, got {args.fps}")
    check_writable(args.out, what="--out", suffixes=(".npz",))
    demos = generate_demos(args.object, args.count, seed=args.seed, fps=args.fps, two_arm=args.two_arm)
    bank = build_reference_bank(demos, two_arm=args.bank_two_arm)
    path = save_demos(args.out, demos, bank, generator={"object": args.object, "seed": args.seed,
                                                       "count": len(demos), "two_arm": args.two_arm,
                                                       "fps": args.fps})
    print(f"wrote {path}: {len(demos)} {args.object} clips ({demos[0].fps:g} Hz), {bank.summary()}")
    return 0


# ------------------------------------------------------------------------------------------
# import-omomo


@_handler("import-omomo")
def _import_omomo(args) -> int:
    from robotmover.demos.omomo import OMOMO_OBJECT_CATEGORIES, load_omomo
    from robotmover.demos.processing import TWO_ARM_CHOICES, build_reference_bank
    from robotmover.demos.storage import save_demos

    known = sorted(set(OMOMO_OBJECT_CATEGORIES.values()))
    cats = tuple(c.strip() for c in args.objects.split(",") if c.strip())
    bad = [c for c in cats if c not in known]
    if not cats or bad:
        raise _UsageError(f"--objects takes a comma list of {', '.join(known)}; got {args.objects!r}")
    if not args.fps > 0:
        raise _UsageError(f"--fps must be > 0, got {args.fps}")
    if args.heading not in ("demonstrator", "mesh"):
        raise _UsageError(f"--heading must be demonstrator or mesh, got {args.heading!r}")
    if args.bank_two_arm not in TWO_ARM_CHOICES:
        raise _UsageError(f"--bank-two-arm must be one of {', '.join(TWO_ARM_CHOICES)}, got {args.bank_two_arm!r}")
    if args.two_arm not in (None, "symmetric", "asymmetric"):
        raise _UsageError(f"--two-arm must be symmetric or asymmetric, got {args.two_arm!r}")
    for cat in cats if "{category}" in args.out else cats[:1]:
        check_writable(args.out.replace("{category}", cat), what="--out", suffixes=(".npz",))
    demos, report = load_omomo(args.paths, fps=args.fps, categories=cats, heading=args.heading)
    print(report.format())
    if args.two_arm is not None:  # keep the two-arm clips of one labelled set (the synthetic sets' labels)
        from robotmover.demos.processing import TWO_ARM_STYLES, process_demo

        kept = [d for d in demos if TWO_ARM_STYLES[process_demo(d).two_arm_style] == args.two_arm]
        print(f"--two-arm {args.two_arm}: kept {len(kept)} of {len(demos)} sequences")
        demos = kept
    if not demos:
        raise ValueError("no sequences imported (see the report above)")
    by_cat: dict[str, list] = {}
    for d in demos:
        by_cat.setdefault(d.category, []).append(d)
    if len(by_cat) > 1 and "{category}" not in args.out:
        raise _UsageError(f"the imported sequences span categories {', '.join(sorted(by_cat))}; put '{{category}}' "
                          "in --out (e.g. omomo_{category}.npz) or pass --objects with one category")
    for cat, group in sorted(by_cat.items()):
        bank = build_reference_bank(group, two_arm=args.bank_two_arm)
        path = save_demos(args.out.replace("{category}", cat), group, bank)
        print(f"wrote {path}: {len(group)} {cat} clips")
    return 0


# ------------------------------------------------------------------------------------------
# inspect


def _bank_of(path: str):
    from robotmover.demos.storage import load_demos

    demos, bank = load_demos(path)
    if bank is None:
        raise ValueError(f"{path}: holds no reference bank (mixed categories); nothing to summarise per category")
    return demos, bank


def _range(a: np.ndarray) -> str:
    return f"{a.min():+.2f}..{a.max():+.2f}"


@_handler("inspect")
def _inspect(args) -> int:
    from robotmover.demos.processing import ARM_NAMES, TWO_ARM_STYLES

    demos, bank = _bank_of(args.file)
    by_name = {d.name: d for d in demos}
    name_w = max(4, *(len(n) for n in bank.clip_names))
    obj_w = max(6, *(len(n) for n in bank.clip_object_names))
    native = sorted({f"{d.fps:g}" for d in demos})
    print(f"{args.file}: {bank.summary()}; native rate {', '.join(native)} Hz; two-arm chains: {bank.two_arm}; "
          f"two-arm set: {bank.two_arm_set}")
    header = (f"{'clip':<{name_w}}  {'object':<{obj_w}}  {'arm':<5}  {'dur[s]':>6}  {'frames':>6}  {'speed[m/s]':>10}  "
              f"{'vx[m/s]':>12}  {'vy[m/s]':>12}  {'yaw[rad/s]':>12}  {'contact':>7}  mode")
    print(header)
    print("-" * len(header))
    speeds, coverage = [], {"forward (vx>0.3)": 0, "backward (vx<-0.3)": 0, "lateral (|vy|>0.2)": 0,
                            "turning (|yaw|>0.3)": 0}
    rows = range(bank.num_clips) if args.max_rows is None else range(min(args.max_rows, bank.num_clips))
    for c in range(bank.num_clips):
        d = bank.clip(c)
        tv = d["target_vel"].astype(np.float64)
        speed = np.linalg.norm(tv[:, :2], axis=1)
        speeds.append(speed.max())
        coverage["forward (vx>0.3)"] += bool((tv[:, 0] > 0.3).any())
        coverage["backward (vx<-0.3)"] += bool((tv[:, 0] < -0.3).any())
        coverage["lateral (|vy|>0.2)"] += bool((np.abs(tv[:, 1]) > 0.2).any())
        coverage["turning (|yaw|>0.3)"] += bool((np.abs(tv[:, 2]) > 0.3).any())
        if c not in rows:
            continue
        demo = by_name[bank.clip_names[c]]
        mode = str(demo.meta.get("motion_mode") or demo.source.split(":")[0])  # synthetic mode, or 'omomo'
        if int(bank.two_arm_style[c]):
            mode += f"/{TWO_ARM_STYLES[int(bank.two_arm_style[c])]}"
        n = int(bank.clip_length[c])
        print(f"{bank.clip_names[c]:<{name_w}}  {bank.clip_object_names[c]:<{obj_w}}  "
              f"{ARM_NAMES[int(bank.active_arm[c])]:<5}  {(n - 1) * bank.dt:6.2f}  {n:6d}  {speed.max():10.2f}  "
              f"{_range(tv[:, 0]):>12}  {_range(tv[:, 1]):>12}  {_range(tv[:, 2]):>12}  "
              f"{d['contact'].mean() * 100:6.0f}%  {mode}")
    if args.max_rows is not None and bank.num_clips > args.max_rows:
        print(f"... {bank.num_clips - args.max_rows} more clips")
    tv = bank.target_vel.astype(np.float64)
    arms = np.bincount(bank.active_arm, minlength=3)
    durations = (bank.clip_length - 1) * bank.dt
    print("-" * len(header))
    print(f"clips {bank.num_clips}, duration {durations.min():.1f}-{durations.max():.1f} s "
          f"(total {durations.sum() / 60:.1f} min); peak speed per clip {min(speeds):.2f}-{max(speeds):.2f} m/s; "
          f"vx {_range(tv[:, 0])} m/s, vy {_range(tv[:, 1])} m/s, yaw rate {_range(tv[:, 2])} rad/s")
    print("dominant arms: " + ", ".join(f"{ARM_NAMES[i]} {arms[i]}" for i in range(3) if arms[i]))
    print("clips covering: " + ", ".join(f"{k} {v}" for k, v in coverage.items()))
    return 0


# ------------------------------------------------------------------------------------------
# plot


@_handler("plot")
def _plot(args) -> int:
    from robotmover.demos.plotting import plot_bank

    check_writable(args.out, what="--out")
    _, bank = _bank_of(args.file)
    if args.clips < 1:
        raise _UsageError(f"--clips must be >= 1, got {args.clips}")
    if not 0 <= args.side_clip < bank.num_clips:
        raise _UsageError(f"--side-clip must be in [0, {bank.num_clips - 1}], got {args.side_clip}")
    path = plot_bank(bank, args.out, clips=args.clips, side_clip=args.side_clip, title=f"{Path(args.file).name}: "
                     f"{bank.summary()}")
    print(f"wrote {path}")
    return 0


# ------------------------------------------------------------------------------------------


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``demos`` command and its sub-commands to the top-level ``subparsers``."""
    p = subparsers.add_parser("demos", help="generate, import, inspect and plot demonstration files",
                              description="Human-object demonstrations: synthetic sets, OMOMO import, inspection.")
    sub = p.add_subparsers(dest="demos_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda args: (p.print_help(), _USAGE_ERROR)[1])

    g = sub.add_parser("generate", help="generate a synthetic demonstration set",
                       description="Generate synthetic demonstrations and their reference bank into one .npz file.")
    g.add_argument("--object", default="chair", help="chair | table | stick | coffee_table (two-arm); default chair")
    g.add_argument("--count", type=int, default=None,
                   help="number of clips (default: chair 50, table 30, stick 40, coffee_table 20)")
    g.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    g.add_argument("--fps", type=float, default=30.0, help="frame rate of the clips [Hz] (default 30, like OMOMO)")
    g.add_argument("--two-arm", default="both", help="coffee_table styles: symmetric | asymmetric | both (default)")
    g.add_argument("--bank-two-arm", default="aggregate",
                   help="chain of two-arm clips in the bank: aggregate (default) | left | right")
    g.add_argument("--out", required=True, help="output .npz file")
    g.set_defaults(func=_generate)

    o = sub.add_parser("import-omomo", help="import OMOMO *_diffusion_manip_seq_joints24.p files",
                       description="Import OMOMO sequences of the paper's objects; prints what was skipped and why.")
    o.add_argument("paths", nargs="+", help="OMOMO .p files (train_/test_diffusion_manip_seq_joints24.p)")
    o.add_argument("--out", required=True,
                   help="output .npz; put {category} in it when importing several categories (one file each)")
    o.add_argument("--fps", type=float, default=30.0, help="frame rate of the sequences [Hz] (default 30)")
    o.add_argument("--objects", default="chair,table,stick", help="categories to import (default chair,table,stick)")
    o.add_argument("--heading", default="demonstrator",
                   help="object frame: demonstrator (default; re-based to face away from the person) | mesh")
    o.add_argument("--bank-two-arm", default="aggregate",
                   help="chain of two-arm clips in the bank: aggregate (default) | left | right")
    o.add_argument("--two-arm", default=None,
                   help="keep only two-arm sequences labelled symmetric | asymmetric (the synthetic sets' labels)")
    o.set_defaults(func=_import_omomo)

    i = sub.add_parser("inspect", help="summarise a demonstration file",
                       description="Print a per-clip table (durations, speeds, yaw rates, arms) and set totals.")
    i.add_argument("file", help="a .npz demonstration file")
    i.add_argument("--max-rows", type=int, default=None, help="print at most this many clip rows")
    i.set_defaults(func=_inspect)

    pl = sub.add_parser("plot", help="plot object paths and chains of a demonstration file",
                        description="Top-down object paths with chain snapshots, a side view of one clip's chain, "
                                    "its target velocity and the set's velocity coverage.")
    pl.add_argument("file", help="a .npz demonstration file")
    pl.add_argument("--out", required=True, help="output image (.png, .pdf, ...)")
    pl.add_argument("--clips", type=int, default=6, help="clips in the top-down panel (default 6)")
    pl.add_argument("--side-clip", type=int, default=0, help="clip index for the side view (default 0)")
    pl.set_defaults(func=_plot)
    return p
