"""Progress targets: how much of a description's events a window of play has completed.

A match pair asks "does this window match the text?"; a potential needs "how far along the
instruction is the player?" (PixL2R regresses on the same question). The narrator words a clip's
events, so the frames where each described event starts and ends are known from the clip's RAM
trace. A window of the same trajectory that starts earlier and overlaps the clip ends part-way
through them: its target is the share of the described events it has completed, each event
counted by the share of its frames before the window's end (a climb seen two thirds of the way
counts 2/3; a pick-up, one frame long, 0 or 1). That is 0 for a window that ends before the
first event starts and 1 for the clip's own window. Partial credit matters: an event still going
on when the clip is cut (most climbs and walks) ends at the clip's last frame, so counting whole
events only would give nearly every earlier window 0.
"""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from extlearn.data import narrator
from extlearn.data.clip import CLIP_FRAMES
from extlearn.data.store import Dataset


def event_spans(ds: Dataset, clips: np.ndarray) -> dict[int, np.ndarray]:
    """For each clip of ``clips``: (k, 2) first and last frames (RAM rows, 0 to 150, from the
    clip's start) of the k events its descriptions word; none for a clip narrated as standing still."""
    narrator.check_version(ds, "progress targets")
    out = {}
    for c in tqdm(clips, desc="events", unit="clip", disable=None, leave=False):
        evs = narrator.described(narrator.events(ds.ram_trace[c], ds.actions[c]))
        out[int(c)] = np.array([(e.start, e.end) for e in evs if e.kind != "idle"], dtype=np.int64).reshape(-1, 2)
    return out


def completed(spans: np.ndarray, window_end: int) -> float:
    """The share of events (rows of first and last frame, ``spans``) done by frame ``window_end``,
    each counted by the share of its frames up to there; 0 where there are none."""
    if not len(spans):
        return 0.0
    start, end = spans[:, 0], spans[:, 1]
    return float(np.clip((window_end - start) / np.maximum(end - start, 1), 0.0, 1.0).mean())


def earlier_windows(ds: Dataset, clips: np.ndarray) -> dict[int, np.ndarray]:
    """For each clip of ``clips``: the clips of ``clips`` from its own trajectory that start
    before it and overlap it (so their window ends inside the clip's)."""
    traj, start = ds.clips["trajectory"], ds.clips["start_frame"].astype(np.int64)
    by_traj: dict[str, list[int]] = {}
    for c in clips:
        by_traj.setdefault(traj[c], []).append(int(c))
    out = {}
    for members in by_traj.values():
        m = np.array(sorted(members, key=lambda c: start[c]))
        s = start[m]
        lo = np.searchsorted(s, s - CLIP_FRAMES, side="right")  # starts after s - 150: they overlap
        hi = np.searchsorted(s, s, side="left")  # and before s
        for k, c in enumerate(m):
            out[int(c)] = m[lo[k] : hi[k]]
    return out
