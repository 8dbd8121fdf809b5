"""A grid's results in a form to commit: what the report needs and nothing else.

``pack_grid(GRID, OUT)`` writes ``OUT/grid.json`` and, for every finished run, one file
``OUT/runs/<id>.json.gz``: its result.json with its arguments (config.json's ``args``) and its
episode records folded in (``extlearn.rl.train.packed_run``; one small file costs a whole disk
block), no checkpoints, no TensorBoard logs; the gzip streams carry no time stamp, so packing
twice gives the same bytes. A pack written before 2026-12-17 (``runs/<id>/{result.json,
episodes.jsonl.gz}``) is read as it is and rewritten in this form when packed again. Then
the report (``summary.json``, figures, ``report.html``) from the packed copy.
``extlearn experiments report OUT`` recomputes every figure from it alone, and a pack is a
grid folder: copied back (``cp -r OUT GRID``), ``extlearn experiments run SPEC --out GRID``
runs only what it lacks (its finished runs are done), so a grid can go on in a later session
on another machine.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import atomic_path
from extlearn.rl.train import finished_episodes, is_finished, packed_path, packed_run


def pack_grid(grid_dir: str | Path, out: str | Path, share: tuple = ()) -> dict:
    """``share``: committed packs whose runs this grid copied (``--reuse``); a run found there with
    the same result and records is listed in ``OUT/shared.json`` instead of stored twice."""
    grid_dir, out = Path(grid_dir), Path(out)
    if not (grid_dir / "grid.json").is_file():
        raise ExtlearnError(f"{grid_dir}: not a grid folder (no grid.json)")
    if out.resolve() == grid_dir.resolve() or grid_dir.resolve() in out.resolve().parents:
        raise ExtlearnError(f"{out}: inside the grid it packs ({grid_dir}); pack into a folder outside it",
                            setting="out")
    if out.exists() and any(out.iterdir()) and not (out / "grid.json").is_file():
        raise ExtlearnError(f"{out}: a folder that is not a packed grid; choose another")
    if (out / "grid.json").is_file() and (out / "grid.json").read_bytes() != (grid_dir / "grid.json").read_bytes():
        raise ExtlearnError(f"{out}: holds another grid's pack; choose another folder")

    from extlearn.experiments.stats import SHARED, load_runs, run_folders

    for p in share:
        if not (Path(p) / "grid.json").is_file():
            raise ExtlearnError(f"{p}: not a pack (no grid.json); --share takes a committed pack", setting="share")
    theirs = [run_folders(p) for p in share]
    for run in load_runs(grid_dir)[1]:  # every record checked before anything is written
        finished_episodes(run["folder"], run)
        packed_run(run["folder"])
    (out / "runs").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(grid_dir / "grid.json", out / "grid.json")
    skipped = sum(1 for run in (grid_dir / "runs").glob("*") if run.is_dir() and not is_finished(run))
    packed, shared = 0, {}
    for name, run in run_folders(grid_dir).items():  # a pack's own shared runs included
        twin = next((f[name] for f in theirs if name in f and _same_run(run, f[name])), None)
        if twin is not None:  # the pack's folder, relative to this pack's
            shared[name] = os.path.relpath(twin.parent.parent.resolve(), out.resolve())
            packed += 1
            continue
        data = packed_run(run)
        dest = out / "runs" / name
        if dest.is_dir():  # this run as a pack of before 2026-12-17 kept it (packed again into the same OUT)
            shutil.rmtree(dest)
        with atomic_path(packed_path(dest)) as tmp:
            tmp.write_bytes(data)
        packed += 1
    if shared:
        (out / SHARED).write_text(json.dumps({"runs": shared}, indent=1, sort_keys=True) + "\n")
    from extlearn.experiments.report import write_report

    write_report(out)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"packed": packed, "unfinished": skipped, "bytes": size}


def _same_run(run: Path, twin: Path) -> bool:
    """The same result and episode records (``run`` as a grid holds it, ``twin`` as a pack does)."""
    return packed_run(run) == packed_run(twin)
