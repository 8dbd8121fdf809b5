"""Positive and negative (clip, description) pairs for training an alignment model.

``trajectory`` (the paper's scheme, the default): a positive is one of the clip's own
descriptions; a negative is a description of a non-overlapping section of the same
trajectory (the demo, or one exploration rollout), so the text is about the same game and
often the same room, and only the clip can tell them apart; a rollout too short to have
another section takes a clip of the same room from another trajectory. ``learn`` (LEARN's scheme): a
negative is a description of any other clip of the split, or (flag ``random_actions``) the
clip's own description with a random action-frequency vector standing in for the clip.
Both draw 50/50 and in the clip's own split only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from extlearn.data.clip import CLIP_FRAMES
from extlearn.data.store import Dataset
from extlearn.errors import ExtlearnError

SCHEMES = ("trajectory", "learn")


@dataclass
class Pairs:
    clip: np.ndarray  # (n,) clip index into the data set
    desc: np.ndarray  # (n,) description index
    label: np.ndarray  # (n,) 1 = the description matches the clip
    random_actions: np.ndarray  # (n,) LEARN scheme: replace the clip's actions by a random vector

    def __len__(self) -> int:
        return len(self.label)


class PairSampler:
    def __init__(self, ds: Dataset, split: str, scheme: str = "trajectory"):
        if scheme not in SCHEMES:
            raise ExtlearnError(f"--scheme {scheme!r}: expected one of {', '.join(SCHEMES)}")
        if split not in ("train", "val"):
            raise ExtlearnError(f"split {split!r}: expected train or val")
        self.scheme = scheme
        in_split = ds.split == split
        self.clips = np.nonzero(in_split)[0]
        if len(self.clips) == 0:
            raise ExtlearnError(f"{ds.path}: no {split} clips")
        # descriptions of each clip, as ranges into an index sorted by clip
        order = np.argsort(ds.desc_clip, kind="stable")
        self._desc_sorted = order
        clip_sorted = ds.desc_clip[order]
        self._first = np.searchsorted(clip_sorted, np.arange(len(ds)), "left")
        self._count = np.searchsorted(clip_sorted, np.arange(len(ds)), "right") - self._first
        self.clips = self.clips[self._count[self.clips] > 0]
        # non-overlapping candidates of the same trajectory, per clip
        traj = ds.clips["trajectory"]
        start = ds.clips["start_frame"]
        self._candidates: dict[int, np.ndarray] = {}
        by_traj: dict[str, list[int]] = {}
        for c in self.clips:
            by_traj.setdefault(traj[c], []).append(int(c))
        room = ds.clips["room"]
        for members in by_traj.values():
            m = np.array(members)
            for c in members:
                far = m[np.abs(start[m] - start[c]) >= CLIP_FRAMES]
                if len(far) == 0:
                    # A rollout cut short by a death has no other section: an overlapping clip
                    # would share events (a false negative), so take the same room elsewhere.
                    far = self.clips[(room[self.clips] == room[c]) & (traj[self.clips] != traj[c])]
                self._candidates[c] = far

    def _a_description(self, clips: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        pick = (rng.random(len(clips)) * self._count[clips]).astype(np.int64)
        return self._desc_sorted[self._first[clips] + pick]

    def sample(self, n: int, seed: int = 0) -> Pairs:
        rng = np.random.default_rng(seed)
        clips = rng.choice(self.clips, size=n)
        label = (rng.random(n) < 0.5).astype(np.int8)
        random_actions = np.zeros(n, dtype=bool)
        other = clips.copy()
        neg = np.nonzero(label == 0)[0]
        if self.scheme == "trajectory":
            for i in neg:
                cand = self._candidates[int(clips[i])]
                other[i] = cand[rng.integers(len(cand))] if len(cand) else rng.choice(self.clips)
        else:
            swap = rng.random(len(neg)) < 0.5
            other[neg[swap]] = rng.choice(self.clips, size=int(swap.sum()))
            same = other[neg[swap]] == clips[neg[swap]]
            other[neg[swap][same]] = rng.choice(self.clips, size=int(same.sum()))  # rarely the same clip again
            random_actions[neg[~swap]] = True
        return Pairs(clips, self._a_description(other, rng), label, random_actions)
