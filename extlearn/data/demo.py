"""The public human playthrough (openai/atari-reset's ``MontezumaRevenge.demo``), regenerated.

The file holds one action per emulator frame and a serialized emulator state every 100
frames. Those states do not ``restoreState`` in ale-py 0.12, so the playthrough is replayed
segment by segment: write a checkpoint's RAM into an emulator, play its 100 actions, and
check that play lands on the next checkpoint (a plain replay of all actions from ``reset``
goes out of sync near frame 2,000).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.common.safe_pickle import load_pickle
from extlearn.game import ram as R
from extlearn.game.emulator import make_ale, write_ram
from extlearn.game.state import ram_from_serialized

DEMO_SOURCE = "https://github.com/openai/atari-reset/blob/master/demos/MontezumaRevenge.demo"
SEGMENT = 100  # frames between the demo's checkpoints


@dataclass
class Demo:
    path: Path
    sha256: str
    actions: np.ndarray  # (F,) uint8, one ALE action per emulator frame
    checkpoint_frames: np.ndarray  # (K,) frame index of each checkpoint
    checkpoint_rams: np.ndarray  # (K, 128) uint8

    @property
    def frames(self) -> int:
        return len(self.actions)

    def head(self, frames: int) -> Demo:
        """Only the first ``frames`` frames (and the checkpoints inside them)."""
        keep = self.checkpoint_frames < min(frames, self.frames)
        return Demo(self.path, self.sha256, self.actions[:frames], self.checkpoint_frames[keep],
                    self.checkpoint_rams[keep])


def load_demo(path: str | Path, max_frames: int | None = None) -> Demo:
    """Read and check the demo file (through the restricted unpickler).

    ``max_frames`` keeps only the start of the playthrough (tests, quick builds)."""
    path = Path(path)
    if not path.is_file():
        raise ExtlearnError(f"{path}: no such file (expected MontezumaRevenge.demo from {DEMO_SOURCE})", setting="demo")
    blob = path.read_bytes()
    data = load_pickle(path)
    if not isinstance(data, dict) or not {"actions", "checkpoints", "checkpoint_action_nr"} <= set(data):
        raise ExtlearnError(f"{path}: not a demo file "
                            "(expected a dict with actions, checkpoints, checkpoint_action_nr)")
    try:
        actions = _integers(data["actions"], path, "actions", 0, 17)
        frames = _integers(data["checkpoint_action_nr"], path, "checkpoint_action_nr")
        rams = np.stack([ram_from_serialized(_integers(c, path, f"checkpoint {i}", 0, 255).astype(np.uint8).tobytes(),
                                             f"{path} checkpoint {i}")
                         for i, c in enumerate(data["checkpoints"])])
    except (TypeError, ValueError) as e:
        raise ExtlearnError(f"{path}: malformed demo arrays ({e})") from None
    if (len(frames) != len(rams) or len(frames) == 0 or np.any(np.diff(frames) != SEGMENT) or frames[0] != SEGMENT
            or frames[-1] >= len(actions)):
        raise ExtlearnError(f"{path}: checkpoints must come every {SEGMENT} frames within the {len(actions)} actions")
    demo = Demo(path, hashlib.sha256(blob).hexdigest(), actions.astype(np.uint8), frames, rams)
    if max_frames is not None and max_frames > demo.frames:
        raise ExtlearnError(f"{max_frames}: the demo {path} has only {demo.frames} frames", setting="demo_frames")
    return demo if max_frames is None else demo.head(max_frames)


def _integers(values, path: Path, what: str, low: int = 0, high: int | None = None) -> np.ndarray:
    """A list of whole numbers in ``low..high`` as int64. Casting would round 1.5 to 1, wrap
    -1 or 300 into a byte and overflow on 10**30: each is refused instead."""
    a = np.asarray(values)
    if a.ndim == 1 and a.size == 0:
        return a.astype(np.int64)
    if a.ndim != 1 or a.dtype.kind not in "iu" or a.min() < low or (high is not None and a.max() > high):
        wanted = f"integers in {low}..{high}" if high is not None else "non-negative integers"
        raise ExtlearnError(f"{path}: {what}: expected a list of {wanted}")
    return a.astype(np.int64)


@dataclass
class DemoReplay:
    """Per-frame RAM of the whole playthrough: ``rams[i]`` is the RAM *before* action ``i``
    (``rams[F]`` after the last one). Frame ``i``'s screen is the one after action ``i``."""

    rams: np.ndarray  # (F + 1, 128) uint8
    mismatches: list[dict] = field(default_factory=list)  # segments not landing on the next checkpoint's room/x/y
    segments: int = 0
    exact_segments: int = 0  # segments whose end RAM equals the next checkpoint's byte for byte


def replay_demo(demo: Demo, progress=None) -> DemoReplay:
    """Regenerate the playthrough segment by segment; ``progress(n)`` is told of frames done."""
    F = demo.frames
    rams = np.zeros((F + 1, 128), dtype=np.uint8)
    mismatches, exact = [], 0
    starts = [0] + [int(f) for f in demo.checkpoint_frames if f > 0]
    ale = make_ale()
    for k, start in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else F
        ale.reset_game()
        if start > 0:
            write_ram(ale, demo.checkpoint_rams[_ckpt_index(demo, start)])
        _play(ale, demo.actions[start:end], rams[start : end + 1])
        if k + 1 < len(starts):
            want, got = demo.checkpoint_rams[_ckpt_index(demo, end)], rams[end]
            exact += bool(np.array_equal(want, got))
            fields = (R.ROOM, R.PLAYER_X, R.PLAYER_Y)
            if any(int(want[f]) != int(got[f]) for f in fields):
                mismatches.append({
                    "segment": k, "frame": end,
                    "want_room_x_y": [int(want[f]) for f in fields], "got_room_x_y": [int(got[f]) for f in fields],
                })
        if progress is not None:
            progress(end - start)
    return DemoReplay(rams, mismatches, segments=len(starts), exact_segments=exact)


def _ckpt_index(demo: Demo, frame: int) -> int:
    return int(np.searchsorted(demo.checkpoint_frames, frame))


def _play(ale, actions: np.ndarray, out: np.ndarray) -> None:
    out[0] = ale.getRAM()
    for i, a in enumerate(actions):
        ale.act(int(a))
        out[i + 1] = ale.getRAM()
