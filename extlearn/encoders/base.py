"""What every encoder offers; another encoder is one new class with these members."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class ImageEncoder(Protocol):
    """Optional flags: ``pairs = True`` — ``encode`` gets (N, 2, 210, 160, 3), each model frame
    and the screen 5 frames later (motion, the agent locator's fallback); ``reads_ram = True``
    — a RAM diagnostic, whose ``encode_ram(now, later)`` the feature cache calls instead."""

    name: str  # names the weights; part of the cache key and of checkpoints
    dim: int

    def encode(self, frames: np.ndarray) -> np.ndarray:
        """(N, 210, 160, 3) uint8 RGB screens -> (N, dim) float32."""


class PairFeatures:
    """An image encoder made by hand, without weights, that reads each model frame with the screen 5
    frames later (``pairs``); having nothing to run, it takes no threads."""

    pairs = True

    def __init__(self, threads: int = 1):
        pass


class TextEncoder(Protocol):
    name: str
    dim: int
    max_tokens: int

    def encode(self, texts: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """-> token features (N, max_tokens, dim) float32, mask (N, max_tokens) bool (True =
        a real token), pooled sentence vectors (N, dim) float32."""
