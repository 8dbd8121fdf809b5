"""Named fields of Montezuma's Revenge's 128-byte RAM (measured on ale-py 0.12.1).

Coordinates are the game's own: x grows to the right, y grows upwards (the top floor of a
room is y = 235, lower floors have smaller y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ROOM = 3
SCORE = (19, 20, 21)  # BCD digits, most significant first
PLAYER_X = 42
PLAYER_Y = 43
SKULL_X = 47
ROOM_ITEM = 49  # non-zero while the current room's collectible is still there (docs/game.md)
POSE = 52
LEVEL = 57
LIVES = 58  # spare lives; ale.lives() == RAM[58] + 1
INVENTORY = 65  # bit flags, key = 0x02 (see INVENTORY_BITS)
OBJECTS = 66  # the current room's door/object bits
KEY_FLAG = 101  # what LEARN's "has_key" read; see tasks.py for what it means in practice

INVENTORY_BITS = {
    "torch": 0x80,
    "sword_a": 0x40,
    "sword_b": 0x20,
    "key_a": 0x10,
    "key_b": 0x08,
    "key_c": 0x04,
    "key": 0x02,
    "amulet": 0x01,
}


def bcd(byte: int) -> int:
    return (byte >> 4) * 10 + (byte & 0x0F)


@dataclass(frozen=True)
class RamState:
    """A readable view of one RAM snapshot."""

    room: int
    x: int
    y: int
    lives: int
    inventory: int
    objects: int
    level: int
    score: int
    room_item: int
    skull_x: int
    pose: int

    @classmethod
    def from_ram(cls, ram: np.ndarray) -> RamState:
        r = [int(v) for v in ram]
        return cls(
            room=r[ROOM],
            x=r[PLAYER_X],
            y=r[PLAYER_Y],
            lives=r[LIVES],
            inventory=r[INVENTORY],
            objects=r[OBJECTS],
            level=r[LEVEL],
            score=bcd(r[SCORE[0]]) * 10_000 + bcd(r[SCORE[1]]) * 100 + bcd(r[SCORE[2]]),
            room_item=r[ROOM_ITEM],
            skull_x=r[SKULL_X],
            pose=r[POSE],
        )

    @property
    def items(self) -> list[str]:
        return [name for name, bit in INVENTORY_BITS.items() if self.inventory & bit]
