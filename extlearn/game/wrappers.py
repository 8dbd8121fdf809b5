"""Gymnasium wrappers for Montezuma's Revenge, each named by what it changes.

They sit on an ALE env that emulates exactly one frame per step (``frameskip=1``), so that
later layers (language shaping) can see every emulator frame inside the skip loop.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.game import ram as R
from extlearn.game.emulator import make_ale, survives, write_ram
from extlearn.game.tasks import MAX_EPISODE_STEPS, Task

FrameHook = Callable[[Any], None]  # called with the ALE interface after every emulated frame


class FrameSkip(gym.Wrapper):
    """Repeat each action for ``skip`` emulator frames, summing rewards.

    ``skip`` is an int or an inclusive range ``(lo, hi)`` drawn uniformly per step (LEARN's
    ``{2, 3, 4}`` is ``(2, 4)``). ``frame_hooks`` run after every emulated frame. Stops early
    when the game ends.
    """

    def __init__(self, env: gym.Env, skip: int | tuple[int, int]):
        super().__init__(env)
        lo, hi = (skip, skip) if isinstance(skip, int) else skip
        if not 1 <= lo <= hi:
            raise ValueError(f"frame skip must be >= 1 (got {skip!r})")
        self._lo, self._hi = int(lo), int(hi)
        self.frame_hooks: list[FrameHook] = []

    def step(self, action):
        n = self.action_space.n
        if isinstance(action, np.ndarray) and action.shape in ((), (1,)):
            action = action.reshape(()).item()
        if isinstance(action, bool) or not (isinstance(action, (int, np.integer)) and 0 <= action < n):
            # ALE aborts the process natively on an action outside its set: refuse it here
            raise ExtlearnError(f"action {action!r}: expected an integer in 0..{n - 1}")
        skip = self._lo if self._lo == self._hi else int(self.np_random.integers(self._lo, self._hi + 1))
        ale = self.unwrapped.ale
        total = 0.0
        for _ in range(skip):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            for hook in self.frame_hooks:
                hook(ale)
            if terminated or truncated:
                break
        info["frames"] = skip
        return obs, total, terminated, truncated, info


class TaskEpisode(gym.Wrapper):
    """Turn the game into one of LEARN's tasks.

    Reset writes the task's start RAM, then plays ``noops`` + U{0..random_noops} NOOP steps
    (they count towards ``max_steps``, as in LEARN). Reward is +1 when the goal is reached by a
    player who survives it and 0 otherwise; reaching the goal ends the episode, and so does
    losing a life (no reward); ``max_steps`` agent steps truncate it. ``info`` carries
    ``success``, ``lethal_touch`` (the goal touched by a player already falling to his death:
    no reward, the episode goes on until the life is lost), ``game_reward`` (the game's own
    score change), the player's room and position and ``condition_met`` (the goal's item or key
    condition, True for a task without one).

    The survival rule is a correction to LEARN, whose predicate counts the frame a falling
    player passes through the goal box: see :func:`extlearn.game.emulator.survives`.

    ``others`` (a fork's other goals, :mod:`extlearn.game.forks`): the episode also ends with +1
    at any of them, by the same rule, and ``info["goal"]`` names the task whose goal a survivor
    reached (None elsewhere). ``task`` stays the one the run is told: ``condition_met`` is its.
    """

    def __init__(
        self,
        env: gym.Env,
        task: Task,
        start_ram: np.ndarray,
        noops: int = 9,
        random_noops: int = 0,
        max_steps: int = MAX_EPISODE_STEPS,
        others: tuple[Task, ...] = (),
    ):
        super().__init__(env)
        if noops + random_noops >= max_steps:
            raise ValueError("set-up NOOPs must leave room for the agent within max_steps")
        self.task = task
        self.goals = (task, *others)  # the first whose box holds the player is the one touched
        self.fork = bool(others)
        self.start_ram = np.asarray(start_ram, dtype=np.uint8).copy()
        self.noops, self.random_noops, self.max_steps = noops, random_noops, max_steps
        self.steps = 0
        self._lives = 0
        self._scratch = make_ale()  # the survival check's own emulator

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        ale = self.unwrapped.ale
        write_ram(ale, self.start_ram)
        n = self.noops + (int(self.np_random.integers(0, self.random_noops + 1)) if self.random_noops else 0)
        for _ in range(n):
            obs, *_ = self.env.step(0)
        self.steps = n
        self._lives = ale.lives()
        info = self._info(ale, success=False, game_reward=0.0)
        info["lost_life"] = info["lethal_touch"] = False
        if self.fork:
            info["goal"] = None
        return obs, info

    def step(self, action):
        obs, game_reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        ale = self.unwrapped.ale
        lost_life = ale.lives() < self._lives
        ram = ale.getRAM()
        goal = None if lost_life else next((g for g in self.goals if g.reached(ram)), None)
        touched = goal is not None
        success = touched and survives(ale, self._lives, self._scratch)
        terminated = terminated or lost_life or success
        truncated = (truncated or self.steps >= self.max_steps) and not terminated
        out = self._info(ale, success=success, game_reward=float(game_reward))
        out["lost_life"] = lost_life
        out["lethal_touch"] = touched and not success
        out["frames"] = info.get("frames", 1)
        if self.fork:
            out["goal"] = goal.id if success else None
        return obs, float(success), terminated, truncated, out

    def _info(self, ale, success: bool, game_reward: float) -> dict:
        ram = ale.getRAM()
        return {
            "success": success,
            "game_reward": game_reward,
            "room": int(ram[R.ROOM]),
            "x": int(ram[R.PLAYER_X]),
            "y": int(ram[R.PLAYER_Y]),
            "condition_met": self.task.condition_met(ram),
            "task_steps": self.steps,
        }
