"""What the CLI verbs of ``train/`` share: accepted file suffixes and where a checkpoint's run folder is."""

from __future__ import annotations

import pathlib

__all__ = ["IMAGE_SUFFIXES", "USD_SUFFIXES", "run_dir_of"]

USD_SUFFIXES = (".usda", ".usdc", ".usd")
IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def run_dir_of(checkpoint) -> pathlib.Path:
    """The run folder of ``checkpoint``: the folder itself; for a file in a run's ``checkpoints/`` that
    run (``<run>/checkpoints/latest.pt``), for any other file its own folder (a slim
    ``docs/results/<run>/policy.pt``, whose evaluations must land beside it, not one folder up where
    every run of that folder would write over the others')."""
    p = pathlib.Path(checkpoint)
    if p.is_dir():
        return p
    return p.parent.parent if p.parent.name == "checkpoints" else p.parent
