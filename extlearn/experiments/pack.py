"""A grid's results in a form to commit: what the report needs and nothing else.

``pack_grid(GRID, OUT)`` writes ``OUT/grid.json`` and, for every finished run,
``OUT/runs/<id>/{config.json, result.json, episodes.jsonl.gz}`` (no checkpoints, no
TensorBoard logs; the gzip streams carry no time stamp, so packing twice gives the same
bytes), then the report (``summary.json``, figures, ``report.html``) from the packed copy.
``extlearn experiments report OUT`` recomputes every figure from it alone, and a pack is a
grid folder: copied back (``cp -r OUT GRID``), ``extlearn experiments run SPEC --out GRID``
runs only what it lacks (its finished runs are done), so a grid can go on in a later session
on another machine.
"""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

from extlearn.common.errors import ExtlearnError
from extlearn.rl.train import finished_episodes


def pack_grid(grid_dir: str | Path, out: str | Path) -> dict:
    grid_dir, out = Path(grid_dir), Path(out)
    if not (grid_dir / "grid.json").is_file():
        raise ExtlearnError(f"{grid_dir}: not a grid folder (no grid.json)")
    if out.resolve() == grid_dir.resolve() or grid_dir.resolve() in out.resolve().parents:
        raise ExtlearnError(f"{out}: inside the grid it packs ({grid_dir}); pack into a folder outside it", setting="out")
    if out.exists() and any(out.iterdir()) and not (out / "grid.json").is_file():
        raise ExtlearnError(f"{out}: a folder that is not a packed grid; choose another")
    if (out / "grid.json").is_file() and (out / "grid.json").read_bytes() != (grid_dir / "grid.json").read_bytes():
        raise ExtlearnError(f"{out}: holds another grid's pack; choose another folder")
    from extlearn.experiments.stats import load_runs

    for run in load_runs(grid_dir)[1]:  # every record checked before anything is written
        finished_episodes(run["folder"], run)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(grid_dir / "grid.json", out / "grid.json")
    packed = skipped = 0
    for run in sorted((grid_dir / "runs").glob("*")):
        if not (run / "result.json").is_file():
            skipped += 1
            continue
        dest = out / "runs" / run.name
        dest.mkdir(exist_ok=True)
        for name in ("config.json", "result.json"):
            shutil.copyfile(run / name, dest / name)
        episodes = run / "episodes.jsonl"
        if episodes.is_file():
            (dest / "episodes.jsonl.gz").write_bytes(gzip.compress(episodes.read_bytes(), compresslevel=9, mtime=0))
        elif (run / "episodes.jsonl.gz").is_file():  # a run restored from an earlier pack
            shutil.copyfile(run / "episodes.jsonl.gz", dest / "episodes.jsonl.gz")
        else:
            raise ExtlearnError(f"{run}: a finished run without its episode records (episodes.jsonl)")
        packed += 1
    from extlearn.experiments.report import write_report

    write_report(out)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"packed": packed, "unfinished": skipped, "bytes": size}
