"""A grid's results in a form to commit: what the report needs and nothing else.

``pack_grid(GRID, OUT)`` writes ``OUT/grid.json`` and ``OUT/runs.zip``, one member
``<id>.json`` per finished run: its result.json with its arguments (config.json's ``args``) and
its episode records folded in (``extlearn.rl.train.packed_run``), no checkpoints, no
TensorBoard logs. One archive, not a file per run: most runs are smaller than a disk block
(``extlearn.common.archive``). Packing twice gives the same bytes. Runs OUT already holds stay
in it; a pack of an older layout (``runs/<id>.json.gz``, or ``runs/<id>/{result.json,
episodes.jsonl.gz}``) is read as it is and rewritten in this form when packed again. Then the
report (``summary.json``, figures, ``report.html``) from the packed copy.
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

from extlearn.common.archive import write_archive
from extlearn.common.errors import ExtlearnError
from extlearn.rl.train import PACK_ARCHIVE, PACKED_SUFFIX, finished_episodes, is_finished, packed_run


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
    skipped = sum(1 for run in (grid_dir / "runs").glob("*") if run.is_dir() and not is_finished(run))
    before = run_folders(out) if (out / "grid.json").is_file() else {}  # what OUT holds stays in it
    members = {f"{name}.json": packed_run(f) for name, f in before.items() if f.parents[1] == out}
    shared = {name: _relative(f, out) for name, f in before.items() if f.parents[1] != out}
    packed = 0
    for name, run in run_folders(grid_dir).items():  # a pack's own shared runs included
        twin = next((f[name] for f in theirs if name in f and _same_run(run, f[name])), None)
        packed += 1
        if twin is not None:
            shared[name] = _relative(twin, out)
            members.pop(f"{name}.json", None)
        else:
            members[f"{name}.json"] = packed_run(run)
            shared.pop(name, None)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(grid_dir / "grid.json", out / "grid.json")
    if shared:  # first: each run it names is whole in its other pack already
        (out / SHARED).write_text(json.dumps({"runs": shared}, indent=1, sort_keys=True) + "\n")
    write_archive(out / PACK_ARCHIVE, members)
    if not shared:
        (out / SHARED).unlink(missing_ok=True)
    _drop_older_layout(out)
    from extlearn.experiments.report import write_report

    write_report(out)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"packed": packed, "unfinished": skipped, "bytes": size}


def _same_run(run: Path, twin: Path) -> bool:
    """The same result and episode records (``run`` as a grid holds it, ``twin`` as a pack does)."""
    return packed_run(run) == packed_run(twin)


def _relative(run: Path, out: Path) -> str:
    """The pack that holds ``run`` (``PACK/runs/<id>``), as shared.json names it: relative to OUT."""
    return os.path.relpath(run.parent.parent.resolve(), out.resolve())


def _drop_older_layout(out: Path) -> None:
    """A pack's runs as files (``runs/<id>.json.gz``, ``runs/<id>/``), now that its archive holds
    them: only what that layout wrote is removed, then ``runs/`` if it is left empty."""
    runs = out / "runs"
    if not runs.is_dir():
        return
    for p in runs.iterdir():
        if p.name.endswith(PACKED_SUFFIX) and p.is_file():
            p.unlink()
        elif p.is_dir() and {c.name for c in p.iterdir()} <= {"result.json", "episodes.jsonl.gz"}:
            shutil.rmtree(p)
    if not any(runs.iterdir()):
        runs.rmdir()
