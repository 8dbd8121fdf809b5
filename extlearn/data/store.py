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
import pyarrow.compute as pc
import pyarrow.parquet as pq

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import check_output, claim_folder, read_json, read_npy
from extlearn.data.splits import SPLITS

FORMAT = "extlearn-dataset"
VERSION = 2  # 2: three-way split by the room of every frame, crossing clips dropped
CARD = "dataset.json"
ARRAYS = {"start_ram": (128,), "actions": (150,), "ram_trace": (151, 128)}
N_ACTIONS = 18  # ALE's full action set: it aborts the process natively on any other
# What the card's readers (data stats, align train and eval, the feature cache) take from it.
CARD_KEYS = {"created": str, "narrator_version": int, "counts": dict, "split": dict, "demo_check": dict}
CARD_COUNTS = ("clips", "human_clips", "explore_clips", "descriptions", "rooms", "train_clips", "select_clips",
               "test_clips", "vocabulary")
CARD_SPLIT = {"train_rooms": list, "select_rooms": list, "test_rooms": list, "val_rooms": list,
              "dropped_crossing": dict}
CARD_DEMO_CHECK = ("segments", "exact")
CLIP_COLUMNS = {"id": "int", "source": "str", "trajectory": "str", "start_frame": "int", "room": "int", "level": "int",
                "split": "str"}
DESC_COLUMNS = {"clip": "int", "text": "str"}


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


def _is_dataset(folder: Path) -> bool:
    try:
        return json.loads((folder / CARD).read_text()).get("format") == FORMAT
    except (ValueError, AttributeError, OSError, UnicodeDecodeError, RecursionError):
        return False


def check_out(out: str | Path, force: bool) -> None:
    """Where a data set may be written: a new path, an empty folder, or (with ``force``) a data
    set of this project, which is replaced. Anything else is never deleted."""
    if not str(out).strip() or Path(out).name in ("", ".."):  # the partial folder is named after it
        raise ExtlearnError(f"{str(out)!r}: expected the path of a folder, ending in its name", setting="out")
    out = Path(out)
    if out.is_symlink():  # force never follows a link to replace what it points at
        raise ExtlearnError(f"{out}: a symbolic link; give the folder's own path", setting="out")

    check_output(out, "out", folder=True)  # writable, not under a file: before minutes of work
    inside = next((p for p in out.resolve().parents if (p / CARD).is_file()), None)
    if inside is not None:  # a data set's folder is its own: a build inside it would be replaced with it
        raise ExtlearnError(f"{out}: inside the data set {inside}; choose a path outside it", setting="out")
    if not out.exists():
        return
    if not out.is_dir():
        raise ExtlearnError(f"{out}: a file, not a folder", setting="out")
    if not any(out.iterdir()):
        return
    claim_folder(out, "an extlearn data set", ours=_is_dataset, leftovers=(), after="never replaced, even with force; "
                 "choose another")
    if not force:
        raise ExtlearnError(f"{out}: already exists (force replaces it)", setting="out")


def write_dataset(out: str | Path, card: dict, clips: dict, desc_clip, desc_text, arrays: dict,
                  force: bool = False) -> Path:
    """Write a complete data set to ``out`` atomically (a temporary folder renamed into place)."""
    out = Path(out)
    check_out(out, force)
    tmp = out.with_name(f".{out.name}.partial-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        pq.write_table(pa.table(clips), tmp / "clips.parquet")
        pq.write_table(pa.table({"clip": np.asarray(desc_clip, dtype=np.int64), "text": list(desc_text)}),
                       tmp / "descriptions.parquet")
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


def _check_card(card: dict, card_path: Path) -> None:
    """Every key the card's readers take, with its type: a damaged card fails here, once,
    not as a KeyError in whichever command reads that key."""
    def need(obj: dict, key: str, kind, where: str):
        value = obj.get(key)
        ok = isinstance(value, kind) and not (kind is int and (isinstance(value, bool) or value < 0))
        if not ok:
            what = {str: "a string", int: "a non-negative integer", dict: "an object", list: "a list"}[kind]
            found = (f"missing (expected {what})" if key not in obj
                     else f"expected {what}, found {type(value).__name__} {value!r:.60}")
            raise ExtlearnError(f"{card_path}: {where}{key}: {found}")

    for key, kind in CARD_KEYS.items():
        need(card, key, kind, "")
    for key in CARD_COUNTS:
        need(card["counts"], key, int, "counts.")
    for key, kind in CARD_SPLIT.items():
        need(card["split"], key, kind, "split.")
    for key in CARD_DEMO_CHECK:
        need(card["demo_check"], key, int, "demo_check.")


def _read_table(path: Path, columns: dict[str, str]) -> pa.Table:
    """A Parquet table with ``columns`` of these kinds and no nulls; one-line errors otherwise."""
    if not path.is_file():  # a FIFO or a device would block or stream forever
        raise ExtlearnError(f"{path}: missing table (or not a regular file)")
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as e:
        raise ExtlearnError(f"{path.parent}: cannot read a table ({e})") from None
    for name, kind in columns.items():
        if name not in table.column_names:
            raise ExtlearnError(f"{path}: missing column {name!r} (expected {', '.join(columns)})")
        col = table.column(name)
        if kind == "int" and not pa.types.is_integer(col.type):
            raise ExtlearnError(f"{path}: column {name!r} holds {col.type}, expected integers")
        if kind == "str" and not (pa.types.is_string(col.type) or pa.types.is_large_string(col.type)):
            raise ExtlearnError(f"{path}: column {name!r} holds {col.type}, expected strings")
        if col.null_count:
            row = int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0])
            raise ExtlearnError(f"{path}: row {row}: {name} is null")
    return table


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def load_dataset(path: str | Path) -> Dataset:
    """Open a data-set folder; arrays are memory-mapped. Problems are one-line errors, found
    here (cheap, vectorised checks) rather than deep inside a command that already wrote."""
    path = Path(path)
    if not path.is_dir():
        raise ExtlearnError(f"{path}: not a data-set folder (build one with `extlearn data build`)")
    card_path = path / CARD
    if not card_path.is_file():
        raise ExtlearnError(f"{card_path}: missing card (an unfinished or foreign folder)")

    card = read_json(card_path, "a data-set card")
    if card.get("format") != FORMAT:
        raise ExtlearnError(f"{card_path}: not an extlearn data-set card")
    version = card.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version != VERSION:  # 2.0 and true are not 2
        raise ExtlearnError(f"{card_path}: data-set version {version!r} is not supported "
                            f"(this extlearn reads version {VERSION}: rebuild it with `extlearn data build`)")
    _check_card(card, card_path)
    n, n_desc = card["counts"]["clips"], card["counts"]["descriptions"]
    clips_t = _read_table(path / "clips.parquet", CLIP_COLUMNS)
    descs_t = _read_table(path / "descriptions.parquet", DESC_COLUMNS)
    if clips_t.num_rows != n or descs_t.num_rows != n_desc:
        raise ExtlearnError(f"{path}: tables do not match the card's counts ({clips_t.num_rows} clips and "
                            f"{descs_t.num_rows} descriptions; the card says {n} and {n_desc})")
    clips = {k: np.asarray(v) for k, v in clips_t.to_pydict().items()}
    bad = ~np.isin(clips["split"], SPLITS)
    if bad.any():
        row = _first(bad)
        raise ExtlearnError(f"{path / 'clips.parquet'}: row {row}: split {str(clips['split'][row])!r}, "
                            f"expected one of {', '.join(SPLITS)}")
    desc_clip = np.asarray(descs_t.column("clip").to_numpy())
    bad = (desc_clip < 0) | (desc_clip >= n)
    if bad.any():
        row = _first(bad)
        raise ExtlearnError(f"{path / 'descriptions.parquet'}: row {row}: clip {int(desc_clip[row])}, "
                            f"expected a clip index in 0..{n - 1}")
    empty = pc.equal(pc.utf8_length(pc.utf8_trim_whitespace(descs_t.column("text"))), 0).to_numpy(zero_copy_only=False)
    if empty.any():
        raise ExtlearnError(f"{path / 'descriptions.parquet'}: row {_first(empty)}: text is empty, expected words")
    arrays = {}
    for name, shape in ARRAYS.items():
        # header, dtype, shape and size checked before it is mapped; a FIFO or a device is refused
        arrays[name] = read_npy(path / f"{name}.npy", "a data set's array", np.uint8, (n, *shape), mmap_mode="r")
    bad = arrays["actions"].max(axis=1, initial=0) >= N_ACTIONS
    if bad.any():
        row = _first(bad)
        raise ExtlearnError(f"{path / 'actions.npy'}: clip {row}: action {int(arrays['actions'][row].max())}, "
                            f"expected ALE actions 0..{N_ACTIONS - 1}")
    return Dataset(path, card, clips, desc_clip.astype(np.int64), descs_t.column("text").to_pylist(), **arrays)
