"""Features of a data set, computed once and kept beside it, keyed by encoder name.

    DIR/features/<image encoder name>/frames.npy   (clips, 15, dim) float16
    DIR/features/<text encoder name>/tokens.npy    (descriptions, max_tokens, dim) float16
                                    /mask.npy      (descriptions, max_tokens) bool
                                    /pooled.npy    (descriptions, dim) float16

Frames are regenerated from each clip's start RAM and actions and encoded in worker
processes (one thread each). Work is written into memory-mapped arrays with a per-row
"done" mark, so an interrupted run resumes where it stopped; ``meta.json`` is written last
and marks the cache complete.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import shutil
from pathlib import Path

import numpy as np
from tqdm import tqdm

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import MAX_JSON_BYTES, MAX_NPY_BYTES, read_npy, regular_file
from extlearn.data.clip import FRAME_INDICES, MOTION_GAP, ClipPlayer
from extlearn.data.store import Dataset
from extlearn.encoders.registry import make_image_encoder, make_text_encoder

CHUNK = 16  # clips per work item
CACHED = {"frames.npy": (np.float16, 3), "tokens.npy": (np.float16, 3), "mask.npy": (np.bool_, 2),
          "pooled.npy": (np.float16, 2)}  # each cached array's dtype and dimensions (rows first)
_WHAT = "a feature cache"


def _read(folder: Path, name: str, rows: int, mmap_mode: str | None = "r") -> np.ndarray:
    """A cached array, its header checked (dtype, rows, size) before it is mapped or read."""
    dtype, ndim = CACHED[name]
    return read_npy(folder / name, _WHAT, dtype, (rows, *[None] * (ndim - 1)), mmap_mode=mmap_mode)


def _folder(ds: Dataset, encoder_name: str) -> Path:
    return ds.path / "features" / encoder_name


def _complete(folder: Path, ds: Dataset, arrays: dict[str, int]) -> bool:
    """A finished cache of this data set whose arrays all load with their row counts; a
    damaged one (a truncated or foreign file) counts as missing, so it is built again; one that
    is not a regular file (a link to /dev/zero, a FIFO, a folder) is refused, never replaced."""
    meta = folder / "meta.json"
    if regular_file(meta, MAX_JSON_BYTES, _WHAT) is None:
        return False
    try:
        m = json.loads(meta.read_text())
    except (ValueError, RecursionError, UnicodeDecodeError):
        return False
    if not isinstance(m, dict) or m.get("dataset_created") != ds.card.get("created"):
        return False
    for name, rows in arrays.items():
        if regular_file(folder / name, MAX_NPY_BYTES, _WHAT) is None:
            return False
        try:
            _read(folder, name, rows)
        except ExtlearnError:
            return False
    return True


def _write_meta(folder: Path, ds: Dataset, encoder_name: str, rows: int, texts: str | None = None) -> None:
    meta = {"encoder": encoder_name, "dataset_created": ds.card.get("created"), "rows": rows,
            **({"texts": texts} if texts else {})}
    (folder / "meta.json").write_text(json.dumps(meta) + "\n")


_worker_state: dict = {}


def _init_worker(image_name: str, start_ram, actions):
    os.environ["OMP_NUM_THREADS"] = "1"

    _worker_state.update(encoder=make_image_encoder(image_name), player=ClipPlayer(), start_ram=start_ram,
                         actions=actions)


def clip_frames(player, encoder, start_ram, actions) -> np.ndarray:
    """The screens an encoder reads for one clip: (15, ...) frames, or (15, 2, ...) pairs
    (frame t and frame t + MOTION_GAP) for a motion encoder."""
    if getattr(encoder, "pairs", False):
        idx = tuple(sorted(set(FRAME_INDICES) | {i + MOTION_GAP for i in FRAME_INDICES}))
        frames = player.play(start_ram, actions, idx)
        pos = {f: k for k, f in enumerate(idx)}
        return np.stack([np.stack([frames[pos[i]], frames[pos[i + MOTION_GAP]]]) for i in FRAME_INDICES])
    return player.play(start_ram, actions, FRAME_INDICES)


def _encode_chunk(rows: list[int]):
    st = _worker_state
    frames = np.concatenate([clip_frames(st["player"], st["encoder"], st["start_ram"][i], st["actions"][i])
                             for i in rows])
    feats = st["encoder"].encode(frames).reshape(len(rows), len(FRAME_INDICES), -1)
    return rows, feats.astype(np.float16)


def frame_features(ds: Dataset, image_name: str = "efficientnet-lite0", workers: int | None = None, build: bool = True):
    """(clips, 15, dim) float16, memory-mapped, and the encoder's full name; computed and
    cached on first use."""
    encoder = make_image_encoder(image_name)
    folder = _folder(ds, encoder.name)
    if not _complete(folder, ds, {"frames.npy": len(ds)}):
        if not build:
            raise ExtlearnError(f"{ds.path}: no frame features for {encoder.name}, or damaged ones "
                                f"(run `extlearn align features --data {ds.path}`: it builds them again)")
        _build_frames(ds, image_name, encoder, folder, workers)
    return _read(folder, "frames.npy", len(ds)), encoder.name


def _build_frames(ds, image_name, encoder, folder: Path, workers):
    if (folder / "meta.json").exists():  # features of an older build of this folder
        shutil.rmtree(folder)
    folder.mkdir(parents=True, exist_ok=True)
    n, T = len(ds), len(FRAME_INDICES)
    if getattr(encoder, "reads_ram", False):  # the RAM oracle: straight from the trace, no emulator

        # Screen i is the one after action i: the RAM row after it is i + 1.
        rams = np.asarray(ds.ram_trace)
        now = rams[:, [i + 1 for i in FRAME_INDICES]].reshape(n * T, -1)
        later = rams[:, [i + 1 + MOTION_GAP for i in FRAME_INDICES]].reshape(n * T, -1)
        np.save(folder / "frames.npy", encoder.encode_ram(now, later).reshape(n, T, -1).astype(np.float16))
        _write_meta(folder, ds, encoder.name, n)
        return
    path, done_path = folder / "frames.npy", folder / "done.npy"
    feats = done = None
    # a killed build's arrays go on, checked first (a link is refused, never written through)
    if all(regular_file(f, MAX_NPY_BYTES, _WHAT) is not None for f in (path, done_path)):
        try:
            feats = read_npy(path, _WHAT, np.float16, (n, T, encoder.dim), mmap_mode="r+")
            done = read_npy(done_path, _WHAT, np.bool_, (n,))
        except ExtlearnError:  # damaged: the build starts again
            feats = done = None
    if feats is None:
        feats = np.lib.format.open_memmap(path, mode="w+", dtype=np.float16, shape=(n, T, encoder.dim))
        done = np.zeros(n, dtype=bool)
    todo = np.nonzero(~done)[0].tolist()
    chunks = [todo[i : i + CHUNK] for i in range(0, len(todo), CHUNK)]
    workers = workers or max(1, min(os.cpu_count() or 1, 8))
    ctx = mp.get_context("spawn")
    with (tqdm(total=n, initial=n - len(todo), desc=f"encode frames ({workers} proc)", unit="clip",
               disable=None) as bar,
          ctx.Pool(workers, _init_worker, (image_name, np.asarray(ds.start_ram), np.asarray(ds.actions))) as pool):
        for k, (rows, f) in enumerate(pool.imap_unordered(_encode_chunk, chunks)):
            feats[rows] = f
            done[rows] = True
            bar.update(len(rows))
            if k % 20 == 0:
                feats.flush()
                np.save(done_path, done)
    feats.flush()
    del feats
    np.save(done_path, done)
    _write_meta(folder, ds, encoder.name, n)
    done_path.unlink()


def text_features(ds: Dataset, text_name: str = "minilm", max_tokens: int = 32, build: bool = True):
    """(tokens, mask, pooled) for every description, memory-mapped, and the encoder's full
    name; cached on first use."""
    encoder = make_text_encoder(text_name, max_tokens)
    return _text_cache(ds, encoder, _folder(ds, encoder.name), ds.desc_text, build, max_tokens), encoder.name


def more_text_features(ds: Dataset, texts: list[str], kind: str, text_name: str = "minilm", max_tokens: int = 32):
    """(tokens, mask, pooled) for ``texts`` that are not the data set's descriptions (``kind``
    names them: the reordered negatives), cached under ``features/<encoder>/<kind>/`` and keyed by
    the texts' digest, so other texts are encoded again rather than read wrongly."""
    encoder = make_text_encoder(text_name, max_tokens)
    digest = hashlib.sha256(b"".join(t.encode("utf-8") + b"\0" for t in texts)).hexdigest()[:16]
    return _text_cache(ds, encoder, _folder(ds, encoder.name) / kind, texts, True, max_tokens, digest)


def _text_cache(ds: Dataset, encoder, folder: Path, texts: list[str], build: bool, max_tokens: int,
                digest: str | None = None):
    rows = len(texts)
    complete = _complete(folder, ds, {"tokens.npy": rows, "mask.npy": rows, "pooled.npy": rows})
    if complete and digest is not None:
        complete = json.loads((folder / "meta.json").read_text()).get("texts") == digest
    if not complete:
        if not build:
            raise ExtlearnError(f"{ds.path}: no text features for {encoder.name}, or damaged ones (run `extlearn align "
                                f"features --data {ds.path}`: it builds them again)")
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        tok = np.lib.format.open_memmap(folder / "tokens.npy", mode="w+", dtype=np.float16,
                                        shape=(len(texts), max_tokens, encoder.dim))
        mask = np.zeros((len(texts), max_tokens), dtype=bool)
        pooled = np.zeros((len(texts), encoder.dim), dtype=np.float16)
        step = 512
        for s in tqdm(range(0, len(texts), step), desc="encode text", unit="batch", disable=None):
            t, m, p = encoder.encode(texts[s : s + step])
            tok[s : s + len(t)], mask[s : s + len(t)], pooled[s : s + len(t)] = t, m, p
        tok.flush()
        del tok
        np.save(folder / "mask.npy", mask)
        np.save(folder / "pooled.npy", pooled)
        _write_meta(folder, ds, encoder.name, len(texts), digest)
    return (_read(folder, "tokens.npy", rows), _read(folder, "mask.npy", rows, None),
            _read(folder, "pooled.npy", rows, None))
