"""A grid's results in a form to commit: what the report needs and nothing else.

``pack_grid(GRID, OUT)`` writes ``OUT/grid.json`` and, for every finished run,
``OUT/runs/<id>/{result.json, episodes.jsonl.gz}``: result.json with the run's arguments
folded in (its config.json's ``args``; one small file costs a whole disk block), no checkpoints,
no TensorBoard logs; the gzip streams carry no time stamp, so packing twice gives the same
bytes. Then the report (``summary.json``, figures, ``report.html``) from the packed copy.
``extlearn experiments report OUT`` recomputes every figure from it alone, and a pack is a
grid folder: copied back (``cp -r OUT GRID``), ``extlearn experiments run SPEC --out GRID``
runs only what it lacks (its finished runs are done), so a grid can go on in a later session
on another machine.
"""

from __future__ import annotations

import gzip
import json
import os
import shutil
from pathlib import Path

from extlearn.common.errors import ExtlearnError
from extlearn.rl.train import finished_episodes, packed_result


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
        packed_result(run["folder"])
    (out / "runs").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(grid_dir / "grid.json", out / "grid.json")
    skipped = sum(1 for run in (grid_dir / "runs").glob("*") if not (run / "result.json").is_file())
    packed, shared = 0, {}
    for name, run in run_folders(grid_dir).items():  # a pack's own shared runs included
        twin = next((f[name] for f in theirs if name in f and _same_run(run, f[name])), None)
        if twin is not None:  # the pack's folder, relative to this pack's
            shared[name] = os.path.relpath(twin.parent.parent.resolve(), out.resolve())
            packed += 1
            continue
        dest = out / "runs" / name
        dest.mkdir(exist_ok=True)
        (dest / "config.json").unlink(missing_ok=True)  # a pack written before the two files were one
        (dest / "result.json").write_text(packed_result(run))
        episodes = run / "episodes.jsonl"
        if episodes.is_file():
            (dest / "episodes.jsonl.gz").write_bytes(gzip.compress(episodes.read_bytes(), compresslevel=9, mtime=0))
        elif (run / "episodes.jsonl.gz").is_file():  # a run restored from an earlier pack
            shutil.copyfile(run / "episodes.jsonl.gz", dest / "episodes.jsonl.gz")
        else:
            raise ExtlearnError(f"{run}: a finished run without its episode records (episodes.jsonl)")
        packed += 1
    if shared:
        (out / SHARED).write_text(json.dumps({"runs": shared}, indent=1, sort_keys=True) + "\n")
    from extlearn.experiments.report import write_report

    write_report(out)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"packed": packed, "unfinished": skipped, "bytes": size}


def _same_run(run: Path, twin: Path) -> bool:
    """The same result and episode records (``run`` as a grid holds it, ``twin`` as a pack does)."""
    if packed_result(run) != packed_result(twin):
        return False
    mine = (run / "episodes.jsonl").read_bytes() if (run / "episodes.jsonl").is_file() else \
        gzip.decompress((run / "episodes.jsonl.gz").read_bytes())
    return mine == gzip.decompress((twin / "episodes.jsonl.gz").read_bytes())
