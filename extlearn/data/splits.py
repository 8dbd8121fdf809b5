"""The room split, three ways (room ids are level-independent: a room keeps its split on every
level):

- ``train``: 14 rooms the models learn from;
- ``select``: 4 held-out rooms that hold no task, for early stopping and every design choice;
- ``test``: the six task rooms (LEARN kept its task rooms out of training), looked at only for
  a final report.

A clip belongs to a split only if every frame of it shows a room of that split; a clip that
crosses from one split's room into another's is dropped when the data set is built.
"""

from __future__ import annotations

import numpy as np

from extlearn.game.tasks import TASKS

# Every room a task starts or ends in (LEARN's six: 0, 3, 4, 8, 9, 10), derived, so that a task
# added in a new room takes its room out of training instead of leaking its clips into it.
TEST_ROOMS = tuple(sorted({room for t in TASKS.values() for room in (t.start_room, t.goal_room)}))
SELECT_ROOMS = tuple(r for r in (6, 12, 18, 22) if r not in TEST_ROOMS)
VAL_ROOMS = tuple(sorted(SELECT_ROOMS + TEST_ROOMS))  # every held-out room
TRAIN_ROOMS = tuple(r for r in range(24) if r not in VAL_ROOMS)
SPLITS = ("train", "select", "test")


def split_of(room: int) -> str:
    room = int(room)
    return "test" if room in TEST_ROOMS else "select" if room in SELECT_ROOMS else "train"


def clip_split(rooms: np.ndarray) -> str | None:
    """The split of a clip whose frames show ``rooms`` (one per frame), or None if they
    belong to more than one split."""
    splits = {split_of(r) for r in np.unique(np.asarray(rooms))}
    return splits.pop() if len(splits) == 1 else None
