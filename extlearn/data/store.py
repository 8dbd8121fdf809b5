"""The data-set folder: Parquet tables, memory-mapped arrays and a ``dataset.json`` card.

    DIR/dataset.json        card: format, version, sources with sha256, counts, split, narrator
    DIR/clips.parquet       one row per clip: id, source, trajectory, start_frame, room, level, split
    DIR/descriptions.parquet one row per description: clip, text
    DIR/start_ram.npy       (N, 128) uint8   RAM before the clip's first action
    DIR/actions.npy         (N, 150) uint8   one ALE action per emulator frame
    DIR/ram_trace.npy       (N, 151, 128) uint8  RAM before every action and after the last

Frames are not stored: :class:`extlearn.data.clip.ClipPlayer` regenerates them exactly from
start RAM and actions. Nothing here unpickles; a folder is written under a temporary name
and renamed into place when complete, so an interrupted build never looks whole.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from extlearn.errors import ExtlearnError

FORMAT = "extlearn-dataset"
VERSION = 2  # 2: three-way split by the room of every frame, crossing clips dropped
CARD = "dataset.json"
ARRAYS = {"start_ram": (128,), "actions": (150,), "ram_trace": (151, 128)}


@dataclass
class Dataset:
    path: Path
    card: dict
    clips: dict[str, np.ndarray]  # columns of clips.parquet
    desc_clip: np.ndarray  # (D,) clip index of each description
    desc_text: list[str]
    start_ram: np.ndarray
    actions: np.ndarray
    ram_trace: np.ndarray

    def __len__(self) -> int:
        return len(self.clips["id"])

    @property
    def split(self) -> np.ndarray:
        return self.clips["split"]

    def descriptions_of(self, clip: int) -> list[str]:
        return [self.desc_text[i] for i in np.nonzero(self.desc_clip == clip)[0]]


def check_out(out: str | Path, force: bool) -> None:
    """Where a data set may be written: a new path, an empty folder, or (with ``force``) a data
    set of this project, which is replaced. Anything else is never deleted."""
    out = Path(out)
    if not out.exists():
        return
    if not out.is_dir():
        raise ExtlearnError(f"{out}: a file, not a folder", setting="out")
    if not any(out.iterdir()):
        return
    card = out / CARD
    ours = False
    if card.is_file():
        try:
            ours = json.loads(card.read_text()).get("format") == FORMAT
        except (ValueError, AttributeError, OSError, UnicodeDecodeError):
            ours = False
    if not ours:
        raise ExtlearnError(f"{out}: a folder that is not an extlearn data set and not empty: never replaced, even with "
                            "force; choose another", setting="out")
    if not force:
        raise ExtlearnError(f"{out}: already exists (force replaces it)", setting="out")


def write_dataset(out: str | Path, card: dict, clips: dict, desc_clip, desc_text, arrays: dict, force: bool = False) -> Path:
    """Write a complete data set to ``out`` atomically (a temporary folder renamed into place)."""
    out = Path(out)
    check_out(out, force)
    tmp = out.with_name(f".{out.name}.partial-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        pq.write_table(pa.table(clips), tmp / "clips.parquet")
        pq.write_table(pa.table({"clip": np.asarray(desc_clip, dtype=np.int64), "text": list(desc_text)}), tmp / "descriptions.parquet")
        for name in ARRAYS:
            np.save(tmp / f"{name}.npy", arrays[name], allow_pickle=False)
        (tmp / CARD).write_text(json.dumps(card, indent=2) + "\n")  # last: a folder with a card is complete
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def load_dataset(path: str | Path) -> Dataset:
    """Open a data-set folder; arrays are memory-mapped. Problems are one-line errors."""
    path = Path(path)
    if not path.is_dir():
        raise ExtlearnError(f"{path}: not a data-set folder (build one with `extlearn data build`)")
    card_path = path / CARD
    if not card_path.is_file():
        raise ExtlearnError(f"{card_path}: missing card (an unfinished or foreign folder)")
    from extlearn.fileio import read_json

    card = read_json(card_path, "a data-set card")
    if card.get("format") != FORMAT:
        raise ExtlearnError(f"{card_path}: not an extlearn data-set card")
    if card.get("version") != VERSION:
        raise ExtlearnError(f"{card_path}: data-set version {card.get('version')!r} is not supported (this extlearn reads version {VERSION}: rebuild it with `extlearn data build`)")
    try:
        clips = pq.read_table(path / "clips.parquet").to_pydict()
        descs = pq.read_table(path / "descriptions.parquet").to_pydict()
    except (OSError, pa.ArrowException) as e:
        raise ExtlearnError(f"{path}: cannot read a table ({e})") from None
    clips = {k: np.asarray(v) for k, v in clips.items()}
    n = card["counts"]["clips"]
    arrays = {}
    for name, shape in ARRAYS.items():
        f = path / f"{name}.npy"
        try:
            arr = np.load(f, mmap_mode="r", allow_pickle=False)
        except FileNotFoundError:
            raise ExtlearnError(f"{f}: missing array") from None
        except (ValueError, OSError) as e:
            raise ExtlearnError(f"{f}: corrupt array ({e})") from None
        if arr.shape != (n, *shape) or arr.dtype != np.uint8:
            raise ExtlearnError(f"{f}: expected uint8 of shape {(n, *shape)}, found {arr.dtype} {arr.shape}")
        arrays[name] = arr
    if len(clips.get("id", [])) != n or len(descs.get("text", [])) != card["counts"]["descriptions"]:
        raise ExtlearnError(f"{path}: tables do not match the card's counts")
    return Dataset(path, card, clips, np.asarray(descs["clip"]), list(descs["text"]), **arrays)
