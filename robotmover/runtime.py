"""Warp start-up shared by the library, the CLI and the tests."""

from __future__ import annotations

import re

from robotmover.errors import DeviceError

__all__ = ["init_warp"]


def init_warp(device: str | None = None) -> str:
    """Initialise Warp quietly and resolve ``device``: None means cuda:0 when present, else cpu.

    Raises:
        DeviceError: (a RuntimeError) the device is not 'cpu', 'cuda' or 'cuda:<index>', or this
            machine has no such device; the message lists the devices it has.
    """
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # no line per loaded module
    wp.init()
    if device is None:
        return "cuda:0" if wp.is_cuda_available() else "cpu"
    count = wp.get_cuda_device_count() if wp.is_cuda_available() else 0
    have = ", ".join(["cpu", *(f"cuda:{i}" for i in range(count))])
    m = re.fullmatch(r"cpu|cuda(?::(\d+))?", device)
    if m is None:
        raise DeviceError(f"unknown device {device!r}; this machine has {have}")
    if device.startswith("cuda"):
        index = int(m.group(1) or 0)
        if index >= count:
            raise DeviceError(f"device {device!r} asked for, but Warp finds {count or 'no'} CUDA device"
                              f"{'s' if count != 1 else ''}; this machine has {have}"
                              + ("; pass --device cpu to run here (a checkpoint trained on a GPU asks for its "
                                 "training device unless --device names another)" if count == 0 else ""))
    return device
