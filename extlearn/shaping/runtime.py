"""How the Ext-LEARN potential runs its alignment model on the windows of play.

- ``torch`` (the default): PyTorch eager, the model as trained.
- ``onnx``: the same network, with the instruction's encoding fixed into it, exported once to
  ONNX (in memory, when the potential is made) and run by onnxruntime on one thread. Shaping
  calls the model on a handful of windows at a time, where PyTorch's per-operation overhead is
  most of the cost (``bench/shaping_speed.py`` measures both side by side).

The two agree on P(match) to about 1e-6, not bit for bit, and PPO amplifies any difference in
its rewards, so a run's identity names its runtime when it is not ``torch`` (runs from before
the setting keep their ids and their records).
"""

from __future__ import annotations

import io
import warnings

import numpy as np
import torch

from extlearn.common.errors import ExtlearnError
from extlearn.kinds import MODEL_RUNTIMES
from extlearn.shaping.contrast import match_probability


class _Windows(torch.nn.Module):
    """Frames windows (B, 15, frame_dim) -> P(match) (B,) for one fixed encoded instruction; with
    a contrast (:mod:`extlearn.shaping.contrast`), its probability against the other fixed texts
    (T, width), the instruction first, each window's frames encoded once."""

    def __init__(self, model: torch.nn.Module, text: torch.Tensor, contrast: str = "none"):
        super().__init__()
        self.model, self.contrast = model, contrast
        self.register_buffer("text", text)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        if self.contrast == "none":  # as before contrasts existed, bit for bit
            return torch.sigmoid(self.model.logit(self.model.encode_frames(windows), self.text))
        return match_probability(texts_logits(self.model, windows, self.text), self.contrast)


class TorchWindows:
    def __init__(self, model: torch.nn.Module, text: torch.Tensor, threads: int = 1, contrast: str = "none"):
        self.net = _Windows(model, text, contrast).eval()

    @torch.no_grad()
    def __call__(self, windows: np.ndarray) -> np.ndarray:
        return self.net(torch.from_numpy(windows)).numpy()


class OnnxWindows:
    def __init__(self, model: torch.nn.Module, text: torch.Tensor, threads: int = 1, contrast: str = "none"):
        import onnxruntime as ort

        net = _Windows(model, text, contrast).eval()
        buf = io.BytesIO()
        dummy = torch.zeros((2, model.cfg.n_frames, model.cfg.frame_dim), dtype=torch.float32)
        fast = torch.backends.mha.get_fastpath_enabled()
        torch.backends.mha.set_fastpath_enabled(False)  # its fused layer has no ONNX form: trace the plain ops
        try:
            with warnings.catch_warnings():  # the exporter's notes are not the user's business
                warnings.simplefilter("ignore")
                torch.onnx.export(net, (dummy,), buf, input_names=["windows"], output_names=["p"],
                                  dynamic_axes={"windows": {0: "n"}, "p": {0: "n"}}, opset_version=17, dynamo=False)
        finally:
            torch.backends.mha.set_fastpath_enabled(fast)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(buf.getvalue(), opts, providers=["CPUExecutionProvider"])

    def __call__(self, windows: np.ndarray) -> np.ndarray:
        return self.session.run(None, {"windows": np.ascontiguousarray(windows, dtype=np.float32)})[0]


def window_scorer(runtime: str, model: torch.nn.Module, text: torch.Tensor, threads: int = 1,
                  contrast: str = "none"):
    """A callable: windows (B, 15, frame_dim) float32 -> P(match) (B,) float32 (with a contrast:
    ``text`` holds its T encoded texts, the instruction first, and the result is the contrast's)."""
    if runtime not in MODEL_RUNTIMES:
        raise ExtlearnError(f"model runtime {runtime!r}: expected one of {', '.join(MODEL_RUNTIMES)}")
    return {"torch": TorchWindows, "onnx": OnnxWindows}[runtime](model, text, threads, contrast)


def texts_logits(model: torch.nn.Module, windows: torch.Tensor, texts: torch.Tensor) -> torch.Tensor:
    """Logits (B, K) of windows (B, 15, frame_dim) under K encoded texts (K, width), in one model
    call: each window's frames are encoded once, and the head reads its K (window, text) rows
    (window-major; written with expand, not repeat, so that an ONNX export keeps B free)."""
    v = model.encode_frames(windows)
    k, width = texts.shape
    rows_v = v.unsqueeze(1).expand(-1, k, -1).reshape(-1, v.shape[-1])
    rows_t = texts.unsqueeze(0).expand(v.shape[0], -1, -1).reshape(-1, width)
    return model.logit(rows_v, rows_t).view(-1, k)
