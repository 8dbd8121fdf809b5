"""How often the player crops repeat along play, and what the crop memo saves: random play
from each task's start, every model-frame pair the shaping wrapper would hand out, through
the agent encoder with the memo off and on (one thread, side by side in one run).

    python bench/crop_memo.py --learn-dir ../shared/data/learn [--tasks 4 8] [--pairs 1500]

Prints per task the share of crops (appearance and motion) the memo already held, the
encoder's ms per pair without and with it, and whether the features are bit-identical. The
last line is one JSON object.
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

from extlearn.encoders import agent  # noqa: E402
from extlearn.game.env import make_env  # noqa: E402
from extlearn.shaping.capture import CaptureClipScreens  # noqa: E402


def random_pairs(ckpt_dir: str, task: int, n: int, seed: int) -> np.ndarray:
    env = CaptureClipScreens(make_env(task=task, ckpt_dir=ckpt_dir, preset="default"))
    env.reset(seed=seed)
    rng, pairs = np.random.default_rng(seed), []
    while len(pairs) < n:
        _, _, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
        pairs += info["clip_screens"]
        if terminated or truncated:
            env.reset()
    return np.stack(pairs[:n])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--learn-dir", required=True)
    ap.add_argument("--tasks", type=int, nargs="+", default=[4, 8])
    ap.add_argument("--pairs", type=int, default=1500)
    ap.add_argument("--batch", type=int, default=4, help="pairs per call (8 envs at 0.48 pairs per step: ~4)")
    a = ap.parse_args()
    ckpt = str(Path(a.learn_dir) / "game_state_ckpts")
    out = {"memo": agent.CROP_MEMO, "tasks": {}}
    for task in a.tasks:
        pairs = random_pairs(ckpt, task, a.pairs, seed=task)
        timing, feats = {}, {}
        for memo in (0, agent.CROP_MEMO):
            agent.CROP_MEMO = memo
            enc = agent.Agent(threads=1)
            t0 = time.perf_counter()
            feats[memo] = np.concatenate([enc.encode(pairs[s : s + a.batch]) for s in range(0, len(pairs), a.batch)])
            timing[memo] = (time.perf_counter() - t0) / len(pairs) * 1000
            if memo:
                hit = enc.net.memo.hits / (enc.net.memo.hits + enc.net.memo.misses)
        row = {"pairs": len(pairs), "crop_hit_rate": round(hit, 3), "ms_per_pair_off": round(timing[0], 2),
               "ms_per_pair_on": round(timing[agent.CROP_MEMO], 2),
               "speedup": round(timing[0] / timing[agent.CROP_MEMO], 2),
               "identical": bool(np.array_equal(feats[0], feats[agent.CROP_MEMO]))}
        out["tasks"][task] = row
        print(f"task {task:>2}: {row['crop_hit_rate']:.1%} of crops remembered; {row['ms_per_pair_off']:.2f} -> "
              f"{row['ms_per_pair_on']:.2f} ms per pair ({row['speedup']:.2f}x); identical {row['identical']}",
              flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
