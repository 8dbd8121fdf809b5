"""Which tasks to tune the shaping recipe on and which to report on, by a rule that uses no
language run: how often uniformly random play solves each task.

A task is *in range* when random play reaches its goal (surviving it) at least once in the
budget but in at most a quarter of its episodes: neither hopeless for an agent that explores
nor trivial. The in-range tasks, ordered by random-play successes, are dealt out in turn —
report, report, tune — so both sets span easy and hard; the rest are left out.

    python bench/task_split.py --learn-dir ../shared/data/learn [--steps 20000] [--preset default] [--tasks ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from extlearn.game.env import make_env  # noqa: E402
from extlearn.game.tasks import TASKS  # noqa: E402

MAX_SHARE = 0.25  # of episodes: above it, random play already solves the task


def random_play(task: int, ckpt_dir: Path, steps: int, seed: int, preset: str) -> dict:
    env = make_env(task, ckpt_dir, preset=preset)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    episodes = successes = 0
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
        if terminated or truncated:
            episodes += 1
            successes += bool(info["success"])
            env.reset()
    env.close()
    return {"task": task, "episodes": episodes, "successes": successes}


def split(rows: list[dict]) -> dict:
    in_range = [r for r in rows if r["successes"] >= 1 and r["successes"] <= MAX_SHARE * max(r["episodes"], 1)]
    ordered = sorted(in_range, key=lambda r: (-r["successes"], r["task"]))
    report = [r["task"] for k, r in enumerate(ordered) if k % 3 != 2]
    tune = [r["task"] for k, r in enumerate(ordered) if k % 3 == 2]
    return {"report": sorted(report), "tune": sorted(tune), "left_out": sorted(set(TASKS) - set(report) - set(tune))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--learn-dir", type=Path, required=True)
    ap.add_argument("--steps", type=int, default=20_000, help="agent steps of random play per task")
    ap.add_argument("--preset", default="default", help="env/PPO preset the grid will use")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", type=int, nargs="+", default=sorted(TASKS), help="measure only these (the split needs all)")
    args = ap.parse_args()
    rows = []
    for t in args.tasks:
        rows.append(random_play(t, args.learn_dir / "game_state_ckpts", args.steps, args.seed, args.preset))
        r = rows[-1]
        print(f"task {t:>2}: {r['successes']:>5} successes in {r['episodes']:>5} episodes", flush=True)
    out = {"steps": args.steps, "preset": args.preset, "max_share": MAX_SHARE, "tasks": rows, **split(rows)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
