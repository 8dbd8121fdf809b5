"""Ext-LEARN: does this instruction describe these 15 frames?

Frame features (in temporal order, with positional embeddings) and token features each go
through an MLP to a common width and through one transformer encoder per modality; both are
average-pooled (padding masked), combined, and an MLP gives one logit.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass
class ExtLearnConfig:
    frame_dim: int = 1280
    token_dim: int = 384
    n_frames: int = 15
    max_tokens: int = 32
    width: int = 128
    layers: int = 2
    heads: int = 4
    dropout: float = 0.1
    temporal: bool = True  # False: mean of the projected frame features (ablation)
    # Also feed each frame's difference from the clip's mean frame: the room's static picture
    # dominates pooled CNN features; what moves (the player, enemies) is the difference.
    center_frames: bool = True
    fuse: str = "concat-product"  # "concat" (the paper) or "concat-product" ([v, t, v*t])
    use_frames: bool = True  # False: text-only control
    use_text: bool = True  # False: frames-only control


def _mlp(i: int, o: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, o), nn.GELU(), nn.Dropout(dropout), nn.Linear(o, o))


def _encoder(cfg: ExtLearnConfig) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(cfg.width, cfg.heads, 4 * cfg.width, cfg.dropout, activation="gelu",
                                       batch_first=True, norm_first=True)
    return nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    m = mask.unsqueeze(-1).to(x.dtype)
    return (x * m).sum(1) / m.sum(1).clamp(min=1.0)


class ExtLearn(nn.Module):
    def __init__(self, cfg: ExtLearnConfig):
        super().__init__()
        if cfg.fuse not in ("concat", "concat-product"):
            raise ValueError(f"fuse must be 'concat' or 'concat-product', not {cfg.fuse!r}")
        self.cfg = cfg
        w = cfg.width
        self.frame_in = _mlp(2 * cfg.frame_dim if cfg.center_frames else cfg.frame_dim, w, cfg.dropout)
        self.frame_pos = nn.Parameter(torch.zeros(1, cfg.n_frames, w))
        self.frame_enc = _encoder(cfg)
        self.text_in = _mlp(cfg.token_dim, w, cfg.dropout)
        self.text_pos = nn.Parameter(torch.zeros(1, cfg.max_tokens, w))
        self.text_enc = _encoder(cfg)
        fused = 3 * w if cfg.fuse == "concat-product" else 2 * w
        self.head = nn.Sequential(nn.LayerNorm(fused), nn.Linear(fused, w), nn.GELU(), nn.Dropout(cfg.dropout), nn.Linear(w, 1))
        nn.init.normal_(self.frame_pos, std=0.02)
        nn.init.normal_(self.text_pos, std=0.02)

    def encode_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, 15, frame_dim) -> (B, width)."""
        if self.cfg.center_frames:
            frames = torch.cat([frames, frames - frames.mean(1, keepdim=True)], -1)
        x = self.frame_in(frames)
        if not self.cfg.temporal:
            return x.mean(1)
        return self.frame_enc(x + self.frame_pos[:, : x.shape[1]]).mean(1)

    def encode_text(self, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, L, token_dim), (B, L) bool with True = real token -> (B, width)."""
        x = self.text_in(tokens) + self.text_pos[:, : tokens.shape[1]]
        x = self.text_enc(x, src_key_padding_mask=~mask)
        return masked_mean(x, mask)

    def forward(self, frames: torch.Tensor, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        v = self.encode_frames(frames)
        t = self.encode_text(tokens, mask)
        if not self.cfg.use_frames:
            v = torch.zeros_like(v)
        if not self.cfg.use_text:
            t = torch.zeros_like(t)
        parts = [v, t, v * t] if self.cfg.fuse == "concat-product" else [v, t]
        return self.head(torch.cat(parts, -1)).squeeze(-1)
