"""Forks: one start state and two goals, where only the instruction tells the goals apart.

A fork's goals are LEARN tasks that start from the same state (the same start file, room and
place): its episodes end, with +1, at *either* goal (``make_env(task, ..., fork=...)``), so the
environment's reward does not say which one to reach; the run's ``task`` is the goal it is told
(its instruction, and for the RAM oracle its stored solution). Each goal keeps its own task's
goal box, condition, stored solution (``extlearn/game/solutions/task_NN.json``) and human
instructions.

LEARN's tasks hold four pairs with one start (docs/game.md, "Forks"):

* ``f1-2``: room 0, left along the top for the item (1) or down the central ladder (2);
* ``f4-5``: room 4, down the ladder to its foot (4) or left along the top past the spider (5);
* ``f7-8``: room 10, down the ladder and left for the item (7) or right (8);
* ``f11-12``: room 8, jump onto the rope and slide to its bottom (11) or climb to its top (12).
  It was thought nested (12's goal on the way to 11's), but measured it is not: both stored
  solutions leave the top floor by the same jump, catch the rope at about (77, 194), and part
  there, 11 down to y 155 and 12 up to y 235; neither passes the other's goal box, and each
  replays to its own goal in the fork's env (tests/test_forks.py). A player can still reach 12's
  goal on his way to 11's by climbing up first: that episode ends at 12, which is the choice the
  fork measures.

Every goal of a fork is checked at each agent step by its task's own rule (same room, within
5 of the goal, the item or key condition, and the survival rule): ``TaskEpisode``'s, not a copy.
"""

from __future__ import annotations

from dataclasses import dataclass

from extlearn.common.errors import ExtlearnError
from extlearn.game.tasks import TASKS, Task


@dataclass(frozen=True)
class Fork:
    id: str
    goals: tuple[int, int]  # LEARN task ids: goal A, goal B (the order the measures read)
    about: str = ""

    def __post_init__(self):
        unknown = [g for g in self.goals if g not in TASKS]
        if unknown:
            raise ExtlearnError(f"fork {self.id}: unknown goal {unknown[0]!r} (a goal is one of LEARN's tasks, "
                                f"1..{len(TASKS)})")
        if len(self.goals) != 2 or self.goals[0] == self.goals[1]:
            raise ExtlearnError(f"fork {self.id}: goals {self.goals!r}: expected two different tasks")
        a, b = (TASKS[g] for g in self.goals)
        if (a.start_file, a.start_room, a.start_xy) != (b.start_file, b.start_room, b.start_xy):
            raise ExtlearnError(f"fork {self.id}: tasks {a.id} and {b.id} start from different states "
                                f"({a.start_file} and {b.start_file}); a fork's goals share one start")

    @property
    def label(self) -> str:
        return "/".join(map(str, self.goals))

    @property
    def start(self) -> Task:
        """The task whose start state the fork starts from (both goals' start)."""
        return TASKS[self.goals[0]]

    def tasks(self) -> tuple[Task, Task]:
        return TASKS[self.goals[0]], TASKS[self.goals[1]]

    def other(self, task_id: int) -> int:
        """The goal that is not ``task_id`` (one of the fork's)."""
        check_goal(self, task_id)
        return self.goals[1] if task_id == self.goals[0] else self.goals[0]


FORKS: dict[str, Fork] = {f.id: f for f in (
    Fork("f1-2", (1, 2), "room 0: left along the top for the item, or down the central ladder"),
    Fork("f4-5", (4, 5), "room 4: down the ladder to its foot, or left along the top past the spider"),
    Fork("f7-8", (7, 8), "room 10: down the ladder and left for the item, or right"),
    Fork("f11-12", (11, 12), "room 8: jump onto the rope and slide to its bottom, or climb to its top"),
)}


def get_fork(fork_id) -> Fork:
    try:
        return FORKS[fork_id]
    except (KeyError, TypeError):
        raise ExtlearnError(f"unknown fork {fork_id!r:.40}: expected one of {', '.join(FORKS)}") from None


def check_goal(fork: Fork, task_id: int) -> int:
    """``task_id``, a goal of ``fork``; else one line naming both."""
    if task_id not in fork.goals:
        raise ExtlearnError(f"{fork.id}: its goals are tasks {fork.label}, not task {task_id!r:.20} (a fork run's "
                            "task is the goal it is told)", setting="fork")
    return task_id
