"""How many random-policy "successes" are a falling player passing through the goal box.

Plays uniformly random actions on each task under LEARN's preset for a number of agent steps
and counts, per task, the episodes that end in a real success (the goal reached by a player
who survives 32 more frames: the rule here) and the episodes whose first goal touch was
lethal. LEARN's rule ends the episode at the first touch with +1, so what it would have
counted is the sum of the two (the episodes are identical up to that touch).

    python bench/lethal_touches.py --learn-dir ../shared/data/learn [--tasks 5 11 14] [--steps 20000]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from extlearn.game.env import make_env  # noqa: E402


def count(task: int, ckpt_dir: Path, steps: int, seed: int) -> dict:
    env = make_env(task, ckpt_dir, preset="learn")
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    episodes = successes = lethal = 0
    touched = False
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
        touched |= info["lethal_touch"]
        if terminated or truncated:
            episodes += 1
            successes += info["success"]
            lethal += touched and not info["success"]
            touched = False
            env.reset()
    env.close()
    return {"task": task, "episodes": episodes, "successes": successes, "lethal_touch_episodes": lethal,
            "learn_rule_successes": successes + lethal}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--learn-dir", type=Path, required=True)
    ap.add_argument("--tasks", type=int, nargs="+", default=[5, 11, 14])
    ap.add_argument("--steps", type=int, default=20_000, help="agent steps of random play per task")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rows = [count(t, args.learn_dir / "game_state_ckpts", args.steps, args.seed) for t in args.tasks]
    print(f"{'task':>4} {'episodes':>8} {'LEARN rule':>10} {'survival rule':>13} {'lethal':>6}")
    for r in rows:
        print(f"{r['task']:>4} {r['episodes']:>8} {r['learn_rule_successes']:>10} {r['successes']:>13} "
              f"{r['lethal_touch_episodes']:>6}")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
