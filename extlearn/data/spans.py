"""Spans: the play of several consecutive clips of one trajectory, seen as 15 frames spaced
evenly over all of it (an "episode so far" input, issue 24).

A clip's 15 model frames are 10 emulator frames apart and clips start every 50 frames, so the
frames of ``k`` consecutive clips lie on one 10-frame grid of ``5 (k - 1) + 15`` points, and every
point is a model frame of some clip whose features are cached. A span's 15 frames are the grid
points ``round(linspace(0, 5 (k - 1) + 14, 15))``: for ``k = 1`` the clip's own frames. Nothing is
encoded again; a span is a gather of cached rows (``clip * 15 + frame``).
"""

from __future__ import annotations

import numpy as np

from extlearn.data.clip import MODEL_FRAMES, SAMPLE_EVERY
from extlearn.data.store import Dataset

CLIP_STRIDE = 50  # emulator frames between consecutive clips of a trajectory (exploration's; the demo's by default)
PER_STRIDE = CLIP_STRIDE // SAMPLE_EVERY  # grid points between consecutive clips' first frames


def grid_points(k: int) -> np.ndarray:
    """The grid points (from the span's first frame, in model frames) a span of ``k`` clips shows."""
    return np.rint(np.linspace(0, PER_STRIDE * (k - 1) + MODEL_FRAMES - 1, MODEL_FRAMES)).astype(np.int64)


def neighbours(ds: Dataset, clips: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(previous, next): for every clip of the data set, the clip of ``clips`` that starts
    ``CLIP_STRIDE`` frames earlier / later in the same trajectory, or -1 (none, or not in ``clips``)."""
    traj, start = ds.clips["trajectory"], ds.clips["start_frame"].astype(np.int64)
    at = {(traj[c], int(start[c])): int(c) for c in clips}
    prev, nxt = np.full(len(ds), -1, dtype=np.int64), np.full(len(ds), -1, dtype=np.int64)
    for c in clips:
        p = at.get((traj[c], int(start[c]) - CLIP_STRIDE))
        if p is not None:
            prev[c], nxt[p] = p, c
    return prev, nxt


def chain_length(prev: np.ndarray, clips: np.ndarray, most: int) -> np.ndarray:
    """How many clips (at most ``most``) a span ending at each of ``clips`` can hold."""
    n, cur = np.ones(len(clips), dtype=np.int64), clips.copy()
    for _ in range(most - 1):
        cur = np.where(cur >= 0, prev[np.maximum(cur, 0)], -1)
        n += cur >= 0
    return n


def span_rows(prev: np.ndarray, last: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(B, 15) rows ``clip * 15 + frame`` of the spans of ``k[i]`` clips ending at clip ``last[i]``
    (each chain must be that long: :func:`chain_length`)."""
    last, k = np.asarray(last, dtype=np.int64), np.asarray(k, dtype=np.int64)
    chain = np.zeros((len(last), int(k.max()) if len(k) else 1), dtype=np.int64)  # chain[:, m]: the span's m-th clip
    cur = last.copy()
    for back in range(chain.shape[1]):  # walk back from the last clip; m = k - 1 - back
        m = k - 1 - back
        ok = m >= 0
        if (ok & (cur < 0)).any():
            raise ValueError("a span longer than its chain")
        chain[ok, m[ok]] = cur[ok]
        cur = np.where(ok, prev[np.maximum(cur, 0)], cur)
    out = np.zeros((len(last), MODEL_FRAMES), dtype=np.int64)
    for kk in np.unique(k):
        rows = k == kk
        g = grid_points(int(kk))
        m = np.minimum(g // PER_STRIDE, kk - 1)  # the latest clip that shows grid point g
        out[rows] = chain[rows][:, m] * MODEL_FRAMES + (g - PER_STRIDE * m)[None, :]
    return out
