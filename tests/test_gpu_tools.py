"""The device-call helper scripts: the bundle split keeps every byte, in order, in parts of the asked size;
the trimmed split drops only what training never imports."""

import os
import pathlib
import subprocess

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _bundle(tmp_path, first: tuple[int, int], second: tuple[int, int]) -> list[bytes]:
    """A random two-part bundle as gpu-bundle writes it (p1/part.00, p2/part.01), sizes drawn in the ranges."""
    rng = np.random.default_rng()
    halves = [rng.integers(0, 256, int(rng.integers(*r)), dtype=np.uint8).tobytes() for r in (first, second)]
    for sub, name, data in (("p1", "part.00", halves[0]), ("p2", "part.01", halves[1])):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / name).write_bytes(data)
    return halves


def _checkout(tmp_path, tree: int) -> pathlib.Path:
    """A git checkout whose tracked tree is ``tree`` bytes, holding a copy of tools/gpu_bundle_split.sh (the script
    measures the tree of the checkout it lives in): the room tests then do not depend on this repository's size,
    which grows with docs/results/ (and is slimmed for device calls by tools/device_tree.sh)."""
    repo = tmp_path / "repo"
    (repo / "tools").mkdir(parents=True)
    script = repo / "tools" / "gpu_bundle_split.sh"
    script.write_bytes((ROOT / "tools/gpu_bundle_split.sh").read_bytes())
    (repo / "payload.bin").write_bytes(bytes(tree - script.stat().st_size))
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "add", "."], check=True)
    return script


def _gpu_train(tmp_path, trainer: str, work: pathlib.Path, **env) -> subprocess.CompletedProcess:
    """Run tools/gpu_train.sh in ``work`` with ``python3 -m robotmover.cli train`` replaced by ``trainer`` (bash,
    its arguments in "$@"; any other python3 call goes to this interpreter), so no training runs here."""
    import sys

    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    fake = bin_dir / "python3"
    fake.write_text(f"""#!/usr/bin/env bash
if [[ $1 == -m && $2 == robotmover.cli && $3 == train ]]; then
  shift 3
{trainer}
fi
exec {sys.executable} "$@"
""")
    fake.chmod(0o755)
    return subprocess.run(["bash", str(ROOT / "tools/gpu_train.sh")], cwd=work, capture_output=True, text=True,
                          env={**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}", **env}, timeout=120)


def test_bundle_split_keeps_the_bytes_in_order(tmp_path):
    halves = _bundle(tmp_path, (5000, 9000), (3000, 6000))
    (tmp_path / "b9").mkdir()  # a stale part of an earlier split must not survive
    (tmp_path / "b9" / "part.09").write_bytes(b"stale")
    subprocess.run(["bash", str(ROOT / "tools/gpu_bundle_split.sh"), str(tmp_path), "4K"], check=True,
                   capture_output=True, env={**os.environ, "LC_ALL": "C"})
    parts = sorted(tmp_path.glob("b*/part.*"))
    sizes = [p.stat().st_size for p in parts]
    total = sum(len(h) for h in halves)
    assert len(parts) == -(-total // 4096)
    assert all(s == 4096 for s in sizes[:-1]) and 0 < sizes[-1] <= 4096
    assert [p.parent.name for p in parts] == [f"b{i + 1}" for i in range(len(parts))]
    assert b"".join(p.read_bytes() for p in parts) == halves[0] + halves[1]
    assert not (tmp_path / "b9").exists()


def test_bundle_split_into_ten_or_more_parts_checks_them_in_cut_order_not_folder_order(tmp_path):
    # b1 b10 b11 ... b2 is the folders' glob order; the parts must be checked (and joined) as part.00, part.01, ...
    halves = _bundle(tmp_path, (7000, 9000), (4000, 6000))
    res = subprocess.run(["bash", str(ROOT / "tools/gpu_bundle_split.sh"), str(tmp_path), "1K"],
                         capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})
    assert res.returncode == 0, res.stderr
    parts = sorted(tmp_path.glob("b*/part.*"), key=lambda p: p.name)
    assert len(parts) == -(-sum(len(h) for h in halves) // 1024) >= 10
    assert [p.parent.name for p in parts] == [f"b{i + 1}" for i in range(len(parts))]
    assert b"".join(p.read_bytes() for p in parts) == halves[0] + halves[1]


def test_bundle_trim_drops_what_training_never_imports_and_keeps_the_rest(tmp_path):
    site = tmp_path / "site"
    keep = ["warp/bin/warp.so", "mujoco/__init__.py", "mujoco/experimental/dear_imgui/x.py", "newton/_src/sim/a.py"]
    drop = ["mujoco/experimental/studio/app.py", "mujoco/_render_filament.cpython-312-x86_64-linux-gnu.so",
            "newton/examples/robot.py", "mujoco/batch_test.py"]
    rng = np.random.default_rng()
    for rel in keep + drop:
        (site / rel).parent.mkdir(parents=True, exist_ok=True)
        (site / rel).write_bytes(rng.integers(0, 256, 2000, dtype=np.uint8).tobytes())
    archive = subprocess.run(f"tar -C {site} -cf - . | xz -1", shell=True, check=True, capture_output=True).stdout
    for sub, name, data in (("p1", "part.00", archive[:3000]), ("p2", "part.01", archive[3000:])):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / name).write_bytes(data)
    subprocess.run(["bash", str(ROOT / "tools/gpu_bundle_split.sh"), str(tmp_path), "8K"], check=True,
                   capture_output=True, env={**os.environ, "LC_ALL": "C", "TRIM": "1"})
    out = tmp_path / "out"
    out.mkdir()
    subprocess.run(f"cat {tmp_path}/b*/part.* | tar -xJ -C {out}", shell=True, check=True)
    for rel in keep:
        assert (out / rel).read_bytes() == (site / rel).read_bytes(), rel
    for rel in drop:
        assert not (out / rel).exists(), rel


def test_bundle_split_warns_when_a_part_and_the_tree_pass_a_calls_64_mib(tmp_path):
    tree = 55 * 1048576 + int(np.random.default_rng().integers(0, 1048576))
    split = _checkout(tmp_path, tree)
    room = 64 * 1048576 - tree  # the largest part a call can carry beside the tree
    (tmp_path / "p1").mkdir()
    (tmp_path / "p2").mkdir()
    (tmp_path / "p1" / "part.00").write_bytes(bytes(room + 1))  # one part that does not fit ...
    (tmp_path / "p2" / "part.01").write_bytes(bytes(100))        # ... and a last one that does
    res = subprocess.run(["bash", str(split), str(tmp_path), str(room + 1)],
                         capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})
    assert res.returncode == 0, res.stderr
    warned = [line for line in res.stderr.splitlines() if line.startswith("warning:")]
    assert len(warned) == 1 and "b1/part.00" in warned[0]
    for f in tmp_path.glob("b*/part.*"):  # the room is exact: one byte less fits
        f.unlink()
    res = subprocess.run(["bash", str(split), str(tmp_path), str(room)],
                         capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})
    assert res.returncode == 0 and "warning:" not in res.stderr, res.stderr


def test_bundle_split_auto_cuts_the_fewest_equal_parts_that_fit_beside_the_tree(tmp_path):
    rng = np.random.default_rng()
    tree = 50 * 1048576 + int(rng.integers(0, 1048576))
    split = _checkout(tmp_path, tree)
    room = 64 * 1048576 - tree - 5 * 1048576  # a part, the tree and a 5 MiB kernel cache in one call
    halves = [rng.integers(0, 256, room // 2, dtype=np.uint8).tobytes(), bytes(room // 2 + 1001)]  # one part too many
    for sub, name, data in (("p1", "part.00", halves[0]), ("p2", "part.01", halves[1])):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / name).write_bytes(data)
    res = subprocess.run(["bash", str(split), str(tmp_path), "auto"],
                         capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})
    assert res.returncode == 0 and "warning:" not in res.stderr, res.stderr
    parts = sorted(tmp_path.glob("b*/part.*"))
    sizes = [p.stat().st_size for p in parts]
    assert len(parts) == 2 and max(sizes) <= room and max(sizes) - min(sizes) <= 1
    assert b"".join(p.read_bytes() for p in parts) == halves[0] + halves[1]


def test_bundle_split_auto_refuses_a_tree_that_leaves_no_room_and_names_the_slim_step(tmp_path):
    # a full checkout with its reported runs (docs/results/) can leave less than a part's room in a 64 MiB call
    split = _checkout(tmp_path, 58 * 1048576 + int(np.random.default_rng().integers(1, 1048576)))
    _bundle(tmp_path, (3000, 5000), (3000, 5000))
    res = subprocess.run(["bash", str(split), str(tmp_path), "auto"],
                         capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})
    assert res.returncode == 1 and "no room" in res.stderr and "tools/device_tree.sh slim" in res.stderr, res.stderr
    assert not list(tmp_path.glob("b*/part.*")) and not list(tmp_path.glob(".split.*")), "nothing left behind"


def test_gpu_train_scores_packs_and_lists_only_this_calls_runs_and_returns_a_failed_runs_log(tmp_path):
    """tools/gpu_train.sh on a warm machine: run folders of earlier calls stay out of $OUT and out of the
    table (a call returns at most 8 files), a run that failed before it made its folder sends its log
    back, and the table gives each run's median collection and update times. `python3 -m robotmover.cli
    train` is replaced by a stand-in that writes a run folder (or fails), so no training runs here."""
    trainer = """  rd=""; fail=0
  while [[ $# -gt 0 ]]; do case $1 in --run-dir) rd=$2; shift;; --fail-now) fail=1;; esac; shift; done
  if [[ $fail == 1 ]]; then echo "error: a bad flag" >&2; exit 2; fi
  mkdir -p "$rd/checkpoints"
  printf 'iteration,wall_s,steps_per_s,collect_s,learn_s,tracking_score,eval_score\\n0,1,100,0.5,0.1,0.4,nan\\n1,2,120,0.7,0.3,0.6,0.45\\n2,3,120,0.6,0.2,0.5,nan\\n' > "$rd/progress.csv"
  exit 0"""
    work, out = tmp_path / "work", tmp_path / "out"
    (work / "runs/gpu/old-run").mkdir(parents=True)  # an earlier call's run, already sent back then
    (work / "runs/gpu/old-run/progress.csv").write_text("iteration,collect_s,learn_s,tracking_score\n0,1,1,0.1\n")
    r = _gpu_train(tmp_path, trainer, work, OUT=str(out), EVAL="0", SEQUENTIAL="1", MINUTES="0.1",
                   RUNS="ok-run|robotmover|--seed 1;bad-run|rl|--fail-now")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["bad-run.train.log", "ok-run.tgz"]
    assert "a bad flag" in (out / "bad-run.train.log").read_text()
    assert "bad-run left no run folder" in r.stdout
    table = r.stdout[r.stdout.index("run "):]
    assert "ok-run latest" in table and "old-run" not in table
    assert "quick eval last 0.450" in table and "collect 0.600 s, update 0.200 s (medians)" in table


def test_gpu_train_warmup_builds_each_run_once_for_one_iteration_and_trains_nothing(tmp_path):
    """WARMUP=1 (the call before a fresh machine's first timed run): each named run is built for one
    iteration with its own flags and a quick evaluation at that iteration (so its kernels are built too),
    in WARM_DIR, not runs/gpu/ (nothing to pack or resume); only its log comes back in $OUT; a resume entry
    is skipped with a message; a failed warm-up fails the call and shows its log's tail."""
    calls = tmp_path / "calls.txt"
    trainer = f"""  echo "$*" >> {calls}
  for a in "$@"; do [[ $a == --fail-now ]] && {{ echo "error: no such method" >&2; exit 2; }}; done
  echo "ready in 4.2 s"; exit 0"""
    work, out, warm = tmp_path / "work", tmp_path / "out", tmp_path / "warm"
    work.mkdir()
    env = dict(OUT=str(out), WARM_DIR=str(warm), WARMUP="1", ENVS="4096",
               RUNS="a-run|rl_ik|--seed 1 --set best_eval_seeds=5;old-run||")
    r = _gpu_train(tmp_path, trainer, work, **env)
    assert r.returncode == 0, r.stderr
    (line,) = calls.read_text().splitlines()  # the resume entry is not built
    args = line.split()
    assert args[args.index("--iterations") + 1] == "1" and args[args.index("--num-envs") + 1] == "4096"
    assert args[args.index("--run-dir") + 1] == str(warm / "a-run") and args[args.index("--method") + 1] == "rl_ik"
    assert "--seed 1 --set best_eval_seeds=5 --set best_eval_interval=1" in line  # its flags, then the quick eval
    assert "a-run built in" in r.stdout and "(ready in 4.2 s)" in r.stdout and "old-run resumes a run" in r.stdout
    assert sorted(p.name for p in out.iterdir()) == ["a-run.warmup.log"] and not (work / "runs/gpu/a-run").exists()

    r = _gpu_train(tmp_path, trainer, work, **{**env, "RUNS": "bad-run|rl|--fail-now"})
    assert r.returncode == 1 and "bad-run failed" in r.stdout and "no such method" in r.stdout


def test_device_tree_slim_keeps_docs_results_off_a_call_and_restore_gives_the_index_back(tmp_path):
    """What a device call carries is the tracked files plus the untracked, not-ignored ones: after `slim`
    nothing under docs/results/ may be either (on disk it stays); `restore` gives back the index it found."""
    def git(*a, **kw):
        return subprocess.run(["git", *a], cwd=tmp_path, check=True, capture_output=True, text=True, **kw).stdout

    git("init", "-q")
    git("config", "user.email", "t@t"), git("config", "user.name", "t")
    rng = np.random.default_rng()
    files = {"tools/device_tree.sh": (ROOT / "tools/device_tree.sh").read_bytes(), "README.md": b"x\n"}
    for i in range(int(rng.integers(2, 5))):
        files[f"docs/results/run-{i}/policy.pt"] = rng.integers(0, 256, int(rng.integers(100, 900)), dtype=np.uint8).tobytes()
    for rel, data in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(data)
    git("add", "-A"), git("commit", "-q", "-m", "init")
    run = lambda *a: subprocess.run(["bash", "tools/device_tree.sh", *a], cwd=tmp_path, capture_output=True, text=True)  # noqa: E731

    assert run("slim").returncode == 0
    tracked = git("ls-files").split()
    untracked = git("ls-files", "--others", "--exclude-standard").split()
    assert not [p for p in tracked + untracked if p.startswith("docs/results/")]
    assert "README.md" in tracked and "tools/device_tree.sh" in tracked
    assert all((tmp_path / rel).read_bytes() == data for rel, data in files.items())  # the files stay on disk
    assert run("status").stdout.startswith("slim")
    assert run("slim").returncode == 0  # idempotent

    assert run("restore").returncode == 0
    assert git("status", "--porcelain") == ""
    assert git("ls-files").split() == sorted(files)
    assert run("status").stdout.startswith("full")

    (tmp_path / "README.md").write_text("y\n")
    git("add", "README.md")
    refused = run("slim")
    assert refused.returncode == 2 and "staged" in refused.stderr
    assert "docs/results/run-0/policy.pt" in git("ls-files").split()
