"""A run folder: ``config.json`` (rebuilds the model, names its encoders) and safetensors weights."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, fields
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from extlearn.align.config import TrainConfig
from extlearn.common.errors import ExtlearnError, first_line
from extlearn.common.fileio import atomic_path, check_record, read_json
from extlearn.models import MODELS

RUN_VERSION = 1


def save_weights(model: torch.nn.Module, path: Path) -> None:
    with atomic_path(path) as tmp:
        save_file({k: v.detach().contiguous() for k, v in model.state_dict().items()}, str(tmp))


def run_config(model_name: str, model_cfg, train_cfg, image_encoder: str, text_encoder: str, data: dict) -> dict:
    return {
        "version": RUN_VERSION,
        "model": model_name,
        "model_config": asdict(model_cfg),
        "train_config": asdict(train_cfg),
        "encoders": {"image": image_encoder, "text": text_encoder},
        "data": data,
    }


def read_config(run_dir: str | Path) -> dict:
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise ExtlearnError(f"{run_dir}: not a run folder (no config.json; train one with `extlearn align train`)")
    cfg = read_json(path, "an alignment run's config")
    version = cfg.get("version")
    if version != RUN_VERSION or isinstance(version, bool):
        raise ExtlearnError(f"{path}: run config version {version!r} is not supported (expected {RUN_VERSION})")
    if not isinstance(cfg.get("model"), str) or cfg["model"] not in MODELS:
        raise ExtlearnError(f"{path}: unknown model {cfg.get('model')!r} (expected one of {', '.join(MODELS)})")
    check_record(cfg, path, model_config="dict", train_config="dict", encoders="dict", data="dict")
    check_record(cfg["encoders"], f"{path}: encoders", image="str", text="str")

    try:
        TrainConfig(**cfg["train_config"]).check()
    except TypeError as e:
        raise ExtlearnError(f"{path}: train_config does not fit this version ({e})") from None
    except ExtlearnError as e:
        raise ExtlearnError(f"{path}: train_config: {e}") from None
    return cfg


def model_digest(run_dir: str | Path, which: str = "best", calibrated: bool = True) -> str | None:
    """What a trained model is, not where it lies: a hash of its architecture, its encoders and
    its weights' bytes (``sha256:`` + 16 hex digits), of the longest span a span model's potential
    reads (``align train --span-pairs``), and of its temperature where the run is calibrated
    (:func:`temperature`; ``calibrated=False``: without it). A rebuilt model
    with other weights gets another digest, the same model copied elsewhere the same one. None
    where no model is."""
    run_dir = Path(run_dir)
    weights = run_dir / f"{which}.safetensors"
    if not (run_dir / "config.json").is_file() or not weights.is_file():
        return None
    cfg = read_config(run_dir)
    h = hashlib.sha256(json.dumps({k: cfg[k] for k in ("model", "model_config", "encoders")}, sort_keys=True).encode())
    h.update(weights.read_bytes())
    tc = cfg["train_config"]
    if tc.get("span_pairs"):  # a span model's potential reads the episode so far, up to its longest span
        h.update(json.dumps({"span": tc.get("max_span", 7)}).encode())
    t = temperature(run_dir) if calibrated and which == "best" else None
    if t is not None:  # an uncalibrated run's digest stays what it was before calibration existed
        h.update(json.dumps({"temperature": t}).encode())
    return "sha256:" + h.hexdigest()[:16]


CALIBRATION_FILE = "calibration.json"  # written by `extlearn align calibrate` (extlearn.align.calibrate)


def temperature(run_dir: str | Path) -> float | None:
    """The temperature ``align calibrate`` fit to the run's best weights (P(match) =
    sigmoid(logit / T)), or None where the run is not calibrated. Refused where the file was fit
    to other weights (the run trained again since), so a stale temperature never applies."""
    path = Path(run_dir) / CALIBRATION_FILE
    if not path.is_file():
        return None
    cal = read_json(path, "a run's calibration")
    check_record(cal, path, temperature="number", fit_to="str")
    t = cal["temperature"]
    if t <= 0:
        raise ExtlearnError(f"{path}: temperature {t!r}: expected a positive number")
    if cal["fit_to"] != model_digest(run_dir, calibrated=False):
        raise ExtlearnError(f"{path}: fit to model {cal['fit_to']}, not this run's weights "
                            f"({model_digest(run_dir, calibrated=False)}); run `extlearn align calibrate` again "
                            "or delete it")
    return float(t)


def apply_temperature(model: torch.nn.Module, t: float) -> torch.nn.Module:
    """Divides the model's logit by ``t`` where it is made, in the last layer of its head (each
    model ends in one ``Linear(·, 1)``), so every caller that reads the model reads P(match)
    calibrated, with no call site of its own."""
    last = model.head[-1]
    if not isinstance(last, torch.nn.Linear) or last.out_features != 1:
        raise ExtlearnError(f"{type(model).__name__}: its head does not end in one logit; cannot calibrate it")
    with torch.no_grad():
        last.weight.div_(t)
        last.bias.div_(t)
    return model


def build_model(cfg: dict) -> torch.nn.Module:
    kind = MODELS[cfg["model"]]
    try:
        model_cfg = kind.config(**cfg["model_config"])
    except TypeError as e:
        raise ExtlearnError(f"model_config does not fit {cfg['model']} ({e})") from None
    declared = {f.name: str(f.type) for f in fields(model_cfg)}
    for k, v in asdict(model_cfg).items():
        if declared[k] == "float":  # dropout, the one number that is not a size (given as 0 or -1 too)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < 1:
                raise ExtlearnError(f"model_config {k} = {v!r}: expected a probability in [0, 1)")
        elif isinstance(v, int) and not isinstance(v, bool) and v < 1:
            raise ExtlearnError(f"model_config {k} = {v!r}: expected a positive integer")
        if isinstance(v, float) and not 0 <= v < 1:
            raise ExtlearnError(f"model_config {k} = {v!r}: expected a probability in [0, 1)")
    try:  # torch's own checks (heads dividing the width, a dropout probability, known options) as one line
        return kind.model(model_cfg)
    except (TypeError, ValueError, RuntimeError, AssertionError) as e:
        raise ExtlearnError(f"model_config does not build the {cfg['model']} model ({first_line(e)})") from None


def load_model(run_dir: str | Path, which: str = "best", image_encoder: str | None = None,
               text_encoder: str | None = None, calibrated: bool = True):
    """Model and config of a run; ``image_encoder``/``text_encoder``, if given, must be the
    encoders it was trained on. The best weights of a calibrated run come with its temperature
    applied (``calibrated=False``: as trained)."""
    cfg = read_config(run_dir)
    for kind, given in (("image", image_encoder), ("text", text_encoder)):
        want = cfg["encoders"][kind]
        if given is not None and given != want:
            raise ExtlearnError(f"{run_dir}: trained on {kind} encoder {want!r}, not {given!r}")
    try:
        model = build_model(cfg)
    except ExtlearnError as e:
        raise ExtlearnError(f"{Path(run_dir) / 'config.json'}: {e}") from None
    path = Path(run_dir) / f"{which}.safetensors"
    if not path.is_file():
        raise ExtlearnError(f"{path}: missing weights")
    try:
        state = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as e:
        raise ExtlearnError(f"{path}: unreadable weights ({e})") from None
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    if missing:
        raise ExtlearnError(f"{path}: missing tensor {missing[0]!r} ({len(missing)} missing)")
    extra = [k for k in state if k not in own]
    if extra:
        raise ExtlearnError(f"{path}: unexpected tensor {extra[0]!r}")
    bad = [k for k in own if own[k].shape != state[k].shape]
    if bad:
        raise ExtlearnError(f"{path}: tensor {bad[0]!r} has shape {tuple(state[bad[0]].shape)}, "
                            f"expected {tuple(own[bad[0]].shape)}")
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:  # a diverged or damaged run: its probabilities would be NaN, and so every reward
        raise ExtlearnError(f"{path}: tensor {bad[0]!r} holds NaN or infinite weights")
    model.load_state_dict(state)
    t = temperature(run_dir) if calibrated and which == "best" else None
    if t is not None:
        apply_temperature(model, t)
    return model.eval(), cfg
