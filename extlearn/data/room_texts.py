"""The narrator's descriptions of the human demo's segments in each task room: the distractor
texts of the contrastive potential (``phi_contrast = contrast``, :mod:`extlearn.shaping.contrast`).

They are the descriptions the data set holds (``extlearn data build``, seed 0, 8 per human clip)
for its human clips that show one task room on every frame: the demo is replayed and cut as the
build cuts it (clips of 150 frames every 50, a clip crossing the room split dropped), and each
clip narrated with the build's own seed for it (:func:`extlearn.data.build.describe_clip`), so
no frame is encoded and the result is the same texts without the hour-long build. Per room they
are kept once each (the first clip to say a text keeps it), and any text that words one of
LEARN's 45 human instructions is left out (they are a test set: never a distractor).

Shipped as ``room_texts.json`` beside this module (texts and the segments' start frames, no
paths), written by::

    extlearn data room-texts --demo ../shared/data/atari-demo/MontezumaRevenge.demo \\
        --learn-dir ../shared/data/learn --out extlearn/data/room_texts.json
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import atomic_write_text, read_json
from extlearn.data import ROOM_TEXTS, narrator
from extlearn.data.build import clip_splits, describe_clip
from extlearn.data.demo import DEMO_SOURCE, load_demo, replay_demo
from extlearn.data.sources import STRIDE, human_clips
from extlearn.data.splits import TEST_ROOMS
from extlearn.game import ram as R
from extlearn.game.tasks import learn_files, load_instructions

FORMAT = "extlearn-room-texts"
VERSION = 1
SHIPPED = ROOM_TEXTS
SEED, PER_CLIP = 0, 8  # the default build's seed and descriptions per human clip (BuildConfig)


def normalized(text: str) -> str:
    """A text as words alone (lower case, no punctuation): two texts that say the same are equal."""
    return " ".join(re.findall(r"[a-z0-9']+", text.lower()))


def room_segments(demo_path: str | Path, rooms=TEST_ROOMS, exclude=(), demo_frames: int | None = None) -> dict:
    """``segments``, ``{room: [{"start": frame, "texts": [...]}]}``: per room of ``rooms``, the demo's
    human clips that show it on every frame, in demo order, each with its build descriptions not said
    before in the room and not equal (:func:`normalized`) to a text of ``exclude``; ``excluded``, how
    many descriptions ``exclude`` took out; the demo's file ``demo`` and ``sha256``."""
    demo = load_demo(demo_path, demo_frames)
    clips = human_clips(demo.actions, replay_demo(demo).rams, STRIDE)
    kept = [i for i, split in enumerate(clip_splits(clips.rams)) if split is not None]  # as the build keeps them
    banned = {normalized(t) for t in exclude}
    out: dict[int, list[dict]] = {int(r): [] for r in rooms}
    said: dict[int, set[str]] = {int(r): set() for r in rooms}
    excluded = 0
    for index, i in enumerate(kept):  # index: the clip's number in the build (human clips come first)
        shown = np.unique(clips.rams[i, :, R.ROOM])
        room = int(shown[0])
        if len(shown) != 1 or room not in out:
            continue
        texts = []
        for text in describe_clip(clips.rams[i], clips.actions[i], PER_CLIP, SEED, index):
            key = normalized(text)
            if key in banned:
                excluded += 1
            elif key not in said[room]:
                said[room].add(key)
                texts.append(text)
        if texts:
            out[room].append({"start": int(clips.start_frame[i]), "texts": texts})
    return {"segments": out, "excluded": excluded, "sha256": demo.sha256, "demo": Path(demo_path).name}


def write_room_texts(demo_path: str | Path, learn_dir: str | Path, out: str | Path) -> dict:
    """Writes the table of :func:`room_segments` for the task rooms, LEARN's 45 human instructions
    left out, to ``out``; returns its card (without the texts)."""

    human = [t for texts in load_instructions(learn_files(learn_dir)[1]).values() for t in texts]
    got = room_segments(demo_path, TEST_ROOMS, exclude=human)
    card = {"format": FORMAT, "version": VERSION, "narrator_version": narrator.NARRATOR_VERSION,
            "source": {"name": got["demo"], "sha256": got["sha256"], "public": DEMO_SOURCE},
            "build": {"seed": SEED, "human_descriptions": PER_CLIP, "clips": "human, every frame in the room"},
            "excluded_human_instructions": got["excluded"],
            "counts": {str(r): sum(len(s["texts"]) for s in segs) for r, segs in got["segments"].items()}}
    table = {**card, "rooms": {str(r): segs for r, segs in got["segments"].items()}}
    atomic_write_text(Path(out), json.dumps(table, indent=1) + "\n")
    return card


def load_room_texts(path: str | Path = SHIPPED) -> dict[int, list[list[str]]]:
    """Per room, its segments' texts (a list per segment), from a table of :func:`write_room_texts`."""
    table = read_json(path, "a room-texts table")
    if table.get("format") != FORMAT or table.get("version") != VERSION or not isinstance(table.get("rooms"), dict):
        raise ExtlearnError(f"{path}: not a room-texts table of version {VERSION} (extlearn data room-texts)")
    if table.get("narrator_version") != narrator.NARRATOR_VERSION:
        raise ExtlearnError(f"{path}: narrated by narrator version {table.get('narrator_version')}, this one is "
                            f"{narrator.NARRATOR_VERSION}; write it again (extlearn data room-texts)")
    out = {}
    for room, segments in table["rooms"].items():
        ok = room.isdigit() and isinstance(segments, list) and all(
            isinstance(s, dict) and isinstance(s.get("texts"), list) and all(isinstance(t, str) and t.strip()
                                                                            for t in s["texts"]) for s in segments)
        if not ok:
            raise ExtlearnError(f"{path}: room {room!r}: expected a list of segments, each with its texts")
        out[int(room)] = [list(s["texts"]) for s in segments]
    return out
