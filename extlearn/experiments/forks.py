"""Fork grids (``forks = [...]`` in a spec): which runs a fork holds, and what they measure.

A fork (:mod:`extlearn.game.forks`) has goals A and B from one start, and its env pays +1 at
either. A kind whose reward knows the goal (an instruction, or the RAM oracle's solution) runs
told A and told B (the run's ``task``); the others (ExtOnly, random phi) run once, with task A,
and their shares are the base rate. Per run:

* successes at each goal, in training (the episode records' ``goal``) and by the final policy
  (its evaluation's ``successes_by_goal``);
* the **instructed share**: successes at the run's task's goal over all its successes (ExtOnly's:
  its share of goal A); undefined (null) for a run without a success.

Per fork, seed and kind that reads the goal, **steering** = the share of goal A told A minus the
share of goal A told B (a seed's runs of several instructions averaged first), for training and
for the final policy: 1 where the words decide the goal, 0 where they do not matter, below 0
where the agent goes the other way. A seed where either side has no success is left out (counted).
Means over seeds get a t interval per fork, and pooled over forks (the mean of the forks' means,
Welch-Satterthwaite), from :func:`extlearn.experiments.stats.mean_interval`, which
:func:`fork_summary` is handed (stats imports this module, so it passes its own interval in).

The pre-registered rule (issue 41): a kind steers if its pooled final-policy steering is at
least ``STEERING_TARGET`` with its interval above 0, and above 0 on at least ``FORKS_ABOVE_0``
forks.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.game.forks import Fork, get_fork
from extlearn.kinds import KINDS, REWARD_KINDS
from extlearn.rl.records import finished_episodes, read_result

STEERING_TARGET = 0.5
FORKS_ABOVE_0 = 3
PHASES = ("training", "final")


def arm_tasks(fork: Fork, reward: str) -> tuple[int, ...]:
    """The tasks ``reward``'s runs of ``fork`` are told: both goals for a kind whose reward knows
    the goal, goal A alone for the others (their runs do not depend on it)."""
    return fork.goals if KINDS[reward].reads_goal else fork.goals[:1]


def fork_cells(forks: list[str], rewards: list[str]) -> list[tuple[int, str, str]]:
    """(task, reward, fork) of every run of a fork grid at one seed and instruction."""
    return [(t, r, f) for f in forks for r in rewards for t in arm_tasks(get_fork(f), r)]


def share(counts: dict[str, int] | None, goal: int) -> float | None:
    """Successes at ``goal`` over all successes (None: no success, or no counts)."""
    if not counts:
        return None
    total = sum(counts.values())
    return counts.get(str(goal), 0) / total if total else None


def fork_row(run: dict) -> dict:
    """A finished fork run (a ``stats.load_runs`` row) as the measures read it: its successes at
    each goal in training (from its episode records) and by the final policy (from its result)."""
    fork = get_fork(run["fork"])
    folder = Path(run["folder"])
    training = {str(g): 0 for g in fork.goals}
    for n, e in enumerate(finished_episodes(folder, run), 1):
        goal = e.get("goal")
        if e["success"] != (goal is not None) or (goal is not None and goal not in fork.goals):
            raise ExtlearnError(f"{folder}: episode {n}: success {e['success']} with goal {goal!r:.20}; a run of fork "
                                f"{fork.id} ends a success at goal {fork.goals[0]} or {fork.goals[1]} (a damaged "
                                "or foreign record)")
        if goal is not None:
            training[str(goal)] += 1
    ev = read_result(folder / "result.json").get("eval")
    final = None
    if ev is not None:
        final = ev.get("successes_by_goal")
        if not (isinstance(final, dict) and set(final) == set(training)
                and all(type(v) is int and v >= 0 for v in final.values())):
            raise ExtlearnError(f"{folder}: eval: successes_by_goal {final!r:.60}: expected a count for each goal of "
                                f"fork {fork.id} (a damaged or foreign record)")
    return {"fork": fork.id, "task": run["task"], "reward": run["reward"], "instruction": run.get("instruction"),
            "seed": run["seed"], "told": run["task"] if KINDS[run["reward"]].reads_goal else None,
            "training": training, "final": final}


def _arm(row: dict) -> str:
    return row["reward"] if row["told"] is None else f"{row['reward']} told {row['told']}"


def steering_values(rows: list[dict], fork: Fork, reward: str, phase: str) -> tuple[list[float], int]:
    """Steering at each seed of ``reward``'s runs of ``fork`` (seed order), and how many seeds
    were left out (no success told A, or none told B)."""
    a, b = fork.goals
    by_seed: dict[int, dict[int, list[float]]] = {}
    for r in rows:
        if r["fork"] == fork.id and r["reward"] == reward and r["told"] is not None:
            side = by_seed.setdefault(r["seed"], {a: [], b: []})[r["told"]]
            if (s := share(r[phase], a)) is not None:
                side.append(s)
    values, left_out = [], 0
    for _, sides in sorted(by_seed.items()):
        if sides[a] and sides[b]:
            values.append(float(np.mean(sides[a]) - np.mean(sides[b])))
        else:
            left_out += 1
    return values, left_out


Interval = Callable[[list], dict]  # stats.mean_interval: groups of samples -> {"mean", "ci"}


def _arms(fork: Fork, rows: list[dict], interval: Interval, pooled: dict) -> dict:
    """Each arm of ``fork`` (a kind, told which goal): its runs' successes at each goal and their
    instructed shares; each share list also goes into ``pooled`` under the arm's side (told A / B)."""
    arms = {}
    order = sorted(rows, key=lambda r: (REWARD_KINDS.index(r["reward"]), r["told"] or 0))
    for name in dict.fromkeys(map(_arm, order)):
        arm = [r for r in rows if _arm(r) == name]
        reward, told = arm[0]["reward"], arm[0]["told"]
        side = reward if told is None else f"{reward} told {'A' if told == fork.goals[0] else 'B'}"
        arms[name] = {"runs": len(arm), "reward": reward, "told": told}
        for phase in PHASES:
            shares = [s for r in arm if (s := share(r[phase], r["task"])) is not None]
            counted = [r[phase] for r in arm if r[phase] is not None]
            arms[name][phase] = {
                "successes": {str(g): sum(c[str(g)] for c in counted) for g in fork.goals} if counted else None,
                "instructed_share": {**interval([shares]), "runs": len(shares),
                                     "without_success": len(counted) - len(shares)}}
            pooled.setdefault(side, {p: [] for p in PHASES})[phase].append(shares)
    return arms


def fork_summary(rows: list[dict], interval: Interval) -> dict:
    """{"per_fork": {fork: {"goals", "label", "arms", "steering"}}, "pooled": {"steering", "arms"},
    "rule": {kind: issue 41's rule}, "runs": the rows} from :func:`fork_row` rows."""
    forks = [get_fork(f) for f in dict.fromkeys(r["fork"] for r in rows)]
    steering_kinds = [k for k in REWARD_KINDS if KINDS[k].reads_goal and any(r["reward"] == k for r in rows)]
    per_fork, sides = {}, {}
    for fork in forks:
        mine = [r for r in rows if r["fork"] == fork.id]
        steering = {k: {} for k in steering_kinds}
        for k in steering_kinds:
            for phase in PHASES:
                values, left_out = steering_values(mine, fork, k, phase)
                steering[k][phase] = {**interval([values]), "values": values, "seeds": len(values),
                                      "seeds_left_out": left_out}
        per_fork[fork.id] = {"goals": list(fork.goals), "label": fork.label, "arms": _arms(fork, mine, interval, sides),
                             "steering": steering}
    pooled = {"steering": {k: {} for k in steering_kinds},
              "arms": {side: {p: interval([s for s in v[p] if s]) for p in PHASES} for side, v in sides.items()}}
    for k in steering_kinds:
        for phase in PHASES:
            groups = [per_fork[f.id]["steering"][k][phase]["values"] for f in forks]
            means = [per_fork[f.id]["steering"][k][phase]["mean"] for f in forks]
            pooled["steering"][k][phase] = {**interval([g for g in groups if g]), "forks": sum(map(bool, groups)),
                                            "forks_above_0": sum(m is not None and m > 0 for m in means)}
    rule = {k: steers(pooled["steering"][k]["final"]) for k in steering_kinds}
    return {"per_fork": per_fork, "pooled": pooled, "rule": rule, "runs": rows}


def steers(pooled_final: dict) -> dict:
    """Issue 41's rule on a kind's pooled final-policy steering."""
    mean, ci = pooled_final.get("mean"), pooled_final.get("ci")
    checks = {"pooled_at_least_target": mean is not None and mean >= STEERING_TARGET,
              "interval_above_0": ci is not None and ci[0] > 0,
              "enough_forks_above_0": pooled_final.get("forks_above_0", 0) >= FORKS_ABOVE_0}
    return {**checks, "met": all(checks.values()), "target": STEERING_TARGET, "forks_needed": FORKS_ABOVE_0}
