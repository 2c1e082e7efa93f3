"""The versioned ``.npz`` demonstration file and the cached default synthetic sets.

A file holds the raw demonstrations (native frame rate, concatenated along time) and,
optionally, the reference bank built from them (the extracted chains and reference tracks at
20 Hz). Everything is stored as plain numpy arrays (strings as unicode arrays), so files load
with ``allow_pickle=False``. Layout (``D`` demos with ``T_d`` frames, ``F`` bank frames,
``C = D`` clips):

====================================  =================  ==================================
array                                 shape / dtype      meaning
====================================  =================  ==================================
``format``, ``format_version``        str, int64         ``robotmover.demos``, ``FORMAT_VERSION``
``keypoint_names``                    [11] str           ``KEYPOINTS`` when written
``demo_names`` / ``_categories`` /    [D] str            per demo
``_object_names`` / ``_sources`` /
``_meta`` (JSON)
``demo_fps`` / ``demo_length``        [D] f8 / i8        frame rate [Hz], frames T_d
``demo_obj_pos`` / ``demo_obj_quat``  [sum T, 3 / 4] f8  object root pose
``demo_keypoints``                    [sum T, 11, 3] f8  human keypoints
``demo_contact``                      [sum T, 2] u1      (left, right) contact
``demo_pelvis_heading``               [sum T] f8         demonstrator heading [rad]
``has_bank``                          bool               whether ``bank_*`` arrays follow
``bank_<field>``                      see ReferenceBank  every bank array, e.g. ``bank_chain_dirs``,
                                                        ``bank_two_arm_style`` (per-clip label; computed when absent)
``bank_clip_names`` / ``..._object_names``  [C] str
``bank_category`` / ``bank_object_name`` / ``bank_two_arm``  str;  ``bank_dt``  f8
``generator``                         str (JSON)         how a cached synthetic set was made, or ""
====================================  =================  ==================================
"""

from __future__ import annotations

import json
import os
import re
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from robotmover.demos.data import KEYPOINTS, Demonstration
from robotmover.demos.processing import BANK_CLIP_FIELDS, BANK_FRAME_FIELDS, ReferenceBank, build_reference_bank

__all__ = [
    "DemoFile",
    "DemoFileError",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "cache_root",
    "default_demo_file",
    "default_reference_bank",
    "load_demos",
    "load_reference_bank",
    "NAMED_SETS",
    "named_demo_file",
    "demo_file_of",
    "named_reference_bank",
    "named_set",
    "save_demos",
]

FORMAT_NAME = "robotmover.demos"
FORMAT_VERSION = 1
"""Version of the ``.npz`` layout; files of another version are refused with a clear message."""

_DEMO_ARRAYS = ("keypoint_names", "demo_names", "demo_categories", "demo_object_names", "demo_sources", "demo_meta",
                "demo_fps", "demo_length", "demo_obj_pos", "demo_obj_quat", "demo_keypoints", "demo_contact",
                "demo_pelvis_heading", "has_bank")
_BANK_SCALARS = ("bank_clip_names", "bank_clip_object_names", "bank_category", "bank_object_name", "bank_dt",
                 "bank_two_arm")


class DemoFileError(ValueError):
    """A demonstration file is malformed, of another format version or lacks an array."""


class DemoFile(NamedTuple):
    """Contents of a demonstration file: ``demos, bank = load_demos(path)``."""

    demos: list[Demonstration]
    bank: ReferenceBank | None


def _str_array(items) -> np.ndarray:
    return np.array([str(s) for s in items], dtype=np.str_)


def _meta_json(demo: Demonstration) -> str:
    try:
        return json.dumps(demo.meta, sort_keys=True)
    except (TypeError, ValueError) as e:
        raise ValueError(f"demo {demo.name!r}: field 'meta' is not JSON-serialisable ({e})") from None


def _pack(demos: list[Demonstration], bank: ReferenceBank | None, generator: dict | None) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT_NAME),
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "keypoint_names": _str_array(KEYPOINTS),
        "demo_names": _str_array(d.name for d in demos),
        "demo_categories": _str_array(d.category for d in demos),
        "demo_object_names": _str_array(d.object_name for d in demos),
        "demo_sources": _str_array(d.source for d in demos),
        "demo_meta": _str_array(_meta_json(d) for d in demos),
        "demo_fps": np.array([d.fps for d in demos], dtype=np.float64),
        "demo_length": np.array([d.num_frames for d in demos], dtype=np.int64),
        "demo_obj_pos": np.concatenate([d.obj_pos for d in demos]),
        "demo_obj_quat": np.concatenate([d.obj_quat for d in demos]),
        "demo_keypoints": np.concatenate([d.keypoints for d in demos]),
        "demo_contact": np.concatenate([d.contact for d in demos]).astype(np.uint8),
        "demo_pelvis_heading": np.concatenate([d.pelvis_heading for d in demos]),
        "has_bank": np.array(bank is not None),
        "generator": np.array(json.dumps(generator, sort_keys=True) if generator else ""),
    }
    if bank is not None:
        for f, a in bank.frame_arrays().items():
            arrays[f"bank_{f}"] = a
        arrays["bank_clip_names"] = _str_array(bank.clip_names)
        arrays["bank_clip_object_names"] = _str_array(bank.clip_object_names)
        arrays["bank_category"] = np.array(bank.category)
        arrays["bank_object_name"] = np.array(bank.object_name)
        arrays["bank_dt"] = np.array(bank.dt, dtype=np.float64)
        arrays["bank_two_arm"] = np.array(bank.two_arm)
    return arrays


def _atomic_savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write an npz next to ``path`` under a temporary name, then rename it into place.

    The file gets the umask's ordinary mode (0644 usually), like checkpoints, not mkstemp's 0600."""
    from robotmover.files import atomic_write

    atomic_write(path, lambda f: np.savez_compressed(f, **arrays))


def save_demos(path, demos, bank: ReferenceBank | None = None, *, generator: dict | None = None) -> Path:
    """Write demonstrations (and their reference bank) to a versioned ``.npz`` file, atomically.

    Args:
        path: destination file; parent directories are created.
        demos: the raw demonstrations.
        bank: their reference bank. ``None`` builds it (default ``two_arm='aggregate'``) when all
            demos share one category; mixed-category files are written without a bank.
        generator: optional JSON-serialisable description of how the set was made.

    Returns:
        The path written.

    Raises:
        ValueError: no demos, or a bank whose clips are not these demos.
    """
    demos = list(demos)
    if not demos:
        raise ValueError("save_demos: no demonstrations to save")
    if bank is None and len({d.category for d in demos}) == 1:
        bank = build_reference_bank(demos)
    if bank is not None:
        if list(bank.clip_names) != [d.name for d in demos]:
            raise ValueError("save_demos: the bank's clips are not the given demonstrations (names or order differ)")
        bank.validate()
    path = Path(path)
    _atomic_savez(path, _pack(demos, bank, generator))
    return path


def _require(z, path: Path, names) -> None:
    missing = [n for n in names if n not in z.files]
    if missing:
        raise DemoFileError(f"{path}: missing array(s) {', '.join(missing)} (format {FORMAT_NAME} v{FORMAT_VERSION})")


def _open(path) -> tuple[Path, np.lib.npyio.NpzFile]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"demonstration file not found: {path}")
    if not zipfile.is_zipfile(path):  # numpy would go on to suggest allow_pickle=True: never
        raise DemoFileError(f"{path}: not a {FORMAT_NAME} .npz file (not a zip archive)")
    try:
        z = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as e:
        raise DemoFileError(f"{path}: not a {FORMAT_NAME} .npz file ({e})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise DemoFileError(f"{path}: not a {FORMAT_NAME} .npz file (holds a single array)")
    _require(z, path, ("format", "format_version"))
    if str(z["format"]) != FORMAT_NAME:
        raise DemoFileError(f"{path}: format {str(z['format'])!r} is not {FORMAT_NAME!r}")
    version = int(z["format_version"])
    if version != FORMAT_VERSION:
        raise DemoFileError(f"{path}: format version {version}, but this robotmover reads version {FORMAT_VERSION}; "
                            "regenerate or re-import the file")
    return path, z


def _two_arm_labels(z, kwargs: dict) -> np.ndarray:
    """Two-arm labels of a file written before banks stored them: a clip's stored meta label, else
    classified from the bank's arm chains (:func:`~robotmover.demos.processing.classify_two_arm`)."""
    from robotmover.demos.processing import ARM_NAMES, classify_two_arm

    starts, lengths = kwargs["clip_start"], kwargs["clip_length"]
    metas = [json.loads(str(m)) for m in z["demo_meta"]] if "demo_meta" in z.files else [{}] * len(starts)
    out = np.zeros(len(starts), dtype=np.int32)
    for c, (s, n) in enumerate(zip(starts, lengths)):
        sl = slice(int(s), int(s) + int(n))
        both = (kwargs["arm_contact"][sl] > 0.5).all(axis=1)
        dominant = "both" if (ARM_NAMES[int(kwargs["active_arm"][c])] == "both" or both.mean() >= 0.2) else "left"
        label = metas[c].get("two_arm_style") if c < len(metas) and dominant == "both" else None
        out[c] = classify_two_arm(kwargs["arm_chain_nodes"][sl], kwargs["obj_quat"][sl], kwargs["arm_contact"][sl],
                                  dominant=dominant, label=label)
    return out


def _read_bank(z, path: Path) -> ReferenceBank | None:
    if not bool(z["has_bank"]):
        return None
    optional = {"two_arm_style"}  # written since the two-arm sets; older files get it computed on read
    names = [f"bank_{f}" for f in list(BANK_FRAME_FIELDS) + list(BANK_CLIP_FIELDS) if f not in optional]
    _require(z, path, names + list(_BANK_SCALARS))
    kwargs = {f: np.ascontiguousarray(z[f"bank_{f}"]) for f in list(BANK_FRAME_FIELDS) + list(BANK_CLIP_FIELDS)
              if f"bank_{f}" in z.files}
    if "two_arm_style" not in kwargs:
        kwargs["two_arm_style"] = _two_arm_labels(z, kwargs)
    bank = ReferenceBank(
        clip_names=[str(s) for s in z["bank_clip_names"]],
        clip_object_names=[str(s) for s in z["bank_clip_object_names"]],
        category=str(z["bank_category"]), object_name=str(z["bank_object_name"]), dt=float(z["bank_dt"]),
        two_arm=str(z["bank_two_arm"]), **kwargs,
    )
    try:
        bank.validate()
    except ValueError as e:
        raise DemoFileError(f"{path}: {e}") from None
    return bank


def load_demos(path) -> DemoFile:
    """Read a demonstration file written by :func:`save_demos`.

    Returns:
        ``DemoFile(demos, bank)``; ``bank`` is ``None`` for files saved without one.

    Raises:
        FileNotFoundError: no such file.
        DemoFileError: another format or version, a missing array, or inconsistent contents.
    """
    path, z = _open(path)
    with z:
        _require(z, path, _DEMO_ARRAYS)
        if tuple(str(s) for s in z["keypoint_names"]) != KEYPOINTS:
            raise DemoFileError(f"{path}: keypoint order {list(z['keypoint_names'])} differs from {list(KEYPOINTS)}")
        lengths = z["demo_length"].astype(np.int64)
        total = int(lengths.sum())
        for a in ("demo_obj_pos", "demo_obj_quat", "demo_keypoints", "demo_contact", "demo_pelvis_heading"):
            if z[a].shape[0] != total:
                raise DemoFileError(f"{path}: array {a} has {z[a].shape[0]} rows, demo_length sums to {total}")
        bounds = np.concatenate([[0], np.cumsum(lengths)])
        pos, quat, kp = z["demo_obj_pos"], z["demo_obj_quat"], z["demo_keypoints"]
        contact, heading = z["demo_contact"].astype(bool), z["demo_pelvis_heading"]
        demos = []
        for i, name in enumerate(z["demo_names"]):
            sl = slice(int(bounds[i]), int(bounds[i + 1]))
            try:
                demos.append(Demonstration(
                    name=str(name), category=str(z["demo_categories"][i]), object_name=str(z["demo_object_names"][i]),
                    fps=float(z["demo_fps"][i]), obj_pos=pos[sl], obj_quat=quat[sl], keypoints=kp[sl],
                    contact=contact[sl], pelvis_heading=heading[sl], source=str(z["demo_sources"][i]),
                    meta=json.loads(str(z["demo_meta"][i])),
                ))
            except ValueError as e:
                raise DemoFileError(f"{path}: {e}") from None
        bank = _read_bank(z, path)
    if bank is not None and bank.clip_names != [d.name for d in demos]:
        raise DemoFileError(f"{path}: the bank's clips do not match the stored demonstrations")
    return DemoFile(demos, bank)


def load_reference_bank(path) -> ReferenceBank:
    """Read only the reference bank of a demonstration file.

    Raises:
        FileNotFoundError: no such file.
        DemoFileError: another format or version, a missing array, or a file without a bank.
    """
    path, z = _open(path)
    with z:
        _require(z, path, ("has_bank",))
        bank = _read_bank(z, path)
        if bank is None:
            cats = sorted({str(c) for c in z["demo_categories"]}) if "demo_categories" in z.files else []
            raise DemoFileError(f"{path}: holds no reference bank (its demonstrations span categories "
                                f"{', '.join(cats) or '?'}); build one per category with build_reference_bank")
    return bank


# ------------------------------------------------------------------------------------------
# cached default sets


def cache_root() -> Path:
    """``${ROBOTMOVER_CACHE:-~/.cache/robotmover}/demos``."""
    base = os.environ.get("ROBOTMOVER_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "robotmover")
    return Path(base) / "demos"


def _generator_key(name: str, seed: int, count: int, two_arm: str, style: str = "both") -> dict:
    from robotmover.demos.synthetic import GENERATOR_VERSION

    key = {"object": name, "seed": int(seed), "count": int(count), "two_arm": two_arm,
           "generator_version": GENERATOR_VERSION, "format_version": FORMAT_VERSION}
    if style != "both":
        key["style"] = style
    return key


NAMED_SETS: dict[str, tuple[str, str, int]] = {
    "two-arm-symmetric": ("coffee_table", "symmetric", 50),
    "two-arm-asymmetric": ("coffee_table", "asymmetric", 50),
    "two-arm-mixed": ("coffee_table", "both", 50),
}
"""Default demonstration sets by name (``EnvConfig.demos`` / ``--demos`` take these as well as files):
(object, two-arm style, clips) of synthetic two-arm coffee-table clips, symmetric, asymmetric or both
alternating; 50 clips each, so the held-out split (every 5th) has 10, as the chair set's.

One-arm default sets of another size or generator seed are named too (:func:`named_set`):
``<category>-n<count>[-seed<seed>]`` or ``<category>-seed<seed>``, e.g. ``chair-n250`` (the default 50
chair clips and 200 more: the first clips of a set do not depend on its size, and the 10 clips the
default set holds out stay held out among its 50) or ``chair-seed1`` (50 clips of another generator
seed: none of them is in any seed-0 set)."""

_SIZED_SET = re.compile(r"^(?P<cat>chair|table|stick)(?:-n(?P<count>\d+))?(?:-seed(?P<seed>\d+))?$")


def named_set(name: str) -> tuple[str, str, int, int] | None:
    """``(object, two-arm style, clips, generator seed)`` of the default set called ``name``, or None when
    ``name`` names none (a file, then). Names: the keys of :data:`NAMED_SETS`, and
    ``<category>-n<count>[-seed<seed>]`` / ``<category>-seed<seed>`` for the one-arm categories."""
    from robotmover.demos.synthetic import DEFAULT_COUNTS

    if name in NAMED_SETS:
        obj, style, count = NAMED_SETS[name]
        return obj, style, count, 0
    m = _SIZED_SET.match(name)
    if m is None or (m["count"] is None and m["seed"] is None):
        return None
    count = DEFAULT_COUNTS[m["cat"]] if m["count"] is None else int(m["count"])
    if count < 1:
        raise ValueError(f"demonstration set {name!r}: a set needs at least 1 clip")
    return m["cat"], "both", count, 0 if m["seed"] is None else int(m["seed"])


def named_demo_file(name: str, *, seed: int | None = None, count: int | None = None, cache_dir=None) -> Path:
    """The cached file of the default set called ``name`` (:func:`named_set`), generated on first use;
    ``seed`` and ``count`` override the name's."""
    spec = named_set(name)
    if spec is None:
        raise ValueError(f"unknown demonstration set {name!r}; named sets: {', '.join(NAMED_SETS)}, "
                         "and <chair|table|stick>-n<count>[-seed<seed>] or <category>-seed<seed>")
    obj, style, default_count, default_seed = spec
    return default_demo_file(obj, seed=default_seed if seed is None else seed,
                             count=default_count if count is None else count, style=style, cache_dir=cache_dir)


def named_reference_bank(name: str, *, seed: int | None = None, count: int | None = None,
                         cache_dir=None) -> ReferenceBank:
    """The reference bank of :func:`named_demo_file`."""
    return load_reference_bank(named_demo_file(name, seed=seed, count=count, cache_dir=cache_dir))


def demo_file_of(demos: str | os.PathLike) -> Path:
    """The file ``EnvConfig.demos`` names: a default set's cached file (:func:`named_demo_file`) for a set
    name, else the path as given."""
    return named_demo_file(str(demos)) if named_set(str(demos)) else Path(demos)


def default_demo_file(category: str = "chair", *, seed: int = 0, count: int | None = None,
                      two_arm: str = "aggregate", style: str = "both", cache_dir=None) -> Path:
    """Path of the cached default synthetic set, generating it when missing or stale.

    Args:
        category: 'chair', 'table' or 'stick' (one-arm sets on the default object of that
            category), or 'coffee_table' (two-arm set, category table).
        seed: generator seed.
        count: number of clips (default: 50 chair, 30 table, 40 stick, 20 coffee_table).
        two_arm: bank chain of two-arm clips: 'aggregate', 'left' or 'right'.
        style: two-arm clips' style (``coffee_table``): 'symmetric', 'asymmetric' or 'both' (alternating).
        cache_dir: directory to use instead of :func:`cache_root`.

    Returns:
        The file ``<cache>/<category>[-<style>]-seed<seed>-n<count>-<two_arm>-v<format>.<generator>.npz``.
    """
    from robotmover.demos.synthetic import DEFAULT_COUNTS, GENERATOR_VERSION, SYNTHETIC_OBJECTS, generate_demos

    from robotmover.demos.processing import TWO_ARM_CHOICES

    if category not in SYNTHETIC_OBJECTS:
        raise ValueError(f"unknown default demonstration set {category!r}; expected one of {SYNTHETIC_OBJECTS}")
    if two_arm not in TWO_ARM_CHOICES:
        raise ValueError(f"two_arm must be one of {TWO_ARM_CHOICES}, got {two_arm!r}")
    from robotmover.demos.synthetic import TWO_ARM_MODES, TWO_ARM_OBJECTS

    if style not in TWO_ARM_MODES:
        raise ValueError(f"style must be one of {TWO_ARM_MODES}, got {style!r}")
    if style != "both" and category not in TWO_ARM_OBJECTS:
        raise ValueError(f"a two-arm style applies to two-arm sets ({', '.join(TWO_ARM_OBJECTS)}), not {category!r}")
    count = DEFAULT_COUNTS[category] if count is None else int(count)
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    key = _generator_key(category, seed, count, two_arm, style)
    root = Path(cache_dir) if cache_dir is not None else cache_root()
    tag = category if style == "both" else f"{category}-{style}"
    path = root / f"{tag}-seed{seed}-n{count}-{two_arm}-v{FORMAT_VERSION}.{GENERATOR_VERSION}.npz"
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                if "generator" in z.files and str(z["generator"]) and json.loads(str(z["generator"])) == key:
                    load_reference_bank(path)  # also checks the format version and every array
                    return path
        except (DemoFileError, OSError, ValueError, zipfile.BadZipFile, EOFError):
            pass  # stale or corrupt: regenerate below
    demos = generate_demos(category, count, seed=seed, two_arm=style)
    bank = build_reference_bank(demos, two_arm=two_arm)
    return save_demos(path, demos, bank, generator=key)


def default_reference_bank(category: str = "chair", *, seed: int = 0, count: int | None = None,
                           two_arm: str = "aggregate", style: str = "both", cache_dir=None) -> ReferenceBank:
    """The default synthetic reference bank of a category, generated once and cached.

    See :func:`default_demo_file` for the arguments. No download is needed: the set is
    generated deterministically from ``seed`` and cached under
    ``${ROBOTMOVER_CACHE:-~/.cache/robotmover}/demos/``.
    """
    return load_reference_bank(default_demo_file(category, seed=seed, count=count, two_arm=two_arm, style=style,
                                                 cache_dir=cache_dir))
