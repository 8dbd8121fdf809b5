"""Alignment models: Ext-LEARN (frames + tokens) and the LEARN baseline (action frequencies +
sentence). A model kind is one entry of ``MODELS``; what the layers above need to know about
it is in its entry, not in comparisons of its name."""

from dataclasses import dataclass

from extlearn.models.ext_learn import ExtLearn, ExtLearnConfig
from extlearn.models.learn import Learn, LearnConfig


@dataclass(frozen=True)
class ModelKind:
    name: str
    model: type  # model(config) -> torch.nn.Module
    config: type  # its config dataclass
    # Reads a clip's frame features and an instruction's tokens: model(frames, tokens, mask),
    # with encode_frames / encode_text / logit. Otherwise LEARN's inputs: model(action
    # frequencies, pooled sentence).
    frames: bool


MODELS = {k.name: k for k in (
    ModelKind("ext-learn", ExtLearn, ExtLearnConfig, frames=True),
    ModelKind("learn", Learn, LearnConfig, frames=False),
)}
