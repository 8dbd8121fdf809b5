"""The room split: 14 rooms for training, 10 held out, all six task rooms among the held out
(LEARN kept its task rooms out of training). Room ids are level-independent: a room keeps its
split on every level."""

VAL_ROOMS = (0, 3, 4, 6, 8, 9, 10, 12, 18, 22)  # task rooms 0, 3, 4, 8, 9, 10 + four more
TRAIN_ROOMS = tuple(r for r in range(24) if r not in VAL_ROOMS)
TASK_ROOMS = (0, 3, 4, 8, 9, 10)

assert len(TRAIN_ROOMS) == 14 and set(TASK_ROOMS) <= set(VAL_ROOMS)


def split_of(room: int) -> str:
    return "val" if int(room) in VAL_ROOMS else "train"
