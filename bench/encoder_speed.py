"""Per-frame cost of each image encoder, side by side in one run, on the same real screens.

What shaping pays for every captured frame: the full-screen features (EfficientNet-Lite0 on
the screen and on its motion image, the previous default) against the agent-centric default (locator + two 64 x 64
crops through the same network + track). One thread.

    python bench/encoder_speed.py --learn-dir ../shared/data/learn [--frames 300]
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

from extlearn.encoders.features import ImageFeatures  # noqa: E402
from extlearn.game.emulator import make_ale, write_ram  # noqa: E402
from extlearn.game.tasks import TASKS, start_ram  # noqa: E402

FULL_SCREEN = "efficientnet-lite0-grid,efficientnet-lite0-motion"  # the previous default
SPECS = (FULL_SCREEN, "efficientnet-lite0", "agent")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--learn-dir", type=Path, required=True)
    ap.add_argument("--frames", type=int, default=300, help="model frames to encode per encoder")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    screens = []
    for tid in (4, 6, 11):  # random play in three task rooms
        ale = make_ale()
        ale.reset_game()
        write_ram(ale, start_ram(TASKS[tid], args.learn_dir / "game_state_ckpts"))
        for _ in range(10 * args.frames // 3 + 10):
            ale.act(int(rng.integers(18)))
            screens.append(ale.getScreenRGB())
    screens = np.stack(screens)
    idx = np.arange(0, len(screens) - 10, 10)[: args.frames]
    encoders = {spec: ImageFeatures(spec) for spec in SPECS}
    for enc in encoders.values():
        enc.encode_at(screens, idx[:8])  # warm up (and export ONNX models once)
    best = {spec: float("inf") for spec in SPECS}
    for _ in range(args.repeats):  # interleaved, so a busy machine slows all of them alike
        for spec, enc in encoders.items():
            t = time.perf_counter()
            enc.encode_at(screens, idx)
            best[spec] = min(best[spec], (time.perf_counter() - t) / len(idx) * 1e3)
    out = {"frames": len(idx), "ms_per_frame": {s: round(v, 2) for s, v in best.items()},
           "speedup_agent_vs_full_screen": round(best[FULL_SCREEN] / best["agent"], 2)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
