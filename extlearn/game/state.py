"""Old serialized emulator states: LEARN's task ``ckpt-*.npy`` files and the human demo's checkpoints.

ale-py 0.12 cannot ``restoreState`` these (they come from an older Stella), but they hold the
console's 128 RAM bytes, and writing those into a fresh emulator reproduces the room, the
player and all following play. Layout: after the ``M6532`` tag (the RIOT chip that holds the
RAM) come 129 little-endian int32 values; the first is the RAM size (128), then one value per
byte, stored as int32 (modulo 256 gives the byte).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import read_npy

_TAG = b"M6532"
RAM_SIZE = 128
MAX_STATE_BYTES = 2**20  # a state file: LEARN's are 1,165 bytes


def ram_from_serialized(blob: bytes, source: str = "state") -> np.ndarray:
    """The 128 RAM bytes inside an old serialized ALE state; ``source`` names it in errors."""
    at = blob.find(_TAG)
    if at < 0:
        raise ExtlearnError(f"{source}: not a serialized emulator state (no {_TAG.decode()} tag)")
    start = at + len(_TAG)
    need = 4 * (RAM_SIZE + 1)
    if len(blob) < start + need:
        raise ExtlearnError(
            f"{source}: truncated emulator state ({len(blob)} bytes, RAM block needs {start + need})"
        )
    values = struct.unpack_from(f"<{RAM_SIZE + 1}i", blob, start)
    if values[0] != RAM_SIZE:
        raise ExtlearnError(f"{source}: unexpected RAM size {values[0]} in emulator state (expected 128)")
    return np.array([v % 256 for v in values[1:]], dtype=np.uint8)


def load_state_file(path: str | Path) -> np.ndarray:
    """RAM bytes from a LEARN ``ckpt-*.npy`` file (a uint8 array holding a serialized state)."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise ExtlearnError(f"{path}: no such state file")
    # its header checked before the data is read: a 10 GB claim, an object array (a pickle), a
    # link to /dev/zero or a FIFO is one line
    arr = read_npy(path, "a serialized emulator state", np.uint8, (None,), cap=MAX_STATE_BYTES)
    return ram_from_serialized(arr.tobytes(), source=str(path))
