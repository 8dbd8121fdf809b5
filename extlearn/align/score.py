"""Scoring a user's own (demo clip, instruction) pairs with a trained run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from extlearn.align.run import AlignmentRun
from extlearn.common.config import check_words
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import MAX_JSON_BYTES, read_bounded
from extlearn.data.clip import CLIP_FRAMES, FRAME_INDICES, ClipPlayer
from extlearn.data.demo import load_demo, replay_demo
from extlearn.data.learn_format import action_frequencies


def read_pairs(path: str | Path, frames: int) -> list[tuple[int, str]]:
    path = Path(path)
    if not path.is_file():
        raise ExtlearnError(f"{path}: no such file", setting="pairs")
    out = []

    try:
        text = read_bounded(path, MAX_JSON_BYTES, "a pairs file").decode("utf-8")
    except UnicodeDecodeError:
        raise ExtlearnError(f"{path}: not UTF-8 text (expected JSON lines)") from None
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            s, text = rec["start_frame"], rec["text"]
        except (ValueError, KeyError, TypeError, RecursionError):
            rec = s = None
        if not isinstance(rec, dict) or not isinstance(s, int) or isinstance(s, bool):
            raise ExtlearnError(f'{path}:{n}: expected {{"start_frame": S (an integer), "text": "..."}}')
        text = check_words(text, f"{path}:{n}: text")
        if not 0 <= s <= frames - CLIP_FRAMES:
            raise ExtlearnError(f"{path}:{n}: start_frame {s} outside 0..{frames - CLIP_FRAMES} "
                                f"(the demo has {frames} frames)")
        out.append((s, text))
    if not out:
        raise ExtlearnError(f"{path}: no pairs")
    return out


@torch.no_grad()
def score_demo_pairs(run_dir: str | Path, demo_path: str | Path, pairs_path: str | Path) -> np.ndarray:
    run = AlignmentRun.load(run_dir)
    model = run.model
    demo = load_demo(demo_path)
    pairs = read_pairs(pairs_path, demo.frames)
    text = tuple(torch.from_numpy(np.asarray(x)) for x in run.text_encoder().encode([t for _, t in pairs]))

    def frames():  # each clip's 15 frame features, from a replay of the demo as far as the pairs reach
        last = max(s for s, _ in pairs) + CLIP_FRAMES
        rams = replay_demo(demo.head(((last + 99) // 100) * 100 + 100)).rams
        image, player, every = run.image_features(), ClipPlayer(), tuple(range(CLIP_FRAMES))
        return torch.from_numpy(np.stack([
            image.encode_at(player.play(rams[s], demo.actions[s : s + CLIP_FRAMES], every), FRAME_INDICES)
            for s, _ in pairs]))

    def action_freq():
        return torch.from_numpy(action_frequencies(np.stack([demo.actions[s : s + CLIP_FRAMES] for s, _ in pairs])))

    return torch.sigmoid(model(*run.kind.play_inputs(frames, action_freq), *run.kind.text_inputs(text))).numpy()
