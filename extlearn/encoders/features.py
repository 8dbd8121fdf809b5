"""Image features of screens by an encoder spec: the registry's names (``IMAGE_ENCODERS``), joined
by commas. Apart from the encoders' own modules, which the registry imports and which import none
of it."""

from __future__ import annotations

import numpy as np

from extlearn.data.clip import MOTION_GAP
from extlearn.encoders.registry import make_image_encoder


class ImageFeatures:
    """One image encoder or several side by side (``"a,b"``), applied at chosen frames of a
    sequence of screens; what the feature cache stores for a clip, computed on the fly (task
    trajectories, a user's demo clips)."""

    def __init__(self, spec: str, threads: int = 1):
        self.encoders = [make_image_encoder(n.strip(), threads) for n in spec.split(",")]
        self.name = "+".join(e.name for e in self.encoders)

    def encode_at(self, screens: np.ndarray, indices) -> np.ndarray:
        """screens (T, 210, 160, 3); indices into it -> (len(indices), total dim)."""
        indices = list(indices)
        later = [min(i + MOTION_GAP, len(screens) - 1) for i in indices]
        return self.encode_pairs(np.stack([screens[indices], screens[later]], 1))

    def encode_pairs(self, pairs: np.ndarray) -> np.ndarray:
        """(N, 2, 210, 160, 3): each model frame and the screen ``MOTION_GAP`` frames after it
        -> (N, total dim). Appearance encoders read the first screen, motion encoders both."""
        if len(pairs) == 0:
            return np.zeros((0, sum(e.dim for e in self.encoders)), dtype=np.float32)
        parts = [e.encode(pairs) if getattr(e, "pairs", False) else e.encode(pairs[:, 0]) for e in self.encoders]
        return np.concatenate(parts, 1)
