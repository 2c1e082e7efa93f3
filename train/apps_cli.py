"""``robotmover metrics | cart`` and ``robotmover play --planner``: the paper's evaluation and applications.

Like every verb, the handlers check their flags, input files and outputs before building a world;
bad input is one line and exit code 2 (:func:`robotmover.errors.cli_handler`).
"""

from __future__ import annotations

import json
import pathlib

from robotmover.config import MODES
from robotmover.errors import ConfigError, cli_handler

CATEGORY_OF_APP = {"planner": "chair", "cart": "chair"}
"""The policy category each application takes: the paper moves chairs and the trash cart with the chair policy."""


def register(subparsers) -> None:
    from robotmover.agents import AGENTS

    m = subparsers.add_parser(
        "metrics", help="the paper's six hardware metrics in simulation (JSON, a table, a plot per metric)",
        description="Capability (LIN-CAP, ANG-CAP), robustness (DIV-ROB, IC-ROB) and controllability (STT-CON, "
                    "MTT-CON) of a trained policy or a scripted agent, driven by object target velocities. "
                    "docs/metrics.md defines each metric. --compare puts several metrics.json side by side.",
        epilog="Protocol fields (--set NAME=VALUE): seconds, settle, tolerance, cap_start, cap_step, cap_max, "
               "cap_trials, cap_need, medium_speed, div_trials, ic_poses, ic_trials, ic_lateral, ic_yaw, con_trials, "
               "stt_seconds, mtt_seconds, seed; with --agent also env.<field> (an EnvConfig field).")
    src = m.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", help="checkpoint file or run folder")
    src.add_argument("--agent", choices=AGENTS, help="a scripted agent (the teleoperation baselines are agents)")
    src.add_argument("--compare", nargs="+", metavar="METRICS_JSON",
                     help="metrics.json files (one per method): write one table of them (--out: a .md file)")
    m.add_argument("--metric", default="all", help="a metric name, a comma-separated list, or all (default)")
    m.add_argument("--object", default=None,
                   help="with --agent: the object (default chair); with --checkpoint: another object of its category")
    m.add_argument("--mode", default=None, choices=MODES, help="with --agent: sd (default) or fd")
    m.add_argument("--worlds", type=int, default=10, help="worlds stepped at once (trials run in waves of these)")
    m.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a protocol field (e.g. seconds=8, cap_trials=5) or, with --agent, env.FIELD=VALUE")
    m.add_argument("--device", default=None)
    m.add_argument("--out", default=None,
                   help="output folder (default: <run>/metrics, or runs/metrics-<agent>-<object>); with --compare a "
                        ".md file (default metrics-table.md)")
    m.set_defaults(func=_metrics)

    c = subparsers.add_parser(
        "cart", help="drag the trash cart with a chair policy through a cookbook of short target-velocity trajectories",
        description="The paper's trash-cart transportation: a scripted route (default: 10 m backward, a 90 degree turn, "
                    "3 m backward) or an interactive terminal mode in which keys pick cookbook entries (works over "
                    "SSH; no display). Reports the path error along the route.")
    csrc = c.add_mutually_exclusive_group(required=True)
    csrc.add_argument("--checkpoint", help="checkpoint file or run folder of a chair policy")
    csrc.add_argument("--agent", choices=AGENTS, help="a scripted agent instead of a policy")
    how = c.add_mutually_exclusive_group()
    how.add_argument("--route", default=None, metavar="FILE", help="a route file (JSON; default: the paper's route)")
    how.add_argument("--interactive", action="store_true", help="keys pick cookbook entries (h: help, z: quit)")
    c.add_argument("--object", default=None, help="the object to drag (default trash_cart, or the route file's)")
    c.add_argument("--seconds", type=float, default=600.0, help="interactive: simulated time limit [s]")
    c.add_argument("--out", default=None, help="USD recording of the run (.usda/.usdc/.usd)")
    c.add_argument("--report", default=None, help="JSON report (default: cart.json, beside --out if given)")
    c.add_argument("--device", default=None)
    c.set_defaults(func=_cart)


def _split_sets(items: list[str]) -> tuple[list[str], list[str]]:
    env = [s[len("env."):] for s in items if s.startswith("env.")]
    return [s for s in items if not s.startswith("env.")], env


def _check_category(checkpoint, app: str, flag: str):
    """The checkpoint's data; a policy of another category than ``app`` needs is refused."""
    from robotmover.scenes.objects import get_object

    from .checkpoint import env_config_of, load_checkpoint

    data = load_checkpoint(checkpoint)
    trained = get_object(env_config_of(data).object)
    need = CATEGORY_OF_APP[app]
    if trained.category != need:
        raise ConfigError(f"{flag} {checkpoint} was trained on {trained.name!r} ({trained.category} category); "
                          f"{app} moves with a {need} policy (as in the paper): pass a checkpoint trained on a {need}")
    return data


def _policy_factory(checkpoint, agent):
    if checkpoint is not None:
        from .evaluate import load_policy

        return lambda env: load_policy(checkpoint, env)[0]
    from robotmover.agents import make_agent

    return lambda env: make_agent(agent, env)


def _base_env(data, device, *, mode=None):
    import dataclasses

    from robotmover.config import EnvConfig

    from .checkpoint import env_config_of

    cfg = env_config_of(data, fallback=EnvConfig(mode=mode or "sd"))
    return dataclasses.replace(cfg, device=device) if device is not None else cfg


@cli_handler("metrics")
def _metrics(args) -> int:
    from robotmover.config import override
    from robotmover.files import atomic_write, check_writable
    from robotmover.runtime import init_warp

    from .metrics import MetricsConfig, metrics_table, parse_metrics, run_metrics
    from .plots import plot_metric

    if args.compare:
        out = pathlib.Path(args.out or "metrics-table.md")
        check_writable(out, what="--out", suffixes=(".md",))
        summaries = []
        for f in args.compare:
            try:
                s = json.loads(pathlib.Path(f).read_text())
            except json.JSONDecodeError as e:
                raise ConfigError(f"{f}: not valid JSON ({e.msg})") from None
            if not isinstance(s, dict) or not isinstance(s.get("metrics"), dict) or "method" not in s:
                raise ConfigError(f"{f} is not a `robotmover metrics` summary (it lacks method or metrics)")
            summaries.append(s)
        text = metrics_table(summaries)
        atomic_write(out, lambda fh: fh.write(text.encode()))
        print(text, end="")
        print(f"wrote {out}")
        return 0
    names = parse_metrics(args.metric)
    protocol, env_sets = _split_sets(args.set)
    try:
        cfg = override(MetricsConfig(), protocol).check()
    except ConfigError as e:  # the protocol's fields are listed by --help, not by `robotmover config`
        raise ConfigError(str(e).replace("`robotmover config` lists every field", "`robotmover metrics --help` "
                                         "lists the protocol fields")) from None
    if args.checkpoint is not None and args.mode is not None:
        raise ConfigError("--mode goes with --agent; a checkpoint runs in its own configuration")
    if args.worlds < 1:
        raise ConfigError(f"--worlds must be at least 1, got {args.worlds}")
    if args.checkpoint is not None:
        from .cli_common import run_dir_of as _run_dir_of

        out = pathlib.Path(args.out) if args.out else _run_dir_of(args.checkpoint) / "metrics"
    else:
        out = pathlib.Path(args.out or f"runs/metrics-{args.agent}-{args.object or 'chair'}")
    check_writable(out, what="--out folder")
    init_warp(args.device)
    summary = run_metrics(names, checkpoint=args.checkpoint, agent=args.agent, object_name=args.object,
                          mode=args.mode, config=cfg, worlds=args.worlds, device=args.device, env_overrides=env_sets)
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(summary, indent=2).encode()
    atomic_write(out / "metrics.json", lambda f: f.write(text))
    table = metrics_table([summary])
    atomic_write(out / "metrics.md", lambda f: f.write(table.encode()))
    title = f"{summary['object']} {summary['mode'].upper()} {summary['method']}"
    for name, result in summary["metrics"].items():
        plot_metric(name, result, out / f"{name}.png", title=title)
    print(table, end="")
    print(f"wrote {out / 'metrics.json'}, {out / 'metrics.md'} and {len(summary['metrics'])} plot(s) "
          f"({', '.join(f'{n}.png' for n in summary['metrics'])})")
    return 0


def planner_main(args) -> int:
    """``robotmover play --planner goals.json``: chair rearrangement (called by play's handler)."""
    from robotmover.files import atomic_write, check_writable
    from robotmover.planner import load_goals, rearrange_chairs
    from robotmover.runtime import init_warp

    from .cli_common import USD_SUFFIXES, run_dir_of as _run_dir_of

    given = [f for f, v in (("--target-velocity", args.target_velocity), ("--demo", args.demo),
                            ("--video", args.video), ("--gif", args.gif), ("--viewer", args.viewer),
                            ("--rrd", args.rrd), ("--mode", args.mode), ("--object", args.object)) if v]
    if args.worlds != 1:
        given.append("--worlds")
    if args.on_done != "reset":
        given.append("--on-done")
    if given:
        raise ConfigError(f"--planner runs the goals file's chairs in one world; {', '.join(given)} do not apply "
                          "(the goals file names the chair: \"object\")")
    goals = load_goals(args.planner)
    data = _check_category(args.checkpoint, "planner", "--checkpoint") if args.checkpoint else None
    default_dir = _run_dir_of(args.checkpoint) if args.checkpoint else pathlib.Path(".")
    usd = pathlib.Path(args.out or default_dir / "rearrangement.usda")
    check_writable(usd, what="--out", suffixes=USD_SUFFIXES)
    report_path = usd.with_suffix(".json")
    init_warp(args.device)
    report = rearrange_chairs(goals, _policy_factory(args.checkpoint, args.agent), _base_env(data, args.device),
                              usd=usd)
    report["source"] = {"checkpoint": str(args.checkpoint)} if args.checkpoint else {"agent": args.agent}
    text = json.dumps(report, indent=2).encode()
    atomic_write(report_path, lambda f: f.write(text))
    th = report["planner"]
    print(f"{report['done']} of {len(report['chairs'])} chairs moved by the planner to the end, {report['placed']} "
          f"left within {th['position_threshold']:g} m and {th['heading_threshold']:g} rad of their goals; mean time "
          f"{report['mean_seconds']:.1f} s, mean error {report['mean_position_error_m']:.3f} m, "
          f"{report['mean_heading_error_rad']:.3f} rad")
    print(f"wrote {usd} and {report_path}")
    return 0


@cli_handler("cart")
def _cart(args) -> int:
    import math

    from robotmover.cart import COOKBOOK, interactive, load_route, paper_route, run_route, terminal_keys
    from robotmover.files import atomic_write, check_writable
    from robotmover.runtime import init_warp
    from robotmover.scenes.objects import get_object

    from .cli_common import USD_SUFFIXES

    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise ConfigError(f"--seconds must be a positive number, got {args.seconds:g}")
    route = None
    if not args.interactive:
        route = load_route(args.route) if args.route else paper_route()
        if args.object:
            import dataclasses

            route = dataclasses.replace(route, object=args.object)
    object_name = route.object if route is not None else (args.object or "trash_cart")
    get_object(object_name)
    data = _check_category(args.checkpoint, "cart", "--checkpoint") if args.checkpoint else None
    if args.out:
        check_writable(args.out, what="--out", suffixes=USD_SUFFIXES)
    report_path = pathlib.Path(args.report or (pathlib.Path(args.out).with_suffix(".json") if args.out else "cart.json"))
    check_writable(report_path, what="--report", suffixes=(".json",))
    init_warp(args.device)
    policy = _policy_factory(args.checkpoint, args.agent)
    env = _base_env(data, args.device)
    if route is not None:
        report = run_route(route, policy, env, usd=args.out)
    else:
        report = interactive(policy, env, keys=terminal_keys(), cookbook=dict(COOKBOOK), object_name=object_name,
                             seconds=args.seconds, usd=args.out)
    report["source"] = {"checkpoint": str(args.checkpoint)} if args.checkpoint else {"agent": args.agent}
    text = json.dumps(report, indent=2).encode()
    atomic_write(report_path, lambda f: f.write(text))
    if "cross_track_mean_m" in report:
        print(f"{report['seconds']:.1f} s, {report['actual_length_m']:.1f} m of {report['planned_length_m']:.1f} m "
              f"planned; off the planned path by {report['cross_track_mean_m']:.3f} m on average "
              f"(max {report['cross_track_max_m']:.3f} m), at the end {report['end_position_error_m']:.3f} m and "
              f"{report['end_heading_error_rad']:.3f} rad" + ("" if report["completed"] else
                                                              f"; stopped: {', '.join(report['ended_by'])}"))
    print(f"wrote {report_path}" + (f" and {report['usd']}" if report.get("usd") else ""))
    return 0
