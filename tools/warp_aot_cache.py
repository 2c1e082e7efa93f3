#!/usr/bin/env python3
"""Build Warp's CUDA kernel cache ahead of time, on a machine without a GPU, for a device machine.

    python tools/warp_aot_cache.py --arch 90 --out scratch/warpcache            # chair SD and FD, both starts
    python tools/warp_aot_cache.py --arch 90 --set reset.start=open --methods robotmover,rl --modes sd
    python tools/warp_aot_cache.py --arch 90 --modes sd --methods robotmover --starts grasped \
        --variant object=coffee_table demos=two-arm-symmetric chain=per_robot \
        --variant object=coffee_table demos=two-arm-symmetric chain=per_robot action.base_frame=object \
        --variant object=coffee_table demos=two-arm-symmetric chain=aggregate \
        --merge scratch/warpcache --out scratch/warpcache   # the two-arm runs' modules added to a device's cache

A fresh device machine compiles every Warp and MuJoCo-Warp kernel of a training run before its first
step: ~200 s of a 10-minute device call (`docs/measurements.md`, "Kernel cache across machines").
Warp names each compiled module by a hash of its source and options, not of the device, and NVRTC
(inside Warp's library) compiles CUDA code without a GPU or a driver. So this tool builds the same
environments on the CPU (which creates every module the run uses, with the sizes the run uses), then
compiles each loaded module for the given CUDA architecture(s) (`wp.compile_aot_module`) into a
cache laid out as the device's `$WARP_CACHE_PATH` (`warpcache/<warp version>/wp_<module>_<hash>/`),
and packs it as `<out>/warpcache.tgz.partNN` (15 MiB parts, what a device call carries), which
`tools/gpu_setup.sh` restores to `/tmp/warpcache` on the device.

What it cannot cover, compiled on the device as before: kernels that only a CUDA run creates
(MuJoCo-Warp's conditional-graph and tile variants with a CUDA block size). `gpu_setup.sh`'s
`ready in` line and each run's `ready in ... s` tell how much was left to compile.
Cubins (not PTX) are written: the device picks cubins when its driver is at least as new as Warp's
CUDA toolkit (the H100/H200 machines are), and PTX otherwise, which this cache then does not serve.
"""

from __future__ import annotations

import argparse
import itertools
import pathlib
import subprocess
import sys
import tempfile
import time


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--arch", default="90", help="CUDA architectures, comma-separated (90: H100 / H200)")
    p.add_argument("--out", default="scratch/warpcache", help="folder for warpcache.tgz.partNN")
    p.add_argument("--objects", default="chair")
    p.add_argument("--modes", default="sd,fd")
    p.add_argument("--methods", default="robotmover,rl", help="reward methods to build (their kernels differ)")
    p.add_argument("--starts", default="grasped,open", help="reset starts to build")
    p.add_argument("--worlds", type=int, default=4,
                   help="worlds of each CPU env (a module specialized on the world count would miss; the device "
                        "then compiles it)")
    p.add_argument("--steps", type=int, default=3, help="env steps of each CPU env (touches every step kernel)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override")
    p.add_argument("--variant", action="append", nargs="+", default=[], metavar="KEY=VALUE",
                   help="also build this configuration: the EnvConfig overrides of one more env, on top of "
                        "--set (repeat it: one env each), e.g. a two-robot one: object=coffee_table "
                        "demos=two-arm-symmetric chain=per_robot (its modules differ from one robot's)")
    p.add_argument("--part-size", default="15M")
    p.add_argument("--merge", action="append", default=[], metavar="DIR",
                   help="also keep the modules of the cache packed in DIR/warpcache.tgz.part* (e.g. one a device "
                        "packed, which holds the CUDA-only variants too): one cache for both kinds of run; a "
                        "module in both is taken from DIR")
    args = p.parse_args(argv)
    args.arch = [int(a) for a in args.arch.split(",") if a]
    if not args.arch:
        p.error("--arch needs at least one CUDA architecture, e.g. 90")
    return args


def env_configs(args) -> list[tuple[str, object]]:
    """(label, EnvConfig) of every env to build: objects x modes x methods x starts with ``--set``, then
    each ``--variant`` (the defaults with ``--set`` and the variant's own overrides)."""
    from robotmover.config import EnvConfig, RewardConfig, ResetConfig, override

    out = []
    for obj, mode, method, start in itertools.product(args.objects.split(","), args.modes.split(","),
                                                       args.methods.split(","), args.starts.split(",")):
        cfg = EnvConfig(object=obj, mode=mode, reward=RewardConfig(method=method), reset=ResetConfig(start=start),
                        num_envs=args.worlds, device="cpu")
        out.append((f"{obj} {mode} {method} {start}", override(cfg, args.set)))
    for variant in args.variant:
        out.append((" ".join(variant), override(EnvConfig(num_envs=args.worlds, device="cpu"), args.set + variant)))
    return out


def _touch_modules(args, log):
    """Build and step every configured env on the CPU, so that every module they use is created."""
    import torch

    from robotmover.env import MoveEnv

    for label, cfg in env_configs(args):
        t0 = time.time()
        env = MoveEnv(cfg)
        env.reset()
        for _ in range(args.steps):
            env.step(torch.zeros(args.worlds, env.num_actions))
        log(f"  {label}: built and stepped in {time.time() - t0:.1f} s")
        del env


def compile_loaded_modules(root: pathlib.Path, archs, log, modules=None) -> tuple[int, int]:
    """compile_aot_module every Warp module the process has loaded (or ``modules``) into ``root``.

    ``root`` is laid out as a kernel cache (``root/<module identifier>/<identifier>.sm<arch>.cubin`` and
    its ``.meta``), where ``Module.load`` on a CUDA device looks first. Only loaded modules: one that
    is defined but never launched is skipped (Newton's soft contacts, 1 MB of CUDA, which the device
    never compiles either).
    """
    import warp as wp
    from warp._src import context

    done = skipped = 0
    for module in list(context.user_modules.values()) if modules is None else modules:
        if not module.kernels or not module.execs:
            continue
        try:
            wp.compile_aot_module(module, arch=archs, module_dir=root / module.get_module_identifier(),
                                  use_ptx=False)
            done += 1
        except Exception as exc:  # e.g. a module of generic kernels without overloads
            skipped += 1
            log(f"  skipped {module.name}: {type(exc).__name__}: {str(exc).splitlines()[0][:120]}")
    return done, skipped


def main(argv=None) -> int:
    args = _parse(argv)
    log = lambda msg: print(msg, flush=True)  # noqa: E731
    import warp as wp

    from robotmover.runtime import init_warp

    init_warp("cpu")
    stage = pathlib.Path(tempfile.mkdtemp(prefix="warp-aot-"))
    root = stage / "warpcache" / wp.config.version
    log(f"building the envs on the CPU ({args.objects} x {args.modes} x {args.methods} x {args.starts}"
        f"{f', and {len(args.variant)} variant(s)' if args.variant else ''})")
    _touch_modules(args, log)
    t0 = time.time()
    log(f"compiling the loaded modules for sm_{args.arch} into {root}")
    done, skipped = compile_loaded_modules(root, args.arch, log)
    log(f"compiled {done} modules ({skipped} skipped) in {time.time() - t0:.1f} s")
    for d in args.merge:
        log(f"merged the cache of {d}: {merge_packed_cache(pathlib.Path(d), stage)} modules in all")
    size = pack(stage, pathlib.Path(args.out), args.part_size)
    log(f"wrote {args.out}/warpcache.tgz.part* ({size / 2**20:.1f} MiB) for tools/gpu_setup.sh")
    return 0


def merge_packed_cache(src: pathlib.Path, stage: pathlib.Path) -> int:
    """Unpack the cache packed in ``src/warpcache.tgz.part*`` over ``stage/warpcache`` (its modules
    replace the stage's of the same name); returns how many module folders the stage holds then."""
    parts = sorted(src.glob("warpcache.tgz.part*"))
    if not parts:
        raise SystemExit(f"--merge {src}: no warpcache.tgz.part* there")
    data = b"".join(p.read_bytes() for p in parts)
    subprocess.run(["tar", "-xz", "-C", str(stage)], input=data, check=True)
    return len([m for v in (stage / "warpcache").iterdir() if v.is_dir() for m in v.iterdir() if m.is_dir()])


def pack(stage: pathlib.Path, out: pathlib.Path, part_size: str) -> int:
    """``stage/warpcache`` as ``out/warpcache.tgz.partNN`` (earlier parts there removed); returns the bytes."""
    out.mkdir(parents=True, exist_ok=True)
    tgz = stage / "warpcache.tgz"
    subprocess.run(["tar", "-czf", str(tgz), "-C", str(stage), "warpcache"], check=True)
    for old in out.glob("warpcache.tgz.part*"):  # after the merge read them: --out may be a --merge folder
        old.unlink()
    subprocess.run(["split", "-b", part_size, "-d", str(tgz), str(out / "warpcache.tgz.part")], check=True)
    return sum(p.stat().st_size for p in out.glob("warpcache.tgz.part*"))


if __name__ == "__main__":
    sys.exit(main())
