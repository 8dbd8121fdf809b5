"""phi about *this* instruction: its score against other texts' scores on the same input (issue 42).

``phi_contrast`` (a run setting, read by the kinds with a reward model):

* ``none``: phi from P(match) = sigmoid(logit(instruction)), as always;
* ``contrast``: the softmax probability of the instruction's logit against the logits of
  ``contrast_k`` distractor texts on the same window (Baumli et al. 2023): 1 / (1 + sum_j
  exp(l_j - l_0)). The distractors are the narrator's descriptions of other segments of the
  task's room (:mod:`extlearn.data.room_texts`), drawn once per run by its seed;
* ``baseline``: sigmoid(logit(instruction) - logit(``baseline_text``)), a generic text's score
  taken off (VLM-RMs' goal-baseline idea, on the logit).

Each is a probability and takes the place of P(match) before phi's smoothing (the mean over the
last windows), scale and floor, so those settings mean what they always meant.
"""

from __future__ import annotations

import numpy as np
import torch

from extlearn.common.config import check_words
from extlearn.common.errors import ExtlearnError
from extlearn.data.room_texts import load_room_texts, normalized
from extlearn.kinds import DEFAULT_BASELINE_TEXT, DEFAULT_CONTRAST_K, MAX_CONTRAST_K, PHI_CONTRASTS

_ROOM_TEXTS: dict | None = None  # the shipped table, read once per process


def room_texts() -> dict[int, list[list[str]]]:
    global _ROOM_TEXTS
    if _ROOM_TEXTS is None:
        _ROOM_TEXTS = load_room_texts()
    return _ROOM_TEXTS


def check_contrast(contrast: str, k: int = DEFAULT_CONTRAST_K, baseline_text: str = DEFAULT_BASELINE_TEXT) -> str:
    if contrast not in PHI_CONTRASTS:
        raise ExtlearnError(f"{contrast!r}: expected one of {', '.join(PHI_CONTRASTS)}", setting="phi_contrast")
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= MAX_CONTRAST_K:
        raise ExtlearnError(f"{k!r}: expected a whole number of distractor texts in 1..{MAX_CONTRAST_K}",
                            setting="contrast_k")
    check_words(baseline_text, "baseline_text")
    return contrast


def distractors(room: int, k: int, seed: int, instruction: str, table: dict | None = None) -> list[str]:
    """``k`` narrator descriptions of segments of ``room``, none saying ``instruction``: the
    segments in an order drawn by ``seed``, one text of each in turn (each segment's texts in a
    drawn order too), so that k texts span as many segments as they can."""
    table = room_texts() if table is None else table
    own = normalized(instruction)
    segments = [[t for t in texts if normalized(t) != own] for texts in table.get(int(room), [])]
    segments = [s for s in segments if s]
    pool = sum(map(len, segments))
    if pool < k:
        held = ", ".join(map(str, sorted(table)))
        raise ExtlearnError(f"{k}: room {room} has {pool} narrator descriptions to draw distractors from"
                            + ("" if pool else f" (the table holds rooms {held}: extlearn data room-texts)"),
                            setting="contrast_k")
    rng = np.random.default_rng([seed, int(room)])
    order = [[s[j] for j in rng.permutation(len(s))] for s in (segments[i] for i in rng.permutation(len(segments)))]
    out: list[str] = []
    while len(out) < k:
        for s in order:
            if s and len(out) < k:
                out.append(s.pop(0))
    return out


def contrast_texts(instruction: str, contrast: str, room: int | None, k: int = DEFAULT_CONTRAST_K, seed: int = 0,
                   baseline_text: str = DEFAULT_BASELINE_TEXT) -> list[str]:
    """The texts a potential scores on each input, the instruction first: it alone (``none``),
    with ``k`` distractors of ``room`` (``contrast``) or with the baseline text (``baseline``)."""
    check_contrast(contrast, k, baseline_text)
    if contrast == "none":
        return [instruction]
    if contrast == "baseline":
        if normalized(baseline_text) == normalized(instruction):
            raise ExtlearnError(f"{baseline_text!r}: says the instruction itself (phi would be 1/2 everywhere)",
                                setting="baseline_text")
        return [instruction, check_words(baseline_text, "baseline_text")]
    if room is None:
        raise ExtlearnError("contrast draws its distractors from the task's room: give the task",
                            setting="phi_contrast")
    return [instruction, *distractors(room, k, seed, instruction)]


def match_probability(logits: torch.Tensor, contrast: str) -> torch.Tensor:
    """(B, T) logits, the instruction's in column 0 -> (B,): sigmoid(l_0) (none), the softmax
    probability of column 0 (contrast), sigmoid(l_0 - l_1) (baseline)."""
    if contrast == "contrast":
        return torch.softmax(logits, dim=1)[:, 0]
    if contrast == "baseline":
        return torch.sigmoid(logits[:, 0] - logits[:, 1])
    return torch.sigmoid(logits[:, 0])
