"""Stored task solutions: small JSON files shipped with the package, and replaying them."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import MAX_JSON_BYTES, atomic_write_text, read_bounded, regular_file
from extlearn.game.env import make_env, replay_preset
from extlearn.game.tasks import MAX_EPISODE_STEPS, Task

SOLUTIONS_DIR = Path(__file__).parent / "solutions"


def solution_path(task_id: int, directory: Path = SOLUTIONS_DIR) -> Path:
    return Path(directory) / f"task_{task_id:02d}.json"


def save_solution(record: dict, directory: Path = SOLUTIONS_DIR) -> Path:
    """Write atomically, so an interrupted solver never leaves a half-written file."""
    path = solution_path(record["task"], directory)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(record, indent=None, separators=(",", ":")) + "\n")
    return path


MAX_FRAMESKIP = 100  # emulator frames per agent step; LEARN's are 2..4


def _whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def load_solution(task_id: int, directory: Path = SOLUTIONS_DIR) -> dict:
    """A stored solution, checked before any replay: a hand-edited value would otherwise be
    rounded (12.9), read as a number (true, "0123") or fail deep in the environment."""
    path = solution_path(task_id, directory)
    if regular_file(path, MAX_JSON_BYTES, "a solution") is None:  # a link, FIFO or folder: refused by name
        raise ExtlearnError(f"{path}: no stored solution for task {task_id} "
                            f"(run `extlearn tasks solve --task {task_id}`)")

    try:
        rec = json.loads(read_bounded(path, MAX_JSON_BYTES, "a solution").decode("utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError) as e:
        raise ExtlearnError(f"{path}: not a solution file ({type(e).__name__}: {e})") from None
    if not isinstance(rec, dict) or not {"actions", "frameskip", "noops"} <= set(rec):
        raise ExtlearnError(f"{path}: not a solution file "
                            "(expected a JSON object with task, frameskip, noops, actions)")
    task, frameskip, noops, actions = rec.get("task", task_id), rec["frameskip"], rec["noops"], rec["actions"]
    expected = None
    if not _whole(task):
        expected = f"task: expected an integer, not {task!r}"
    elif not (_whole(frameskip) and 1 <= frameskip <= MAX_FRAMESKIP):
        expected = f"frameskip: expected an integer in 1..{MAX_FRAMESKIP}, not {frameskip!r}"
    elif not (_whole(noops) and 0 <= noops < MAX_EPISODE_STEPS):
        expected = f"noops: expected an integer in 0..{MAX_EPISODE_STEPS - 1}, not {noops!r}"
    elif not (isinstance(actions, list) and actions and all(_whole(a) for a in actions)):
        expected = "actions: expected a list of integers (at least one)"
    elif len(actions) > MAX_EPISODE_STEPS - noops:
        expected = (f"actions: {len(actions)}, expected at most {MAX_EPISODE_STEPS - noops} ({MAX_EPISODE_STEPS} steps "
                    "less the set-up NOOPs)")
    if expected:
        raise ExtlearnError(f"{path}: not a solution file ({expected:.160})")
    if task != task_id or not all(0 <= a < 18 for a in actions):
        raise ExtlearnError(f"{path}: not a solution of task {task_id} with actions in 0..17")
    return {**rec, "actions": actions, "frameskip": frameskip, "noops": noops}


@dataclass
class Replay:
    task: int
    steps: int  # agent steps, set-up NOOPs included
    success: bool
    frames: list[np.ndarray]  # RGB screens: after set-up, then after every step (if kept)
    rams: list[np.ndarray]
    goal: int | None = None  # in a fork's env: the task whose goal the episode ended at


def replay_solution(task: Task, record: dict, ckpt_dir: str | Path, keep_frames: bool = False,
                    fork: str | None = None) -> Replay:
    """Play a stored solution in a fresh deterministic environment; success as the env reports it
    (with ``fork``, in the fork's env: ``goal`` is the goal it ended at)."""
    preset = replay_preset(record["frameskip"], record["noops"])
    env = make_env(task.id, ckpt_dir, preset=preset, max_steps=MAX_EPISODE_STEPS, fork=fork)
    _, info = env.reset(seed=0)
    ale = env.unwrapped.ale
    frames = [ale.getScreenRGB()] if keep_frames else []
    rams = [ale.getRAM().copy()]
    success = False
    for action in record["actions"]:
        _, _, terminated, truncated, info = env.step(action)
        rams.append(ale.getRAM().copy())
        if keep_frames:
            frames.append(ale.getScreenRGB())
        if terminated or truncated:
            success = bool(info["success"])
            break
    env.close()
    return Replay(task.id, int(info["task_steps"]), success, frames, rams, info.get("goal"))
