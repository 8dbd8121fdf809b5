"""LEARN's 15 Montezuma's Revenge tasks: start states, goals and the human instructions.

The table follows rl-learn's ``rl/tasks.py`` (Goyal et al., 2019) with one correction. LEARN's
tasks 1, 3 and 7 require ``orb_collected()``, which reads RAM[49]; but RAM[49] is non-zero
while the room's item is *still there* and drops to 0 the frame it is picked up (measured:
room 8's key, rooms 0 and 10's items). Taken literally those tasks meant "arrive without
touching the item", the opposite of the function's name and of the human instructions
("jump pick up the coin and down to step the ladder"). Here they require the item to have
been collected (RAM[49] == 0). Tasks 13 and 14 require the key, read from the inventory bit
(RAM[65] & 0x02); LEARN read RAM[101], which turns 1 the same frame (measured), but the
inventory byte is the documented one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from extlearn.common.config import check_words
from extlearn.common.errors import ExtlearnError
from extlearn.common.safe_pickle import load_pickle
from extlearn.game import ram as R
from extlearn.game.state import load_state_file

GOAL_TOLERANCE = 5  # |x - gx| <= 5 and |y - gy| <= 5, as LEARN
# LEARN's public folder (github.com/prasoongoyal/rl-learn): the task start states and the
# 45 human instructions. The only place its layout is written.
CKPT_DIR = "game_state_ckpts"
INSTRUCTIONS_FILE = "test_lang_data.pkl"


def learn_files(learn_dir: str | Path) -> tuple[Path, Path]:
    """(start-state folder, instruction file) of LEARN's folder."""
    return Path(learn_dir) / CKPT_DIR, Path(learn_dir) / INSTRUCTIONS_FILE


MAX_EPISODE_STEPS = 1000  # agent steps per episode, set-up NOOPs included, as LEARN

# Public source of the start states, for users who need to fetch them.
CKPT_SOURCE = "https://github.com/prasoongoyal/rl-learn/tree/master/rl/game_state_ckpts"
INSTRUCTIONS_SOURCE = "https://github.com/tsujuifu/code_ssi/blob/master/data/test_lang_data.pkl"


@dataclass(frozen=True)
class Task:
    id: int
    start_file: str  # stem of the ckpt file in the user's start-state directory
    start_room: int
    start_xy: tuple[int, int]
    goal_room: int
    goal_xy: tuple[int, int]
    needs: str | None = None  # None, "item" (room item collected) or "key" (key in inventory)

    def reached(self, ram: np.ndarray) -> bool:
        """Whether a RAM snapshot satisfies this task's goal."""
        if int(ram[R.ROOM]) != self.goal_room:
            return False
        gx, gy = self.goal_xy
        if abs(int(ram[R.PLAYER_X]) - gx) > GOAL_TOLERANCE or abs(int(ram[R.PLAYER_Y]) - gy) > GOAL_TOLERANCE:
            return False
        return self.condition_met(ram)

    def condition_met(self, ram: np.ndarray) -> bool:
        """The goal's extra condition (room item collected, key held); True for a task without one."""
        if self.needs == "item":
            return int(ram[R.ROOM_ITEM]) == 0
        if self.needs == "key":
            return bool(int(ram[R.INVENTORY]) & R.INVENTORY_BITS["key"])
        return True

    @property
    def goal_text(self) -> str:
        extra = {None: "", "item": " + item collected", "key": " + key held"}[self.needs]
        return f"room {self.goal_room} ({self.goal_xy[0]},{self.goal_xy[1]}){extra}"


TASKS: dict[int, Task] = {
    t.id: t
    for t in [
        Task(1, "ckpt-1-2", 0, (151, 235), 0, (27, 235), "item"),
        Task(2, "ckpt-1-2", 0, (151, 235), 0, (77, 138)),
        Task(3, "ckpt-3", 0, (27, 235), 0, (77, 138), "item"),
        Task(4, "ckpt-4-5", 4, (77, 246), 4, (77, 137)),
        Task(5, "ckpt-4-5", 4, (77, 246), 4, (21, 235)),
        Task(6, "ckpt-6", 3, (144, 235), 3, (77, 137)),
        Task(7, "ckpt-7-8", 10, (77, 244), 10, (13, 235), "item"),
        Task(8, "ckpt-7-8", 10, (77, 244), 10, (138, 235)),
        Task(9, "ckpt-9", 10, (13, 235), 10, (138, 235)),
        Task(10, "ckpt-10", 9, (77, 250), 9, (8, 235)),
        Task(11, "ckpt-11-12", 8, (147, 235), 8, (77, 155)),
        Task(12, "ckpt-11-12", 8, (147, 235), 8, (77, 235)),
        Task(13, "ckpt-13", 8, (77, 194), 8, (77, 235), "key"),
        Task(14, "ckpt-14", 8, (77, 235), 8, (77, 155), "key"),
        Task(15, "ckpt-15", 8, (77, 155), 8, (149, 235)),
    ]
}


# The RL task split (bench/task_split.py, measured in results/task-split/): shaping recipes are
# tuned on TUNING_TASKS and reported on REPORT_TASKS; on HARD_TASKS uniform random play never
# reached the goal there (100k steps), so no success comes without guidance.
TUNING_TASKS = (4, 8)
REPORT_TASKS = (5, 7, 10, 11)
HARD_TASKS = (1, 2, 6, 9, 13, 14, 15)


def get_task(task_id: int | str) -> Task:
    try:
        return TASKS[int(task_id)]
    except (KeyError, ValueError):
        raise ExtlearnError(f"unknown task {task_id!r}: expected an integer 1..{len(TASKS)}") from None


def start_ram(task: Task, ckpt_dir: str | Path) -> np.ndarray:
    """The task's start RAM, read from ``<ckpt_dir>/<start_file>.npy`` (LEARN's files)."""
    ckpt_dir = Path(ckpt_dir)
    if not ckpt_dir.is_dir():
        raise ExtlearnError(
            f"--ckpt-dir {ckpt_dir}: not a directory (expected LEARN's game_state_ckpts, from {CKPT_SOURCE})"
        )
    path = ckpt_dir / f"{task.start_file}.npy"
    if not path.exists() and not path.is_symlink():  # a link to /dev/zero, a FIFO: refused by its reader
        raise ExtlearnError(f"{path}: missing start state for task {task.id} (expected LEARN's {task.start_file}.npy)")
    ram = load_state_file(path)
    if int(ram[R.ROOM]) != task.start_room:
        raise ExtlearnError(
            f"{path}: start state is in room {int(ram[R.ROOM])}, task {task.id} starts in room {task.start_room}"
        )
    return ram


def load_instructions(path: str | Path) -> dict[int, list[str]]:
    """The three human instructions of each task from LEARN's ``test_lang_data.pkl``.

    These 45 sentences are a test set: nothing in extlearn trains or selects models on them.
    """
    data = load_pickle(path)
    n = 3 * len(TASKS)
    if not isinstance(data, list) or len(data) != n:
        raise ExtlearnError(f"{path}: expected a list of {n} instruction records (LEARN's test_lang_data.pkl)")
    out: dict[int, list[str]] = {t: [] for t in TASKS}
    for i, rec in enumerate(data):
        sentence = rec.get("sentence", rec.get(b"sentence")) if isinstance(rec, dict) else None
        if isinstance(sentence, bytes):
            sentence = sentence.decode("utf-8", "replace")
        if not isinstance(sentence, str):
            raise ExtlearnError(f"{path}: record {i} has no 'sentence' string")
        out[i // 3 + 1].append(check_words(sentence, f"{path}: record {i} sentence"))  # an empty one would train on ""
    return out


def task_instruction(path: str | Path, task: Task, k: int) -> str:
    """Instruction ``k`` (1..3) of ``task`` from LEARN's ``test_lang_data.pkl``."""
    texts = load_instructions(path)[task.id]
    if not 1 <= int(k) <= len(texts):
        raise ExtlearnError(f"instruction {k}: task {task.id} has instructions 1..{len(texts)}")
    return texts[int(k) - 1]
