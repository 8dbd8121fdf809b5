"""A clip: 150 emulator frames of play, kept as its start RAM and actions and regenerated exactly.

Writing a RAM snapshot into a fresh emulator and replaying the same actions reproduces every
following frame bit for bit (tested against continuous replays of the demo), so a data set
stores 128 bytes and 150 actions per clip instead of frames.
"""

from __future__ import annotations

import numpy as np

from extlearn.game.emulator import FRAME_SHAPE, make_ale, write_ram

CLIP_FRAMES = 150
SAMPLE_EVERY = 10
FRAME_INDICES = tuple(range(0, CLIP_FRAMES, SAMPLE_EVERY))  # 0, 10, ..., 140: the 15 model frames
MODEL_FRAMES = len(FRAME_INDICES)  # the window an image-reading model sees
MOTION_GAP = 5  # frames between the two screens whose difference shows what moved (motion encoders)


class ClipPlayer:
    """Regenerates clips on one reusable emulator."""

    def __init__(self):
        self.ale = make_ale()

    def play(self, start_ram: np.ndarray, actions: np.ndarray, frame_indices=FRAME_INDICES, trace: bool = False):
        """Frames (len(frame_indices), 210, 160, 3) uint8 — frame i is the screen after action i —
        and, with ``trace``, the RAM before every action and after the last, (len(actions)+1, 128)."""
        ale = self.ale
        ale.reset_game()
        write_ram(ale, start_ram)
        wanted = set(frame_indices)
        frames = np.zeros((len(frame_indices), *FRAME_SHAPE), dtype=np.uint8)
        slot = {f: k for k, f in enumerate(frame_indices)}
        rams = np.zeros((len(actions) + 1, 128), dtype=np.uint8) if trace else None
        if trace:
            rams[0] = ale.getRAM()
        for i, a in enumerate(actions):
            ale.act(int(a))
            if trace:
                rams[i + 1] = ale.getRAM()
            if i in wanted:
                ale.getScreenRGB(frames[slot[i]])
        return (frames, rams) if trace else frames
