"""A PPO run's records: what a run folder holds, how a pack stores a finished run, and the readers
that take either (every figure, curve and re-run reads a run through these). Loads no torch, SB3 or
Gymnasium: a grid's statistics and report read runs without them.

Run folder (training, :mod:`extlearn.rl.train`, writes it; ``tb/`` and ``checkpoint/`` are
training's own)::

    config.json         the run's arguments, ``{"version", "identity", "args"}`` (a different run in
                        the same folder is refused)
    episodes.jsonl      one line per finished training episode: step (global step at its end),
                        success, length, env_return, language_return, lethal_touches (goal
                        touches by a player already falling to his death: no success); a
                        fork run's also goal (the task whose goal was reached, or null)
    result.json         written last: totals, AUC, final-policy evaluation; a finished run

A run's id is its identity's (``extlearn.rl.args.identity_run_id``): a record found under a run's
name is checked to be that run (:func:`check_run_name`).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import fields
from itertools import accumulate, pairwise
from pathlib import Path

from extlearn.common.archive import member_names, read_member
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import (
    MAX_JSON_BYTES,
    MAX_RECORDS_BYTES,
    check_record,
    parse_json,
    read_bounded,
    read_json,
    regular_file,
)
from extlearn.kinds import KINDS
from extlearn.rl.args import TrainArgs, identity_run_id, legacy_settings

RESULT_VERSION = 1

# A packed run (``extlearn experiments pack``) is one member of its pack's ``runs.zip``,
# ``<id>.json``: its result.json with the run's ``args`` and its episode records (``records``: one
# list per field) folded in. One archive per pack, not a file per run: the results budget
# (tests/test_repository.py) counts 4 KiB disk blocks, and most runs are smaller than one. Every
# reader below takes the run's folder path (``runs/<id>``) and reads the packed run where there is
# no folder. Packs of 2026-12-17 to 2026-12-21 keep each run as one file, ``runs/<id>.json.gz``
# (the same JSON, gzipped); they are still read, and rewritten as an archive when packed again.
PACK_ARCHIVE = "runs.zip"
PACKED_SUFFIX = ".json.gz"
RUN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")  # a run id's letters; not ".." nor a path


def packed_path(folder: Path) -> Path:
    """Where a pack of 2026-12-17 to 2026-12-21 keeps the run of ``runs/<id>``: one file."""
    folder = Path(folder)
    if folder.name in ("", ".."):  # `--out .` (no name) or `..` (a name, but not the folder's own)
        folder = Path(os.path.abspath(folder))
    return folder.with_name(folder.name + PACKED_SUFFIX)


def archive_path(folder: Path) -> Path:
    """The archive that holds the packed run of ``runs/<id>``: ``runs.zip`` beside ``runs/``."""
    # absolute first: a one-part relative folder ("run") has "." for a parent, which has no name;
    # abspath, not Path.absolute: "..", as a folder, is its parent's own ("/a/b/.." is "/a")
    return Path(os.path.abspath(folder)).parent.parent / PACK_ARCHIVE


def member_name(folder: Path) -> str:
    return Path(folder).name + ".json"


def packed_names(grid_dir: Path) -> list[str]:
    """The run ids a grid folder or pack holds packed, in its archive or (older) as files."""
    grid_dir = Path(grid_dir)
    members = member_names(grid_dir / PACK_ARCHIVE, "a pack's runs")
    bad = next((m for m in members if not (m.endswith(".json") and RUN_NAME.fullmatch(m[:-5]))), None)
    if bad is not None:  # a name is a run id, never a path (runs/<id> is where it is read as)
        raise ExtlearnError(f"{grid_dir / PACK_ARCHIVE}: member {bad!r:.80}: expected a run id, <id>.json "
                            "(a damaged or foreign archive)")
    names = [m[:-5] for m in members]
    # a damaged one too (a link, a folder): refused when it is read
    return names + [p.name[:-len(PACKED_SUFFIX)] for p in (grid_dir / "runs").glob(f"*{PACKED_SUFFIX}")]


def has_result(folder: Path) -> bool:
    """Whether the run folder holds its result.json; one there that is not a regular file (a link
    to /dev/zero, a FIFO, a folder) is refused, never taken for an unfinished run and replaced."""
    return regular_file(Path(folder) / "result.json", MAX_JSON_BYTES, "a PPO run's result") is not None


def is_finished(folder: Path) -> bool:
    """A run folder with its result.json, or a packed run."""
    folder = Path(folder)
    return (has_result(folder) or packed_path(folder).is_file()
            or member_name(folder) in member_names(archive_path(folder), "a pack's runs"))


def _packed_bytes(folder: Path) -> tuple[bytes, str] | None:
    """The packed run stored for ``folder`` as JSON bytes, and where it is (for messages); None
    where the folder holds a result.json, or nothing is packed for it."""
    folder = Path(folder)
    if (folder / "result.json").is_file():
        return None
    old = packed_path(folder)
    if old.exists() or old.is_symlink():
        return read_bounded(old, MAX_RECORDS_BYTES, "a packed run"), str(old)
    archive = archive_path(folder)
    data = read_member(archive, member_name(folder), MAX_RECORDS_BYTES, "a pack's runs")
    return None if data is None else (data, f"{archive}: {member_name(folder)}")


def packed_where(folder: Path) -> str | None:
    """Where the packed run of ``folder`` is, as messages name it (None: not packed)."""
    found = _packed_bytes(folder)
    return None if found is None else found[1]


def _read_packed(folder: Path) -> tuple[dict, str] | None:
    """The packed run stored for ``folder`` and where it is (None where the folder holds a
    result.json, or no packed run is there)."""
    found = _packed_bytes(folder)
    if found is None:
        return None
    data, path = found
    run = check_record(parse_json(data, path, "a packed run"), path, version="int", identity="dict", args="dict",
                       records="dict")
    cols = run["records"]
    if not all(isinstance(v, list) for v in cols.values()) or len({len(v) for v in cols.values()}) > 1:
        raise ExtlearnError(f"{path}: records: expected one list per field, all of one length (a damaged file)")
    deltas = run.pop("deltas", [])  # packs of before 2026-12-21 store every field as it is
    if not isinstance(deltas, list) or not all(isinstance(k, str) and k in cols for k in deltas):
        raise ExtlearnError(f"{path}: deltas: expected a list of fields of its records (a damaged file)")
    for key in deltas:
        bad = next((n for n, d in enumerate(cols[key], 1) if type(d) is not int), None)
        if bad is not None:
            raise ExtlearnError(f"{path}: episode {bad}: {key} = {cols[key][bad - 1]!r:.60}: expected a whole number "
                                "(stored as the difference from the episode before; a damaged file)")
        cols[key] = list(accumulate(cols[key]))
    check_run_name(run["identity"], Path(folder).name, path)  # a member named for one run holds that run
    return run, path


def check_run_name(identity: dict, name: str, where) -> None:
    """A record found under ``name`` (a pack's member ``<name>.json``, a folder ``runs/<name>``) is
    that run: its identity gives the same id (``extlearn.rl.args.identity_run_id``; every run
    packed under results/ does). One named for another task, kind or seed would be counted there."""
    ident = check_record(identity, f"{where}: identity", task="int", reward="str", seed="int")
    if ident["reward"] not in KINDS:
        raise ExtlearnError(f"{where}: identity reward {ident['reward']!r}: expected one of {', '.join(KINDS)}")
    try:
        want = identity_run_id(ident)
    except (TypeError, ValueError):  # a field of the id of another type (instruction_task "x")
        raise ExtlearnError(f"{where}: identity: not a run's identity (a damaged or foreign record)") from None
    if want != name:
        raise ExtlearnError(f"{where}: its record is run {want!r:.120}, not {name!r:.80} (stored under another run's "
                            "name: a damaged or edited pack)")


def read_result(path: Path) -> dict:
    """A finished run's result.json (or a packed run's result, ``runs/<id>/result.json`` naming it),
    every figure a report reads checked (a file changed by hand is one line naming it, not a
    KeyError in a plot). A packed run's ``args`` and episodes are left out: they are its config
    (``read_config``) and records (``read_episodes``), not its result."""
    path = Path(path)
    packed = _read_packed(path.parent) if path.name == "result.json" else None
    if packed is not None:
        r, path = packed
        r.pop("records")
    else:
        r = read_json(path, "a PPO run's result")
    r = check_record(r, path, version="int", identity="dict", steps="int", episodes="int", successes="int",
                     auc="number")
    r.pop("args", None)
    if r["version"] != RESULT_VERSION:
        raise ExtlearnError(f"{path}: version {r['version']!r}; this extlearn reads version {RESULT_VERSION} "
                            "(written by another extlearn?)")
    if r.get("eval") is not None or r.get("final_successes") is not None:  # null: a run without a final evaluation
        check_record(r, path, final_successes="int", eval="dict")
    ident = check_record(r["identity"], f"{path}: identity", task="int", reward="str", seed="int")
    if ident["reward"] not in KINDS:
        raise ExtlearnError(f"{path}: identity reward {ident['reward']!r}: expected one of {', '.join(KINDS)}")
    for key in ("steps", "episodes", "successes", "auc", "final_successes"):
        if r.get(key) is not None and r[key] < 0:
            raise ExtlearnError(f"{path}: {key} = {r[key]!r}: expected a non-negative figure")
    return r


def read_config(folder: Path) -> dict:
    """A run's stored arguments, ``{"version", "identity", "args"}``: its config.json, or in a pack
    the ``args`` its result carries beside the same identity."""
    folder = Path(folder)
    packed = _read_packed(folder)
    if packed is not None:
        run = packed[0]
        return {"version": run["version"], "identity": run["identity"], "args": run["args"]}
    if (folder / "config.json").is_file() or not (folder / "result.json").is_file():
        path = folder / "config.json"
        return check_record(read_json(path, "a PPO run's config"), path, version="int", identity="dict", args="dict")
    path = folder / "result.json"  # a pack of before 2026-12-17: result.json (with args) and episodes.jsonl.gz
    r = check_record(read_json(path, "a PPO run's result"), path, version="int", identity="dict")
    if not isinstance(r.get("args"), dict):
        raise ExtlearnError(f"{path}: no config.json beside it, and no 'args' in it (expected a run folder or a "
                            "packed run)")
    return {"version": r["version"], "identity": r["identity"], "args": r["args"]}


def packed_run(folder: Path) -> bytes:
    """A finished run as a pack stores it (JSON, compressed by the archive): its result with the
    run's ``args`` (the identity is the same in config and result, so stored once) and its episode
    records as ``records``, one list per field, the fields named in ``deltas`` (``step``) as the
    difference from the episode before; the same run gives the same bytes."""
    folder = Path(folder)
    result = read_result(folder / "result.json")  # checked; packed figures come back the same
    config = read_config(folder)
    if (config["version"], config["identity"]) != (result["version"], result["identity"]):
        raise ExtlearnError(f"{folder}: its config and result name different runs (a damaged or edited record)")
    packed = _read_packed(folder)  # a packed run's name is checked as it is read
    if packed is None:
        check_run_name(result["identity"], folder.name, folder / "result.json")
    raw = packed[0] if packed is not None else read_json(folder / "result.json", "a PPO run's result")
    eps = finished_episodes(folder, result)
    fields_ = list(dict.fromkeys(k for e in eps for k in e))
    if any(set(e) != set(fields_) for e in eps):
        raise ExtlearnError(f"{folder}: episode records with different fields (a damaged or foreign file)")
    body = {k: v for k, v in raw.items() if k not in ("args", "deltas", "records")}
    records = {k: [e[k] for e in eps] for k in fields_}
    # The step at each episode's end climbs through the run; as differences it compresses far better
    # (the 330 runs committed by 2026-12-20: 3,360 KiB of disk blocks before, 2,760 after).
    deltas = ["step"] if "step" in records else []  # a run that ended no episode has no fields
    for key in deltas:
        records[key] = [b - a for a, b in pairwise([0, *records[key]])]
    body.update(args=config["args"], deltas=deltas, records=records)
    return json.dumps(body, separators=(",", ":")).encode()


def finished_episodes(folder: Path, result: dict) -> list[dict]:
    """A finished run's episode records, as many as its result counts (a file cut short, emptied
    or swapped would otherwise give curves of another length without a word)."""
    folder = Path(folder)
    eps = read_episodes(folder / "episodes.jsonl")
    if len(eps) != result["episodes"]:
        where = next((p for p in (folder / "episodes.jsonl", folder / "episodes.jsonl.gz") if p.exists()),
                     packed_where(folder) or folder / "episodes.jsonl")
        raise ExtlearnError(f"{where}: {len(eps)} episode records, but result.json counts "
                            f"{result['episodes']} (a damaged or foreign file)")
    return eps


def read_episodes(path: Path, limit: int | None = None) -> list[dict]:
    """A run's episode records: ``episodes.jsonl`` (or ``episodes.jsonl.gz`` beside it, an older
    pack), or a packed run's (``runs/<id>/episodes.jsonl`` naming them)."""
    path = Path(path)
    packed = path.with_name(path.name + ".gz")
    if not path.exists() and not path.is_symlink():
        if not packed.exists() and not packed.is_symlink():
            packed = _read_packed(path.parent)
            if packed is None:
                return []
            cols, where = packed[0]["records"], packed[1]
            out = [dict(zip(cols, row, strict=True)) for row in zip(*cols.values(), strict=True)]
            for n, rec in enumerate(out, 1):
                check_record(rec, f"{where}: episode {n}", step="int", success="bool")
            return out if limit is None else out[:limit]
        path = packed
    try:
        text = read_bounded(path, MAX_RECORDS_BYTES, "episode records").decode("utf-8")
    except UnicodeDecodeError as e:
        raise ExtlearnError(f"{path}: unreadable episode records ({e})") from None
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                rec = json.loads(line)
            except (ValueError, RecursionError):  # a line cut by a kill: everything before it is intact
                break
            if not isinstance(rec, dict):
                raise ExtlearnError(f"{path}:{n}: not an episode record")
            check_record(rec, f"{path}:{n}", step="int", success="bool")
            out.append(rec)
    return out if limit is None else out[:limit]


def args_from_dict(d: dict) -> TrainArgs:
    d = legacy_settings(d, "run arguments")
    known = {f.name for f in fields(TrainArgs)}
    unknown = set(d) - known
    if unknown:
        raise ExtlearnError(f"unknown run argument(s): {', '.join(sorted(unknown))}")
    return TrainArgs(**d)
