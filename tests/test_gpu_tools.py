"""The device-call helper scripts: the bundle split keeps every byte, in order, in parts of the asked size;
the trimmed split drops only what training never imports."""

import os
import pathlib
import subprocess

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_bundle_split_keeps_the_bytes_in_order(tmp_path):
    rng = np.random.default_rng()
    halves = [rng.integers(0, 256, n, dtype=np.uint8).tobytes() for n in (int(rng.integers(5000, 9000)), int(rng.integers(3000, 6000)))]
    for sub, name, data in (("p1", "part.00", halves[0]), ("p2", "part.01", halves[1])):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / name).write_bytes(data)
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
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True).stdout
    tree = sum((ROOT / f).stat().st_size for f in files.decode().split("\0") if f and (ROOT / f).exists())
    room = 64 * 1048576 - tree  # the largest part a call can carry beside the tree
    (tmp_path / "p1").mkdir()
    (tmp_path / "p2").mkdir()
    (tmp_path / "p1" / "part.00").write_bytes(bytes(room + 1))  # one part that does not fit ...
    (tmp_path / "p2" / "part.01").write_bytes(bytes(100))        # ... and a last one that does
    res = subprocess.run(["bash", str(ROOT / "tools/gpu_bundle_split.sh"), str(tmp_path), str(room + 1)],
                         capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})
    assert res.returncode == 0, res.stderr
    warned = [line for line in res.stderr.splitlines() if line.startswith("warning:")]
    assert len(warned) == 1 and "b1/part.00" in warned[0]
    for f in tmp_path.glob("b*/part.*"):  # the room is exact: one byte less fits
        f.unlink()
    res = subprocess.run(["bash", str(ROOT / "tools/gpu_bundle_split.sh"), str(tmp_path), str(room)],
                         capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})
    assert res.returncode == 0 and "warning:" not in res.stderr, res.stderr


def test_bundle_split_auto_cuts_the_fewest_equal_parts_that_fit_beside_the_tree(tmp_path):
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True).stdout
    tree = sum((ROOT / f).stat().st_size for f in files.decode().split("\0") if f and (ROOT / f).exists())
    room = 64 * 1048576 - tree - 5 * 1048576  # a part, the tree and a 5 MiB kernel cache in one call
    rng = np.random.default_rng()
    halves = [rng.integers(0, 256, room // 2, dtype=np.uint8).tobytes(), bytes(room // 2 + 1001)]  # one part too many
    for sub, name, data in (("p1", "part.00", halves[0]), ("p2", "part.01", halves[1])):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / name).write_bytes(data)
    res = subprocess.run(["bash", str(ROOT / "tools/gpu_bundle_split.sh"), str(tmp_path), "auto"],
                         capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})
    assert res.returncode == 0 and "warning:" not in res.stderr, res.stderr
    parts = sorted(tmp_path.glob("b*/part.*"))
    sizes = [p.stat().st_size for p in parts]
    assert len(parts) == 2 and max(sizes) <= room and max(sizes) - min(sizes) <= 1
    assert b"".join(p.read_bytes() for p in parts) == halves[0] + halves[1]
