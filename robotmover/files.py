"""Writing files safely: atomic replacement with ordinary permissions, outputs checked before the work."""

from __future__ import annotations

import os
import pathlib
import tempfile

__all__ = ["atomic_write", "check_writable", "file_mode", "write_json"]


def file_mode() -> int:
    """The mode a plain ``open(path, "w")`` gives a new file here: 0o666 less the umask (0o644 usually)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path, write) -> pathlib.Path:
    """Write ``path`` through ``write(file)`` into a temporary file beside it, then rename it into place.

    A reader sees the old file or the complete new one, never a torn one (the data is flushed to
    disk before the rename). The file gets :func:`file_mode`'s permissions, like any other output,
    not ``mkstemp``'s 0600.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, file_mode())
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_json(path, obj, *, indent: int = 1) -> pathlib.Path:
    """``obj`` as JSON at ``path``, atomically (:func:`atomic_write`); the probes' and reports' writer."""
    import json

    text = json.dumps(obj, indent=indent).encode()
    return atomic_write(path, lambda f: f.write(text))


def check_writable(path, *, what: str = "output", suffixes: tuple[str, ...] | None = None) -> pathlib.Path:
    """Fail now, before any work, if ``path`` cannot be written later.

    ``path`` is a file or folder to be created (or replaced). The nearest existing ancestor must be
    a folder we can create files in; a file standing where a folder is needed is an error. Nothing
    is left behind: the probe is an anonymous temporary file. ``suffixes`` restricts the extension.

    Raises:
        ValueError: the extension is not one of ``suffixes``.
        OSError: (with the path named) the location cannot be written.
    """
    path = pathlib.Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ValueError(f"{what} {path}: the file name must end in {' or '.join(suffixes)}")
    if path.is_dir() and suffixes is not None:
        raise IsADirectoryError(21, f"{what} is a folder, expected a file", str(path))
    probe = path if path.is_dir() else path.parent
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise NotADirectoryError(20, f"{what} cannot be created: {probe} is a file, not a folder", str(path))
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as e:
        raise PermissionError(e.errno, f"{what} cannot be written in {probe} ({e.strerror})", str(path)) from None
    if path.exists() and not path.is_dir() and not os.access(path, os.W_OK):
        raise PermissionError(13, f"{what} exists and is read-only", str(path))
    return path
