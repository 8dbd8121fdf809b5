"""LEARN's published data formats (rl-learn, Goyal et al. 2019).

``action_labels.txt``: one line per clip, ``<trajectory>/clip_<n>.mp4`` then 150 per-frame
ALE actions. Clip n covers frames [50n, 50n + 150) of its trajectory. The frames are no longer
public and the trajectories' starts are missing, so these are action statistics: LEARN's
action-frequency inputs. Annotation pickles (lists of dicts with a ``sentence``) go through the
restricted unpickler.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.common.safe_pickle import load_pickle
from extlearn.game.emulator import N_ACTIONS

ACTION_LABELS_SOURCE = "https://github.com/prasoongoyal/rl-learn/blob/master/data/action_labels.txt"
_NAME = re.compile(r"^(?P<traj>[^/\s]+)/clip_(?P<n>\d+)\.mp4$")


@dataclass
class ActionClips:
    trajectory: list[str]
    clip_number: np.ndarray  # (N,)
    actions: np.ndarray  # (N, 150) uint8


def read_action_labels(path: str | Path) -> ActionClips:
    path = Path(path)
    if not path.is_file():
        raise ExtlearnError(f"{path}: no such file (LEARN's action_labels.txt, from {ACTION_LABELS_SOURCE})")
    trajs, numbers, actions = [], [], []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        m = _NAME.match(parts[0])
        if not m or len(parts) != 151:
            raise ExtlearnError(f"{path}:{lineno}: expected '<trajectory>/clip_<n>.mp4' and 150 actions")
        try:
            acts = [int(a) for a in parts[1:]]
        except ValueError:
            raise ExtlearnError(f"{path}:{lineno}: actions must be integers") from None
        if min(acts) < 0 or max(acts) >= N_ACTIONS:
            raise ExtlearnError(f"{path}:{lineno}: actions must be in 0..{N_ACTIONS - 1}")
        trajs.append(m["traj"])
        numbers.append(int(m["n"]))
        actions.append(acts)
    if not actions:
        raise ExtlearnError(f"{path}: no clips")
    return ActionClips(trajs, np.array(numbers), np.array(actions, dtype=np.uint8))


def action_frequencies(actions: np.ndarray) -> np.ndarray:
    """LEARN's action-frequency vector: the share of each of the 18 actions, per row."""
    actions = np.atleast_2d(np.asarray(actions, dtype=np.int64))
    counts = np.stack([np.bincount(a, minlength=N_ACTIONS) for a in actions]).astype(np.float32)
    return counts / np.maximum(counts.sum(1, keepdims=True), 1.0)


def load_annotations(path: str | Path) -> list[dict]:
    """LEARN-style annotation pickle: a list of dicts with at least a 'sentence' string."""
    data = load_pickle(path)
    if not isinstance(data, list) or not all(isinstance(d, dict) for d in data):
        raise ExtlearnError(f"{path}: expected a list of annotation dicts")
    out = []
    for i, d in enumerate(data):
        d = {(k.decode() if isinstance(k, bytes) else k): v for k, v in d.items()}
        s = d.get("sentence")
        if isinstance(s, bytes):
            s = s.decode("utf-8", "replace")
        if not isinstance(s, str):
            raise ExtlearnError(f"{path}: record {i} has no 'sentence' string")
        out.append({**d, "sentence": s})
    return out
