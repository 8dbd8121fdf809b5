"""A trained alignment run, loaded once: its config, its model, and the encoders it was trained
on, each checked against what is installed here (one check, used by eval, score and shaping)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch

from extlearn.align.checkpoint import load_model
from extlearn.align.config import TrainConfig
from extlearn.align.features import Inputs
from extlearn.common.errors import ExtlearnError
from extlearn.data.store import load_dataset
from extlearn.encoders.features import ImageFeatures
from extlearn.encoders.registry import make_text_encoder
from extlearn.models import MODELS, ModelKind


@dataclass
class AlignmentRun:
    path: Path
    cfg: dict
    model: torch.nn.Module
    _encoders: dict = field(default_factory=dict, repr=False)

    @classmethod
    def load(cls, run_dir: str | Path, which: str = "best") -> AlignmentRun:
        model, cfg = load_model(run_dir, which)
        return cls(Path(run_dir), cfg, model)

    @property
    def kind(self) -> ModelKind:
        return MODELS[self.cfg["model"]]

    @property
    def train_config(self):
        return TrainConfig(**self.cfg["train_config"])

    def _check(self, what: str, installed: str) -> None:
        trained = self.cfg["encoders"][what]
        if installed != trained:
            raise ExtlearnError(f"{self.path}: trained on {what} features {trained!r}, but the installed encoders give "
                                f"{installed!r} (install the weights it was trained with)")

    def check_features(self, inp) -> None:
        """Cached features (:class:`~extlearn.align.features.Inputs`) are those of the run's encoders."""
        for what in self.kind.features:
            self._check(what, {"text": inp.text_encoder, "image": inp.image_encoder}[what])

    def text_encoder(self):
        """The run's text encoder (cached), checked to be the one it was trained on."""
        if "text" not in self._encoders:
            text = make_text_encoder(self.cfg["train_config"]["text_encoder"],
                                     self.cfg["model_config"].get("max_tokens", 32))
            self._check("text", text.name)
            self._encoders["text"] = text
        return self._encoders["text"]

    def image_features(self, threads: int = 1):
        """The run's image features (cached), checked; only for a model that reads frames."""
        if "image" not in self.kind.features:
            raise ExtlearnError(f"{self.path}: a {self.kind.name} run reads no frames")
        if "image" not in self._encoders:
            image = ImageFeatures(self.cfg["train_config"]["image_encoder"], threads)
            self._check("image", image.name)
            self._encoders["image"] = image
        return self._encoders["image"]

    def training_inputs(self, data: str | Path | None = None):
        """(data set, cached inputs) of the data set it was trained on (or ``data``, which must be
        that one), the features checked to be the ones it was trained on, before any number."""
        tc = self.train_config
        ds = load_dataset(self.data_path(data))
        created = self.cfg["data"].get("created")
        if not isinstance(created, str):  # a run align train wrote names its data set's; a foreign config may not
            raise ExtlearnError(f"{self.path / 'config.json'}: data: no 'created' of the data set it was trained on (a "
                                f"damaged or foreign config): cannot tell whether {ds.path} is that data set")
        if ds.card["created"] != created:
            raise ExtlearnError(f"{ds.path}: not the data set {self.path} was trained on (rebuilt since?)")
        inp = Inputs.load(ds, tc.image_encoder, tc.text_encoder, need_frames="image" in self.kind.features, build=False)
        self.check_features(inp)
        return ds, inp

    def data_path(self, given: str | Path | None = None) -> Path:
        """The data set it was trained on (or ``given``): runs store it absolute; an older run's
        relative path is tried from the working directory, then from the run's folder."""
        if given is not None:
            return Path(given)
        stored = self.cfg["data"].get("path")
        if not isinstance(stored, str) or not stored:
            raise ExtlearnError(f"{self.path}: its config names no data set it was trained on; give the data-set "
                                "folder explicitly")
        stored = Path(stored)
        for p in ([stored] if stored.is_absolute() else [stored, self.path / stored]):
            if p.is_dir():
                return p
        raise ExtlearnError(f"{self.path}: the data set it was trained on ({stored}) is not there; give the "
                            "data-set folder explicitly")
