"""How a grid's agents spend their episodes, per reward kind and task, from the training records:
episodes, their pooled mean length in agent steps, the share that end within --short steps (a
lost life soon after the start: the signature of an agent that banks a kept potential and dies),
the shares that end in a lost life and at the time limit, the mean language return per episode,
successes, and the runs that ever succeed.

An episode without success ended at the time limit when its length is at least the shortest a
truncated episode can have (extlearn.game.tasks.MAX_EPISODE_STEPS less the env preset's most
set-up NOOPs: 962 agent steps under preset fast); every other one without success lost a life.
The records do not say which, so a death in that last stretch is counted at the time limit.

    python bench/episode_profile.py GRID [--short 8] [--last 0.25] [--json]

``--last F`` profiles only each run's last F of its training steps as well (what the agent has
learnt to do, not how it explored first). Works on a grid folder or a pack.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from extlearn.experiments.stats import load_runs  # noqa: E402
from extlearn.game.env import get_preset  # noqa: E402
from extlearn.game.tasks import MAX_EPISODE_STEPS  # noqa: E402
from extlearn.rl.presets import get_ppo_preset  # noqa: E402
from extlearn.rl.records import finished_episodes  # noqa: E402


def time_limit_length(ppo_preset: str) -> int:
    """The fewest agent steps a truncated episode has under this PPO preset."""
    env = get_preset(get_ppo_preset(ppo_preset).env_preset)
    return MAX_EPISODE_STEPS - env.noops - env.random_noops


def profile(grid: str, short: int, last: float) -> list[dict]:
    spec, runs = load_runs(grid)
    groups: dict[tuple, list] = defaultdict(list)
    for run in runs:
        groups[(run["reward"], run["task"])].append(run)
    rows = []
    for (kind, task), mine in sorted(groups.items()):
        row = {"reward": kind, "task": task, "runs": len(mine), "ever_succeed": 0}
        for part in ("all", "last"):
            eps = []
            for run in mine:
                cap = time_limit_length(run["preset"])
                recs = [{**e, "time_limit": not e["success"] and e["length"] >= cap}
                        for e in finished_episodes(run["folder"], run)]
                if part == "last":
                    recs = [e for e in recs if e["step"] > (1 - last) * run["steps_done"]]
                eps += recs
                if part == "all":
                    row["ever_succeed"] += any(e["success"] for e in recs)
            n = len(eps)
            row[part] = {"episodes": n, "mean_length": round(sum(e["length"] for e in eps) / n, 1) if n else None,
                         "short_share": round(sum(e["length"] <= short for e in eps) / n, 3) if n else None,
                         "death_share": round(sum(not e["success"] and not e["time_limit"] for e in eps) / n, 3)
                         if n else None,
                         "time_limit_share": round(sum(e["time_limit"] for e in eps) / n, 3) if n else None,
                         "language_per_episode": round(sum(e["language_return"] for e in eps) / n, 3) if n else None,
                         "successes": sum(e["success"] for e in eps)}
        rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("grid", help="grid folder or pack")
    ap.add_argument("--short", type=int, default=8, help="an episode of at most this many agent steps is short")
    ap.add_argument("--last", type=float, default=0.25, help="the share of each run's steps profiled apart at its end")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON list only")
    a = ap.parse_args()
    rows = profile(a.grid, a.short, a.last)
    if a.json:
        print(json.dumps(rows))
        return
    print(f"{'reward':>16} {'task':>4} {'runs':>4} {'ever':>4} | {'episodes':>8} {'length':>7} {'short':>6} "
          f"{'died':>6} {'t-lim':>6} {'lang/ep':>7} {'succ':>5} | last {a.last:g}: {'length':>7} {'short':>6} "
          f"{'died':>6} {'t-lim':>6} {'succ':>5}")
    for r in rows:
        al, la = r["all"], r["last"]
        print(f"{r['reward']:>16} {r['task']:>4} {r['runs']:>4} {r['ever_succeed']:>4} | {al['episodes']:>8} "
              f"{al['mean_length']!s:>7} {al['short_share']!s:>6} {al['death_share']!s:>6} "
              f"{al['time_limit_share']!s:>6} {al['language_per_episode']!s:>7} "
              f"{al['successes']:>5} | {'':>{len(f'last {a.last:g}:')}} {la['mean_length']!s:>7} "
              f"{la['short_share']!s:>6} {la['death_share']!s:>6} {la['time_limit_share']!s:>6} {la['successes']:>5}")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
