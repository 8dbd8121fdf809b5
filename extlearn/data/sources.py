"""Where clips come from: windows of the human demo, and exploration started from demo states."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.data.clip import CLIP_FRAMES
from extlearn.game import ram as R
from extlearn.game.emulator import N_ACTIONS, make_ale, write_ram

STRIDE = 50  # LEARN cut clip n at frames [50n, 50n + 150)


@dataclass
class ClipBatch:
    """Clips in arrays; row i of each belongs to clip i."""

    source: list[str]  # "human" | "explore"
    trajectory: list[str]
    start_frame: np.ndarray  # (N,) frame of the trajectory where the clip starts
    actions: np.ndarray  # (N, 150) uint8
    rams: np.ndarray  # (N, 151, 128) uint8: RAM before each action, and after the last

    def __len__(self) -> int:
        return len(self.source)


def human_clips(demo_actions: np.ndarray, demo_rams: np.ndarray, stride: int = STRIDE) -> ClipBatch:
    """Every 150-frame window of the demo with the given stride (about 1,060 clips)."""
    starts = np.arange(0, len(demo_actions) - CLIP_FRAMES + 1, stride)
    actions = np.stack([demo_actions[s : s + CLIP_FRAMES] for s in starts]).astype(np.uint8)
    rams = np.stack([demo_rams[s : s + CLIP_FRAMES + 1] for s in starts])
    n = len(starts)
    return ClipBatch(["human"] * n, ["demo"] * n, starts, actions, rams)


def _rollout(ale, start_ram: np.ndarray, frames: int, rng: np.random.Generator, mean_hold: float):
    """Random play with held actions (people and agents hold a direction for a while).

    Returns actions (n,) and RAM (n+1, 128); stops 40 frames after a lost life (so the death
    is in view) and at game over.
    """
    ale.reset_game()
    write_ram(ale, start_ram)
    acts = np.zeros(frames, dtype=np.uint8)
    rams = np.zeros((frames + 1, 128), dtype=np.uint8)
    rams[0] = ale.getRAM()
    # Lives are read from RAM: ale.lives() lags a frame behind a RAM write.
    stop, action, hold = frames, 0, 0
    for t in range(frames):
        if hold <= 0:
            action, hold = int(rng.integers(N_ACTIONS)), int(rng.geometric(1.0 / mean_hold))
        hold -= 1
        ale.act(action)
        acts[t], rams[t + 1] = action, ale.getRAM()
        if ale.game_over():
            stop = t + 1
            break
        if rams[t + 1, R.LIVES] < rams[t, R.LIVES] and stop == frames:
            stop = min(frames, t + 41)
        if t + 1 >= stop:
            break
    return acts[:stop], rams[: stop + 1]


def exploration_clips(
    demo_rams: np.ndarray,
    n_clips: int,
    seed: int | list[int] = 0,
    rollout_frames: int = 450,
    mean_hold: float = 12.0,
    progress=None,
    rooms=None,
    name: str = "explore",
) -> ClipBatch:
    """About ``n_clips`` clips of random play started from demo states, spread evenly over
    ``rooms`` (default: every room the demo visits). Each rollout is one trajectory cut like
    the demo (stride 50), so it holds non-overlapping sections to draw negatives from; its
    name starts with ``name`` (trajectories of two calls must not share names)."""
    rng = np.random.default_rng(seed)
    visited = np.unique(demo_rams[:-1, R.ROOM])
    rooms = visited if rooms is None else np.array(sorted(set(int(r) for r in rooms) & set(visited.tolist())))
    if len(rooms) == 0:
        raise ExtlearnError("exploration: none of the requested rooms is visited by the demo "
                            "(use more demo frames, or no training-room exploration)")
    per_rollout = (rollout_frames - CLIP_FRAMES) // STRIDE + 1
    ale = make_ale()
    source, traj, starts, actions, rams = [], [], [], [], []
    k = 0
    while len(source) < n_clips:
        room = int(rooms[k % len(rooms)])
        frames_in_room = np.nonzero(demo_rams[:-1, R.ROOM] == room)[0]
        f = int(rng.choice(frames_in_room))
        acts, trace = _rollout(ale, demo_rams[f], rollout_frames, rng, mean_hold)
        traj_name = f"{name}-{k:05d}-f{f}"
        for s in range(0, len(acts) - CLIP_FRAMES + 1, STRIDE):
            if len(source) == n_clips:
                break
            source.append("explore")
            traj.append(traj_name)
            starts.append(s)
            actions.append(acts[s : s + CLIP_FRAMES])
            rams.append(trace[s : s + CLIP_FRAMES + 1])
            if progress is not None:
                progress(1)
        k += 1
        if k > 50 * max(1, n_clips // per_rollout) + 100:
            break  # every rollout died at once: give up rather than loop forever
    if not source:
        return ClipBatch([], [], np.zeros(0, np.int64), np.zeros((0, CLIP_FRAMES), np.uint8),
                         np.zeros((0, CLIP_FRAMES + 1, 128), np.uint8))
    return ClipBatch(source, traj, np.array(starts), np.stack(actions), np.stack(rams))
