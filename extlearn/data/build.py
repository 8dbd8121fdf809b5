"""``extlearn data build``: demo → clips → narrated descriptions → a data-set folder."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import ale_py
import numpy as np
from tqdm import tqdm

from extlearn.data import narrator
from extlearn.data.clip import CLIP_FRAMES, FRAME_INDICES
from extlearn.data.demo import DEMO_SOURCE, load_demo, replay_demo
from extlearn.data.sources import STRIDE, ClipBatch, exploration_clips, human_clips
from extlearn.data.splits import TRAIN_ROOMS, VAL_ROOMS, split_of
from extlearn.data.store import FORMAT, VERSION, write_dataset
from extlearn.game import ram as R


@dataclass
class BuildConfig:
    explore: int = 3000  # exploration clips
    human_descriptions: int = 7  # per human clip: 7,413 on the full demo, above the paper's 6,870
    explore_descriptions: int = 2  # per exploration clip
    seed: int = 0
    demo_frames: int | None = None  # only the start of the demo (tests, quick builds)


def vocabulary(texts) -> set[str]:
    return {w for t in texts for w in re.findall(r"[a-z']+", t.lower())}


def _concat(a: ClipBatch, b: ClipBatch) -> ClipBatch:
    if len(b) == 0:
        return a
    return ClipBatch(a.source + b.source, a.trajectory + b.trajectory, np.concatenate([a.start_frame, b.start_frame]),
                     np.concatenate([a.actions, b.actions]), np.concatenate([a.rams, b.rams]))


def build(demo_path: str | Path, out: str | Path, cfg: BuildConfig = BuildConfig(), force: bool = False, log=print) -> dict:
    t0 = time.monotonic()
    demo = load_demo(demo_path, cfg.demo_frames)
    with tqdm(total=demo.frames, desc="replay demo", unit="frame", unit_scale=True, disable=None) as bar:
        replay = replay_demo(demo, progress=bar.update)
    if replay.mismatches:
        log(f"warning: {len(replay.mismatches)} demo segments did not land on the next checkpoint: {replay.mismatches[:3]}")
    t_replay = time.monotonic() - t0
    clips = human_clips(demo.actions, replay.rams)
    n_human = len(clips)
    if cfg.explore:
        with tqdm(total=cfg.explore, desc="explore", unit="clip", disable=None) as bar:
            clips = _concat(clips, exploration_clips(replay.rams, cfg.explore, cfg.seed, progress=bar.update))
    desc_clip, desc_text = [], []
    for i in tqdm(range(len(clips)), desc="narrate", unit="clip", disable=None):
        evs = narrator.events(clips.rams[i], clips.actions[i])
        n = cfg.human_descriptions if clips.source[i] == "human" else cfg.explore_descriptions
        for text in narrator.descriptions(evs, n, seed=cfg.seed * 1_000_003 + i):
            desc_clip.append(i)
            desc_text.append(text)
    rooms = clips.rams[:, 0, R.ROOM].astype(np.int64)
    table = {
        "id": np.arange(len(clips), dtype=np.int64),
        "source": clips.source,
        "trajectory": clips.trajectory,
        "start_frame": clips.start_frame.astype(np.int64),
        "room": rooms,
        "level": clips.rams[:, 0, R.LEVEL].astype(np.int64),
        "split": [split_of(r) for r in rooms],
    }
    split = np.array(table["split"])
    counts = {
        "clips": len(clips),
        "human_clips": n_human,
        "explore_clips": len(clips) - n_human,
        "descriptions": len(desc_text),
        "rooms": int(len(np.unique(rooms))),
        "train_clips": int((split == "train").sum()),
        "val_clips": int((split == "val").sum()),
        "vocabulary": len(vocabulary(desc_text)),
    }
    card = {
        "format": FORMAT,
        "version": VERSION,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "sources": [{"name": Path(demo_path).name, "sha256": demo.sha256, "public": DEMO_SOURCE, "frames": demo.frames}],
        "emulator": f"ale-py {ale_py.__version__}",
        "clip": {"frames": CLIP_FRAMES, "stride": STRIDE, "frame_indices": list(FRAME_INDICES)},
        "narrator_version": narrator.NARRATOR_VERSION,
        "split": {"by": "room", "train_rooms": list(TRAIN_ROOMS), "val_rooms": list(VAL_ROOMS)},
        "build": {"explore": cfg.explore, "human_descriptions": cfg.human_descriptions,
                  "explore_descriptions": cfg.explore_descriptions, "seed": cfg.seed,
                  "demo_frames": demo.frames},
        "demo_check": {"segments": replay.segments, "exact": replay.exact_segments, "mismatches": replay.mismatches},
        "counts": counts,
    }
    arrays = {"start_ram": np.ascontiguousarray(clips.rams[:, 0]), "actions": clips.actions, "ram_trace": clips.rams}
    write_dataset(out, card, table, desc_clip, desc_text, arrays, force=force)
    card["seconds"] = {"replay": round(t_replay, 1), "total": round(time.monotonic() - t0, 1)}
    return card
