"""``extlearn align eval``: held-out-room pair accuracy and AUROC, and retrieval of LEARN's 15
tasks from their 45 human instructions.

Task retrieval: each task's stored solution is replayed frame by frame (set-up NOOPs
included) and every 10th frame encoded once; a window is 15 consecutive such frames (150
emulator frames, as in training), one every 10 frames along the trajectory (a trajectory
shorter than a window is padded at its start with its first frame). An instruction's score
for a task is the **maximum over windows** of the model's match probability: "this happens
somewhere in the episode". The instruction retrieves its own task if that task scores
highest (top-1) or among the three highest (top-3); chance is 1/15 and 3/15. The 45
sentences are a test set: nothing trains or selects models on them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from extlearn.align.checkpoint import load_model
from extlearn.align.features import Inputs
from extlearn.align.train import TrainConfig, pair_metrics, score_pairs
from extlearn.data.clip import SAMPLE_EVERY
from extlearn.data.learn_format import action_frequencies
from extlearn.data.pairs import PairSampler
from extlearn.data.store import load_dataset
from extlearn.errors import ExtlearnError
from extlearn.game.emulator import make_ale, write_ram
from extlearn.game.solutions import load_solution
from extlearn.game.tasks import TASKS, load_instructions, start_ram

WINDOW = 15


def solution_frames(task_id: int, ckpt_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Every screen of the task's stored solution (frame i = after action i) and all
    per-frame actions, NOOP set-up included."""
    rec = load_solution(task_id)
    actions = np.concatenate([np.zeros(rec["noops"] * rec["frameskip"], np.uint8),
                              np.repeat(np.array(rec["actions"], np.uint8), rec["frameskip"])])
    ale = make_ale()
    ale.reset_game()
    write_ram(ale, start_ram(TASKS[task_id], ckpt_dir))
    frames = []
    for a in actions:
        ale.act(int(a))
        frames.append(ale.getScreenRGB())
    return np.stack(frames), actions


def windows(feats: np.ndarray) -> np.ndarray:
    """(T, F) sampled-frame features -> (W, 15, F) windows, one per sampled frame."""
    if len(feats) < WINDOW:
        feats = np.concatenate([np.repeat(feats[:1], WINDOW - len(feats), 0), feats])
    return np.stack([feats[k : k + WINDOW] for k in range(len(feats) - WINDOW + 1)])


@torch.no_grad()
def task_scores(model, cfg: dict, instructions: list[str], ckpt_dir: str | Path) -> np.ndarray:
    """(instructions, 15 tasks) match scores, aggregated as documented above."""
    from extlearn.encoders.image import ImageFeatures
    from extlearn.encoders.text import make_text_encoder

    text = make_text_encoder(cfg["train_config"]["text_encoder"], cfg["model_config"].get("max_tokens", 32))
    if text.name != cfg["encoders"]["text"]:
        raise ExtlearnError(f"text encoder is now {text.name}, the run was trained on {cfg['encoders']['text']}")
    tokens, mask, pooled = text.encode(instructions)
    image = ImageFeatures(cfg["train_config"]["image_encoder"]) if cfg["model"] == "ext-learn" else None
    if image is not None and image.name != cfg["encoders"]["image"]:
        raise ExtlearnError(f"image encoder is now {image.name}, the run was trained on {cfg['encoders']['image']}")
    out = np.zeros((len(instructions), len(TASKS)), dtype=np.float32)
    for j, tid in enumerate(TASKS):
        frames, actions = solution_frames(tid, ckpt_dir)
        if image is not None:
            w = torch.from_numpy(windows(image.encode_at(frames, range(0, len(frames), SAMPLE_EVERY))))
            for i in range(len(instructions)):
                t = torch.from_numpy(tokens[i : i + 1]).expand(len(w), -1, -1)
                m = torch.from_numpy(mask[i : i + 1]).expand(len(w), -1)
                out[i, j] = torch.sigmoid(model(w, t, m)).max().item()
        else:  # LEARN: action frequencies of the episode so far, as its potential reads them
            prefixes = [actions[: e + 1] for e in range(SAMPLE_EVERY * WINDOW - 1, len(actions), SAMPLE_EVERY)] or [actions]
            af = torch.from_numpy(np.concatenate([action_frequencies(p) for p in prefixes]))
            for i in range(len(instructions)):
                s = torch.from_numpy(pooled[i : i + 1]).expand(len(af), -1)
                out[i, j] = torch.sigmoid(model(af, s)).max().item()
    return out


def evaluate(run_dir: str | Path, learn_dir: str | Path | None = None, data: str | Path | None = None, which: str = "best") -> dict:
    model, cfg = load_model(run_dir, which)
    tc = TrainConfig(**cfg["train_config"])
    ds = load_dataset(data or cfg["data"]["path"])
    if ds.card["created"] != cfg["data"]["created"]:
        raise ExtlearnError(f"{ds.path}: not the data set {run_dir} was trained on (rebuilt since?)")
    inp = Inputs.load(ds, tc.image_encoder, tc.text_encoder, need_frames=cfg["model"] == "ext-learn", build=False)
    val_pairs = PairSampler(ds, "val", "trajectory").sample(tc.val_pairs, seed=10_000 + tc.seed)
    val = pair_metrics(score_pairs(model, cfg["model"], inp, val_pairs, shuffle_frames=tc.shuffle_frames), val_pairs.label)
    result = {"model": cfg["model"], "val_accuracy": val["accuracy"], "val_auroc": val["auroc"], "val_pairs": len(val_pairs)}
    if learn_dir is not None:
        instr = load_instructions(Path(learn_dir) / "test_lang_data.pkl")
        sentences = [s for t in TASKS for s in instr[t]]
        own = np.array([t for t in TASKS for _ in instr[t]]) - 1
        scores = task_scores(model, cfg, sentences, Path(learn_dir) / "game_state_ckpts")
        rank = (scores > scores[np.arange(len(own)), own][:, None]).sum(1)  # tasks scoring strictly higher
        result.update({
            "task_retrieval_top1": float((rank == 0).mean()),
            "task_retrieval_top3": float((rank < 3).mean()),
            "task_retrieval_mean_rank": float(rank.mean() + 1),
            "instructions": len(sentences),
        })
    return result
