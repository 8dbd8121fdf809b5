"""``extlearn data build``: demo → clips → narrated descriptions → a data-set folder."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import ale_py
import numpy as np
from tqdm import tqdm

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import exclusive
from extlearn.data import narrator
from extlearn.data.clip import CLIP_FRAMES, FRAME_INDICES
from extlearn.data.demo import DEMO_SOURCE, load_demo, replay_demo
from extlearn.data.sources import STRIDE, ClipBatch, exploration_clips, human_clips
from extlearn.data.splits import SELECT_ROOMS, SPLITS, TEST_ROOMS, TRAIN_ROOMS, VAL_ROOMS, clip_split
from extlearn.data.store import FORMAT, VERSION, check_out, write_dataset
from extlearn.game import ram as R


@dataclass(frozen=True)
class BuildConfig:
    explore: int = 3000  # exploration clips, spread over every room the demo visits
    # More exploration clips started in the training rooms only (the held-out clips stay
    # those of the build without them: they come after, from their own random stream).
    # 30,000 (ten times the default build's training clips) was chosen on the select rooms:
    # same-room accuracy 0.694 against 0.648 with none (docs/alignment.md, "Data scale"; results/align-scale).
    explore_train: int = 30_000
    # The same for the select rooms (every choice is made there: 274 clips make figures that wobble
    # by 0.02-0.03 from epoch to epoch). Off by default so that the default build, and with it the
    # shipped model's rebuild, stays as it is. The test rooms never get any: they stay human-demo only.
    explore_select: int = 0
    # per human clip: 6,880 on the full demo (860 clips after the split), the paper had 6,870
    human_descriptions: int = 8
    explore_descriptions: int = 2  # per exploration clip
    seed: int = 0
    demo_frames: int | None = None  # only the start of the demo (tests, quick builds)
    stride: int = STRIDE  # frames between human clip starts (LEARN's 50; larger for quick builds)


def check_config(cfg: BuildConfig) -> BuildConfig:
    """Ranges of a build's sizes; a one-line error naming the first that is wrong."""
    for name, low in (("explore", 0), ("explore_train", 0), ("explore_select", 0), ("human_descriptions", 1),
                      ("explore_descriptions", 1), ("seed", 0), ("stride", 1)):
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 10**7:
            raise ExtlearnError(f"{value!r}: expected an integer in {low}..10,000,000", setting=name)
    if cfg.demo_frames is not None and (not isinstance(cfg.demo_frames, int) or cfg.demo_frames < 200):
        raise ExtlearnError(f"{cfg.demo_frames!r}: expected at least 200 (two demo segments)", setting="demo_frames")
    return cfg


def vocabulary(texts) -> set[str]:
    return {w for t in texts for w in re.findall(r"[a-z']+", t.lower())}


def _take(c: ClipBatch, keep: np.ndarray) -> ClipBatch:
    return ClipBatch([c.source[i] for i in keep], [c.trajectory[i] for i in keep], c.start_frame[keep], c.actions[keep],
                     c.rams[keep])


def clip_splits(rams: np.ndarray) -> list[str | None]:
    """Each clip's split from the room of every one of its frames (None: it crosses splits)."""
    return [clip_split(r[:, R.ROOM]) for r in rams]


def _concat(a: ClipBatch, b: ClipBatch) -> ClipBatch:
    if len(b) == 0:
        return a
    return ClipBatch(a.source + b.source, a.trajectory + b.trajectory, np.concatenate([a.start_frame, b.start_frame]),
                     np.concatenate([a.actions, b.actions]), np.concatenate([a.rams, b.rams]))


_ROOM_EXPLORATION = {"train": (TRAIN_ROOMS, 1), "select": (SELECT_ROOMS, 2)}  # rooms, random stream


def room_exploration(demo_rams: np.ndarray, n: int, seed: int, split: str = "train") -> ClipBatch:
    """``n`` exploration clips that lie wholly in ``split``'s rooms (train or select), from
    rollouts started there. Rollouts that wander out lose those clips, so rounds go on until
    ``n`` are kept; each round has its own random stream and trajectory names."""
    rooms, stream = _ROOM_EXPLORATION[split]
    out = ClipBatch([], [], np.zeros(0, np.int64), np.zeros((0, CLIP_FRAMES), np.uint8),
                    np.zeros((0, CLIP_FRAMES + 1, 128), np.uint8))
    with tqdm(total=n, desc=f"explore {split} rooms", unit="clip", disable=None) as bar:
        for rnd in range(20):
            want = n - len(out)
            batch = exploration_clips(demo_rams, int(want * 1.15) + 16, [seed, stream, rnd], rooms=rooms,
                                      name=f"explore-{split}{rnd}")
            keep = np.array([i for i, sp in enumerate(clip_splits(batch.rams)) if sp == split][:want], dtype=np.int64)
            out = _concat(out, _take(batch, keep))
            bar.update(len(keep))
            if len(out) >= n:
                break
    return out


def describe_clip(rams: np.ndarray, actions: np.ndarray, n: int, seed: int, index: int) -> list[str]:
    """The ``n`` descriptions a build with ``seed`` gives its clip number ``index``."""
    return narrator.descriptions(narrator.events(rams, actions), n, seed=seed * 1_000_003 + index)


def build(demo_path: str | Path, out: str | Path, cfg: BuildConfig = BuildConfig(), force: bool = False,
          log=print) -> dict:
    """Build a data set into ``out``; one build per folder at a time (a lock file beside it)."""
    out = Path(out)
    check_config(cfg)
    check_out(out, force)  # before minutes of work
    with exclusive(out.with_name(f".{out.name}.lock"), str(out)):
        return _build(demo_path, out, cfg, force, log)


def _build(demo_path: str | Path, out: Path, cfg: BuildConfig, force: bool, log) -> dict:
    t0 = time.monotonic()
    demo = load_demo(demo_path, cfg.demo_frames)
    with tqdm(total=demo.frames, desc="replay demo", unit="frame", unit_scale=True, disable=None) as bar:
        replay = replay_demo(demo, progress=bar.update)
    if replay.mismatches:
        log(f"warning: {len(replay.mismatches)} demo segments did not land on the next checkpoint: "
            f"{replay.mismatches[:3]}")
    t_replay = time.monotonic() - t0
    clips = human_clips(demo.actions, replay.rams, cfg.stride)
    if cfg.explore:
        with tqdm(total=cfg.explore, desc="explore", unit="clip", disable=None) as bar:
            clips = _concat(clips, exploration_clips(replay.rams, cfg.explore, cfg.seed, progress=bar.update))
    if cfg.explore_train:
        clips = _concat(clips, room_exploration(replay.rams, cfg.explore_train, cfg.seed, "train"))
    if cfg.explore_select:  # after the training rooms': a build with both keeps the other's clips as they were
        clips = _concat(clips, room_exploration(replay.rams, cfg.explore_select, cfg.seed, "select"))
    # A clip that walks from a training room into a held-out one would show the model frames of
    # the rooms it is judged on: it is dropped (every frame's room counts, not the first).
    splits = clip_splits(clips.rams)
    crossing = [i for i, sp in enumerate(splits) if sp is None]
    dropped = {src: sum(clips.source[i] == src for i in crossing) for src in ("human", "explore")}
    keep = np.array([i for i, sp in enumerate(splits) if sp is not None], dtype=np.int64)
    clips, splits = _take(clips, keep), [splits[i] for i in keep]
    n_human = sum(s == "human" for s in clips.source)
    desc_clip, desc_text = [], []
    for i in tqdm(range(len(clips)), desc="narrate", unit="clip", disable=None):
        n = cfg.human_descriptions if clips.source[i] == "human" else cfg.explore_descriptions
        for text in describe_clip(clips.rams[i], clips.actions[i], n, cfg.seed, i):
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
        "split": splits,
    }
    split = np.array(table["split"])
    counts = {
        "clips": len(clips),
        "human_clips": n_human,
        "explore_clips": len(clips) - n_human,
        "descriptions": len(desc_text),
        "rooms": int(len(np.unique(rooms))),
        **{f"{name}_clips": int((split == name).sum()) for name in SPLITS},
        "vocabulary": len(vocabulary(desc_text)),
    }
    card = {
        "format": FORMAT,
        "version": VERSION,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "sources": [{"name": Path(demo_path).name, "sha256": demo.sha256, "public": DEMO_SOURCE,
                     "frames": demo.frames}],
        "emulator": f"ale-py {ale_py.__version__}",
        "clip": {"frames": CLIP_FRAMES, "stride": cfg.stride, "frame_indices": list(FRAME_INDICES)},
        "narrator_version": narrator.NARRATOR_VERSION,
        "split": {"by": "room of every frame", "train_rooms": list(TRAIN_ROOMS), "select_rooms": list(SELECT_ROOMS),
                  "test_rooms": list(TEST_ROOMS), "val_rooms": list(VAL_ROOMS), "dropped_crossing": dropped},
        "build": {"explore": cfg.explore, "explore_train": cfg.explore_train, "explore_select": cfg.explore_select,
                  "human_descriptions": cfg.human_descriptions, "explore_descriptions": cfg.explore_descriptions,
                  "seed": cfg.seed, "demo_frames": demo.frames},
        "demo_check": {"segments": replay.segments, "exact": replay.exact_segments, "mismatches": replay.mismatches},
        "counts": counts,
    }
    arrays = {"start_ram": np.ascontiguousarray(clips.rams[:, 0]), "actions": clips.actions, "ram_trace": clips.rams}
    write_dataset(out, card, table, desc_clip, desc_text, arrays, force=force)
    card["seconds"] = {"replay": round(t_replay, 1), "total": round(time.monotonic() - t0, 1)}
    return card
