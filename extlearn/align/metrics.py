"""How an alignment model is judged on pairs: fixed draws per split, accuracy and AUROC under
both negative schemes, and the text-prior control.

Every model is judged on the same pairs: each split and negative scheme has one fixed draw
(seeded by the scheme, not by the run), so two runs' numbers are paired.

- ``accuracy_same_room`` / ``auroc_same_room``: negatives from another section of the same
  trajectory in the same room (the primary measure: room look cannot answer it).
- ``accuracy`` / ``auroc``: the paper's negatives, any other section of the same trajectory.
- ``ece`` / ``ece_same_room``: expected calibration error of P(match) over 10 equal-width bins
  (:func:`calibration`); 0 when, in every bin, the share of true pairs equals the mean P(match).
- ``order_accuracy``: on each clip of the split whose events have another order, the share of
  clips where the model scores the clip's own first description above a description of the same
  events in another order (:mod:`extlearn.data.counterfactual`; ties half). 0.5: the model reads a
  bag of events, not their order. ``order_accuracy_shuffled_frames``: the same with the clip's
  frames in random order, the control (a model that reads the frames' order falls towards 0.5
  there). ``altered_accuracy`` (and its shuffled control): the same against a description with
  one event changed in one word (left for right, another item): the token-level question.
- ``text_prior_accuracy``: a control that never sees a clip. It learns, from a draw of
  training pairs, the label rate of each description string and of each event signature
  (what the narrator read from the description's clip), and predicts a judged pair from the
  description's rate (its string if seen in training, else its signature, else a coin: half a
  point). Pairs whose label can be told from the text alone would lift it above 0.5.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from extlearn.align.features import Inputs, batch_inputs
from extlearn.data import narrator
from extlearn.data.counterfactual import counterfactual_descriptions
from extlearn.data.pairs import Pairs, PairSampler
from extlearn.data.store import Dataset
from extlearn.encoders.cache import more_text_features

JUDGED = {"same-room": "_same_room", "trajectory": ""}  # scheme -> metric suffix
DRAW_SEED = {"same-room": 20_001, "trajectory": 20_002}
PRIOR_TRAIN_PAIRS = 200_000


def auroc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Probability that a random positive outscores a random negative (ties count half)."""
    from scipy.stats import rankdata

    labels = labels.astype(bool)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(scores)
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


@torch.no_grad()
def pair_logits(model, model_name: str, inp: Inputs, pairs: Pairs, batch: int = 1024, shuffle_frames: bool = False,
                seed: int = 0) -> np.ndarray:
    model.eval()
    rng = np.random.default_rng(seed)
    out = np.zeros(len(pairs), dtype=np.float32)
    for s in range(0, len(pairs), batch):
        idx = np.arange(s, min(s + batch, len(pairs)))
        out[idx] = model(*batch_inputs(model_name, inp, pairs, idx, rng, shuffle_frames)).numpy()
    return out


def score_pairs(model, model_name: str, inp: Inputs, pairs: Pairs, batch: int = 1024, shuffle_frames: bool = False,
                seed: int = 0) -> np.ndarray:
    """P(match) of each pair."""
    logits = pair_logits(model, model_name, inp, pairs, batch, shuffle_frames, seed)
    return torch.sigmoid(torch.from_numpy(logits)).numpy()


CALIBRATION_BINS = 10


def calibration(probs: np.ndarray, labels: np.ndarray, bins: int = CALIBRATION_BINS) -> tuple[float, list[dict]]:
    """Expected calibration error over ``bins`` equal-width bins of P(match): the pair-weighted
    mean of |positive rate - mean P(match)| per bin. And the bins a reliability diagram draws
    (lo, hi, pairs, mean_prob, positive_rate; empty bins left out)."""
    probs, labels = np.asarray(probs, dtype=np.float64), np.asarray(labels, dtype=np.float64)
    edges = np.linspace(0.0, 1.0, bins + 1)
    which = np.digitize(probs, edges[1:-1])  # 0 .. bins-1; P = 1 falls in the last bin
    table, ece = [], 0.0
    for b in range(bins):
        inside = which == b
        if not inside.any():
            continue
        mean_p, rate = float(probs[inside].mean()), float(labels[inside].mean())
        ece += inside.sum() / len(probs) * abs(rate - mean_p)
        table.append({"lo": float(edges[b]), "hi": float(edges[b + 1]), "pairs": int(inside.sum()),
                      "mean_prob": mean_p, "positive_rate": rate})
    return float(ece), table


def pair_metrics(probs: np.ndarray, labels: np.ndarray) -> dict:
    eps = 1e-7
    loss = -np.mean(labels * np.log(probs + eps) + (1 - labels) * np.log(1 - probs + eps))
    return {"accuracy": float(((probs > 0.5) == labels).mean()), "auroc": auroc(probs, labels), "loss": float(loss)}


def judged_draws(ds: Dataset, split: str, n: int) -> dict[str, Pairs]:
    """The fixed pairs a split is judged on, one draw per negative scheme."""
    return {scheme: PairSampler(ds, split, scheme).sample(n, seed=DRAW_SEED[scheme]) for scheme in JUDGED}


MILESTONE_FPR = 0.05  # the milestone shaping form's default false-positive rate


def false_positive_threshold(negatives: np.ndarray, fpr: float = MILESTONE_FPR) -> float:
    """The split-conformal (1 - fpr) quantile of negative pairs' scores: a new negative scores
    above it with probability at most ``fpr``. 1.0 where there are too few negatives to say."""
    x = np.sort(np.asarray(negatives, dtype=np.float64))
    k = int(np.ceil((len(x) + 1) * (1 - fpr)))
    return float(x[k - 1]) if 1 <= k <= len(x) else 1.0


def judge(model, model_name: str, inp: Inputs, draws: dict[str, Pairs], shuffle_frames: bool = False,
          reliability: bool = False) -> dict:
    """{"accuracy", "auroc", "loss", "ece", the same with "_same_room", "pairs", "milestone_threshold"}:
    the last is :func:`false_positive_threshold` of the same-room negatives (on the select rooms,
    the milestone shaping form's threshold: ``--milestone-threshold``). ``reliability``: also the
    same-room pairs' calibration bins (:func:`calibration`) as "reliability_same_room"."""
    out = {}
    for scheme, pairs in draws.items():
        probs = score_pairs(model, model_name, inp, pairs, shuffle_frames=shuffle_frames)
        ece, bins = calibration(probs, pairs.label)
        m = {**pair_metrics(probs, pairs.label), "ece": ece}
        out.update({f"{k}{JUDGED[scheme]}": v for k, v in m.items()})
        if scheme == "same-room":
            out["milestone_threshold"] = false_positive_threshold(probs[pairs.label == 0])
            out["milestone_fpr"] = MILESTONE_FPR
            if reliability:
                out["reliability_same_room"] = bins
    out["pairs"] = len(next(iter(draws.values())))
    return out


def event_signatures(ds: Dataset) -> list[tuple]:
    """Per clip, the narrator's events (kind, direction, object) in order: what its
    descriptions say, without their wording."""
    rams, acts = ds.ram_trace, ds.actions
    return [tuple(e.key() for e in narrator.events(np.asarray(rams[i]), np.asarray(acts[i]))) for i in range(len(ds))]


class TextPrior:
    """Label rates per description string and per event signature, from training pairs."""

    def __init__(self, ds: Dataset, train_pairs: Pairs, signatures: list[tuple]):
        self.ds, self.signatures = ds, signatures
        self.by_text: dict[str, list[int]] = {}
        self.by_sig: dict[tuple, list[int]] = {}
        for d, y in zip(train_pairs.desc, train_pairs.label, strict=True):
            for table, key in ((self.by_text, ds.desc_text[d]), (self.by_sig, signatures[ds.desc_clip[d]])):
                c = table.setdefault(key, [0, 0])
                c[0] += int(y)
                c[1] += 1

    def predict(self, pairs: Pairs) -> np.ndarray:
        """1 / 0 where the rate says positive / negative, 0.5 where it says nothing."""
        out = np.full(len(pairs), 0.5)
        for i, d in enumerate(pairs.desc):
            c = self.by_text.get(self.ds.desc_text[d]) or self.by_sig.get(self.signatures[self.ds.desc_clip[d]])
            if c:
                rate = c[0] / c[1]
                out[i] = 1.0 if rate > 0.5 else 0.0 if rate < 0.5 else 0.5
        return out

    def accuracy(self, pairs: Pairs) -> float:
        p = self.predict(pairs)
        return float(np.where(p == 0.5, 0.5, p == pairs.label).mean())


def text_prior(ds: Dataset, scheme: str, seed: int = 0) -> TextPrior:
    """The control as a run trained with ``scheme`` negatives would have learnt it."""
    pairs = PairSampler(ds, "train", scheme).sample(PRIOR_TRAIN_PAIRS, seed=seed)
    return TextPrior(ds, pairs, event_signatures(ds))


def rise(phi: np.ndarray, terminal: bool = True) -> float:
    """How much phi grows along an episode: mean of its last third minus mean of its first
    third (with ``terminal``, the last step's phi, set to 0 by the shaping, is left out)."""
    x = np.asarray(phi[:-1] if terminal and len(phi) > 3 else phi, dtype=np.float64)
    k = max(1, len(x) // 3)
    return float(x[-k:].mean() - x[:k].mean())


PREFIX = {"reordered": "order", "altered": "altered"}  # counterfactual change -> metric name
TIE = 1e-6  # P(match) this close for one clip's two descriptions: a tie (float rounding, not a judgement)


def counterfactual_accuracy(model, model_name: str, inp: Inputs, ds: Dataset, split: str, text_encoder: str,
                            shuffle_frames: bool = False, change: str = "reordered") -> dict:
    """On ``split``'s clips that have a ``change`` of their description
    (:mod:`extlearn.data.counterfactual`), own first description against the changed one, paired
    by clip (ties half): ``order_accuracy`` for ``reordered``, ``altered_accuracy`` for
    ``altered``; the same with each clip's frames shuffled (``…_shuffled_frames``, the control)
    and the clips counted (``order_clips`` / ``altered_clips``)."""
    name = PREFIX[change]
    described, first_desc = np.unique(ds.desc_clip, return_index=True)
    clips = described[ds.split[described] == split]
    have, texts = counterfactual_descriptions(ds, clips, change)
    if not len(have):
        return {f"{name}_accuracy": None, f"{name}_accuracy_shuffled_frames": None, f"{name}_clips": 0}
    more, first = inp.with_texts(*more_text_features(ds, texts, f"{change}-{split}", text_encoder))
    own = first_desc[np.searchsorted(described, have)]
    n = len(have)
    # Only these clips' frames, so that the control can shuffle each clip once for both of its pairs.
    frames = more.frames[torch.from_numpy(have)]
    perm = torch.from_numpy(np.argsort(np.random.default_rng(0).random((n, frames.shape[1])), axis=1))
    shuffled = frames[torch.arange(n)[:, None], perm]
    rows = np.r_[np.arange(n), np.arange(n)]
    pairs = Pairs(rows, np.r_[own, first + np.arange(n)], np.r_[np.ones(n), np.zeros(n)].astype(np.int8),
                  np.zeros(2 * n, bool), np.r_[np.ones(n), np.zeros(n)].astype(np.float32), np.zeros(2 * n, bool))
    out = {f"{name}_clips": n}
    for key, f in ((f"{name}_accuracy", frames), (f"{name}_accuracy_shuffled_frames", shuffled)):
        sub = replace(more, frames=f, action_freq=more.action_freq[torch.from_numpy(have)])
        p = score_pairs(model, model_name, sub, pairs, shuffle_frames=shuffle_frames and key == f"{name}_accuracy")
        # a tie within float rounding (the two rows of one clip sit at other places in the batch) is a tie
        tie = np.abs(p[:n] - p[n:]) <= TIE
        out[key] = float(np.mean((p[:n] > p[n:]) & ~tie) + 0.5 * np.mean(tie))
    return out
