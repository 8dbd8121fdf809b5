"""What every encoder offers; another encoder is one new class with these members."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class ImageEncoder(Protocol):
    name: str  # names the weights; part of the cache key and of checkpoints
    dim: int

    def encode(self, frames: np.ndarray) -> np.ndarray:
        """(N, 210, 160, 3) uint8 RGB screens -> (N, dim) float32."""


class TextEncoder(Protocol):
    name: str
    dim: int
    max_tokens: int

    def encode(self, texts: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """-> token features (N, max_tokens, dim) float32, mask (N, max_tokens) bool (True =
        a real token), pooled sentence vectors (N, dim) float32."""
