"""Alignment models: Ext-LEARN (frames + tokens) and the LEARN baseline (action frequencies +
sentence). A model kind is one entry of ``MODELS`` and the adapter between the model and the
layers above: which cached features it reads, how rows of (clip, description) become the
model's arguments, how its config takes the input sizes, and which losses it trains with.
No layer above compares a model's name or asks what it reads.

The inputs (``inp``) are :class:`extlearn.align.features.Inputs`: frame features ``frames``
(N, 15, F), token features ``tokens`` / ``mask`` and pooled sentences ``pooled`` per
description, action frequencies ``action_freq`` per clip.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

    Text = tuple[torch.Tensor, torch.Tensor, torch.Tensor]  # tokens (D, L, E), mask (D, L), pooled (D, E)


@dataclass(frozen=True)
class ModelKind:
    name: str
    module: str  # where its model and config classes are, imported on first use (the CLI stays torch-free)
    classes: tuple[str, str]  # (model(config) -> torch.nn.Module, its config dataclass)
    losses: tuple[str, ...]  # the training losses it can take; the first is its default
    features: tuple[str, ...]  # the cached features it reads: "text", and "image" for frames

    @property
    def model(self) -> type:
        return getattr(importlib.import_module(self.module), self.classes[0])

    @property
    def config(self) -> type:
        return getattr(importlib.import_module(self.module), self.classes[1])

    @property
    def default_loss(self) -> str:
        return self.losses[0]

    def fit(self, model_cfg, inp) -> None:
        """Set the input sizes of ``model_cfg`` from the features ``inp``."""
        raise NotImplementedError

    def play_inputs(self, frames: Callable[[], torch.Tensor], action_freq: Callable[[], torch.Tensor]) -> tuple:
        """The play side of ``model(*play, *text)``: of frame-feature windows (B, 15, F) and
        action frequencies (B, 18), the one the model reads, computed only then."""
        raise NotImplementedError

    def text_inputs(self, text: Text) -> tuple:
        """The text side of ``model(*play, *text)``, one row per description."""
        raise NotImplementedError

    def batch(self, inp, clip: np.ndarray, desc: np.ndarray, random_actions: np.ndarray, rng: np.random.Generator,
              shuffle_frames: bool = False, rows: np.ndarray | None = None) -> tuple:
        """``model(*args)`` for clips ``clip`` paired with descriptions ``desc``; where
        ``random_actions`` is set, the clip's play is replaced by random play (LEARN's scheme).
        ``rows`` (B, 15): the frames to show instead of each clip's own (span pairs,
        :class:`extlearn.data.pairs.Pairs`'s ``frames_at``; a model that reads frames only)."""
        raise NotImplementedError


class FramesAndTokens(ModelKind):
    """model(frames (B, 15, F), tokens (B, L, E), mask (B, L)), with encode_frames / encode_text
    / logit for the contrastive term."""

    def fit(self, model_cfg, inp) -> None:
        model_cfg.frame_dim, model_cfg.token_dim, model_cfg.max_tokens = (
            inp.frames.shape[2], inp.tokens.shape[2], inp.tokens.shape[1])

    def play_inputs(self, frames, action_freq) -> tuple:
        return (frames(),)

    def text_inputs(self, text) -> tuple:
        return text[0].float(), text[1]

    def batch(self, inp, clip, desc, random_actions, rng, shuffle_frames=False, rows=None) -> tuple:
        if random_actions.any():  # a random clip of the data set stands for random play
            clip = clip.copy()
            clip[random_actions] = rng.integers(0, len(inp.frames), int(random_actions.sum()))
            rows = None if rows is None else np.where(random_actions[:, None], clip[:, None] * rows.shape[1]
                                                      + np.arange(rows.shape[1]), rows)
        return (self.clip_frames(inp, clip, rng, shuffle_frames, rows), *self.description_tokens(inp, desc))

    @staticmethod
    def clip_frames(inp, clip: np.ndarray, rng: np.random.Generator, shuffle_frames: bool = False,
                    rows: np.ndarray | None = None) -> torch.Tensor:
        import torch

        if rows is None:
            frames = inp.frames[clip].float()
        else:  # a gather of cached frame rows (clip * 15 + frame)
            frames = inp.frames.reshape(-1, inp.frames.shape[2])[torch.from_numpy(rows)].float()
        if shuffle_frames:  # ablation: order in time destroyed
            perm = torch.from_numpy(np.argsort(rng.random((len(clip), frames.shape[1])), axis=1))
            frames = torch.gather(frames, 1, perm[..., None].expand_as(frames))
        return frames

    @staticmethod
    def description_tokens(inp, desc: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        mask = inp.mask[desc]
        L = max(1, int(mask.sum(1).max()))  # drop columns that are padding in every row: same result, less work
        return inp.tokens[desc, :L].float(), mask[:, :L]


class ActionsAndSentence(ModelKind):
    """LEARN's inputs: model(action frequencies (B, 18), pooled sentence (B, E))."""

    def fit(self, model_cfg, inp) -> None:
        model_cfg.sentence_dim = inp.pooled.shape[1]

    def play_inputs(self, frames, action_freq) -> tuple:
        return (action_freq(),)

    def text_inputs(self, text) -> tuple:
        return (text[2].float(),)

    def batch(self, inp, clip, desc, random_actions, rng, shuffle_frames=False, rows=None) -> tuple:
        import torch

        if rows is not None:
            raise ValueError("LEARN reads action frequencies, not frames: no span pairs")
        af = inp.action_freq[clip].clone()
        if random_actions.any():  # LEARN's scheme: a random action vector instead of the clip's
            af[torch.from_numpy(random_actions)] = torch.from_numpy(
                rng.dirichlet(np.ones(af.shape[1]), int(random_actions.sum())).astype(np.float32))
        return af, inp.pooled[desc].float()


MODELS = {k.name: k for k in (
    # The contrastive term beside BCE was chosen on the select rooms (docs/alignment.md; results/align-scale):
    # 0.78 select-room accuracy against 0.69 with BCE alone.
    FramesAndTokens("ext-learn", "extlearn.models.ext_learn", ("ExtLearn", "ExtLearnConfig"), losses=("bce+nce", "bce"),
                    features=("text", "image")),
    # One vector per side through one MLP: no separate encodings for a contrastive term.
    ActionsAndSentence("learn", "extlearn.models.learn", ("Learn", "LearnConfig"), losses=("bce",), features=("text",)),
)}
