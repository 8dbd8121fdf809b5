"""The Montezuma's Revenge emulator: a raw ALE for search, and writing RAM states into it.

Everything in extlearn that steps the game goes through :func:`make_ale` (fast, no Gymnasium
layers: the solver and data builders) or :func:`extlearn.game.env.make_env` (the Gymnasium
environment agents see). Both start the game the same way, so an action sequence found on one
replays exactly on the other.
"""

from __future__ import annotations

import ale_py
import numpy as np
from ale_py import ALEInterface, roms

# ALE prints a banner for every emulator it loads; errors are still shown.
ALEInterface.setLoggerMode(ale_py.LoggerMode.Error)

ROM_ID = "montezuma_revenge"
GYM_ID = "ALE/MontezumaRevenge-v5"
FRAME_SHAPE = (210, 160, 3)  # an Atari screen, RGB
N_ACTIONS = 18  # Montezuma's minimal action set is the full joystick set, in ALE order
ACTION_NAMES = (
    "NOOP", "FIRE", "UP", "RIGHT", "LEFT", "DOWN", "UPRIGHT", "UPLEFT", "DOWNRIGHT",
    "DOWNLEFT", "UPFIRE", "RIGHTFIRE", "LEFTFIRE", "DOWNFIRE", "UPRIGHTFIRE", "UPLEFTFIRE",
    "DOWNRIGHTFIRE", "DOWNLEFTFIRE",
)  # fmt: skip


def make_ale(sticky: float = 0.0, seed: int = 0) -> ALEInterface:
    """A bare emulator stepping one frame per ``act`` (agents' frame skip is done by callers)."""
    ale = ALEInterface()
    ale.setInt("random_seed", int(seed))
    ale.setFloat("repeat_action_probability", float(sticky))
    ale.setInt("frame_skip", 1)
    ale.loadROM(roms.get_rom_path(ROM_ID))
    return ale


def write_ram(ale: ALEInterface, ram: np.ndarray) -> None:
    """Put a 128-byte RAM snapshot into a running emulator.

    The emulator must not be at game over (ALE then ignores every ``act``), so this resets
    the game first when needed. The screen stays stale until the next frame is emulated.
    """
    if ale.game_over():
        ale.reset_game()
    for i, v in enumerate(np.asarray(ram, dtype=np.uint8)):
        ale.setRAM(i, int(v))


SURVIVE_FRAMES = 32  # a goal counts only if this many NOOP frames after it lose no life


def survives(ale: ALEInterface, lives: int, scratch: ALEInterface, frames: int = SURVIVE_FRAMES) -> bool:
    """Whether the player in ``ale``'s current state is still alive ``frames`` NOOP frames on.

    Played on ``scratch`` (a second emulator, sticky actions 0) from a copy of the state, so
    ``ale`` itself is untouched: not its state, its random generator or its screen. Falling
    through a goal reaches it an instant before the death animation takes the life; this
    tells such a lethal touch from a real arrival (ALE's state copy and 32 frames: ~2 ms).
    """
    scratch.restoreState(ale.cloneState())
    for _ in range(frames):
        scratch.act(0)
    return scratch.lives() >= lives and not scratch.game_over()
