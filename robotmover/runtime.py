"""Warp start-up shared by the library, the CLI and the tests."""

from __future__ import annotations


def init_warp(device: str | None = None) -> str:
    """Initialise Warp quietly and resolve ``device``: None means cuda:0 when present, else cpu.

    Raises:
        RuntimeError: a CUDA device is asked for where Warp finds none.
    """
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # no line per loaded module
    wp.init()
    if device is None:
        return "cuda:0" if wp.is_cuda_available() else "cpu"
    if device.startswith("cuda") and not wp.is_cuda_available():
        raise RuntimeError(f"device {device!r} asked for, but Warp finds no CUDA device")
    return device
