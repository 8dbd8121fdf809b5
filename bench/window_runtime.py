"""The Ext-LEARN potential's model on windows of play, PyTorch against onnxruntime, side by side
in one run: milliseconds a call for batches of 1, 4 and 8 windows, their ratio, and how far
apart the two P(match) are.

    python bench/window_runtime.py [--run RUN_DIR] [--calls 300]

``--run`` defaults to the model that ships. One thread each (the shaping default). The last
line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from extlearn.align.run import AlignmentRun  # noqa: E402
from extlearn.align.shipped import default_run  # noqa: E402
from extlearn.shaping.runtime import window_scorer  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default=default_run("ext-learn"))
    ap.add_argument("--calls", type=int, default=300)
    a = ap.parse_args()
    torch.set_num_threads(1)
    run = AlignmentRun.load(a.run)
    tokens, mask, _ = run.text_encoder().encode(["climb down the ladder"])
    with torch.no_grad():
        text = run.model.encode_text(torch.from_numpy(tokens), torch.from_numpy(mask))
    scorers = {name: window_scorer(name, run.model, text) for name in ("torch", "onnx")}
    rng = np.random.default_rng(0)
    dim = int(run.cfg["model_config"]["frame_dim"])
    out = {"run": str(a.run), "calls": a.calls}
    for batch in (1, 4, 8):
        x = rng.normal(size=(batch, 15, dim)).astype(np.float32)
        ms = {}
        for _ in range(2):  # interleaved twice, so a neighbour's load falls on both alike
            for name, score in scorers.items():
                score(x)  # warm
                t0 = time.perf_counter()
                for _ in range(a.calls):
                    score(x)
                ms.setdefault(name, []).append((time.perf_counter() - t0) / a.calls * 1e3)
        best = {k: min(v) for k, v in ms.items()}
        gap = float(np.abs(scorers["torch"](x) - scorers["onnx"](x)).max())
        print(f"batch {batch}: torch {best['torch']:.3f} ms, onnx {best['onnx']:.3f} ms, "
              f"{best['torch'] / best['onnx']:.2f}x; max |dP| {gap:.1e}", flush=True)
        out[f"batch{batch}"] = {"torch_ms": round(best["torch"], 4), "onnx_ms": round(best["onnx"], 4),
                                "speedup": round(best["torch"] / best["onnx"], 3), "max_abs_diff": gap}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
