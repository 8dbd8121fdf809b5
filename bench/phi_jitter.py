"""How much of Ext-LEARN's phi is jitter: along uniformly random play of some tasks, phi's
spread, the spread of its change from one window to the next, its lag-1 autocorrelation, and
the same for a moving mean of the last N windows (``--phi-smooth N``). Random play, one
instruction in our own words (not one of the 45 human test instructions).

    python bench/phi_jitter.py --learn-dir ../shared/data/learn --align-model RUN [--tasks 4 8]

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--learn-dir", required=True)
    ap.add_argument("--align-model", required=True, help="an Ext-LEARN alignment run")
    ap.add_argument("--tasks", type=int, nargs="+", default=[4, 8])
    ap.add_argument("--steps", type=int, default=4000, help="agent steps of random play per task")
    ap.add_argument("--text", default="climb down the ladder and jump over the skull")
    ap.add_argument("--smooth", type=int, nargs="+", default=[4, 8])
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    from extlearn.game.env import make_env
    from extlearn.game.tasks import learn_files
    from extlearn.shaping import CaptureClipScreens, load_potential

    ckpt_dir, _ = learn_files(Path(a.learn_dir))
    pot = load_potential("ext-learn", a.align_model, a.text)
    out = {"text": a.text, "steps": a.steps, "tasks": {}}
    for task in a.tasks:
        env = CaptureClipScreens(make_env(task, ckpt_dir, "default"))
        rng = np.random.default_rng(a.seed)
        episodes, cur = [], []
        env.reset(seed=a.seed)
        pot.reset(0)
        for _ in range(a.steps):
            action = int(rng.integers(18))
            *_, terminated, truncated, info = env.step(action)
            if info["clip_screens"]:  # a new window: phi as the model scores it
                cur.append(float(pot.step([action], [info])[0]))
            if terminated or truncated:
                if len(cur) > 2 * max(a.smooth):
                    episodes.append(np.array(cur))
                env.reset()
                pot.reset(0)
                cur = []

        def figures(series):
            return {"phi_std": round(float(np.concatenate(series).std()), 3),
                    "change_std": round(float(np.concatenate([np.diff(x) for x in series]).std()), 3)}

        row = {"episodes": len(episodes), "windows": int(sum(map(len, episodes))), **figures(episodes),
               "lag1_autocorr": round(float(np.mean([np.corrcoef(x[:-1], x[1:])[0, 1] for x in episodes])), 3)}
        for n in a.smooth:
            row[f"mean_of_{n}"] = figures([np.convolve(x, np.ones(n) / n, mode="valid") for x in episodes])
        out["tasks"][str(task)] = row
        print(f"task {task}: {row}", flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
