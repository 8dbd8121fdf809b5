"""The encoders by name. An image encoder is a class (``ImageEncoder`` in base.py) in a module
of this package plus one line in ``IMAGE_ENCODERS``; a text encoder is any Hugging Face
BERT-family model (encoders/text.py). Each is imported when first made, so reading the names
(the CLI's choices) loads no model code."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from extlearn.common.errors import ExtlearnError

if TYPE_CHECKING:
    from extlearn.encoders.base import ImageEncoder, TextEncoder

DEFAULT_IMAGE = "efficientnet-lite0"
# Agent-centric crops, crop motion and track (encoders/agent.py): chosen on the select rooms
# (0.648 same-room accuracy vs 0.623 for full-screen grid + motion features) and about 8x
# cheaper per frame (docs/alignment.md, "Alignment results"; bench/encoder_speed.py).
# The full-screen pair stays available: "efficientnet-lite0-grid,efficientnet-lite0-motion".
DEFAULT_IMAGE_FEATURES = "agent"

# name -> (module, class, keyword arguments beside the thread count)
IMAGE_ENCODERS = {
    DEFAULT_IMAGE: ("extlearn.encoders.image", "OnnxLite0", {}),
    "efficientnet-lite0-grid": ("extlearn.encoders.image", "OnnxLite0", {"grid": True}),
    "efficientnet-lite0-motion": ("extlearn.encoders.image", "MotionLite0", {}),
    "agent": ("extlearn.encoders.agent", "Agent", {}),
    "agent-crop": ("extlearn.encoders.agent", "AgentCrop", {}),
    "agent-crop-motion": ("extlearn.encoders.agent", "AgentCropMotion", {}),
    "agent-track": ("extlearn.encoders.agent", "AgentTrack", {}),
    "oracle-track": ("extlearn.encoders.oracle", "OracleTrack", {}),
}


def make_image_encoder(name: str = DEFAULT_IMAGE, threads: int = 1) -> ImageEncoder:
    if name not in IMAGE_ENCODERS:
        raise ExtlearnError(f"image encoder {name!r}: unknown (available: {', '.join(IMAGE_ENCODERS)})")
    module, cls, kw = IMAGE_ENCODERS[name]
    return getattr(importlib.import_module(module), cls)(threads, **kw)


def make_text_encoder(name: str | None = None, max_tokens: int = 32) -> TextEncoder:
    """A Hugging Face BERT-family model by name or local folder; None: the offline default
    (``DEFAULT_TEXT`` of encoders/text.py, all-MiniLM-L6-v2)."""
    from extlearn.encoders.text import DEFAULT_TEXT, HFTextEncoder  # loads torch and transformers

    return HFTextEncoder(DEFAULT_TEXT if name is None else name, max_tokens)
