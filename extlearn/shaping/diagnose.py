"""What phi does on the agent's own kind of play: the bridge between a reward model's accuracy
on clips and what PPO feels.

Rollouts of a task's stored solution under its replay preset (deterministic, so epsilon = 0
reaches the goal), each action replaced by a uniformly random one with probability epsilon;
once the solution's actions run out, the rest is random play up to ``max_steps``. Each step's
phi (the potential's own value, before any shaping form) is set beside the player's progress
read from RAM: 1 - dist(player, goal) / dist(start, goal) in the goal room (clipped to
[0, 1]; the item or key condition ignored), 0 in any other room. Per epsilon and pooled:

* ``mean_phi`` and ``fires`` (the share of steps with phi >= FIRE);
* ``spearman``: Spearman's rank correlation of phi with progress (null where either is constant);
* ``spearman_solution`` (per task): Spearman of phi with the step along the stored solution at
  epsilon = 0 (the solution played as stored): a potential that tracks the instruction rises
  along it and does not fall back;
* ``auroc_near_far``: the AUROC of phi for near-goal steps (progress >= NEAR) against far ones
  (progress < FAR); null when one side is empty. 0.5: phi does not tell them apart;
* ``far_threshold``: phi's (1 - MILESTONE_FPR) quantile over the far steps, a milestone threshold
  set on the agent's kind of play at that false-positive rate (the select rooms' clips score
  higher than play does), and ``near_hits``: the share of near-goal steps at or above it.

A potential that ignores the frames (the random control) scores about 0.5 and 0; the RAM oracle
about 1.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from extlearn.common.config import Range, check_value, option
from extlearn.common.errors import ExtlearnError
from extlearn.game.env import make_env, replay_preset
from extlearn.game.solutions import load_solution
from extlearn.game.tasks import REPORT_TASKS, TASKS, TUNING_TASKS, Task, get_task, learn_files, task_instruction
from extlearn.kinds import reward_kind

EPSILONS = (0.0, 0.3, 1.0)
NEAR, FAR = 0.7, 0.3  # progress of near-goal and far steps
FIRE = 0.5  # phi at or above this: the potential "fires"
MILESTONE_FPR = 0.05  # far steps at or above far_threshold


@dataclass(frozen=True)
class Settings:
    epsilons: tuple[float, ...] = option(EPSILONS, flag=False)  # checked by check(): distinct probabilities
    rollouts: int = option(3, "rollouts per epsilon > 0 (epsilon = 0 is deterministic: one)",
                           range=Range(1, 100, "a number of rollouts"))
    max_steps: int = option(300, "agent steps per rollout (an episode's cap)",
                            range=Range(1, 1000, "a number of agent steps"))
    seed: int = option(0, "seed of the random actions", range=Range(0, 2**32 - 1))

    def check(self) -> Settings:
        eps = self.epsilons
        if not all(isinstance(e, float) and 0.0 <= e <= 1.0 for e in eps) or len(set(eps)) != len(eps):  # NaN fails too
            raise ExtlearnError(f"{' '.join(map(str, eps))}: expected distinct probabilities in [0, 1]",
                                setting="epsilon")
        for f in fields(self):
            if f.name != "epsilons":
                check_value(Settings, f.name, getattr(self, f.name), "diagnose settings")
        return self


def progress(task: Task, room: int, x: int, y: int) -> float:
    if room != task.goal_room:
        return 0.0
    (sx, sy), (gx, gy) = task.start_xy, task.goal_xy
    span = max(np.hypot(gx - sx, gy - sy), 1.0)
    return float(np.clip(1.0 - np.hypot(gx - x, gy - y) / span, 0.0, 1.0))


def rollouts(task: Task, ckpt_dir, potential, settings: Settings = Settings(),
             scores=None) -> dict[float, dict[str, np.ndarray]]:
    """{epsilon: {"phi": ..., "progress": ...}}, every step of every rollout; with ``scores`` (a
    callable read after each step, such as a potential's scores under several instructions),
    also "scores": its value at each step."""
    from extlearn.shaping.shaping import LanguageShaping, ShapingConfig

    rec = load_solution(task.id)
    # kept: phi is not zeroed at a terminal step, so every recorded phi is the potential's own
    env = LanguageShaping(make_env(task.id, ckpt_dir, replay_preset(rec["frameskip"], rec["noops"])), potential,
                          ShapingConfig(lam=1.0, shaping="kept"))
    out = {}
    for k, eps in enumerate(settings.epsilons):
        phi, prog, kept = [], [], []
        for r in range(1 if eps == 0 else settings.rollouts):
            rng = np.random.default_rng([settings.seed, k, r])
            env.reset(seed=settings.seed + r)
            for t in range(settings.max_steps):
                planned = rec["actions"][t] if t < len(rec["actions"]) else None
                a = int(rng.integers(0, 18)) if planned is None or rng.random() < eps else int(planned)
                *_, terminated, truncated, info = env.step(a)
                phi.append(info["phi"])
                prog.append(progress(task, info["room"], info["x"], info["y"]))
                if scores is not None:
                    kept.append(np.array(scores(), dtype=np.float64))
                if terminated or truncated:
                    break
        out[eps] = {"phi": np.array(phi, dtype=np.float64), "progress": np.array(prog, dtype=np.float64)}
        if scores is not None:
            out[eps]["scores"] = np.array(kept)
    env.close()
    return out


CALIBRATION_STEPS = 2000  # steps of random play behind a play-calibrated milestone threshold


def play_threshold(env, potential, fpr: float, steps: int = CALIBRATION_STEPS, seed: int = 0,
                   max_steps: int = 300) -> float:
    """A milestone threshold set on the agent's kind of play, with no goal knowledge: phi's
    (1 - fpr) quantile over ``steps`` steps of uniformly random play from the task's start in
    ``env`` (the training env; episodes of at most ``max_steps``), so that random play spends
    about ``fpr`` of its steps at or above it. Kept in (0, 1]."""
    from extlearn.shaping.shaping import LanguageShaping, ShapingConfig

    shaped = LanguageShaping(env, potential, ShapingConfig(lam=1.0, shaping="kept"))  # phi as the potential gives it
    rng = np.random.default_rng([seed, 0xCA11B])
    phi, episode = [], 0
    while len(phi) < steps:
        shaped.reset(seed=seed + episode)
        episode += 1
        for _ in range(max_steps):
            *_, terminated, truncated, info = shaped.step(int(rng.integers(0, shaped.action_space.n)))
            phi.append(info["phi"])
            if terminated or truncated or len(phi) >= steps:
                break
    shaped.close()
    return float(np.clip(np.quantile(np.asarray(phi, dtype=np.float64), 1 - fpr), 1e-6, 1.0))


def measures(phi: np.ndarray, prog: np.ndarray) -> dict:
    from extlearn.align.metrics import auroc  # loads torch

    near, far = prog >= NEAR, prog < FAR
    rho = _rank_correlation(phi, prog)
    a = None
    if near.any() and far.any():
        a = auroc(np.concatenate([phi[near], phi[far]]), np.r_[np.ones(near.sum()), np.zeros(far.sum())])
    threshold = float(np.quantile(phi[far], 1 - MILESTONE_FPR)) if far.any() else None
    hits = float((phi[near] >= threshold).mean()) if threshold is not None and near.any() else None
    return {"steps": int(len(phi)), "mean_phi": float(phi.mean()) if len(phi) else None,
            "fires": float((phi >= FIRE).mean()) if len(phi) else None, "spearman": rho, "auroc_near_far": a,
            "far_threshold": threshold, "near_hits": hits, "near_steps": int(near.sum()), "far_steps": int(far.sum())}


def _rank_correlation(a: np.ndarray, b: np.ndarray) -> float | None:
    from scipy.stats import spearmanr

    if len(a) > 2 and np.ptp(a) > 0 and np.ptp(b) > 0:
        return float(spearmanr(a, b).statistic)
    return None


def diagnose(task: Task, ckpt_dir, potential, settings: Settings = Settings()) -> dict:
    """Per epsilon and pooled measures of ``potential`` (built for one env) on ``task``."""
    rolls = rollouts(task, ckpt_dir, potential, settings)
    pooled = measures(np.concatenate([r["phi"] for r in rolls.values()]),
                      np.concatenate([r["progress"] for r in rolls.values()]))
    solution = rolls[0.0]["phi"] if 0.0 in rolls else None  # epsilon 0: one rollout, the solution as stored
    pooled["spearman_solution"] = None if solution is None else _rank_correlation(solution, np.arange(len(solution)))
    return {"task": task.id, **pooled,
            "per_epsilon": {f"{eps:g}": measures(r["phi"], r["progress"]) for eps, r in rolls.items()}}


def summarize(per_task: list[dict]) -> dict:
    """Medians over tasks (the nulls left out), and the per-task rows."""
    def median(key):
        xs = [t[key] for t in per_task if t.get(key) is not None]
        return float(np.median(xs)) if xs else None

    return {"tasks": [t["task"] for t in per_task], "median_auroc_near_far": median("auroc_near_far"),
            "median_spearman": median("spearman"), "median_spearman_solution": median("spearman_solution"),
            "tasks_spearman_solution_at_least_half": sum((t.get("spearman_solution") or -1) >= 0.5 for t in per_task),
            "median_mean_phi": median("mean_phi"),
            "median_fires": median("fires"), "per_task": per_task}


def settings_record(settings: Settings) -> dict:
    """The settings as a result records them."""
    return {"epsilons": list(settings.epsilons), "rollouts": settings.rollouts, "max_steps": settings.max_steps,
            "seed": settings.seed}


def by_task_split(rows: list[dict], summary) -> dict:
    """``summary`` (of a list of per-task rows) by the RL task split: "tuning" (for choices),
    "report" (read once) and "other", each where ``rows`` hold all its tasks, without the per-task
    rows; and "all", with them."""
    by_task = {r["task"]: r for r in rows}
    groups = {"tuning": TUNING_TASKS, "report": REPORT_TASKS,
              "other": tuple(t for t in TASKS if t not in TUNING_TASKS + REPORT_TASKS)}
    out = {name: {k: v for k, v in summary([by_task[t] for t in group]).items() if k != "per_task"}
           for name, group in groups.items() if all(t in by_task for t in group)}
    out["all"] = summary(rows)
    return out


def on_play(kind: str, run_dir, learn_dir, tasks, settings: Settings = Settings(), instruction: int = 1,
            text: str | None = None, progress=None) -> list[dict]:
    """:func:`diagnose` of reward kind ``kind`` on each task of ``tasks``, a language kind with
    the task's human instruction ``instruction`` (or ``text``), one potential per task."""
    from extlearn.shaping.potentials import load_potential

    spec = reward_kind(kind)
    ckpt_dir, instructions = learn_files(learn_dir)
    out = []
    for tid in tasks:
        task = get_task(tid)
        words = (text or task_instruction(instructions, task, instruction)) if spec.language else ""
        pot = load_potential(kind, run_dir if spec.model else None, words, 1, seed=settings.seed, task=task.id,
                             ckpt_dir=ckpt_dir)
        out.append(diagnose(task, ckpt_dir, pot, settings))
        if progress is not None:
            progress(out[-1])
    return out
