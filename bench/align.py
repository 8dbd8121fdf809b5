"""Alignment pipeline speed, side by side in one run:

1. frames encoded per second through the feature cache (clip regeneration from RAM + ONNX
   encoding in worker processes) vs. the bare onnxruntime model on the same frames already
   in memory (one process, one thread);
2. training pairs per second and the time of one epoch of the default Ext-LEARN config, and
   the LEARN baseline's.

    python bench/align.py --demo ../shared/data/atari-demo/MontezumaRevenge.demo
"""

import argparse
import os
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from extlearn.align.features import Inputs, batch_inputs  # noqa: E402
from extlearn.data.build import BuildConfig, build  # noqa: E402
from extlearn.data.clip import FRAME_INDICES, ClipPlayer  # noqa: E402
from extlearn.data.pairs import PairSampler  # noqa: E402
from extlearn.data.store import load_dataset  # noqa: E402
from extlearn.encoders.cache import frame_features  # noqa: E402
from extlearn.encoders.registry import make_image_encoder  # noqa: E402
from extlearn.models import MODELS  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--demo", required=True)
    ap.add_argument("--clips", type=int, default=160, help="exploration clips in the bench data set")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--steps", type=int, default=40, help="training steps to time")
    args = ap.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        build(args.demo, f"{tmp}/ds", BuildConfig(explore=args.clips, explore_train=0, demo_frames=2000),
              log=lambda m: None)
        ds = load_dataset(f"{tmp}/ds")
        n_frames = len(ds) * len(FRAME_INDICES)
        enc = make_image_encoder()  # exports the ONNX model once, outside the timings
        t = time.perf_counter()
        frame_features(ds, workers=args.workers)
        cache_fps = n_frames / (time.perf_counter() - t)
        player = ClipPlayer()
        frames = np.concatenate([player.play(ds.start_ram[i], ds.actions[i]) for i in range(len(ds))])
        t = time.perf_counter()
        enc.encode(frames)
        bare_fps = n_frames / (time.perf_counter() - t)
        t = time.perf_counter()
        frame_features(ds)
        cached_read = time.perf_counter() - t
        print(f"frames: {n_frames}; cache pipeline ({args.workers} workers, incl. regeneration): "
              f"{cache_fps:.0f} frames/s; bare onnxruntime (1 thread, frames in memory): {bare_fps:.0f} frames/s; "
              f"ratio {cache_fps / bare_fps:.2f}; second run reads the cache in {cached_read:.2f} s")
        inp = Inputs.load(ds, "efficientnet-lite0", "minilm")
        pairs = PairSampler(ds, "train").sample(args.steps * 256, seed=0)
        for name in MODELS:
            model = MODELS[name].model(MODELS[name].config())
            opt = torch.optim.AdamW(model.parameters(), 3e-4)
            rng = np.random.default_rng(0)
            t = time.perf_counter()
            for k in range(args.steps):
                idx = np.arange(k * 256, (k + 1) * 256)
                loss = torch.nn.functional.binary_cross_entropy_with_logits(
                    model(*batch_inputs(name, inp, pairs, idx, rng)), torch.from_numpy(pairs.label[idx]).float())
                opt.zero_grad()
                loss.backward()
                opt.step()
            pps = args.steps * 256 / (time.perf_counter() - t)
            print(f"{name}: {pps:.0f} training pairs/s (1 thread, batch 256); "
                  f"one default 40,000-pair epoch ≈ {40_000 / pps:.0f} s")


if __name__ == "__main__":
    main()
