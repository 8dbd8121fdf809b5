"""Positive and negative (clip, description) pairs for training and judging an alignment model.

Every pair starts from an **anchor**: a clip of the split drawn uniformly and one of its own
descriptions. A fair coin then makes it a positive (the anchor's clip) or a negative (another
clip, the *partner*, with the anchor's description). The label is therefore independent of
the description: every description is a positive as often as a negative in expectation, so
no reading of the text alone (its words, its events, whether it narrates a death) can beat
chance. Partners are drawn so that every clip is also shown as a negative about as often as
it is shown as a positive (see :func:`_balance`), so the frames alone carry no label either.

Which clips may be partners (the negative scheme):

- ``same-room`` (the primary measure): a non-overlapping section of the same trajectory that
  starts in the same room; where a trajectory has none, a clip of the same room from another
  trajectory. Room look and room-typical words cannot tell these apart: only what the player
  does can.
- ``trajectory`` (the paper's scheme): any non-overlapping section of the same trajectory (the
  demo, or one exploration rollout); where there is none, the same room elsewhere. In the
  demo most such sections are in another room.
- ``learn`` (LEARN's scheme): any other clip of the split, or (flag ``random_actions``) the
  anchor's own clip with a random action-frequency vector standing in for its actions.

**Progress pairs** (:meth:`PairSampler.sample_progress`) ask another question: an anchor's
description with an earlier window of its own trajectory that overlaps it, the target being the
share of the description's events that window has completed (:mod:`extlearn.data.progress`).
**Counterfactual negatives** (:meth:`PairSampler.counterfactual_negatives`) replace some
negatives by the anchor's own clip with its events described in another order, or with one
event changed in one word (:mod:`extlearn.data.counterfactual`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from extlearn.common.errors import ExtlearnError
from extlearn.data.clip import CLIP_FRAMES, MODEL_FRAMES
from extlearn.data.counterfactual import CHANGES
from extlearn.data.progress import completed, earlier_windows, event_spans
from extlearn.data.spans import CLIP_STRIDE, chain_length, neighbours, span_rows
from extlearn.data.splits import SPLITS
from extlearn.data.store import Dataset

SCHEMES = ("same-room", "trajectory", "learn")


@dataclass
class Pairs:
    clip: np.ndarray  # (n,) clip index into the data set
    desc: np.ndarray  # (n,) description index
    label: np.ndarray  # (n,) 1 = the description matches the clip
    random_actions: np.ndarray  # (n,) LEARN scheme: replace the clip's actions by a random vector
    target: np.ndarray  # (n,) float32 training target: the label, or a progress pair's share of events completed
    match: np.ndarray  # (n,) a match pair (the contrastive term reads these only), not a progress or changed one
    # (n, 15) the frames each pair shows, as rows clip * 15 + frame of the cached features (a span
    # pair's, :mod:`extlearn.data.spans`); None: every pair shows its clip's own 15
    frames_at: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.label)

    def frame_rows(self) -> np.ndarray:
        if self.frames_at is not None:
            return self.frames_at
        return self.clip[:, None] * MODEL_FRAMES + np.arange(MODEL_FRAMES)[None, :]

    @classmethod
    def join(cls, *parts: Pairs) -> Pairs:
        """The pairs of ``parts`` one after another (new arrays, also for one part)."""
        cols = [np.concatenate([getattr(p, f) for p in parts]) for f in cls.__dataclass_fields__ if f != "frames_at"]
        spans = any(p.frames_at is not None for p in parts)
        return cls(*cols, np.concatenate([p.frame_rows() for p in parts]) if spans else None)


def _candidates(ds: Dataset, clips: np.ndarray, scheme: str) -> sparse.csr_matrix:
    """Symmetric 0/1 matrix over all clips: which clip may be a negative partner of which."""
    n = len(ds)
    traj, start, room = ds.clips["trajectory"], ds.clips["start_frame"].astype(np.int64), ds.clips["room"]
    rows, cols = [], []
    by_group: dict[tuple, list[int]] = {}
    for c in clips:
        by_group.setdefault((traj[c],) if scheme == "trajectory" else (traj[c], room[c]), []).append(int(c))
    linked = np.zeros(n, dtype=bool)
    for members in by_group.values():
        m = np.array(members)
        far = np.abs(start[m][:, None] - start[m][None, :]) >= CLIP_FRAMES  # never an overlapping section
        i, j = np.nonzero(far)
        rows.append(m[i])
        cols.append(m[j])
        linked[m[i]] = True
    # A section with no other section of its kind in its trajectory (a rollout cut short by a
    # death) takes the same room from other trajectories; the link goes both ways.
    lonely = clips[~linked[clips]]
    for c in lonely:
        other = clips[(room[clips] == room[c]) & (traj[clips] != traj[c])]
        rows += [np.full(len(other), c), other]
        cols += [other, np.full(len(other), c)]
    r, c = (np.concatenate(rows), np.concatenate(cols)) if rows else (np.zeros(0, int), np.zeros(0, int))
    m = sparse.csr_matrix((np.ones(len(r), np.float64), (r, c)), shape=(n, n))
    m.data[:] = 1.0  # duplicates summed: a link is a link
    return m


def _balance(a: sparse.csr_matrix, iters: int = 200) -> sparse.csr_matrix:
    """Symmetric Sinkhorn scaling W = D A D with rows (and so columns) summing to about 1.

    Drawing the anchor uniformly and its partner from row W[anchor] then shows every clip as a
    negative about as often as it is drawn as an anchor. Some candidate graphs admit no exact
    balance (a clip that is the only partner of several others); scaling gets as near as it can.
    """
    d = np.ones(a.shape[0])
    active = np.asarray(a.sum(1)).ravel() > 0
    for _ in range(iters):
        s = a @ d
        d[active] = np.sqrt(d[active] / s[active])
    w = sparse.diags(d) @ a @ sparse.diags(d)
    return w.tocsr()


class PairSampler:
    def __init__(self, ds: Dataset, split: str, scheme: str = "same-room", only: np.ndarray | None = None):
        """Pairs of ``split``'s clips (of those in ``only``, when given: a subset for learning curves)."""
        if scheme not in SCHEMES:
            raise ExtlearnError(f"negative scheme {scheme!r}: expected one of {', '.join(SCHEMES)}")
        if split not in SPLITS:
            raise ExtlearnError(f"split {split!r}: expected one of {', '.join(SPLITS)}")
        self.scheme = scheme
        clips = np.nonzero(ds.split == split)[0]
        if only is not None:
            clips = np.intersect1d(clips, only)
        # descriptions of each clip, as ranges into an index sorted by clip
        order = np.argsort(ds.desc_clip, kind="stable")
        self._desc_sorted = order
        clip_sorted = ds.desc_clip[order]
        self._first = np.searchsorted(clip_sorted, np.arange(len(ds)), "left")
        self._count = np.searchsorted(clip_sorted, np.arange(len(ds)), "right") - self._first
        clips = clips[self._count[clips] > 0]
        self._pool = clips  # the split's clips with descriptions (progress pairs draw from these)
        if scheme == "learn":  # any other clip of the split, uniformly: balanced as it is
            self.clips, self._w = clips, None
        else:
            w = _balance(_candidates(ds, clips, scheme))
            # Only clips that can be both a positive and a negative are anchors (else their
            # descriptions would be positives only).
            self.clips = clips[np.diff(w.indptr)[clips] > 0]
            self._w, self._cum, self._row_sum = w, np.cumsum(w.data), np.asarray(w.sum(1)).ravel()
        if len(self.clips) < 2:
            raise ExtlearnError(f"{ds.path}: fewer than two {split} clips with a {scheme} negative")
        self._ds, self._split, self._progress, self._neighbours = ds, split, None, None

    def _partners(self, anchors: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if self._w is None:
            k = rng.integers(0, len(self.clips) - 1, len(anchors))
            k += k >= np.searchsorted(self.clips, anchors)  # skip the anchor itself
            return self.clips[k]
        w = self._w
        before = np.where(w.indptr[anchors] > 0, self._cum[np.maximum(w.indptr[anchors] - 1, 0)], 0.0)
        target = before + rng.random(len(anchors)) * self._row_sum[anchors]
        k = np.searchsorted(self._cum, target, side="right")
        k = np.clip(k, w.indptr[anchors], w.indptr[anchors + 1] - 1)  # float round-off at a row's end
        return w.indices[k]

    def negative_rate(self) -> np.ndarray:
        """Expected share of negatives among the pairs that show each anchor clip (0.5 = balanced)."""
        if self._w is None:  # any other clip, uniformly: balanced by symmetry
            return np.full(len(self.clips), 0.5)
        w = self._w[self.clips][:, self.clips]
        as_negative = np.asarray((sparse.diags(1.0 / self._row_sum[self.clips]) @ w).sum(0)).ravel()
        return as_negative / (as_negative + 1.0)

    def sample(self, n: int, seed: int = 0) -> Pairs:
        rng = np.random.default_rng(seed)
        anchors = rng.choice(self.clips, size=n)
        pick = (rng.random(n) * self._count[anchors]).astype(np.int64)
        desc = self._desc_sorted[self._first[anchors] + pick]
        label = (rng.random(n) < 0.5).astype(np.int8)
        clip = anchors.copy()
        random_actions = np.zeros(n, dtype=bool)
        neg = np.nonzero(label == 0)[0]
        if self.scheme == "learn":
            own = rng.random(len(neg)) < 0.5
            random_actions[neg[own]] = True  # LEARN: the anchor's clip, its actions replaced
            neg = neg[~own]
        clip[neg] = self._partners(anchors[neg], rng)
        return Pairs(clip, desc, label, random_actions, label.astype(np.float32), np.ones(n, dtype=bool))

    def counterfactual_negatives(self, pairs: Pairs, share: float, texts: dict[int, int], seed: int = 0,
                                 change: str = "reordered") -> Pairs:
        """``pairs`` with about ``share`` of all pairs (so twice that of the negatives) made hard
        negatives: the anchor's own clip with its description changed (``texts``: clip -> row
        of that text, :mod:`extlearn.data.counterfactual`), where the anchor has one. Only
        negatives not yet changed are taken (a second change leaves the first's alone); labels
        and the other pairs are unchanged; a share of 0 changes nothing."""
        stored = pairs.desc < len(self._ds.desc_clip)  # the others are changed already: their clip is the anchor
        anchor = pairs.clip.copy()
        anchor[stored] = self._ds.desc_clip[pairs.desc[stored]]
        rng = np.random.default_rng([seed, CHANGES[change][1]])
        has = np.array([int(a) in texts for a in anchor], dtype=bool)
        pick = np.nonzero((pairs.label == 0) & pairs.match & has & (rng.random(len(pairs)) < 2 * share))[0]
        out = Pairs.join(pairs)  # a copy
        out.clip[pick] = anchor[pick]
        if out.frames_at is not None:
            out.frames_at[pick] = anchor[pick, None] * MODEL_FRAMES + np.arange(MODEL_FRAMES)
        out.desc[pick] = [texts[int(a)] for a in anchor[pick]]
        out.random_actions[pick] = False
        out.match[pick] = False
        return out

    def sample_spans(self, n: int, seed: int = 0, most: int = 7) -> Pairs:
        """``n`` span pairs: play of 1 to ``most`` consecutive clips seen as 15 frames spread over
        all of it (:mod:`extlearn.data.spans`), the "episode so far". Anchors, descriptions and
        negative partners as :meth:`sample` draws them. A positive's span holds the anchor's clip
        and ends at it or at one of the clips after it (the instruction was done earlier in the
        episode so far); a negative's ends at the partner's clip and stops short of the anchor's
        own section (up to four partners are tried for the length wanted). Lengths are wanted
        uniformly from 1 to ``most`` clips, as far as the trajectory goes, and the pairs kept are
        balanced length by length (as many true as false pairs of each length), so a span's
        length says nothing of its label."""
        if self.scheme == "learn":
            raise ExtlearnError("span pairs: not with the learn scheme (LEARN reads no frames)")
        if self._neighbours is None:
            self._neighbours = neighbours(self._ds, self._pool)
            if (self._neighbours[0][self._pool] < 0).all():
                raise ExtlearnError(f"{self._ds.path}: no {self._split} clip follows another of its trajectory "
                                    "50 frames later: span pairs need consecutive clips")
        rng = np.random.default_rng([seed, 0x5BA7])
        got, count = [], 0
        for _ in range(50):  # rounds of candidates until n balanced pairs are in hand
            last, desc, label, k = self._span_candidates(2 * n, rng, most)
            for kk in range(1, most + 1):
                pos, neg = np.nonzero((k == kk) & (label == 1))[0], np.nonzero((k == kk) & (label == 0))[0]
                m = min(len(pos), len(neg))
                keep = np.r_[pos[:m], neg[:m]]
                got.append((last[keep], desc[keep], label[keep], k[keep]))
                count += 2 * m
            if count >= n:
                break
        else:
            raise ExtlearnError(f"{self._ds.path}: too few {self._split} spans to balance by length")
        last, desc, label, k = (np.concatenate(x) for x in zip(*got, strict=True))
        pick = np.sort(rng.permutation(len(label))[:n])
        last, desc, label, k = last[pick], desc[pick], label[pick], k[pick]
        z = np.zeros(n, dtype=bool)
        return Pairs(last, desc, label, z, label.astype(np.float32), z.copy(), span_rows(self._neighbours[0], last, k))

    def _span_candidates(self, m: int, rng: np.random.Generator, most: int):
        """``m`` span pairs before balancing: (last clip, description, label, clips in the span)."""
        prev, nxt = self._neighbours
        start = self._ds.clips["start_frame"].astype(np.int64)
        traj = self._ds.clips["trajectory"]
        anchors = rng.choice(self.clips, size=m)
        desc = self._desc_sorted[self._first[anchors] + (rng.random(m) * self._count[anchors]).astype(np.int64)]
        label = (rng.random(m) < 0.5).astype(np.int8)
        want = rng.integers(1, most + 1, m)
        pos = label == 1
        last, k = anchors.copy(), np.zeros(m, dtype=np.int64)
        # a true pair: walk on up to want - 1 clips past the anchor, then back as far as wanted
        after, goal = np.zeros(m, dtype=np.int64), rng.integers(0, want)
        for _ in range(most - 1):
            step = pos & (after < goal) & (nxt[last] >= 0)
            last[step] = nxt[last[step]]
            after += step
        k[pos] = np.maximum(np.minimum(want, chain_length(prev, last, most)), after + 1)[pos]
        # a false pair: the longest span (up to want) over a few partners that stays off the anchor's section
        neg = np.nonzero(~pos)[0]
        for _ in range(4):
            part = self._partners(anchors[neg], rng)
            fit = np.minimum(want[neg], chain_length(prev, part, most))
            later = (traj[part] == traj[anchors[neg]]) & (start[part] > start[anchors[neg]])
            room = (start[part] - start[anchors[neg]] - CLIP_FRAMES) // CLIP_STRIDE + 1  # clips after the anchor's
            fit = np.where(later, np.minimum(fit, room), fit)
            better = fit > k[neg]
            last[neg[better]], k[neg[better]] = part[better], fit[better]
        return last, desc, label, k

    def _progress_table(self):
        """Anchors that have described events and an earlier overlapping window, each with its
        windows and their targets (computed once: the narrator reads every clip's RAM)."""
        if self._progress is None:
            ds, clips = self._ds, self._pool
            spans, earlier = event_spans(ds, clips), earlier_windows(ds, clips)
            start = ds.clips["start_frame"].astype(np.int64)
            table = []
            for c in clips:
                if len(spans[int(c)]) and len(earlier[int(c)]):
                    w = earlier[int(c)]
                    table.append((int(c), w, np.array([completed(spans[int(c)], start[p] + CLIP_FRAMES - start[c])
                                                       for p in w], dtype=np.float32)))
            if not table:
                raise ExtlearnError(f"{ds.path}: no {self._split} clip has an earlier overlapping window of its "
                                    "trajectory with narrated events: progress pairs need clips cut with a stride "
                                    f"below {CLIP_FRAMES} frames")
            self._progress = table
        return self._progress

    def sample_progress(self, n: int, seed: int = 0) -> Pairs:
        """``n`` progress pairs: an anchor drawn uniformly, one of its descriptions, and one of
        its earlier overlapping windows drawn uniformly, with the share of the description's
        events that window completes as the target."""
        table = self._progress_table()
        rng = np.random.default_rng([seed, 0x9A06])
        rows = rng.integers(0, len(table), n)
        clip, desc, target = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n, np.float32)
        for i, r in enumerate(rows):
            anchor, windows, targets = table[r]
            k = rng.integers(0, len(windows))
            clip[i], target[i] = windows[k], targets[k]
            desc[i] = self._desc_sorted[self._first[anchor] + rng.integers(0, self._count[anchor])]
        return Pairs(clip, desc, (target == 1).astype(np.int8), np.zeros(n, dtype=bool), target, np.zeros(n, bool))
