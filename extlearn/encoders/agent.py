"""Agent-centric frame encoders: what the player does, not what the room looks like.

A frozen ImageNet network on the whole 210 x 160 screen encodes the room (the player is a
figure about 7 px wide); instructions are about the player. These encoders look where the
agent locator (:mod:`extlearn.encoders.locator`, pixels only) finds him:

- ``agent-crop``: the CROP x CROP screen patch centred on him (black outside the screen, and
  all black where he is not visible) through EfficientNet-Lite0: his pose and what is next to
  him (ladder, rope, skull, the floor's edge).
- ``agent-crop-motion``: the same patch of the difference between the screen and the one 5
  frames later (both cut at his first position): how he moves.
- ``agent-track``: no network: his position (x/160, y/210), his displacement over the next 5
  frames (dx/8, dy/8, in pixels) and the two visible flags. With the model's centred inputs
  the positions become relative to the clip's mean.

``agent`` is the three together, computed in one pass. Each is an image encoder like the
full-screen ones (``name``, ``dim``, ``encode``; ``pairs`` for those that read the screen 5
frames later too), so the feature cache, training and shaping use them unchanged; combine
them with commas.
"""

from __future__ import annotations

import numpy as np

from extlearn.encoders.base import PairFeatures
from extlearn.encoders.image import MotionLite0, OnnxLite0
from extlearn.encoders.locator import SCREEN_H, SCREEN_W, locate

CROP = 64
# Crops whose features are remembered (FeatureMemo, ~5 KB each): along random play of tasks 4,
# 5, 8, 11, 58-81% of the crops repeat one seen before (bench/crop_memo.py), and a remembered one
# costs a hash, not a network pass. Output bits are the same either way; 0 turns it off.
CROP_MEMO = 8192
AGENT_VERSION = 1  # the locator, the crops and the track together: a change makes old runs refuse to load


def crops(screens: np.ndarray, centres: np.ndarray, size: int = CROP) -> np.ndarray:
    """(N, 210, 160, 3) screens, (N, 3) ``[x, y, visible]`` -> (N, size, size, 3) patches."""
    half = size // 2
    padded = np.zeros((len(screens), SCREEN_H + size, SCREEN_W + size, 3), dtype=np.uint8)
    padded[:, half : half + SCREEN_H, half : half + SCREEN_W] = screens
    out = np.zeros((len(screens), size, size, 3), dtype=np.uint8)
    for i, (x, y, visible) in enumerate(centres):
        if visible > 0:
            cx, cy = int(round(x)), int(round(y))  # in padded coordinates the patch starts at (cy, cx)
            out[i] = padded[i, cy : cy + size, cx : cx + size]
    return out


class AgentCrop:
    pairs = True  # the locator's fallback reads the later screen

    def __init__(self, threads: int = 1):
        self.net = OnnxLite0(threads, size=(CROP, CROP), memo=CROP_MEMO)
        self.name = self.net.name.replace("image-efficientnet-lite0", "image-agent-crop-lite0")
        self.dim = self.net.dim

    def encode(self, frames: np.ndarray) -> np.ndarray:
        where = locate(frames[:, 0], frames[:, 1])
        return self.net.encode(crops(frames[:, 0], where))


class AgentCropMotion(AgentCrop):
    def __init__(self, threads: int = 1):
        super().__init__(threads)
        self.name = self.name.replace("image-agent-crop-lite0", "image-agent-crop-motion-lite0")

    def encode(self, frames: np.ndarray) -> np.ndarray:
        where = locate(frames[:, 0], frames[:, 1])
        return self.net.encode(MotionLite0.difference(crops(frames[:, 0], where), crops(frames[:, 1], where)))


def track(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Locations now and 5 frames later -> (N, 6) track features."""
    seen = (a[:, 2] > 0) & (b[:, 2] > 0)
    d = np.where(seen[:, None], b[:, :2] - a[:, :2], 0.0)
    return np.column_stack([a[:, 0] / SCREEN_W, a[:, 1] / SCREEN_H, d / 8.0, a[:, 2], b[:, 2]]).astype(np.float32)


class AgentTrack(PairFeatures):
    dim = 6
    name = f"agent-track-v{AGENT_VERSION}"

    def encode(self, frames: np.ndarray) -> np.ndarray:
        return track(locate(frames[:, 0], frames[:, 1]), locate(frames[:, 1], frames[:, 0]))


class Agent(AgentCrop):
    """All three side by side (crop, crop motion, track), the player located once per screen
    and both crops through the network in one batch: the cheap per-step input."""

    def __init__(self, threads: int = 1):
        super().__init__(threads)
        self.name = self.name.replace("image-agent-crop-lite0", "image-agent-lite0") + f"-t{AGENT_VERSION}"
        self.dim = 2 * self.net.dim + AgentTrack.dim

    def encode(self, frames: np.ndarray) -> np.ndarray:
        a, b = locate(frames[:, 0], frames[:, 1]), locate(frames[:, 1], frames[:, 0])
        now = crops(frames[:, 0], a)
        f = self.net.encode(np.concatenate([now, MotionLite0.difference(now, crops(frames[:, 1], a))]))
        return np.concatenate([f[: len(now)], f[len(now) :], track(a, b)], 1)


