"""A run folder: ``config.json`` (rebuilds the model, names its encoders) and safetensors weights."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, fields
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from extlearn.align.config import CALIBRATION_METHODS, TrainConfig
from extlearn.common.errors import ExtlearnError, first_line
from extlearn.common.fileio import MAX_JSON_BYTES, atomic_path, check_record, read_json, regular_file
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
    reads (``align train --span-pairs``), and of its calibration where the run has one
    (:func:`read_calibration`; ``calibrated=False``: without it). A rebuilt model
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
    cal = read_calibration(run_dir) if calibrated and which == "best" else None
    if cal is not None:  # an uncalibrated run's digest stays what it was before calibration existed
        h.update(json.dumps({k: v for k, v in cal.items() if k != "method"}).encode())
    return "sha256:" + h.hexdigest()[:16]


CALIBRATION_FILE = "calibration.json"  # written by `extlearn align calibrate` (extlearn.align.calibrate)


def read_calibration(run_dir: str | Path) -> dict | None:
    """The map ``align calibrate`` fit to the run's best weights, or None where the run is not
    calibrated: ``{"method": "temperature", "temperature": T}`` (P(match) = sigmoid(logit / T))
    or ``{"method": "isotonic", "knots": [...], "values": [...]}`` (the logit mapped through the
    increasing piecewise-linear function with those points, :class:`MonotoneLogit`). Refused
    where the file was fit to other weights (the run trained again since), so a stale map never
    applies. A file without ``method`` is a temperature (as written before isotonic existed)."""
    path = Path(run_dir) / CALIBRATION_FILE
    if regular_file(path, MAX_JSON_BYTES, "a run's calibration") is None:  # a link, FIFO or folder: refused, not
        return None  # taken for an uncalibrated run (that is another reward)
    cal = read_json(path, "a run's calibration")
    check_record(cal, path, fit_to="str")
    method = cal.get("method", "temperature")
    if method == "temperature":
        check_record(cal, path, temperature="number")
        t = cal["temperature"]
        if t <= 0:
            raise ExtlearnError(f"{path}: temperature {t!r}: expected a positive number")
        out = {"method": method, "temperature": float(t)}
    elif method == "isotonic":
        check_record(cal, path, knots="list", values="list")
        x, y = cal["knots"], cal["values"]
        ok = (len(x) == len(y) >= 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                             and math.isfinite(v) for v in x + y)
              and all(b > a for a, b in zip(x, x[1:], strict=False))
              and all(b > a for a, b in zip(y, y[1:], strict=False)))
        if not ok:
            raise ExtlearnError(f"{path}: knots / values: expected two lists of >= 2 finite numbers, "
                                "each strictly increasing, of one length")
        out = {"method": method, "knots": [float(v) for v in x], "values": [float(v) for v in y]}
    else:
        raise ExtlearnError(f"{path}: method {method!r}: expected one of {', '.join(CALIBRATION_METHODS)}")
    if cal["fit_to"] != model_digest(run_dir, calibrated=False):
        raise ExtlearnError(f"{path}: fit to model {cal['fit_to']}, not this run's weights "
                            f"({model_digest(run_dir, calibrated=False)}); run `extlearn align calibrate` again "
                            "or delete it")
    return out


class MonotoneLogit(torch.nn.Module):
    """An increasing piecewise-linear map of the logit through ``(knots[i], values[i])``, with
    slope :data:`END_SLOPE` beyond the end knots so that no two logits tie that did not before
    (every ranking is kept). Written as a sum of ReLUs, so that it exports to ONNX as plain ops."""

    END_SLOPE = 1e-2

    def __init__(self, knots: list[float], values: list[float]):
        super().__init__()
        x = torch.tensor(knots, dtype=torch.float64)
        y = torch.tensor(values, dtype=torch.float64)
        slopes = torch.cat([torch.tensor([self.END_SLOPE], dtype=torch.float64), (y[1:] - y[:-1]) / (x[1:] - x[:-1]),
                            torch.tensor([self.END_SLOPE], dtype=torch.float64)])
        # float64 inside: in float32 the sum's rounding reorders logits 1e-6 apart; rounded
        # back from float64 a monotone map stays monotone (ties at worst, never inversions)
        self.register_buffer("knots", x, persistent=False)
        self.register_buffer("kinks", slopes[1:] - slopes[:-1], persistent=False)
        self.y0, self.x0 = float(y[0]), float(x[0])

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        u = z.double()
        return (self.y0 + self.END_SLOPE * (u - self.x0)
                + (torch.relu(u.unsqueeze(-1) - self.knots) * self.kinks).sum(-1)).to(z.dtype)


def apply_calibration(model: torch.nn.Module, cal: dict) -> torch.nn.Module:
    """The run's calibration where the logit is made: a temperature divides the head's last
    ``Linear(·, 1)``, an isotonic map follows it in the head; so every caller that reads the model
    (eval, score, every shaping potential, the onnx runtime) reads P(match) calibrated, with no
    call site of its own."""
    if cal["method"] == "temperature":
        return apply_temperature(model, cal["temperature"])
    _logit_layer(model)
    model.head.append(MonotoneLogit(cal["knots"], cal["values"]))
    return model


def _logit_layer(model: torch.nn.Module) -> torch.nn.Linear:
    """The ``Linear(·, 1)`` that ends each model's head, where calibration acts."""
    last = model.head[-1]
    if not isinstance(last, torch.nn.Linear) or last.out_features != 1:
        raise ExtlearnError(f"{type(model).__name__}: its head does not end in one logit; cannot calibrate it")
    return last


def apply_temperature(model: torch.nn.Module, t: float) -> torch.nn.Module:
    """Divides the model's logit by ``t`` where it is made, in the last layer of its head (each
    model ends in one ``Linear(·, 1)``), so every caller that reads the model reads P(match)
    calibrated, with no call site of its own."""
    last = _logit_layer(model)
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
    encoders it was trained on. The best weights of a calibrated run come with its calibration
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
    cal = read_calibration(run_dir) if calibrated and which == "best" else None
    if cal is not None:
        apply_calibration(model, cal)
    return model.eval(), cfg
