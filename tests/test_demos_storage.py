"""The versioned .npz file and the cached default sets."""

import json
import os
import zipfile

import numpy as np
import pytest

from robotmover.demos.processing import BANK_CLIP_FIELDS, BANK_FRAME_FIELDS, build_reference_bank
from robotmover.demos.storage import (
    FORMAT_VERSION,
    DemoFileError,
    default_demo_file,
    default_reference_bank,
    load_demos,
    load_reference_bank,
    save_demos,
)
from robotmover.demos.synthetic import generate_demos


@pytest.fixture(scope="module")
def demos():
    return generate_demos("coffee_table", 3, seed=2)


def _rewrite(src, dst, *, drop=(), change=None):
    """Copy an npz, dropping or replacing arrays."""
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k not in drop}
    arrays.update(change or {})
    with open(dst, "wb") as f:
        np.savez(f, **arrays)


def test_round_trip_keeps_demos_and_bank(tmp_path, demos):
    """save -> load returns the same raw demos (native rate, meta) and the same bank arrays."""
    bank = build_reference_bank(demos, two_arm="left")
    path = save_demos(tmp_path / "sub" / "set.npz", demos, bank)
    assert path.is_file()
    loaded, lbank = load_demos(path)
    assert [d.name for d in loaded] == [d.name for d in demos]
    for a, b in zip(demos, loaded):
        for f in ("category", "object_name", "fps", "source", "meta"):
            assert getattr(a, f) == getattr(b, f), f
        for f in ("obj_pos", "obj_quat", "keypoints", "contact", "pelvis_heading"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    for f in list(BANK_FRAME_FIELDS) + list(BANK_CLIP_FIELDS):
        np.testing.assert_array_equal(getattr(bank, f), getattr(lbank, f))
        assert getattr(lbank, f).dtype == getattr(bank, f).dtype
    assert (lbank.clip_names, lbank.category, lbank.object_name, lbank.two_arm, lbank.dt) == \
           (bank.clip_names, bank.category, bank.object_name, "left", bank.dt)
    only = load_reference_bank(path)
    np.testing.assert_array_equal(only.chain_dirs, bank.chain_dirs)


def test_save_builds_the_bank_when_not_given(tmp_path, demos):
    """bank=None builds the default (aggregate) bank for a single-category set."""
    path = save_demos(tmp_path / "a.npz", demos)
    bank = load_reference_bank(path)
    assert bank.two_arm == "aggregate" and bank.num_clips == 3


def test_mixed_categories_are_saved_without_a_bank(tmp_path):
    """A mixed set stores the demos; asking for its bank explains why there is none."""
    mixed = generate_demos("chair", 1) + generate_demos("stick", 1)
    path = save_demos(tmp_path / "mixed.npz", mixed)
    loaded, bank = load_demos(path)
    assert bank is None and len(loaded) == 2
    with pytest.raises(DemoFileError, match=r"mixed.npz.*no reference bank.*chair, stick"):
        load_reference_bank(path)


def test_bank_must_match_the_demos(tmp_path, demos):
    """A bank built from other clips is refused at save time."""
    other = build_reference_bank(generate_demos("coffee_table", 2, seed=5))
    with pytest.raises(ValueError, match="bank's clips"):
        save_demos(tmp_path / "x.npz", demos, other)


def test_version_mismatch_names_file_and_versions(tmp_path, demos):
    """A file of another format version fails with the file, its version and the expected one."""
    good = save_demos(tmp_path / "good.npz", demos)
    old = tmp_path / "old.npz"
    _rewrite(good, old, change={"format_version": np.array(FORMAT_VERSION + 1, dtype=np.int64)})
    for loader in (load_demos, load_reference_bank):
        pattern = rf"old.npz.*version {FORMAT_VERSION + 1}.*reads version {FORMAT_VERSION}"
        with pytest.raises(DemoFileError, match=pattern):
            loader(old)


@pytest.mark.parametrize("array", ["demo_keypoints", "bank_chain_dirs", "format_version"])
def test_missing_array_is_named(tmp_path, demos, array):
    """A file lacking an array fails naming the file and the missing array."""
    good = save_demos(tmp_path / "good.npz", demos)
    broken = tmp_path / "broken.npz"
    _rewrite(good, broken, drop=(array,))
    with pytest.raises(DemoFileError, match=rf"broken.npz.*missing array.*{array}"):
        load_demos(broken)


def test_foreign_and_missing_files(tmp_path):
    """A non-npz file or another npz fails clearly; a missing path raises FileNotFoundError naming it."""
    with pytest.raises(FileNotFoundError, match="nothing.npz"):
        load_demos(tmp_path / "nothing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(DemoFileError, match="junk.npz"):
        load_demos(junk)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(DemoFileError, match=r"other.npz.*missing array.*format"):
        load_demos(other)


def test_files_load_without_pickle(tmp_path, demos):
    """Everything is plain arrays: the file opens with allow_pickle=False and every array is non-object."""
    path = save_demos(tmp_path / "p.npz", demos)
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    assert "demo_meta.npy" in names
    with np.load(path, allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)
        json.loads(str(z["demo_meta"][0]))


def test_default_bank_is_cached_and_regenerated_when_stale(tmp_path, monkeypatch):
    """default_reference_bank generates once under $ROBOTMOVER_CACHE/demos, reuses the file, and rebuilds stale ones."""
    monkeypatch.setenv("ROBOTMOVER_CACHE", str(tmp_path))
    bank = default_reference_bank("stick", seed=4, count=3)
    path = default_demo_file("stick", seed=4, count=3)
    assert path.parent == tmp_path / "demos"
    assert "stick" in path.name and "seed4" in path.name and "n3" in path.name and f"v{FORMAT_VERSION}" in path.name
    mtime = path.stat().st_mtime_ns
    again = default_reference_bank("stick", seed=4, count=3)
    assert path.stat().st_mtime_ns == mtime  # reused, not regenerated
    np.testing.assert_array_equal(again.obj_pos, bank.obj_pos)
    # a stale file (other version) is regenerated in place, atomically: no temporary files remain
    _rewrite(path, path, change={"format_version": np.array(FORMAT_VERSION + 7, dtype=np.int64)})
    fresh = default_reference_bank("stick", seed=4, count=3)
    np.testing.assert_array_equal(fresh.obj_pos, bank.obj_pos)
    with np.load(path, allow_pickle=False) as z:
        assert int(z["format_version"]) == FORMAT_VERSION
    path.write_bytes(b"truncated")
    assert default_reference_bank("stick", seed=4, count=3).num_clips == 3
    assert [p.name for p in path.parent.iterdir() if p.name.endswith(".tmp")] == []
    # the key separates seeds, counts and two-arm modes
    assert default_demo_file("stick", seed=5, count=3) != path
    two = default_reference_bank("coffee_table", count=2, two_arm="right")
    assert two.two_arm == "right" and set(two.active_arm) == {1}
    with pytest.raises(ValueError, match="unknown default demonstration set"):
        default_reference_bank("sofa")


def test_default_cache_dir_falls_back_to_home(tmp_path, monkeypatch):
    """Without $ROBOTMOVER_CACHE the cache lives in ~/.cache/robotmover/demos."""
    monkeypatch.delenv("ROBOTMOVER_CACHE", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    path = default_demo_file("chair", count=1)
    assert path.parent == tmp_path / ".cache" / "robotmover" / "demos"
    assert os.path.isfile(path)


def test_named_sizes_and_seeds_of_the_default_sets(tmp_path):
    """`chair-n<count>` is the default set grown: its first 50 clips are the default set's and the
    default set's held-out clips stay held out; `chair-seed<k>` is another generator seed's set; a
    name of no set is None (a file name, then) and a set of no clips is refused."""
    from robotmover.demos.storage import default_reference_bank, named_reference_bank, named_set

    assert named_set("chair-n250") == ("chair", "both", 250, 0)
    assert named_set("chair-seed1") == ("chair", "both", 50, 1)
    assert named_set("table-n12-seed3") == ("table", "both", 12, 3)
    assert named_set("two-arm-mixed") == ("coffee_table", "both", 50, 0)
    for not_a_set in ("chair", "sofa-n3", "chair-n3.npz", "runs/chair-n3", "chair-seed", "coffee_table-n4"):
        assert named_set(not_a_set) is None, not_a_set
    with pytest.raises(ValueError, match="at least 1 clip"):
        named_set("stick-n0")
    with pytest.raises(ValueError, match="unknown demonstration set"):
        named_reference_bank("chair")
    rng = np.random.default_rng()
    n = int(rng.integers(51, 70))
    own = default_reference_bank("chair", cache_dir=tmp_path)
    grown = named_reference_bank(f"chair-n{n}", cache_dir=tmp_path)
    assert grown.num_clips == n and grown.clip_names[:50] == own.clip_names
    for c in rng.choice(50, 5, replace=False):
        np.testing.assert_array_equal(grown.obj_pos[grown.clip_slice(c)], own.obj_pos[own.clip_slice(c)])
        np.testing.assert_array_equal(grown.chain_nodes[grown.clip_slice(c)], own.chain_nodes[own.clip_slice(c)])
    held = {own.clip_names[i] for i in own.split("eval")}
    assert len(held) == 10
    assert held <= {grown.clip_names[i] for i in grown.split("eval")}
    assert not held & {grown.clip_names[i] for i in grown.split("train")}
    other = named_reference_bank("chair-n3-seed1", cache_dir=tmp_path)
    assert other.clip_names == own.clip_names[:3]
    for c in range(3):
        assert not np.allclose(other.obj_pos[other.clip_slice(c)][:40], own.obj_pos[own.clip_slice(c)][:40])


def test_demo_file_of_maps_a_set_name_to_its_cached_file_and_a_path_to_itself(tmp_path):
    """What `EnvConfig.demos` names, as a file: a default set's cache file for a set name (the file the
    env, score_by_mode and pull_probe then load), the path itself for anything else."""
    import pathlib

    from robotmover.demos import demo_file_of
    from robotmover.demos.storage import named_demo_file

    assert demo_file_of("chair-n8") == named_demo_file("chair-n8") and demo_file_of("chair-n8").is_file()
    assert demo_file_of(tmp_path / "mine.npz") == tmp_path / "mine.npz"
    assert demo_file_of("runs/chair-n3.npz") == pathlib.Path("runs/chair-n3.npz")


def test_a_run_takes_a_named_set_and_names_a_missing_file():
    import dataclasses

    from robotmover.config import EnvConfig
    from robotmover.train.config import TrainConfig
    from robotmover.train.runner import _preflight

    cfg = TrainConfig()
    _preflight(dataclasses.replace(cfg, env=dataclasses.replace(EnvConfig(device="cpu"), demos="chair-n60")))
    with pytest.raises(FileNotFoundError, match="chair-n60x"):
        _preflight(dataclasses.replace(cfg, env=dataclasses.replace(EnvConfig(device="cpu"), demos="chair-n60x")))
