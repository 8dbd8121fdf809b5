"""A diagnostic, never a product path: the player's track read from RAM instead of pixels.

``oracle-track`` gives each model frame what a perfect agent locator and a perfect HUD reader
would: his position in screen pixels (x/160, y/210, from RAM by the mapping measured on the
demo: x_px = RAM x + 2.5, y_px = 315 - RAM y), his displacement over the next 5 frames
(/8, zero across a room change), a visible flag (0 across a room change), spare lives / 5 and
the eight inventory bits: 15 values. Set beside ``agent-track`` (the same quantities found from
pixels) it shows how much of the accuracy gap is perception. It reads the clip's RAM trace, so
the feature cache computes it without the emulator; it cannot run on screens (shaping, task
retrieval), and says so.
"""

from __future__ import annotations

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.encoders.base import PairFeatures
from extlearn.game import ram as R

ORACLE_VERSION = 1


class OracleTrack(PairFeatures):
    reads_ram = True  # the feature cache hands it RAM rows, not screens
    dim = 15
    name = f"oracle-track-v{ORACLE_VERSION}"

    def encode(self, frames: np.ndarray) -> np.ndarray:
        raise ExtlearnError("image encoder oracle-track reads RAM, not screens: it is a diagnostic for "
                            "`align train`/`align eval` pair figures only")

    @staticmethod
    def encode_ram(now: np.ndarray, later: np.ndarray) -> np.ndarray:
        """RAM (N, 128) at each model frame and 5 frames later -> (N, 15) features."""
        now, later = now.astype(np.float32), later.astype(np.float32)
        same = now[:, R.ROOM] == later[:, R.ROOM]
        x, y = now[:, R.PLAYER_X] + 2.5, 315.0 - now[:, R.PLAYER_Y]
        dx = np.where(same, later[:, R.PLAYER_X] - now[:, R.PLAYER_X], 0.0)
        dy = np.where(same, -(later[:, R.PLAYER_Y] - now[:, R.PLAYER_Y]), 0.0)
        inv = now[:, R.INVENTORY].astype(np.uint8)
        bits = np.unpackbits(inv[:, None], axis=1).astype(np.float32)
        return np.column_stack([x / 160.0, y / 210.0, dx / 8.0, dy / 8.0, np.ones(len(now)), same.astype(np.float32),
                                now[:, R.LIVES] / 5.0, bits]).astype(np.float32)
