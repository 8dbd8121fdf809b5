"""The settings of one alignment training (light: `extlearn align train`'s options are
generated from these fields, defaults stated here only)."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

from extlearn.common.config import Range, check_value, option
from extlearn.common.errors import ExtlearnError
from extlearn.encoders.registry import DEFAULT_IMAGE_FEATURES
from extlearn.models import MODELS

SCHEMES = ("same-room", "trajectory", "learn")  # extlearn.data.pairs.SCHEMES
POSITIVE = Range(1, 10**9, says="a positive integer")
LOSSES = ("bce", "bce+nce")  # what align.train implements; each model kind takes some (ModelKind.losses)

CALIBRATION_METHODS = ("temperature", "isotonic")  # align calibrate --method: extlearn.align.calibrate
MAX_CALIBRATION_PAIRS = 10**6  # align calibrate --pairs, per negative scheme (drawn at once; the default is 40,000)


@dataclass
class TrainConfig:
    model: str = option("ext-learn", "ext-learn or learn", choices=tuple(MODELS))
    epochs: int = option(30, "most epochs", range=POSITIVE)
    pairs_per_epoch: int = option(40_000, "training pairs drawn afresh each epoch", range=POSITIVE)
    eval_pairs: int = option(40_000, "pairs per judged select-room draw", range=POSITIVE)
    batch: int = option(256, "pairs per batch", range=POSITIVE)
    lr: float = option(1e-3, "AdamW learning rate", range=Range(0, 10, "a learning rate", low_open=True))
    weight_decay: float = option(0.01, "AdamW weight decay", range=Range(0, 10))
    patience: int = option(4, "epochs without a better select-room accuracy before stopping", range=POSITIVE)
    # Chosen on the select rooms: the paper's any-section negatives gave the full-screen
    # Ext-LEARN 0.623 select accuracy vs 0.603 with same-room negatives (docs/alignment.md; results/align-protocol).
    scheme: str = option("trajectory", "training negatives: trajectory (the paper's), same-room or learn",
                         choices=SCHEMES)
    shuffle_frames: bool = option(False, "ablation: frames in random order (training and evaluation)")
    train_clips: int | None = option(None, "train on about N training clips (every human one, then whole exploration "
                                           "rollouts in a seeded order): learning curves; default all",
                                    range=Range(2, 10**9, says="at least 2 clips"))
    loss: str | None = option(None, "bce (the paper's) or bce+nce (beside it, in-batch InfoNCE with hard negatives); "
                                    "default: the model's (ext-learn bce+nce, learn bce)", choices=LOSSES)
    progress_pairs: float = option(0.0, "share of each epoch's training pairs that are progress pairs: a description "
                                         "with an earlier overlapping window of its clip's trajectory, the target the "
                                         "share of its events that window completes (a soft BCE target on the same "
                                         "logit); 0: match pairs only", range=Range(0, 1, "a share", high_open=True))
    reordered_negatives: float = option(0.0, "share of each epoch's training pairs whose negative is instead the "
                                              "anchor's own clip with its events described in another order "
                                              "(order-aware hard negatives; at most 0.5, the negatives' share); "
                                              "0: none",
                                        range=Range(0, 0.5, "a share"))
    altered_negatives: float = option(0.0, "share of each epoch's training pairs whose negative is instead the "
                                           "anchor's own clip with one of its events changed in one word (left for "
                                           "right, down for up, another item or enemy: token-level hard negatives; "
                                           "with --reordered-negatives at most 0.5 together); 0: none",
                                      range=Range(0, 0.5, "a share"))
    span_pairs: float = option(0.0, "share of each epoch's training pairs whose play is a span of 1 to --max-span "
                                    "consecutive clips seen as 15 frames spread over it (an episode-so-far input; "
                                    "the shaping potential then reads the episode so far the same way); 0: none",
                               range=Range(0, 1, "a share", high_open=True))
    max_span: int = option(7, "span pairs: the most consecutive clips a span holds (7: an exploration rollout's "
                              "450 frames)", range=Range(1, 40, "a whole number of clips"))
    nce_pairs: int = option(64, "descriptions per contrastive term (each against about twice as many clips)",
                            range=POSITIVE)
    seed: int = option(0, "seed of the model and the pair draws", range=Range(0, 2**32 - 1))
    image_encoder: str = option(DEFAULT_IMAGE_FEATURES, "frame features: one encoder or several joined by commas")
    text_encoder: str = option("minilm", "text encoder: minilm or a Hugging Face BERT-family model")

    def check(self) -> TrainConfig:
        """Every field's type and range; a one-line error naming the first that is wrong."""
        for f in fields(self):
            check_value(TrainConfig, f.name, getattr(self, f.name), "alignment settings")
        if self.progress_pairs + self.span_pairs >= 1:
            raise ExtlearnError(f"{self.span_pairs} with progress_pairs {self.progress_pairs}: expected less than 1 "
                                "together (some pairs must be plain ones)", setting="span_pairs")
        if self.span_pairs and self.model == "learn":
            raise ExtlearnError(f"{self.span_pairs}: LEARN reads action frequencies, not frames", setting="span_pairs")
        if self.reordered_negatives + self.altered_negatives > 0.5:  # they share the negatives, half the pairs
            raise ExtlearnError(f"{self.altered_negatives} with reordered_negatives {self.reordered_negatives}: "
                                "expected at most 0.5 together (the negatives' share)", setting="altered_negatives")
        return self

    def resolved(self) -> TrainConfig:
        """With the model's own defaults filled in (what a run records)."""
        return replace(self, loss=self.loss or MODELS[self.model].default_loss)
