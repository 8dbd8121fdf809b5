"""Which potential form to default to: phi = P(match) ("prob") or LEARN's phi = 2P - 1 ("learn").

Both are the same ranking of windows; they differ in what the boundary zeros of potential-based
shaping (phi = 0 at the start and at termination) pay. On random-action episodes of the given
tasks this measures, per form, the language reward of the first step and of the step that
loses a life (the agent is paid -lambda * phi_{T-1} for ending the episode), and the mean
language return of a random episode.

    python bench/potential_form.py --learn-dir ../shared/data/learn --align-model RUN_DIR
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
import torch  # noqa: E402

from extlearn.align.checkpoint import read_config  # noqa: E402
from extlearn.game.tasks import load_instructions  # noqa: E402
from extlearn.shaping import load_potential  # noqa: E402
from extlearn.shaping.trace import play  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--learn-dir", required=True)
    ap.add_argument("--align-model", required=True)
    ap.add_argument("--tasks", default="4,6,11,14")
    ap.add_argument("--episodes", type=int, default=5, help="random episodes per task")
    a = ap.parse_args()
    torch.set_num_threads(1)
    kind = read_config(a.align_model)["model"]
    instr = load_instructions(Path(a.learn_dir) / "test_lang_data.pkl")
    stats = {f: {"first_step": [], "death_step": [], "episode_return": []} for f in ("prob", "learn")}
    for t in [int(x) for x in a.tasks.split(",")]:
        pot = load_potential(kind, a.align_model, instr[t][0], 1, "prob")
        for seed in range(a.episodes):
            tr = play(t, Path(a.learn_dir) / "game_state_ckpts", pot, None, seed=seed, max_steps=300)
            p = np.concatenate([tr.phi[:-1], [0.0]]) if len(tr.phi) else tr.phi  # phi before the terminal zero
            died = len(tr.phi) < 300 and not tr.success
            for form in ("prob", "learn"):
                phi = p if form == "prob" else 2 * p - 1
                if died:
                    phi[-1] = 0.0
                lang = 0.99 * phi - np.concatenate([[0.0], phi[:-1]])
                stats[form]["first_step"].append(lang[0])
                if died:
                    stats[form]["death_step"].append(lang[-1])
                stats[form]["episode_return"].append(lang.sum())
    out = {f: {k: round(float(np.mean(v)), 4) if v else None for k, v in s.items()} for f, s in stats.items()}
    out["deaths"] = len(stats["prob"]["death_step"])
    out["episodes"] = len(stats["prob"]["first_step"])
    for f in ("prob", "learn"):
        print(f"form {f:<5}: first step {out[f]['first_step']:+.3f}, life-losing step {out[f]['death_step']:+.3f}, "
              f"episode language return {out[f]['episode_return']:+.3f}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
