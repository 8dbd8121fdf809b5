"""Which tasks to tune the shaping recipe on and which to report on, by a rule that uses no
language run: how often uniformly random play solves each task.

A task is *in range* when random play reaches its goal (surviving it) in at least one episode
in a thousand but in at most a quarter of them: neither hopeless for an agent that explores
nor trivial. The in-range tasks, ordered by their random-play success share, are dealt out in
turn — tune, report, report — so the tuning set gets the task with the most signal and both
sets span easy and hard; the rest are left out.

    python bench/task_split.py --learn-dir ../shared/data/learn [--steps 100000] [--preset default] [--tasks ...]
    python bench/task_split.py --from results/task-split/*.json    # the split of measured rows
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
MIN_SHARE = 0.001  # below it, a 100k-step run sees the goal about once: no signal to tune or compare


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
    def share(r):
        return r["successes"] / max(r["episodes"], 1)

    in_range = [r for r in rows if r["successes"] >= 1 and MIN_SHARE <= share(r) <= MAX_SHARE]
    ordered = sorted(in_range, key=lambda r: (-share(r), r["task"]))
    tune = [r["task"] for k, r in enumerate(ordered) if k % 3 == 0]
    report = [r["task"] for k, r in enumerate(ordered) if k % 3 != 0]
    return {"report": sorted(report), "tune": sorted(tune), "left_out": sorted(set(TASKS) - set(report) - set(tune))}


def _read_rows(path: Path) -> list[dict]:
    try:
        return json.loads(path.read_text().strip().splitlines()[-1])["tasks"]
    except (OSError, ValueError, KeyError, IndexError):
        sys.exit(f"error: {path}: expected this script's JSON output (its last line)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--learn-dir", type=Path)
    ap.add_argument("--from", dest="from_files", type=Path, nargs="+",
                    help="JSON outputs of earlier runs: split their rows")
    ap.add_argument("--steps", type=int, default=20_000, help="agent steps of random play per task")
    ap.add_argument("--preset", default="default", help="env/PPO preset the grid will use")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", type=int, nargs="+", default=sorted(TASKS),
                    help="measure only these (the split needs all)")
    args = ap.parse_args()
    if args.from_files:
        rows = [r for f in args.from_files for r in _read_rows(f)]
        print(json.dumps({"max_share": MAX_SHARE, "min_share": MIN_SHARE, "tasks": rows, **split(rows)}))
        return
    if args.learn_dir is None:
        ap.error("--learn-dir is required (or --from)")
    rows = []
    for t in args.tasks:
        rows.append(random_play(t, args.learn_dir / "game_state_ckpts", args.steps, args.seed, args.preset))
        r = rows[-1]
        print(f"task {t:>2}: {r['successes']:>5} successes in {r['episodes']:>5} episodes", flush=True)
    out = {"steps": args.steps, "preset": args.preset, "max_share": MAX_SHARE, "min_share": MIN_SHARE, "tasks": rows,
           **split(rows)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
