"""The device-call helper scripts: the bundle split keeps every byte, in order, in parts of the asked size."""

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
