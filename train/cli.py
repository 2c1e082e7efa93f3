"""``robotmover train | play | eval | compare | export``.

Every handler checks its flags and that its outputs can be written before any work; input errors
(files, flags, config values, devices) print one line and exit 2, run-time failures exit 1
(:func:`robotmover.errors.cli_handler`).
"""

from __future__ import annotations

import json
import math
import pathlib
import sys

from robotmover.config import METHODS, MODES
from robotmover.errors import ConfigError, cli_handler

from .cli_common import IMAGE_SUFFIXES, USD_SUFFIXES, run_dir_of as _run_dir_of

CHAINS = ("aggregate", "left", "right", "per-robot")
"""--chain choices (EnvConfig.chain, with '-' for '_'; 'bank' is the default when it is not given)."""

# The embedded default: what `robotmover train` with no arguments runs. Sized to finish in a
# few minutes on a 2-core CPU; on a GPU, the paper's 4096 worlds.
CPU_DEFAULT = dict(num_envs=16, iterations=25, eval_clips=4, rollout_seconds=4.0, video_interval=0,
                   best_eval_interval=0)
GPU_DEFAULT = dict(num_envs=4096, iterations=1500, eval_clips=10, rollout_seconds=8.0, video_interval=250,
                   best_eval_interval=50)


_RUN_FLAGS = (("object", "--object"), ("mode", "--mode"), ("method", "--method"), ("num_envs", "--num-envs"),
              ("seed", "--seed"), ("demos", "--demos"), ("chain", "--chain"), ("set", "--set"), ("run_dir", "--run-dir"))
"""Flags that define a run: a resume refuses them (the run keeps its saved configuration)."""


def register(subparsers) -> None:
    from robotmover.agents import AGENTS

    t = subparsers.add_parser(
        "train", help="train a policy with PPO (no arguments: the embedded default)",
        description="Train a RobotMover (or baseline) policy. With no arguments: chair, SD, RobotMover on the default "
                    "synthetic demonstrations, CPU-sized without a GPU. With --resume, continue a run as it was "
                    "configured: --iterations is then the run's new total (default: the saved total), and the flags "
                    "that define a run (--object, --mode, --method, --num-envs, --seed, --demos, --chain, --set, --run-dir) "
                    "are refused.",
        epilog="Every other setting is a config field: `robotmover config` lists them all (type, default, meaning); "
               "set any with --set NAME=VALUE.")
    t.add_argument("--object", default=None, help="object to move (default chair; `robotmover scene list`)")
    t.add_argument("--mode", default=None, choices=MODES, help="sd (default) or fd")
    t.add_argument("--method", default=None, choices=METHODS, help="reward method (default robotmover)")
    t.add_argument("--num-envs", type=int, default=None, help="worlds, >= 1 (default: 4096 on GPU, 16 on CPU)")
    t.add_argument("--iterations", type=int, default=None,
                   help="PPO iterations of the whole run, >= 1 (default: 1500 on GPU, 25 on CPU); with --resume the "
                        "run's new total (default: the saved total)")
    t.add_argument("--device", default=None, help="cuda:0, cpu, ... (default: cuda:0 when present)")
    t.add_argument("--seed", type=int, default=None, help="seed (default 0)")
    t.add_argument("--demos", default=None, metavar="FILE",
                   help="demonstration / reference bank file (.npz) or a named set: two-arm-symmetric, "
                        "two-arm-asymmetric, two-arm-mixed")
    t.add_argument("--chain", default=None, choices=CHAINS,
                   help="two-arm sets: aggregate (one robot, midpoint of both arms' chains), left, right, or "
                        "per-robot (two robots per world, one per arm, one centralized policy); default: the bank's")
    t.add_argument("--run-dir", default=None,
                   help="run folder, new or empty (default: runs/<object>-<mode>-<method>-s<seed>-<time>[-<n>])")
    t.add_argument("--resume", default=None, metavar="RUN_DIR", help="continue the run in RUN_DIR")
    t.add_argument("--checkpoint", default=None, metavar="model_N.pt",
                   help="with --resume: continue from this checkpoint of the run instead of its latest "
                        "(progress.csv is cut back to it; Isaac Lab's --load_run/--checkpoint habit)")
    t.add_argument("--max-minutes", type=float, default=None, help="stop (checkpointed) after this much wall time")
    t.add_argument("--stop-by", type=float, default=None, metavar="UNIX_TIME",
                   help="stop (checkpointed) at the first iteration boundary after this wall-clock time (seconds "
                        "since the epoch, e.g. $(( $(date +%%s) + 540 ))): a hard end, such as a device call's, "
                        "that the kernel build before training counts against (--max-minutes starts after it)")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any config field, e.g. env.solver.substeps=4 or ppo.learning_rate=3e-4 "
                        "(`robotmover config` lists them)")
    t.add_argument("--no-eval", action="store_true", help="skip the final evaluation and rollout")
    t.add_argument("--nproc", type=int, default=None, metavar="K",
                   help="train on K devices (one process each, torch.distributed: NCCL on GPUs, gloo on CPU); "
                        "--num-envs is per process")
    t.add_argument("--verbose", action="store_true", help="also print rsl-rl's per-iteration report")
    t.add_argument("--video-interval", type=int, default=None, metavar="N",
                   help="record world 0 every N iterations into <run>/videos/ and tensorboard (0: off; "
                        "default: 250 on GPU, off on CPU)")
    t.add_argument("--video-length", type=int, default=200, metavar="STEPS", help="control steps per video (20 Hz)")
    t.add_argument("--logger", choices=("tensorboard", "wandb"), default=None,
                   help="tensorboard (default) or wandb (rsl-rl's W&B writer; WANDB_MODE=offline to sync later)")
    t.set_defaults(func=_train)

    p = subparsers.add_parser("play", help="run a policy and write a USD rollout with both Interaction Chains")
    psrc = p.add_mutually_exclusive_group(required=True)
    psrc.add_argument("--checkpoint", help="checkpoint file or run folder")
    psrc.add_argument("--agent", choices=AGENTS,
                      help="a scripted agent instead of a policy (see the scene move without training)")
    p.add_argument("--mode", default=None, choices=MODES, help="with --agent: sd (default) or fd")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--target-velocity", nargs=3, type=float, metavar=("VX", "VY", "WZ"),
                   help="object target velocity in its own plane frame [m/s, m/s, rad/s]")
    g.add_argument("--demo", default=None, metavar="NAME", help="reference clip to follow (default: the first)")
    p.add_argument("--object", default=None, help="move another object than the one trained on")
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--out", default=None, help="USD file, .usda/.usdc/.usd (default: <run>/play.usda)")
    p.add_argument("--device", default=None)
    p.add_argument("--video", default=None, metavar="FILE.mp4", help="also render an mp4 video (offscreen, EGL/OSMesa)")
    p.add_argument("--gif", default=None, metavar="FILE.gif", help="also render an animated gif")
    p.add_argument("--worlds", type=int, default=1, metavar="K", help="play K worlds (tiled in the video; clip k in "
                                                                         "world k unless --demo)")
    p.add_argument("--size", nargs=2, type=int, default=(640, 480), metavar=("W", "H"), help="video size per world [px]")
    p.add_argument("--on-done", choices=("reset", "stop"), default="reset",
                   help="when an episode ends (its reason is printed): start it again and go on, or stop")
    p.add_argument("--viewer", choices=("rerun", "gl"), default=None,
                   help="live viewer: rerun (web viewer served here, or --rrd file; works over SSH) or gl (a display)")
    p.add_argument("--rrd", default=None, metavar="FILE.rrd", help="with --viewer rerun: record to this file instead")
    p.add_argument("--planner", default=None, metavar="GOALS.json",
                   help="chair rearrangement: move each chair of the goals file to its goal with the heuristic "
                        "planner (USD of the sequence at --out, default <run>/rearrangement.usda, and a JSON report "
                        "beside it)")
    p.set_defaults(func=_play)

    e = subparsers.add_parser("eval", help="tracking score over reference clips x seeds (JSON + bar plot)",
                              description="Score a trained policy (--checkpoint) or a scripted agent (--agent: zero "
                                          "holds still, scripted knows the reference and the object and drives the "
                                          "base, feedforward the same without its pose feedback (only what a policy "
                                          "observes), random) on the clips held out of training (--split eval), each "
                                          "world's own first episode.")
    src = e.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", help="checkpoint file or run folder")
    src.add_argument("--agent", choices=AGENTS,
                     help="a scripted agent instead of a policy (the floor and the ceiling a policy is judged between)")
    e.add_argument("--mode", default=None, choices=MODES, help="with --agent: sd (default) or fd")
    e.add_argument("--split", default="eval", choices=("eval", "train", "all"),
                   help="which reference clips: held out of training (default), the training ones, or all")
    e.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override an env config field (e.g. reset.friction_scale=0.5,1.5): an agent's set-up, or a "
                        "perturbed evaluation of a checkpoint (e.g. action.base_accel=2), which needs an --out "
                        "other than its run folder and records the overrides in its JSON")
    e.add_argument("--clips", type=int, default=10, help="reference clips, >= 1")
    e.add_argument("--seeds", type=int, default=5, help="noise seeds per clip, >= 1")
    e.add_argument("--object", default=None, help="evaluate on another object (e.g. a diverse-object variant)")
    e.add_argument("--demos", default=None, metavar="FILE",
                   help="score on another demonstration file (.npz, or a named set) instead of the one trained on, "
                        "e.g. clips of another generator seed (`demos generate --seed 1`), all unseen: use --split all")
    e.add_argument("--device", default=None)
    e.add_argument("--out", default=None, help="output folder (default: the run folder)")
    e.set_defaults(func=_eval)

    c = subparsers.add_parser("compare", help="methods side by side (the paper's simulation bar plot)",
                              description="One bar per method and (object, mode): the mean and std over its runs. "
                                          "Runs of one method whose config.json (seed and logging aside) or "
                                          "`eval --set` overrides differ get a bar per variant, labelled by "
                                          "the settings that differ among them.")
    c.add_argument("runs", nargs="+", metavar="RUN", help="run folders with an eval.json or summary.json")
    c.add_argument("--out", default="compare.png", help="image file (.png, .pdf, .svg, .jpg)")
    c.add_argument("--allow-mixed", action="store_true",
                   help="compare runs scored by `robotmover eval` (eval.json) with runs that only have the "
                        "training-end summary.json (fewer clips, one seed); without it compare refuses")
    c.add_argument("--eval", default="eval.json", metavar="NAME",
                   help="the evaluation file of each run folder to compare (default eval.json), e.g. "
                        "eval-chair-seed1.json, which `eval --demos chair-seed1 --split all` writes: every run must have it")
    c.add_argument("--curves", default=None, metavar="IMAGE",
                   help="also draw each run's quick-evaluation score against environment steps and wall time (its "
                        "progress.csv) into this image: the time-to-score curves")
    c.add_argument("--paired", action="append", default=[], metavar="RUN",
                   help="a reference run (repeat it for several, e.g. two training seeds: their per-clip mean): "
                        "also print each other run's score minus the reference's, paired over the clips both "
                        "scored (mean, standard error over clips, clips higher / lower); every run must have "
                        "scored the same (clip, seed) episodes")
    c.add_argument("--table", default=None, metavar="FILE.md",
                   help="also write the bars as a Markdown table (object, mode, method and set-up, runs, mean, "
                        "sample std over the runs, the training budget): the method x mean +- std table of the "
                        "results, with the numbers the plot draws")
    c.set_defaults(func=_compare)

    x = subparsers.add_parser("export", help="export a policy: TorchScript, ONNX (with metadata) and policy.json "
                                             "(layouts, PD gains, nominal pose)")
    x.add_argument("--checkpoint", required=True)
    x.add_argument("--out", required=True, metavar="DIR")
    x.add_argument("--no-onnx", action="store_true")
    x.set_defaults(func=_export)


def _at_least(value, flag: str, lo: int):
    """``value`` unless it is below ``lo`` (a ConfigError naming ``flag``); None passes."""
    if value is not None and value < lo:
        raise ConfigError(f"{flag} must be at least {lo}, got {value}")
    return value


def _positive(value, flag: str):
    """``value`` unless it is not a positive finite number (a ConfigError naming ``flag``); None passes."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{flag} must be a positive number, got {value:g}")
    return value


def build_train_config(args):
    """The TrainConfig of a new run from the train flags (device-sized defaults, ``--set`` applied)."""
    from robotmover.config import EnvConfig, RewardConfig, override
    from robotmover.runtime import init_warp

    from .config import TrainConfig

    num_envs = _at_least(args.num_envs, "--num-envs", 1)
    iterations = _at_least(args.iterations, "--iterations", 1)
    device = init_warp(args.device)
    sized = GPU_DEFAULT if device.startswith("cuda") else CPU_DEFAULT
    env = EnvConfig(object=args.object or "chair", mode=args.mode or "sd",
                    reward=RewardConfig(method=args.method or "robotmover"),
                    num_envs=sized["num_envs"] if num_envs is None else num_envs, device=device,
                    seed=0 if args.seed is None else args.seed, demos=args.demos,
                    chain=(getattr(args, "chain", None) or "bank").replace("-", "_"))
    cfg = TrainConfig(env=env, iterations=sized["iterations"] if iterations is None else iterations,
                      run_dir=args.run_dir, eval_clips=sized["eval_clips"], rollout_seconds=sized["rollout_seconds"],
                      best_eval_interval=sized["best_eval_interval"])
    if getattr(args, "logger", None):
        cfg = cfg.with_changes(logger=args.logger)
    return override(cfg, args.set)


def video_interval(args, device: str) -> int:
    """--video-interval, or the default: every 250 iterations on a GPU, off on a CPU."""
    if args.video_interval is not None:
        return _at_least(args.video_interval, "--video-interval", 0)
    return (GPU_DEFAULT if device.startswith("cuda") else CPU_DEFAULT)["video_interval"]


def _refuse_run_flags_on_resume(args) -> None:
    given = [flag for name, flag in _RUN_FLAGS if getattr(args, name, None) not in (None, [])]
    if given:
        them = "it" if len(given) == 1 else "them"
        raise ConfigError(f"--resume continues {args.resume} as it was configured; {', '.join(given)} would change "
                          f"the run: drop {them}, or start a new run (--run-dir) to change {them}")


def _relaunch_distributed(args) -> int:
    """Start ``args.nproc`` ranks of this same command under torch.distributed.run."""
    import os
    import subprocess

    from .checkpoint import claim_run_dir, default_run_dir

    argv = ["train"]
    if args.resume:
        _refuse_run_flags_on_resume(args)
        argv += ["--resume", args.resume]
        if args.checkpoint is not None:
            argv += ["--checkpoint", args.checkpoint]
        if args.iterations is not None:
            argv += ["--iterations", str(_at_least(args.iterations, "--iterations", 1))]
    else:
        cfg = build_train_config(args)
        run_dir = args.run_dir or str(claim_run_dir(default_run_dir(cfg)))
        argv += ["--object", cfg.env.object, "--mode", cfg.env.mode, "--method", cfg.env.method,
                 "--seed", str(cfg.env.seed), "--num-envs", str(cfg.env.num_envs), "--iterations",
                 str(cfg.iterations), "--run-dir", run_dir]
        if args.demos:
            argv += ["--demos", args.demos]
        if getattr(args, "chain", None):
            argv += ["--chain", args.chain]
        for item in args.set:
            argv += ["--set", item]
    if args.device:
        argv += ["--device", args.device]
    if args.max_minutes is not None:
        argv += ["--max-minutes", str(args.max_minutes)]
    if args.stop_by is not None:
        argv += ["--stop-by", repr(args.stop_by)]
    if args.no_eval:
        argv.append("--no-eval")
    if args.video_interval is not None:
        argv += ["--video-interval", str(args.video_interval), "--video-length", str(args.video_length)]
    if args.logger and not args.resume:
        argv += ["--logger", args.logger]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={args.nproc}",
           "-m", "robotmover.cli", *argv]
    print(" ".join(cmd), flush=True)
    env = dict(os.environ, NCCL_NVLS_ENABLE="0", TORCH_SYMM_MEM_DISABLE_MULTICAST="1")
    return subprocess.call(cmd, env=env)


@cli_handler("train")
def _train(args) -> int:
    import os

    from .runner import train

    _at_least(args.nproc, "--nproc", 1)
    _positive(args.max_minutes, "--max-minutes")
    if args.nproc and args.nproc > 1 and int(os.getenv("WORLD_SIZE", "1")) == 1:
        return _relaunch_distributed(args)
    from robotmover.runtime import init_warp

    main_rank = int(os.getenv("RANK", "0")) == 0
    _at_least(args.video_length, "--video-length", 1)
    recorder = None
    try:
        if args.resume is not None:
            _refuse_run_flags_on_resume(args)
            if args.logger:
                raise ConfigError("--logger is part of the run's configuration; a resume keeps the saved one")
            interval = video_interval(args, init_warp(args.device))
            if interval and main_rank:
                from .video import VideoRecorder

                recorder = VideoRecorder(interval, length=args.video_length)
            run = train(None, resume=args.resume, iterations=_at_least(args.iterations, "--iterations", 1),
                        device=args.device, max_minutes=args.max_minutes, stop_by=args.stop_by, verbose=args.verbose,
                        evaluate_at_end=not args.no_eval, on_iteration=recorder, checkpoint=args.checkpoint)
        else:
            if args.checkpoint is not None:
                raise ConfigError("--checkpoint picks the checkpoint a --resume continues from; give --resume RUN too")
            cfg = build_train_config(args)
            interval = video_interval(args, cfg.env.device)
            if interval and main_rank:
                from .video import VideoRecorder

                recorder = VideoRecorder(interval, length=args.video_length)
            run = train(cfg, max_minutes=args.max_minutes, stop_by=args.stop_by, verbose=args.verbose,
                        evaluate_at_end=not args.no_eval, on_iteration=recorder)
    finally:
        if recorder is not None:
            recorder.close()
    if recorder is not None and recorder.written:
        print(f"videos: {len(recorder.written)} in {recorder.written[0].parent}")
    print(f"run folder: {run.dir}")
    return 0


def _device(device: str | None) -> None:
    from robotmover.runtime import init_warp

    init_warp(device)


@cli_handler("play")
def _play(args) -> int:
    from robotmover.files import check_writable

    from .checkpoint import load_checkpoint
    from .play import play

    if args.planner is not None:
        from .apps_cli import planner_main

        return planner_main(args)
    _positive(args.seconds, "--seconds")
    _at_least(args.worlds, "--worlds", 1)
    if args.agent is None and args.mode is not None:
        raise ConfigError("--mode goes with --agent; a checkpoint plays in its own configuration")
    default_dir = _run_dir_of(args.checkpoint) if args.checkpoint else pathlib.Path(".")
    out = args.out or str(default_dir / "play.usda")
    check_writable(out, what="--out", suffixes=USD_SUFFIXES)
    if args.video:
        check_writable(args.video, what="--video", suffixes=(".mp4",))
    if args.gif:
        check_writable(args.gif, what="--gif", suffixes=(".gif",))
    if args.rrd:
        check_writable(args.rrd, what="--rrd", suffixes=(".rrd",))
    _device(args.device)
    env_config = None
    if args.checkpoint:
        load_checkpoint(args.checkpoint)  # fail on the file before building a world
    else:
        from robotmover.config import EnvConfig

        env_config = EnvConfig(object=args.object or "chair", mode=args.mode or "sd")
    viewer = None
    if args.viewer is not None or args.rrd is not None:
        from robotmover.viewer import LiveViewer

        viewer = LiveViewer(args.viewer or "rerun", rrd=args.rrd)
    result = play(args.checkpoint, agent=args.agent, env_config=env_config, seconds=args.seconds, device=args.device,
                  demo=args.demo,
                  target_velocity=args.target_velocity, object_name=args.object, worlds=args.worlds, usd=out,
                  video=args.video, gif=args.gif, viewer=viewer, on_done=args.on_done,
                  width=args.size[0], height=args.size[1])
    ended = f"{len(result.endings)} episode(s) ended" if result.endings else "no episode ended"
    print(f"played {result.seconds:.2f} s ({result.steps} steps); {ended}"
          + ("; stopped at the first end (--on-done stop)" if result.stopped_early else ""))
    for kind, path in result.files.items():
        print(f"wrote {path}" + (f" ({kind})" if kind != "usd" else ""))
    return 0


@cli_handler("eval")
def _eval(args) -> int:
    from robotmover.files import atomic_write, check_writable

    from .checkpoint import load_checkpoint
    from .evaluate import evaluate
    from .plots import plot_evaluation

    _at_least(args.clips, "--clips", 1)
    _at_least(args.seeds, "--seeds", 1)
    if args.agent is None and args.mode is not None:
        raise ConfigError("--mode goes with --agent; a checkpoint evaluates in the mode it was trained in")
    if args.agent is None and args.set:
        # a perturbed evaluation: never over the run's own (unperturbed) eval.json
        if args.out is None or pathlib.Path(args.out).resolve() == _run_dir_of(args.checkpoint).resolve():
            raise ConfigError("--set on a checkpoint scores a perturbed set-up: give it an --out folder other "
                              f"than the run folder (whose eval.json is the policy's own score), e.g. --out "
                              f"{_run_dir_of(args.checkpoint) / 'perturbed'}")
    if args.agent is None:
        out = pathlib.Path(args.out) if args.out else _run_dir_of(args.checkpoint)
    else:
        out = pathlib.Path(args.out or f"runs/agent-{args.agent}-{args.object or 'chair'}-{args.mode or 'sd'}")
    check_writable(out, what="--out folder")
    _device(args.device)
    if args.agent is None:
        load_checkpoint(args.checkpoint)
        summary = evaluate(args.checkpoint, clips=args.clips, seeds=args.seeds, device=args.device,
                           object_name=args.object, split=args.split, demos=args.demos, env_overrides=args.set)
    else:
        from robotmover.config import EnvConfig, override

        env_cfg = override(EnvConfig(object=args.object or "chair", mode=args.mode or "sd"), args.set)
        summary = evaluate(agent=args.agent, env_config=env_cfg, clips=args.clips, seeds=args.seeds,
                           device=args.device, split=args.split, demos=args.demos)
        if args.set:  # recorded as a checkpoint's are: compare tells agents scored in other set-ups apart
            summary["env_overrides"] = [str(x) for x in args.set]
    out.mkdir(parents=True, exist_ok=True)
    suffix = f"-{args.object}" if args.object and args.agent is None else ""
    if args.demos is not None:  # eval-<demos>.json: never over the run's own evaluation
        suffix += f"-{pathlib.Path(args.demos).stem}"
    text = json.dumps(summary, indent=2).encode()
    atomic_write(out / f"eval{suffix}.json", lambda f: f.write(text))
    plot_evaluation(summary, out / f"eval{suffix}.png")
    distinct = summary.get("distinct_clips", summary["clips"])
    repeats = (f"; the {args.split} split has {distinct} clips, so {summary['clips'] - distinct} per seed repeat one "
               "with other reset noise" if distinct < summary["clips"] else "")
    print(f"tracking score {summary['tracking_score_mean']:.3f} +- {summary['tracking_score_std']:.3f} over "
          f"{summary['episodes']} episodes ({summary['clips']} clips x {summary['seeds']} seeds{repeats}); "
          f"success {summary['success_rate']:.0%}; wrote {out / f'eval{suffix}.json'}")
    return 0


_SUMMARY_KEYS = ("object", "mode", "method", "tracking_score_mean", "tracking_score_std")


@cli_handler("compare")
def _compare(args) -> int:
    from robotmover.files import atomic_write, check_writable

    from .plots import METHOD_LABEL, comparison_bars, plot_comparison, plot_time_to_score
    from .variants import budget_labels, budget_note, budget_range, run_variants, training_budget

    check_writable(args.out, what="--out", suffixes=IMAGE_SUFFIXES)
    if args.curves:
        check_writable(args.curves, what="--curves", suffixes=IMAGE_SUFFIXES)
    if args.table:
        check_writable(args.table, what="--table", suffixes=(".md",))
    if pathlib.PurePath(args.eval).name != args.eval or not args.eval.endswith(".json"):
        raise ConfigError(f"--eval takes the name of a .json file inside each run folder (e.g. eval-seed1.json), "
                          f"got {args.eval!r}")
    names = (args.eval, "summary.json") if args.eval == "eval.json" else (args.eval,)  # a named file: no fallback
    groups: dict = {}
    rows, summaries = [], {}
    for r in args.runs:
        d = pathlib.Path(r)
        src = next((d / n for n in names if (d / n).is_file()), None)
        if src is None:
            raise FileNotFoundError(f"{d} has no {' or '.join(names)}; run `robotmover eval --checkpoint {d}` "
                                    "first" + ("" if args.eval == "eval.json" else " with the clips that file scores"))
        s = _read_json(src)
        missing = [k for k in _SUMMARY_KEYS if not isinstance(s, dict) or k not in s]
        if missing:
            raise ValueError(f"{src} is not an evaluation summary: it lacks {', '.join(missing)}")
        if str(d) in summaries:
            raise ConfigError(f"{d} is given twice: each run counts once in its bar's mean")
        summaries[str(d)] = s
        rows.append((s["object"], s["mode"], s["method"], s["tracking_score_mean"], s["tracking_score_std"], src.name,
                     f"{s.get('clips', '?')}x{s.get('seeds', '?')}", d.name, s.get("iteration", "?")))
    sources = {row[5] for row in rows}
    paired = _paired(args, summaries) if args.paired else None  # refused before any image is drawn
    if len(sources) > 1 and not args.allow_mixed:
        only = [row[7] for row in rows if row[5] == "summary.json"]
        raise ConfigError("these runs were scored differently: eval.json (`robotmover eval`) for some, only the "
                          f"training-end summary.json (fewer clips, one seed) for {', '.join(only)}; run "
                          "`robotmover eval --checkpoint RUN` on those, or pass --allow-mixed")
    variants = run_variants(summaries)  # runs of one method trained (or scored) differently: a bar each
    # read each progress.csv once: for the curves (refused before any image is drawn) and the budgets
    progress, quick_sets, rows_of = _progress_of(args.runs) if args.curves else (None, set(), {})
    budgets = {d: training_budget(d, rows_of.get(d)) for d in summaries}
    by_budget = budget_labels(summaries, budgets)  # and those trained for other wall times
    variants = {d: ", ".join(x for x in (variants[d], by_budget[d]) if x) for d in summaries}
    rows = [(*row, variants[d]) for row, d in zip(rows, summaries)]  # a run given twice was refused above
    members: dict = {}
    for (o, m, meth, mean, *_, variant), d in zip(rows, summaries):
        groups.setdefault((o, m), {}).setdefault((meth, variant), []).append(mean)
        members.setdefault((o, m, meth, variant), []).append(d)
    path = plot_comparison(groups, args.out)
    if args.curves:
        # the quick evaluations run on the held-out clips, or on a validation set (TrainConfig.best_eval_demos)
        on = ", ".join(sorted("held-out clips" if q is None else f"validation set {q}" for q in quick_sets))
        curves = plot_time_to_score(progress, args.curves, title=f"quick-evaluation score during training ({on})")

    print(f"{'object':<12} {'mode':<4} {'method':<11} {'score':>6} {'std':>6}  {'from':<12} {'clips x seeds':<13} "
          f"{'iteration':>9}  {'trained':<16} run")
    order = sorted(zip(rows, summaries), key=lambda x: (*x[0][:3], x[0][9], *x[0][3:6]))
    for (o, m, meth, mean, std, src, size, name, it, variant), d in order:
        print(f"{o:<12} {m:<4} {METHOD_LABEL.get(meth, meth):<11} {mean:6.3f} {std:6.3f}  {src:<12} {size:<13} "
              f"{it:>9}  {budget_range([budgets[d]]):<16} {name}" + (f"  [{variant}]" if variant else ""))
    print(f"scores from {' and '.join(sorted(sources))}" + (" (mixed: --allow-mixed)" if len(sources) > 1 else ""))
    bars = comparison_bars(groups)
    for b in bars:  # the training budget of a bar's runs: one range, as the per-run rows give it
        b["trained"] = budget_range([budgets[d] for d in members[(b["object"], b["mode"], b["method"], b["variant"])]])
    print("bars: mean and sample std (n - 1) over each bar's runs ('-': one run, its spread not measured)")
    width = max(len(b["label"]) for b in bars)
    for b in bars:
        std = "-" if b["std"] is None else f"{b['std']:.3f}"
        print(f"  {b['object']:<12} {b['mode']:<4} {b['label']:<{width}}  n={b['n']:<3} {b['mean']:6.3f} {std:>6}  "
              f"{b['trained']}")
    for line in budget_note(summaries, budgets):  # bars of one plot at other budgets: not the paper's comparison
        print(line)
    if paired is not None:
        print(f"paired over {paired['clips']} clips x {paired['seeds']} seeds: run minus the reference "
              f"({' + '.join(pathlib.Path(n).name for n in paired['reference'])}: {paired['reference_mean']:.3f})")
        for r in paired["runs"]:
            print(f"  {pathlib.Path(r['run']).name:<36} {r['mean']:6.3f}  {r['diff_mean']:+.3f} +- "
                  f"{r['diff_stderr']:.3f}  (higher on {r['higher']}, lower on {r['lower']} of {paired['clips']} clips)")
    if args.table:
        text = _bars_markdown(bars, sources).encode()
        atomic_write(args.table, lambda f: f.write(text))
    print(f"wrote {path}" + (f" and {curves}" if args.curves else "") + (f" and {args.table}" if args.table else ""))
    return 0


def _bars_markdown(bars: list[dict], sources: set) -> str:
    """compare's bars as a Markdown table, the numbers the bar plot draws."""
    lines = [f"Tracking score from {' and '.join(sorted(sources))}: mean and sample std (n - 1) over each bar's "
             "runs (training seeds); '-': one run, its spread not measured.", "",
             "| object | mode | method (set-up) | runs | mean | std over runs | trained |",
             "|---|---|---|---:|---:|---:|---|"]
    for b in bars:
        std = "-" if b["std"] is None else f"{b['std']:.3f}"
        lines.append(f"| {b['object']} | {b['mode'].upper()} | {b['label']} | {b['n']} | {b['mean']:.3f} | {std} | "
                     f"{b['trained']} |")
    return "\n".join(lines) + "\n"


def _read_json(src: pathlib.Path):
    """An evaluation file's JSON; a file that is not JSON is named in the error."""
    try:
        return json.loads(src.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{src} is not valid JSON: {e}") from None


def _paired(args, summaries: dict) -> dict:
    """``compare --paired``: the reference runs' evaluation files (``--eval``, no summary.json fallback) and
    every positional run not among them, paired over clips (:func:`train.paired.paired_differences`)."""
    from .paired import paired_differences

    ref_dirs = [str(pathlib.Path(r)) for r in args.paired]
    reference = []
    for d in ref_dirs:
        src = pathlib.Path(d) / args.eval
        if not src.is_file():
            raise FileNotFoundError(f"--paired {d}: it has no {args.eval}; run `robotmover eval --checkpoint {d}` "
                                    "on the same clips as the runs it is compared with")
        # a reference among the compared runs was read from this same file (compare tries --eval first)
        reference.append((d, summaries[d] if d in summaries else _read_json(src)))
    others = [(d, s) for d, s in summaries.items() if d not in ref_dirs]
    if not others:
        raise ConfigError("--paired: every run given is a reference; name at least one other run to compare")
    return paired_differences(reference, others)


def _progress_of(runs) -> tuple[dict[str, list[dict]], set, dict[str, list[dict]]]:
    """Each run folder's progress.csv rows, labelled by folder name (and method), the clip sets their
    quick evaluations scored (``None``: the run's own held-out clips; else its ``best_eval_demos``), and
    the same rows by run folder (``str(pathlib.Path(run))``, as compare keys its runs)."""
    from .checkpoint import Run
    from .plots import held_out_rows

    out, quick_sets, by_dir = {}, set(), {}
    for r in runs:
        run = Run(pathlib.Path(r))
        if not run.progress.is_file():
            raise FileNotFoundError(f"--curves needs {run.progress}: {r} has no progress.csv")
        cfg = json.loads(run.config_path.read_text()) if run.config_path.is_file() else {}
        method = ((cfg.get("env") or {}).get("reward") or {}).get("method")
        rows = run.read_progress()
        if not held_out_rows(rows).any():
            raise ValueError(f"--curves: {run.dir.name}'s progress.csv has no held-out evaluation (eval_score); it "
                             "trained with best_eval_interval 0 (the CPU default; --set best_eval_interval=N turns it on)")
        out[run.dir.name + (f" ({method})" if method else "")] = rows
        by_dir[str(pathlib.Path(r))] = rows
        quick_sets.add(cfg.get("best_eval_demos"))
    return out, quick_sets, by_dir


@cli_handler("export")
def _export(args) -> int:
    from .export import export_policy

    paths = export_policy(args.checkpoint, args.out, onnx=not args.no_onnx)
    for k, v in paths.items():
        print(f"{k}: {v}")
    return 0
