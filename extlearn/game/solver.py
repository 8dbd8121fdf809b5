"""Find an action sequence that solves a task, by Go-Explore-style search with state restore.

The archive maps a coarse cell (room, x and y buckets, inventory, whether the room's item is
still there) to the shortest action sequence found that reaches it and the emulator state it
leads to. Each iteration picks a cell, favouring rarely chosen ones, restores its state and
explores with sticky random actions; every new cell, or a shorter way to a known one, goes
into the archive. After the first solution it searches a while longer and keeps the shortest
(first solutions wander). Runs on the deterministic preset (sticky actions 0, fixed frame skip), so
the sequence found replays exactly in :func:`extlearn.game.env.make_env`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from extlearn.game import ram as R
from extlearn.game.emulator import N_ACTIONS, SURVIVE_FRAMES, make_ale, survives, write_ram
from extlearn.game.env import Preset
from extlearn.game.tasks import Task


@dataclass(frozen=True)
class SolverConfig:
    max_seconds: float = 300.0
    explore_steps: int = 40  # agent steps per exploration from a chosen cell
    repeat_prob: float = 0.9  # chance to repeat the previous action (long, purposeful moves)
    cell_x: int = 8  # bucket sizes for x and y in RAM units
    cell_y: int = 8
    seed: int = 0
    survive_frames: int = SURVIVE_FRAMES  # a goal only counts if NOOPs this long afterwards lose no life
    polish_seconds: float = 30.0  # after the first solution, keep searching this long for a shorter one
    stay_in_room: bool = True


@dataclass
class _Cell:
    actions: list[int]
    state: object
    chosen: int = 0
    seen: int = 0


@dataclass
class Solution:
    task: int
    actions: list[int]  # agent actions after the set-up NOOPs
    frameskip: int
    noops: int
    searched_steps: int = 0
    seconds: float = 0.0
    cells: int = 0

    @property
    def steps(self) -> int:
        """Agent steps of the episode, set-up NOOPs included (LEARN's cap counts them)."""
        return self.noops + len(self.actions)

    def to_json(self) -> dict:
        return {
            "task": self.task,
            "frameskip": self.frameskip,
            "noops": self.noops,
            "steps": self.steps,
            "actions": self.actions,
            "search": {"agent_steps": self.searched_steps, "seconds": round(self.seconds, 1), "cells": self.cells},
        }


def _cell(ram: np.ndarray, prev_y: int, cfg: SolverConfig) -> tuple:
    y = int(ram[R.PLAYER_Y])
    return (
        int(ram[R.ROOM]),
        int(ram[R.PLAYER_X]) // cfg.cell_x,
        y // cfg.cell_y,
        # Airborne or standing: otherwise the shortest way into a cell is often a mid-jump state
        # passing through it, and ledges climbed by repeated jumps (room 8's walls) stay unfound.
        y == prev_y,
        int(ram[R.INVENTORY]),
        int(ram[R.ROOM_ITEM]) == 0,
    )


def solve(
    task: Task,
    start_ram: np.ndarray,
    preset: Preset,
    max_steps: int,
    cfg: SolverConfig = SolverConfig(),
    progress=None,
) -> Solution | None:
    """Search for a sequence reaching ``task``'s goal within ``max_steps`` agent steps.

    ``preset`` must be deterministic. ``progress``, if given, is called with
    ``(elapsed_seconds, cells)`` about once a second. Returns None when time runs out.
    """
    if preset.sticky != 0 or not isinstance(preset.frameskip, int) or preset.random_noops:
        raise ValueError("the solver needs a deterministic preset (see Preset.deterministic)")
    skip, budget = preset.frameskip, max_steps - preset.noops
    rng = np.random.default_rng(cfg.seed)
    ale = make_ale(sticky=0.0, seed=cfg.seed)
    scratch = make_ale()
    ale.reset_game()
    write_ram(ale, start_ram)
    for _ in range(preset.noops * skip):
        ale.act(0)
    lives = ale.lives()
    ram = ale.getRAM()
    archive: dict[tuple, _Cell] = {_cell(ram, int(ram[R.PLAYER_Y]), cfg): _Cell([], ale.cloneState())}
    t0 = last_report = time.monotonic()
    searched = 0

    def done(actions: list[int]) -> Solution:
        return Solution(task.id, actions, skip, preset.noops, searched, time.monotonic() - t0, len(archive))

    best: list[int] | None = None
    deadline = t0 + cfg.max_seconds
    while time.monotonic() < deadline:
        keys = list(archive)
        # Go-Explore's count-based priority: rarely chosen and rarely passed-through cells first.
        weights = np.array([1.0 / math.sqrt(1.0 + archive[k].chosen) + 1.0 / math.sqrt(1.0 + archive[k].seen)
                            for k in keys])
        cell = archive[keys[rng.choice(len(keys), p=weights / weights.sum())]]
        cell.chosen += 1
        ale.restoreState(cell.state)
        actions = list(cell.actions)
        prev_y = int(ale.getRAM()[R.PLAYER_Y])
        action = int(rng.integers(N_ACTIONS))
        for _ in range(min(cfg.explore_steps, budget - len(actions))):
            if rng.random() > cfg.repeat_prob:
                action = int(rng.integers(N_ACTIONS))
            for _ in range(skip):
                ale.act(action)
            searched += 1
            actions.append(action)
            if ale.lives() < lives or ale.game_over():
                break
            ram = ale.getRAM()
            if cfg.stay_in_room and int(ram[R.ROOM]) != task.goal_room:
                break  # LEARN's tasks live in one room; leaving it only finds detours (and glitches)
            if task.reached(ram) and survives(ale, lives, scratch, cfg.survive_frames):
                if best is None:
                    deadline = min(deadline, time.monotonic() + cfg.polish_seconds)
                if best is None or len(actions) < len(best):
                    best = list(actions)
                break
            key = _cell(ram, prev_y, cfg)
            prev_y = int(ram[R.PLAYER_Y])
            known = archive.get(key)
            if known is None or len(actions) < len(known.actions):
                archive[key] = known = _Cell(list(actions), ale.cloneState(),
                                             *((known.chosen, known.seen) if known else (0, 0)))
            known.seen += 1
        now = time.monotonic()
        if progress is not None and now - last_report >= 1.0:
            progress(now - t0, len(archive))
            last_report = now
    return None if best is None else done(best)
