"""Hard text negatives: a clip paired with a description of its own events, changed.

Same-room negatives show another section of play, so they differ in what happens. These keep
the clip and change the words, so only a model that reads the frames closely tells them apart:

- ``reordered`` (:func:`narrator.reordered`): the clip's events in another order. A model that
  pools frames into a bag of events scores them like the clip's own description; one that
  reads order does not.
- ``altered`` (:func:`narrator.altered`): one event changed in a word its clause always says
  (left for right, down for up, another item, another enemy); the rest and the order stay. The
  token-level negative: a model that reads room look and the gist of a clip cannot tell them.

The texts are narrated afresh from each clip's RAM trace with a seed of their own per change,
so a data set stores none of them and a build need not change.
"""

from __future__ import annotations

import random

import numpy as np
from tqdm import tqdm

from extlearn.data import narrator
from extlearn.data.store import Dataset

CHANGES = {"reordered": (narrator.reordered, 0x0DE2), "altered": (narrator.altered, 0xA17E)}  # their own streams


def counterfactual_descriptions(ds: Dataset, clips: np.ndarray, change: str = "reordered"
                                ) -> tuple[np.ndarray, list[str]]:
    """One description per clip of ``clips`` of its events with ``change`` made, where one can
    be: (the clips that have one, their texts). The same data set and clips give the same texts."""
    if change not in CHANGES:
        raise ValueError(f"change {change!r}: expected one of {', '.join(CHANGES)}")
    narrator.check_version(ds, f"{change} descriptions")
    make, seed = CHANGES[change]
    have, texts = [], []
    for c in tqdm(clips, desc=change, unit="clip", disable=None, leave=False):
        rng = random.Random(seed * 1_000_003 + int(c))
        evs = make(narrator.events(ds.ram_trace[c], ds.actions[c]), rng)
        if evs is not None:
            have.append(int(c))
            texts.append(narrator.describe(evs, rng))
    return np.array(have, dtype=np.int64), texts
