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
    """Sizes of the Ext-LEARN model: its inputs (the encoders' widths, frames and tokens) and its own layers."""

    frame_dim: int = 1280
    token_dim: int = 384
    n_frames: int = 15
    max_tokens: int = 32
    # Defaults as measured best on the held-out rooms (docs/alignment.md, "Alignment results"; results/align-protocol).
    width: int = 128
    layers: int = 1
    heads: int = 4
    dropout: float = 0.0
    temporal: bool = True  # False: mean of the projected frame features (ablation)
    # What the frame MLP reads: "raw" features, "centered" (each frame minus the clip's mean
    # frame), or both. The room's static picture dominates pooled CNN features and differs
    # between training and held-out rooms; what moves (the player, enemies) is the difference.
    frames_in: str = "centered"
    norm_inputs: bool = False  # LayerNorm on frame features before the MLP (pooled CNN features are unscaled)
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
        if cfg.frames_in not in ("raw", "centered", "raw+centered"):
            raise ValueError(f"frames_in must be raw, centered or raw+centered, not {cfg.frames_in!r}")
        d_in = 2 * cfg.frame_dim if cfg.frames_in == "raw+centered" else cfg.frame_dim
        self.frame_in = _mlp(d_in, w, cfg.dropout)
        self.frame_norm = nn.LayerNorm(d_in) if cfg.norm_inputs else nn.Identity()
        self.frame_pos = nn.Parameter(torch.zeros(1, cfg.n_frames, w))
        self.frame_enc = _encoder(cfg)
        self.text_in = _mlp(cfg.token_dim, w, cfg.dropout)
        self.text_pos = nn.Parameter(torch.zeros(1, cfg.max_tokens, w))
        self.text_enc = _encoder(cfg)
        fused = 3 * w if cfg.fuse == "concat-product" else 2 * w
        self.head = nn.Sequential(nn.LayerNorm(fused), nn.Linear(fused, w), nn.GELU(), nn.Dropout(cfg.dropout),
                                  nn.Linear(w, 1))
        nn.init.normal_(self.frame_pos, std=0.02)
        nn.init.normal_(self.text_pos, std=0.02)

    def encode_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """(B, 15, frame_dim) -> (B, width)."""
        if self.cfg.frames_in != "raw":
            centered = frames - frames.mean(1, keepdim=True)
            frames = centered if self.cfg.frames_in == "centered" else torch.cat([frames, centered], -1)
        x = self.frame_in(self.frame_norm(frames))
        if not self.cfg.temporal:
            return x.mean(1)
        return self.frame_enc(x + self.frame_pos[:, : x.shape[1]]).mean(1)

    def encode_text(self, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """(B, L, token_dim), (B, L) bool with True = real token -> (B, width)."""
        x = self.text_in(tokens) + self.text_pos[:, : tokens.shape[1]]
        x = self.text_enc(x, src_key_padding_mask=~mask)
        return masked_mean(x, mask)

    def forward(self, frames: torch.Tensor, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.logit(self.encode_frames(frames), self.encode_text(tokens, mask))

    def logit(self, v: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Encoded frames (B, width) and text (B or 1, width) -> logits (B,). Shaping encodes
        its fixed instruction once and calls this for every new window."""
        t = t.expand_as(v)
        if not self.cfg.use_frames:
            v = torch.zeros_like(v)
        if not self.cfg.use_text:
            t = torch.zeros_like(t)
        parts = [v, t, v * t] if self.cfg.fuse == "concat-product" else [v, t]
        return self.head(torch.cat(parts, -1)).squeeze(-1)
