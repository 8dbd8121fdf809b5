"""Stored task solutions: small JSON files shipped with the package, and replaying them."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from extlearn.errors import ExtlearnError
from extlearn.fileio import atomic_write_text
from extlearn.game.env import make_env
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


def load_solution(task_id: int, directory: Path = SOLUTIONS_DIR) -> dict:
    path = solution_path(task_id, directory)
    if not path.is_file():
        raise ExtlearnError(f"{path}: no stored solution for task {task_id} (run `extlearn tasks solve --task {task_id}`)")
    try:
        rec = json.loads(path.read_text())
        actions = [int(a) for a in rec["actions"]]
        frameskip, noops = int(rec["frameskip"]), int(rec["noops"])
    except (ValueError, KeyError, TypeError) as e:
        raise ExtlearnError(f"{path}: not a solution file ({type(e).__name__}: {e})") from None
    if int(rec.get("task", task_id)) != task_id or not all(0 <= a < 18 for a in actions):
        raise ExtlearnError(f"{path}: not a solution of task {task_id} with actions in 0..17")
    return {**rec, "actions": actions, "frameskip": frameskip, "noops": noops}


@dataclass
class Replay:
    task: int
    steps: int  # agent steps, set-up NOOPs included
    success: bool
    frames: list[np.ndarray]  # RGB screens: after set-up, then after every step (if kept)
    rams: list[np.ndarray]


def replay_solution(task: Task, record: dict, ckpt_dir: str | Path, keep_frames: bool = False) -> Replay:
    """Play a stored solution in a fresh deterministic environment; success as the env reports it."""
    from extlearn.game.env import replay_preset

    preset = replay_preset(record["frameskip"], record["noops"])
    env = make_env(task.id, ckpt_dir, preset=preset, max_steps=MAX_EPISODE_STEPS)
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
    return Replay(task.id, int(info["task_steps"]), success, frames, rams)
