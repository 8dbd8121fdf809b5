"""LEARN (Goyal et al. 2019): is this instruction related to these actions?

The clip is summarised by its action-frequency vector (18 bins); the instruction by the frozen
text encoder's sentence vector (LEARN used InferSent/GloVe/one-hot encodings). Each goes
through an MLP, the two are concatenated, an MLP gives one logit (LEARN's two-way softmax
p_related - p_unrelated is 2*sigmoid(logit) - 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass
class LearnConfig:
    """Sizes of LEARN's model: its inputs, one frequency per Atari action and the text encoder's
    pooled sentence vector, and the MLPs between them and the logit."""

    n_actions: int = 18
    sentence_dim: int = 384
    width: int = 128
    dropout: float = 0.1


class Learn(nn.Module):
    def __init__(self, cfg: LearnConfig):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.action_in = nn.Sequential(nn.Linear(cfg.n_actions, w), nn.ReLU(), nn.Linear(w, w), nn.ReLU())
        self.text_in = nn.Sequential(nn.Linear(cfg.sentence_dim, w), nn.ReLU(), nn.Linear(w, w), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(2 * w, w), nn.ReLU(), nn.Dropout(cfg.dropout), nn.Linear(w, 1))

    def forward(self, action_freq: torch.Tensor, sentence: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.action_in(action_freq), self.text_in(sentence)], -1)).squeeze(-1)
