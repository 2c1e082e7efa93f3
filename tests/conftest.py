"""Shared pytest fixtures: Warp on CPU always, CUDA as well when a GPU is present."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.path.expanduser("~"), ".cache", "robotmover", "warp"))


def _devices() -> list[str]:
    import warp as wp

    from robotmover.runtime import init_warp

    init_warp("cpu")
    devs = ["cpu"]
    if wp.is_cuda_available():
        devs.append("cuda:0")
    return devs


DEVICES = _devices()


@pytest.fixture(params=DEVICES)
def device(request) -> str:
    """Every device this machine has: 'cpu', and 'cuda:0' when a GPU is present."""
    return request.param
