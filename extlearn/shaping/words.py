"""Words on play: does the reward model's score depend on the words it is given, on the agent's
own kind of play?

The rollouts are `shaping diagnose`'s (:func:`extlearn.shaping.diagnose.rollouts`: each task's
stored solution with actions made random at each epsilon, the same seeds and steps). Each step's
window is scored under instruction ``k`` (default 1) of every one of the 15 tasks, on the same
frames: each frame is encoded once into the potential's window, as in shaping, and the 15
encoded instructions are scored against each window in one model call
(:func:`extlearn.shaping.runtime.texts_logits`: the window's frames encoded once, the head on
its 15 (window, text) rows; LEARN: the episode's action frequencies against the 15 sentences).
The own instruction's score is the task's phi as `shaping diagnose` reads it.

Per task, pooled over the rollouts (and ``per_epsilon``):

* ``win``: the share of (step, other instruction) pairs where the own instruction scores higher,
  a tie (within :data:`TIE`) counted half (0.5: the words do not matter), and ``win_near`` over the near-goal steps
  (progress >= :data:`~extlearn.shaping.diagnose.NEAR`, as `shaping diagnose` splits them);
  ``against`` has both per other task, with its mean score near the goal (``mean_near``);
* ``own_rank``: the own instruction's mean rank among the 15 (1 = best, ties counted half; the
  middle, 8, for a model that ignores its text). Over the same steps it is K - (K - 1) * win;
* ``siblings``: on a fork (extlearn.game.forks.FORKS), the win
  against each sibling's words, over all steps and near the goal;
* ``never_fires_near_goal``: the own instruction's phi <= :data:`NEVER_FIRES` at every near-goal
  step (null without near-goal steps); ``mean_own_near`` and ``best_other_near`` (the other
  instruction with the highest mean score there) beside it.

:func:`summarize_words` gives the medians of ``win`` and ``win_near`` over tasks, the mean of
``own_rank``, the tasks that never fire, every sibling direction, and whether each of
:data:`TARGETS` (issue 42) is met.
"""

from __future__ import annotations

import numpy as np
import torch

from extlearn.common.errors import ExtlearnError
from extlearn.game.forks import FORKS
from extlearn.game.tasks import TASKS, get_task, learn_files, task_instruction
from extlearn.shaping.diagnose import NEAR, Settings, by_task_split, rollouts, settings_record
from extlearn.shaping.potentials import ExtLearnPotential, LearnPotential, _to_phi, load_kind_run
from extlearn.shaping.runtime import texts_logits

NEVER_FIRES = 1e-3  # the own instruction's phi at or below this at every near-goal step: it never fires there
# What words on play should reach (issue 42): median win over all steps and near the goal, mean
# own rank (of 15), and the win against a fork sibling near the goal in every direction.
TARGETS = {"median_win": 0.75, "median_win_near": 0.95, "mean_own_rank": 3.0, "sibling_win_near": 0.9}
# Scores this close are a tie: one batched model call can round identical rows apart by a float32
# step (measured up to 6e-8 for a model that reads no text); the torch and onnx runtimes agree to ~1e-6.
TIE = 1e-6
DEFAULT_SETTINGS = Settings()


class _Words:
    """A potential built for its ``own`` instruction that scores K instructions on the same
    inputs: phi is the own one's, ``step_scores`` (n_envs, K) all K after the latest step."""

    def _words(self, k: int, own: int) -> None:
        self.own = own
        self.scores = np.zeros((self.n_envs, k), dtype=np.float32)
        self.step_scores = self.scores.copy()

    def _keep(self, envs, p: np.ndarray) -> np.ndarray:
        """Keeps the K P(match)s (envs, K); the own instruction's, for the potential's phi."""
        self.scores[envs] = _to_phi(p, self.phi_scale, self.floor)
        return p[:, self.own]

    def reset(self, i: int) -> None:
        super().reset(i)
        self.scores[i] = 0.0

    def step(self, actions, infos: list[dict]) -> np.ndarray:
        phi = super().step(actions, infos)
        self.step_scores = self.scores.copy()  # before the reset a wrapper makes after an episode's last step
        return phi


class ExtLearnWords(_Words, ExtLearnPotential):
    """Ext-LEARN's windows (each frame encoded once, as for shaping), each scored under the K
    encoded instructions in one call: the frames through the model once, the head on K rows."""

    def __init__(self, run, instructions: list[str], own: int, n_envs: int = 1):
        super().__init__(run, instructions[own], n_envs)
        tokens, mask, _ = run.text_encoder().encode(list(instructions))
        with torch.no_grad():
            self.texts = self.model.encode_text(torch.from_numpy(tokens), torch.from_numpy(mask))  # (K, width): once
        self._words(len(instructions), own)

    @torch.no_grad()
    def _match(self, envs: list[int]) -> np.ndarray:
        self.model_calls += 1
        return self._keep(envs, torch.sigmoid(texts_logits(self.model, torch.from_numpy(self._windows(envs)),
                                                           self.texts)).numpy())


class LearnWords(_Words, LearnPotential):
    """LEARN's action frequencies of the episode so far against the K sentences, in one call."""

    def __init__(self, run, instructions: list[str], own: int, n_envs: int = 1):
        super().__init__(run, instructions[own], n_envs)
        self.sentences = torch.from_numpy(run.text_encoder().encode(list(instructions))[2])  # (K, dim)
        self._words(len(instructions), own)

    def _match(self, freq: np.ndarray) -> np.ndarray:
        k = len(self.sentences)
        logits = self.model(torch.from_numpy(freq).repeat_interleave(k, 0), self.sentences.repeat(self.n_envs, 1))
        return self._keep(slice(None), torch.sigmoid(logits).view(self.n_envs, k).numpy())


WORDS = {"ext-learn": ExtLearnWords, "learn": LearnWords}  # the reward kinds whose model reads words


def _beats(scores: np.ndarray, own: int) -> np.ndarray:
    """(steps, K): 1 where column ``own`` scores above column j, 0.5 for a tie (within TIE), 0 below."""
    d = scores[:, own : own + 1] - scores
    return (d > TIE) + 0.5 * (np.abs(d) <= TIE)


def wins(scores: np.ndarray, own: int) -> np.ndarray:
    """Per column j of ``scores`` (steps, K): the share of steps where column ``own`` scores above
    it, a tie counted half; NaN at ``own``, and everywhere without steps."""
    w = np.full(scores.shape[1], np.nan)
    if len(scores):
        w = _beats(scores, own).mean(0)
        w[own] = np.nan
    return w


def ranks(scores: np.ndarray, own: int) -> np.ndarray:
    """Column ``own``'s rank among the K at each step (1 = best): 1 + the columns above it + half
    the others tied with it."""
    return 1.0 + (1.0 - _beats(scores, own)).sum(1) - 0.5  # its own column: a tie with itself


def never_fires(own_near: np.ndarray) -> bool | None:
    """Whether phi <= NEVER_FIRES at every near-goal step; None without near-goal steps."""
    return bool((own_near <= NEVER_FIRES).all()) if len(own_near) else None


def siblings(task_id: int) -> tuple[int, ...]:
    """The other goals of the forks ``task_id`` is a goal of (extlearn.game.forks.FORKS)."""
    return tuple(f.other(task_id) for f in FORKS.values() if task_id in f.goals)


def _mean(x: np.ndarray) -> float | None:
    return float(np.mean(x)) if len(x) else None


def _float(x: float) -> float | None:
    return None if np.isnan(x) else float(x)


def _part(scores: np.ndarray, own: int) -> dict:
    return {"win": _float(np.nanmean(wins(scores, own))) if len(scores) else None,
            "own_rank": _mean(ranks(scores, own))}


def words_row(task_id: int, ids: list[int], rolls: dict) -> dict:
    """The measures of one task from its rollouts, ``{epsilon: {"scores": (steps, K), "progress":
    (steps,)}}``, the K columns being the instructions of tasks ``ids`` in that order."""
    own = ids.index(task_id)
    scores = np.concatenate([r["scores"] for r in rolls.values()]).reshape(-1, len(ids))
    near = np.concatenate([r["progress"] for r in rolls.values()]) >= NEAR
    w, w_near = wins(scores, own), wins(scores[near], own)
    mean_near = scores[near].mean(0) if near.any() else np.full(len(ids), np.nan)
    against = [{"task": t, "win": _float(w[j]), "win_near": _float(w_near[j]), "mean_near": _float(mean_near[j])}
               for j, t in enumerate(ids) if j != own]
    best = max((a for a in against if a["mean_near"] is not None), key=lambda a: a["mean_near"], default=None)
    near_part = _part(scores[near], own)
    return {"task": task_id, "steps": len(scores), "near_steps": int(near.sum()), **_part(scores, own),
            "win_near": near_part["win"], "own_rank_near": near_part["own_rank"],
            "never_fires_near_goal": never_fires(scores[near, own]), "mean_own_near": _float(mean_near[own]),
            "best_other_near": None if best is None else {"task": best["task"], "mean": best["mean_near"]},
            "siblings": [a for a in against if a["task"] in siblings(task_id)], "against": against,
            "per_epsilon": {f"{eps:g}": {"steps": len(r["scores"]), **_part(r["scores"].reshape(-1, len(ids)), own)}
                            for eps, r in rolls.items()}}


def task_words(task_id: int, ckpt_dir, potential, ids: list[int], settings: Settings = DEFAULT_SETTINGS) -> dict:
    """:func:`words_row` of ``potential`` (n_envs 1, with ``step_scores`` over the instructions
    of ``ids``) along `shaping diagnose`'s rollouts of the task."""
    rolls = rollouts(get_task(task_id), ckpt_dir, potential, settings, scores=lambda: potential.step_scores[0])
    return words_row(task_id, ids, rolls)


def words_on_play(kind: str, run_dir, learn_dir, tasks, settings: Settings = DEFAULT_SETTINGS, instruction: int = 1,
                  progress=None) -> list[dict]:
    """Words on play of reward kind ``kind`` (the run ``run_dir``, else the one that ships) on each
    task of ``tasks``: each window scored under instruction ``instruction`` of all 15 tasks."""
    if kind not in WORDS:
        raise ExtlearnError(f"reward {kind}: words on play compares instructions, and it reads none "
                            f"(expected a reward model: {', '.join(WORDS)})")
    ckpt_dir, path = learn_files(learn_dir)
    ids = list(TASKS)
    texts = [task_instruction(path, TASKS[t], instruction) for t in ids]
    run = load_kind_run(kind, run_dir)  # once: its encoders serve every task
    out = []
    for tid in (get_task(t).id for t in tasks):
        out.append(task_words(tid, ckpt_dir, WORDS[kind](run, texts, ids.index(tid)), ids, settings))
        if progress is not None:
            progress(out[-1])
    return out


def _met(value, target: float, higher: bool = True) -> bool | None:
    return None if value is None else bool(value >= target if higher else value <= target)


def summarize_words(rows: list[dict]) -> dict:
    """Over tasks: medians of win and win near the goal (the nulls left out), the mean own rank,
    the tasks that never fire near their goal, every fork direction, the TARGETS met, and the rows."""
    def median(key):
        xs = [r[key] for r in rows if r[key] is not None]
        return float(np.median(xs)) if xs else None

    directions = [{"task": r["task"], "sibling": s["task"], "win": s["win"], "win_near": s["win_near"]}
                  for r in rows for s in r["siblings"]]
    near_dirs = [d["win_near"] for d in directions if d["win_near"] is not None]
    ranked = [r["own_rank"] for r in rows if r["own_rank"] is not None]
    read = [r for r in rows if r["never_fires_near_goal"] is not None]
    out = {"tasks": [r["task"] for r in rows], "median_win": median("win"), "median_win_near": median("win_near"),
           "mean_own_rank": float(np.mean(ranked)) if ranked else None,
           "never_fire_near_goal": [r["task"] for r in read if r["never_fires_near_goal"]],
           "no_near_goal_steps": [r["task"] for r in rows if r["never_fires_near_goal"] is None],
           "sibling_directions": directions, "min_sibling_win_near": min(near_dirs) if near_dirs else None}
    out["targets_met"] = {
        "median_win": _met(out["median_win"], TARGETS["median_win"]),
        "median_win_near": _met(out["median_win_near"], TARGETS["median_win_near"]),
        "mean_own_rank": _met(out["mean_own_rank"], TARGETS["mean_own_rank"], higher=False),
        "none_never_fires": not out["never_fire_near_goal"] if read else None,
        "sibling_win_near": _met(out["min_sibling_win_near"], TARGETS["sibling_win_near"]),
    }
    return {**out, "per_task": rows}


def words_report(rows: list[dict], settings: Settings, instruction: int = 1) -> dict:
    """:func:`summarize_words` by the RL task split (tuning tasks for choices, report tasks read
    once; "all" with the per-task rows), and the settings."""
    return {**by_task_split(rows, summarize_words), "settings": {**settings_record(settings),
                                                                 "instruction": instruction}}
