"""The settings of one alignment training (light: `extlearn align train`'s options are
generated from these fields, defaults stated here only)."""

from __future__ import annotations

from dataclasses import dataclass

from extlearn.config import option
from extlearn.encoders import DEFAULT_IMAGE_FEATURES

MODEL_NAMES = ("ext-learn", "learn")
SCHEMES = ("same-room", "trajectory", "learn")  # extlearn.data.pairs.SCHEMES
LOSSES = ("bce", "bce+nce")
# Chosen on the select rooms (docs/alignment.md, "Data scale, inputs, objective"; results/align-scale): Ext-LEARN with the
# contrastive term beside BCE reached 0.78 select-room accuracy against 0.69 with BCE alone.
# LEARN's model scores a pair from one vector per side through one MLP: BCE only.
DEFAULT_LOSS = {"ext-learn": "bce+nce", "learn": "bce"}


@dataclass
class TrainConfig:
    model: str = option("ext-learn", "ext-learn or learn", choices=MODEL_NAMES)
    epochs: int = option(30, "most epochs")
    pairs_per_epoch: int = option(40_000, "training pairs drawn afresh each epoch")
    eval_pairs: int = option(40_000, "pairs per judged select-room draw")
    batch: int = option(256, "pairs per batch")
    lr: float = option(1e-3, "AdamW learning rate")
    weight_decay: float = option(0.01, "AdamW weight decay")
    patience: int = option(4, "epochs without a better select-room accuracy before stopping")
    # Chosen on the select rooms: the paper's any-section negatives gave the full-screen
    # Ext-LEARN 0.623 select accuracy vs 0.603 with same-room negatives (docs/alignment.md; results/align-protocol).
    scheme: str = option("trajectory", "training negatives: trajectory (the paper's), same-room or learn", choices=SCHEMES)
    shuffle_frames: bool = option(False, "ablation: frames in random order (training and evaluation)")
    train_clips: int | None = option(None, "train on about N training clips (every human one, then whole exploration "
                                           "rollouts in a seeded order): learning curves; default all")
    loss: str | None = option(None, "bce (the paper's) or bce+nce (beside it, in-batch InfoNCE with hard negatives); "
                                    "default: the model's (ext-learn bce+nce, learn bce)", choices=LOSSES)
    nce_pairs: int = option(64, "descriptions per contrastive term (each against about twice as many clips)")
    seed: int = option(0, "seed of the model and the pair draws")
    image_encoder: str = option(DEFAULT_IMAGE_FEATURES, "frame features: one encoder or several joined by commas")
    text_encoder: str = option("minilm", "text encoder: minilm or a Hugging Face BERT-family model")

    def check(self) -> "TrainConfig":
        """Every field's type and range; a one-line error naming the first that is wrong."""
        from dataclasses import fields

        from extlearn.config import check_value
        from extlearn.errors import ExtlearnError

        for f in fields(self):
            check_value(TrainConfig, f.name, getattr(self, f.name), "alignment settings")
        for name in ("epochs", "pairs_per_epoch", "eval_pairs", "batch", "patience", "nce_pairs"):
            if not 1 <= getattr(self, name) <= 10**9:
                raise ExtlearnError(f"{getattr(self, name)!r}: expected a positive integer", setting=name)
        if not 0 < self.lr <= 10:
            raise ExtlearnError(f"{self.lr!r}: expected a learning rate in (0, 10]", setting="lr")
        if not 0 <= self.weight_decay <= 10:
            raise ExtlearnError(f"{self.weight_decay!r}: expected a number in 0..10", setting="weight_decay")
        if self.train_clips is not None and not 2 <= self.train_clips <= 10**9:
            raise ExtlearnError(f"{self.train_clips!r}: expected at least 2 clips", setting="train_clips")
        if not 0 <= self.seed <= 2**32 - 1:
            raise ExtlearnError(f"{self.seed!r}: expected an integer in 0..{2**32 - 1:,}", setting="seed")
        return self

    def resolved(self) -> "TrainConfig":
        """With the model's own defaults filled in (what a run records)."""
        from dataclasses import replace

        return replace(self, loss=self.loss or DEFAULT_LOSS.get(self.model, "bce"))
