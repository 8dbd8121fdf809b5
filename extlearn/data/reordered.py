"""Order-aware hard negatives: a clip paired with its own events described in another order.

Same-room negatives show another section of play, so they differ in what happens; these differ
only in *when*. A model that pools frames into a bag of events scores them like the clip's own
description; one that reads order does not. The texts are narrated afresh from each clip's RAM
trace (the narrator's events, :func:`narrator.reordered`) with a seed of their own, so a data set
stores none of them and a build need not change.
"""

from __future__ import annotations

import random

import numpy as np
from tqdm import tqdm

from extlearn.data import narrator
from extlearn.data.store import Dataset

SEED = 0x0DE2  # the reordered texts' own random stream, apart from the build's descriptions


def reordered_descriptions(ds: Dataset, clips: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """One description per clip of ``clips`` of its events in another order, where one exists:
    (the clips that have one, their texts). The same data set and clips give the same texts."""
    narrator.check_version(ds, "reordered descriptions")
    have, texts = [], []
    for c in tqdm(clips, desc="reorder", unit="clip", disable=None, leave=False):
        rng = random.Random(SEED * 1_000_003 + int(c))
        order = narrator.reordered(narrator.events(ds.ram_trace[c], ds.actions[c]), rng)
        if order is not None:
            have.append(int(c))
            texts.append(narrator.describe(order, rng))
    return np.array(have, dtype=np.int64), texts

