"""Capture, inside the frame-skip loop, exactly the screens the alignment model was trained on.

A training clip is 150 emulator frames; the model reads the screen after frames 1, 11, ..., 141
of it, and the motion encoder also the screen 5 frames after each (6, 16, ..., 146). Counting
emulator frames from the episode's reset (its set-up NOOPs included), this wrapper keeps the
screen after every frame with count = 1 (mod 10) and, 5 frames later, hands the pair out once
in ``info["clip_screens"]``, a list of (2, 210, 160, 3) arrays. The window the potential reads therefore has
the training clips' spacing whatever frame skip the agent uses, and each screen is copied once.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from extlearn.data.clip import MOTION_GAP, SAMPLE_EVERY
from extlearn.game.emulator import FRAME_SHAPE
from extlearn.game.wrappers import FrameSkip


def find_wrapper(env: gym.Env, cls: type, required: bool = True):
    e = env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, cls):
            return e
        e = e.env
    if required:
        raise ValueError(f"no {cls.__name__} inside {env}: make the env with extlearn.game.env.make_env")
    return None


class CaptureClipScreens(gym.Wrapper):
    """Adds ``info["clip_screens"]`` (new model-frame pairs: at frame skip 4, one every 2.5 steps) and
    ``info["emulator_frames"]`` (frames since reset). Pairs completed during reset's set-up
    NOOPs are handed out with the first step, so vector envs that reset automatically (and
    drop the reset's info) lose nothing."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        find_wrapper(env, FrameSkip).frame_hooks.append(self._on_frame)
        self._frames = 0
        self._first = np.zeros(FRAME_SHAPE, dtype=np.uint8)
        self._pending: list[np.ndarray] = []

    def _on_frame(self, ale) -> None:
        self._frames += 1
        phase = self._frames % SAMPLE_EVERY
        if phase == 1:
            ale.getScreenRGB(self._first)
        elif phase == 1 + MOTION_GAP:
            pair = np.empty((2, *FRAME_SHAPE), dtype=np.uint8)
            pair[0] = self._first
            ale.getScreenRGB(pair[1])
            self._pending.append(pair)

    def reset(self, **kwargs):
        self._frames, self._pending = 0, []
        obs, info = self.env.reset(**kwargs)
        info["emulator_frames"] = self._frames
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["clip_screens"] = self._pending  # a list, so vector envs keep it per env as an object
        info["emulator_frames"] = self._frames
        self._pending = []
        return obs, reward, terminated, truncated, info
