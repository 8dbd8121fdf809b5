"""``extlearn align eval``: how a trained run does under the evaluation protocol.

- **Pairs** (:mod:`extlearn.align.metrics`): on the test rooms (the task rooms, reported) and
  the select rooms (where every choice is made), each with same-room and any-section
  negatives, and the text-prior control.
- **Task retrieval** on LEARN's 45 human instructions: each task's stored solution is replayed
  (set-up NOOPs included) and every 10th frame encoded once; the window ending at each such
  frame holds it and the 14 before (a window not yet full repeats its oldest frame, as the
  shaping potential does). An instruction's score for a task is the **maximum over the full
  windows** (all of them where the solution is shorter than one window): "this happens
  somewhere in the episode". Top-1 / top-3: its own task ranks first / in the top three
  (chance 1/15 and 3/15).
- **φ rise**: along each task's stored solution, φ = P(match) at every window; its rise is the
  mean of the last third minus the mean of the first third. ``own_above_others`` counts the
  tasks whose own three instructions rise more (on average) than the other 42;
  ``own_above_random`` the tasks whose own instructions rise more along the solution than
  along random episodes of the task (uniform random actions, as long as the solution or
  until the episode ends). This is what shaping needs: φ that grows as the agent does what it
  was told.

The 45 sentences are a test set: nothing trains or selects models on them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from extlearn.align.checkpoint import model_digest, read_calibration
from extlearn.align.metrics import PREFIX, counterfactual_accuracy, judge, judged_draws, rise, text_prior
from extlearn.align.run import AlignmentRun
from extlearn.data.clip import MODEL_FRAMES, SAMPLE_EVERY, ClipPlayer
from extlearn.data.learn_format import action_frequencies
from extlearn.data.splits import SELECT_ROOMS, TEST_ROOMS, TRAIN_ROOMS
from extlearn.game.env import make_env, replay_preset
from extlearn.game.solutions import load_solution
from extlearn.game.tasks import TASKS, learn_files, load_instructions, start_ram

WINDOW = MODEL_FRAMES
RANDOM_EPISODES = 3  # per task, for phi rise


def solution_actions(task_id: int) -> tuple[np.ndarray, int]:
    """The stored solution as one action per emulator frame (set-up NOOPs included), and its
    number of agent steps after the set-up."""
    rec = load_solution(task_id)
    frames = np.concatenate([np.zeros(rec["noops"] * rec["frameskip"], np.uint8),
                             np.repeat(np.array(rec["actions"], np.uint8), rec["frameskip"])])
    return frames, len(rec["actions"])


def random_actions(task_id: int, ckpt_dir: str | Path, seed: int, max_steps: int) -> np.ndarray:
    """A uniformly random episode of the task in the deterministic preset, up to ``max_steps``
    agent steps, as one action per emulator frame (set-up NOOPs included)."""
    preset = replay_preset()
    env = make_env(task_id, ckpt_dir, preset)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = [np.zeros(preset.noops * preset.frameskip, np.uint8)]
    for _ in range(max_steps):
        a = int(rng.integers(18))
        _, _, terminated, truncated, info = env.step(a)
        actions.append(np.full(info["frames"], a, np.uint8))
        if terminated or truncated:
            break
    env.close()
    return np.concatenate(actions)


def episode_frames(task_id: int, ckpt_dir: str | Path, actions: np.ndarray) -> np.ndarray:
    """Every screen of an episode from the task's start (frame i = after action i)."""
    return ClipPlayer().play(start_ram(TASKS[task_id], ckpt_dir), actions, tuple(range(len(actions))))


def windows(feats: np.ndarray) -> np.ndarray:
    """(T, F) sampled-frame features -> (T, 15, F): the window ending at each sampled frame."""
    padded = np.concatenate([np.repeat(feats[:1], WINDOW - 1, 0), feats])
    return np.stack([padded[k : k + WINDOW] for k in range(len(feats))])


class WindowScorer:
    """A run's match probability for fixed instructions at every window of an episode."""

    def __init__(self, run: AlignmentRun, instructions: list[str]):
        encoded = run.text_encoder().encode(instructions)
        self.text = run.kind.text_inputs(tuple(torch.from_numpy(np.asarray(x)) for x in encoded))
        self.run, self.model = run, run.model

    @torch.no_grad()
    def probs(self, task_id: int, ckpt_dir, actions: np.ndarray) -> np.ndarray:
        """(instructions, sampled frames) probabilities along the episode of ``actions``."""
        def frames():  # the window ending at each sampled frame
            screens = episode_frames(task_id, ckpt_dir, actions)
            return torch.from_numpy(windows(self.run.image_features().encode_at(
                screens, range(0, len(screens), SAMPLE_EVERY))))

        def action_freq():  # LEARN: action frequencies of the episode so far, as its potential reads them
            ends = range(0, len(actions), SAMPLE_EVERY)
            return torch.from_numpy(np.concatenate([action_frequencies(actions[: e + 1]) for e in ends]))

        play = self.run.kind.play_inputs(frames, action_freq)
        rows = len(play[0])
        out = [torch.sigmoid(self.model(*play, *(x[i : i + 1].expand(rows, *x.shape[1:]) for x in self.text)))
               for i in range(len(self.text[0]))]
        return torch.stack(out).numpy()


def task_measures(run: AlignmentRun, learn_dir: str | Path, random_episodes: int = RANDOM_EPISODES) -> dict:
    """Task retrieval and phi rise on the 45 human instructions."""
    learn_dir = Path(learn_dir)
    ckpt_dir, instructions = learn_files(learn_dir)
    instr = load_instructions(instructions)
    sentences = [s for t in TASKS for s in instr[t]]
    own = np.array([t for t in TASKS for _ in instr[t]])
    scorer = WindowScorer(run, sentences)
    best = np.zeros((len(sentences), len(TASKS)))
    per_task = []
    for j, tid in enumerate(TASKS):
        sol, steps = solution_actions(tid)
        p = scorer.probs(tid, ckpt_dir, sol)
        best[:, j] = (p[:, WINDOW - 1 :] if p.shape[1] >= WINDOW else p[:, -1:]).max(1)
        mine = own == tid
        r_sol = np.array([rise(x, terminal=False) for x in p])
        r_rand = [np.mean([rise(x, terminal=False)
                           for x in scorer.probs(tid, ckpt_dir, random_actions(tid, ckpt_dir, s, steps))[mine]])
                  for s in range(random_episodes)]
        per_task.append({"task": tid, "own": float(r_sol[mine].mean()), "others": float(r_sol[~mine].mean()),
                         "random": float(np.mean(r_rand))})
    rank = (best > best[np.arange(len(own)), own - 1][:, None]).sum(1)  # tasks scoring strictly higher
    return {
        "task_retrieval_top1": float((rank == 0).mean()),
        "task_retrieval_top3": float((rank < 3).mean()),
        "task_retrieval_mean_rank": float(rank.mean() + 1),
        "instructions": len(sentences),
        "phi_rise": {
            "tasks": len(TASKS),
            "own_above_others": sum(t["own"] > t["others"] for t in per_task),
            "own_above_random": sum(t["own"] > t["random"] for t in per_task),
            "mean_margin_others": float(np.mean([t["own"] - t["others"] for t in per_task])),
            "random_episodes": random_episodes,
            "per_task": [{k: round(v, 4) if isinstance(v, float) else v for k, v in t.items()} for t in per_task],
        },
    }


def evaluate(run_dir: str | Path, learn_dir: str | Path | None = None, data: str | Path | None = None,
             which: str = "best", splits: tuple[str, ...] = ("test", "select")) -> dict:
    run = AlignmentRun.load(run_dir, which)
    model, cfg, tc = run.model, run.cfg, run.train_config
    ds, inp = run.training_inputs(data)
    prior = text_prior(ds, tc.scheme, seed=tc.seed)
    cal = read_calibration(run_dir) if which == "best" else None  # align calibrate's, applied by the loader
    result = {"model": cfg["model"], "digest": model_digest(run_dir, which),
              "calibration": cal["method"] if cal else None,
              "temperature": cal["temperature"] if cal and cal["method"] == "temperature" else 1.0,
              "train_scheme": tc.scheme,
              "split": {"train_rooms": list(TRAIN_ROOMS), "select_rooms": list(SELECT_ROOMS),
                        "test_rooms": list(TEST_ROOMS)}}
    for split in splits:
        draws = judged_draws(ds, split, tc.eval_pairs)
        m = judge(model, cfg["model"], inp, draws, shuffle_frames=tc.shuffle_frames, reliability=True)
        m["text_prior_accuracy"] = prior.accuracy(draws["trajectory"])
        m["text_prior_accuracy_same_room"] = prior.accuracy(draws["same-room"])
        if "image" in run.kind.features:  # action frequencies carry no order
            for change in PREFIX:
                m.update(counterfactual_accuracy(model, cfg["model"], inp, ds, split, tc.text_encoder,
                                                 tc.shuffle_frames, change))
        result[split] = m
    if learn_dir is not None and "oracle-track" not in tc.image_encoder:  # the RAM oracle cannot read screens
        result.update(task_measures(run, learn_dir))
    return result


def plot_reliability(result: dict, out: str | Path) -> Path:
    """The reliability diagram of :func:`evaluate`'s same-room pairs, test and select rooms side by
    side: the share of true pairs against mean P(match) per bin (the diagonal is calibrated), and
    how many pairs each bin holds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9, 5.6), height_ratios=[3, 1], sharex=True, layout="constrained")
    for c, split in enumerate(("test", "select")):
        bins, top, bottom = result[split]["reliability_same_room"], axes[0, c], axes[1, c]
        top.plot([0, 1], [0, 1], color="gray", lw=0.8, ls="--", label="calibrated")
        top.plot([b["mean_prob"] for b in bins], [b["positive_rate"] for b in bins], "o-", label="this run")
        top.set_title(f"{split} rooms, same-room pairs (ECE {result[split]['ece_same_room']:.3f})", fontsize=10)
        top.set_ylabel("share of true pairs")
        top.set_ylim(0, 1)
        top.legend(fontsize=8, loc="upper left")
        bottom.bar([(b["lo"] + b["hi"]) / 2 for b in bins], [b["pairs"] for b in bins],
                   width=[b["hi"] - b["lo"] for b in bins], color="tab:gray", edgecolor="white")
        bottom.set_xlabel("P(match)")
        bottom.set_ylabel("pairs")
        bottom.set_xlim(0, 1)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return out
