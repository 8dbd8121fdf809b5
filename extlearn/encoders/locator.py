"""Where Panama Joe is on a screen, from pixels alone (RAM only checks it, in tests and bench).

The colour rule: his head colour (228, 111, 111) is drawn on him and on nothing else in the
play area (measured over the demo; OCAtari, object-centric Atari 2023, finds him by the same
colours). Its centroid is his position: pixel x ≈ RAM x + 2.7, pixel y ≈ 315 − RAM y
(``bench/locator.py`` measures it on every frame of the demo). Where the colour is absent
(death flashes, the frames of a room change, a hidden sprite) the fallback is the largest
moving blob of the difference to a second screen, when one is given; otherwise the player is
reported not visible.
"""

from __future__ import annotations

import cv2
import numpy as np

from extlearn.game import ram as R

HEAD = (228, 111, 111)
PLAY_TOP = 47  # rows above hold the score, lives and inventory
MIN_HEAD_PIXELS = 2
SCREEN_H, SCREEN_W = 210, 160


def _head_mask(screens: np.ndarray) -> np.ndarray:
    s = screens[..., PLAY_TOP:, :, :]
    return (s[..., 0] == HEAD[0]) & (s[..., 1] == HEAD[1]) & (s[..., 2] == HEAD[2])


def locate(screens: np.ndarray, later: np.ndarray | None = None) -> np.ndarray:
    """(N, 210, 160, 3) screens -> (N, 3) float32 rows ``[x, y, visible]`` in pixels: visible 1
    where the colour rule found him, 0.5 where only the moving-blob fallback did (a guess: it
    may be an enemy), 0 where neither (x, y = 0). ``later``: screens a few frames on, for the
    fallback."""
    screens = np.asarray(screens)
    single = screens.ndim == 3
    if single:
        screens = screens[None]
        later = None if later is None else np.asarray(later)[None]
    mask = _head_mask(screens)
    out = np.zeros((len(screens), 3), dtype=np.float32)
    # centroids of every screen at once: sums of pixel indices are whole numbers, so the mean is
    # the same float as averaging each screen's nonzero() coordinates
    counts = mask.sum((1, 2))
    found = counts >= MIN_HEAD_PIXELS
    if found.any():
        m, n = mask[found], counts[found]
        out[found, 0] = (m.sum(1) @ np.arange(m.shape[2])) / n
        out[found, 1] = (m.sum(2) @ np.arange(m.shape[1])) / n + PLAY_TOP
        out[found, 2] = 1.0
    if later is not None:
        for i in np.nonzero(counts < MIN_HEAD_PIXELS)[0]:
            out[i] = _moving_blob(screens[i], later[i])
    return out[0] if single else out


def _moving_blob(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Centroid of the largest connected region that changed between two screens (play area)."""
    diff = np.any(a[PLAY_TOP:] != b[PLAY_TOP:], axis=2).astype(np.uint8)
    if diff.sum() < 4:
        return np.zeros(3, dtype=np.float32)
    n, _, stats, centroids = cv2.connectedComponentsWithStats(diff, connectivity=8)
    if n < 2:
        return np.zeros(3, dtype=np.float32)
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[k, cv2.CC_STAT_AREA] > 2000:  # the whole room changed (a room change, a flash): no player in it
        return np.zeros(3, dtype=np.float32)
    x, y = centroids[k]
    return np.array([x, y + PLAY_TOP, 0.5], dtype=np.float32)


def ram_position(ram: np.ndarray) -> tuple[float, float]:
    """Where the colour rule should find the player, from RAM (for checks only)."""
    return float(ram[R.PLAYER_X]) + 2.7, 315.0 - float(ram[R.PLAYER_Y])
