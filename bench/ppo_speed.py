"""PPO steps/s of the presets side by side (unshaped, one process, one torch thread), as a ratio
to the first preset.

    python bench/ppo_speed.py --learn-dir ../shared/data/learn [--task 4] [--steps 4096] [--presets default fast]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from extlearn.rl.args import TrainArgs  # noqa: E402
from extlearn.rl.train import train  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--learn-dir", required=True)
    ap.add_argument("--task", type=int, default=4)
    ap.add_argument("--steps", type=int, default=4096)
    ap.add_argument("--presets", nargs="+", default=["default", "fast"])
    a = ap.parse_args()
    sps = {}
    with tempfile.TemporaryDirectory() as tmp:
        for preset in a.presets:
            r = train(TrainArgs(task=a.task, out=f"{tmp}/{preset}", steps=a.steps, preset=preset, learn_dir=a.learn_dir,
                                eval_steps=0, checkpoint_every=10**9), progress=False)
            sps[preset] = r["sps"]
            print(f"--preset {preset:<8} {r['steps']:>6} steps in {r['train_wall_s']:>6.1f} s = "
                  f"{r['sps']:>6.1f} steps/s", flush=True)
    base = a.presets[0]
    for preset in a.presets[1:]:
        print(f"ratio {preset} / {base}: {sps[preset] / sps[base]:.2f}")


if __name__ == "__main__":
    main()
