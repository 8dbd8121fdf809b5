"""Model inputs for a data set, in memory: frame features, token features, action frequencies."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from extlearn.data.clip import MODEL_FRAMES
from extlearn.data.learn_format import action_frequencies
from extlearn.data.pairs import Pairs
from extlearn.data.store import Dataset
from extlearn.encoders.cache import frame_features, text_features
from extlearn.models import MODELS


@dataclass
class Inputs:
    frames: torch.Tensor  # (N, 15, F) float16
    tokens: torch.Tensor  # (D, L, E) float16
    mask: torch.Tensor  # (D, L) bool
    pooled: torch.Tensor  # (D, E) float16
    action_freq: torch.Tensor  # (N, 18) float32
    image_encoder: str  # full names, as run configs record them
    text_encoder: str

    @classmethod
    def load(cls, ds: Dataset, image_encoder: str, text_encoder: str, need_frames: bool = True,
             build: bool = True) -> Inputs:
        (tok, mask, pooled), text_name = text_features(ds, text_encoder, build=build)
        if need_frames:  # one encoder, or several separated by commas (their features side by side)
            parts = [frame_features(ds, name.strip(), build=build) for name in image_encoder.split(",")]
            image_name = "+".join(n for _, n in parts)
            frames = torch.from_numpy(np.concatenate([np.asarray(a) for a, _ in parts], axis=2))
        else:
            frames, image_name = torch.zeros((len(ds), MODEL_FRAMES, 1), dtype=torch.float16), "none"
        return cls(frames, torch.from_numpy(np.array(tok)), torch.from_numpy(mask),
                   torch.from_numpy(np.ascontiguousarray(pooled)),
                   torch.from_numpy(action_frequencies(np.asarray(ds.actions))), image_name, text_name)

    def with_texts(self, tokens, mask, pooled) -> tuple[Inputs, int]:
        """These inputs with more texts' features after the descriptions', and the index of the
        first of them (pairs name a text by its row)."""
        more = replace(self, tokens=torch.cat([self.tokens, torch.from_numpy(np.array(tokens))]),
                       mask=torch.cat([self.mask, torch.from_numpy(np.asarray(mask))]),
                       pooled=torch.cat([self.pooled, torch.from_numpy(np.ascontiguousarray(pooled))]))
        return more, len(self.tokens)


def batch_inputs(model_name: str, inp: Inputs, pairs: Pairs, idx: np.ndarray, rng: np.random.Generator,
                 shuffle_frames: bool = False):
    """Arguments of ``model(*args)`` for rows ``idx`` of ``pairs`` (the model kind builds them)."""
    rows = None if pairs.frames_at is None else pairs.frames_at[idx]
    return MODELS[model_name].batch(inp, pairs.clip[idx], pairs.desc[idx], pairs.random_actions[idx], rng,
                                    shuffle_frames, rows)
