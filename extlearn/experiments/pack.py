"""A grid's results in a form to commit: what the report needs and nothing else.

``pack_grid(GRID, OUT)`` writes ``OUT/grid.json`` and ``OUT/runs.zip``, one member
``<id>.json`` per finished run: its result.json with its arguments (config.json's ``args``) and
its episode records folded in (``extlearn.rl.records.packed_run``), no checkpoints, no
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
from extlearn.common.fileio import atomic_write_text
from extlearn.experiments.report import write_report
from extlearn.experiments.stats import SHARED, load_runs, read_grid_record, run_folders
from extlearn.rl.records import PACK_ARCHIVE, PACKED_SUFFIX, finished_episodes, is_finished, packed_run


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
    # the same grid is the same hash, as the runner has it: a record written by a later version
    # names settings added since at their defaults (which leave the hash alone), and replaces it
    if (out / "grid.json").is_file():
        held, packing = read_grid_record(out / "grid.json"), read_grid_record(grid_dir / "grid.json")
        if held["digest"] != packing["digest"]:
            raise ExtlearnError(f"{out}: holds another grid's pack ({held['spec']['name']!r}, hash "
                                f"{held['digest']}; this grid's is {packing['digest']}); choose another folder")

    _check_share(grid_dir, out, share)
    # a shared pack may itself share runs this pack holds (two grids, each with the other's
    # baseline): those are ours, not a twin elsewhere, or they would be shared with themselves
    here = out.resolve()
    theirs = [{n: f for n, f in run_folders(p).items() if f.parents[1].resolve() != here} for p in share]
    for run in load_runs(grid_dir)[1]:  # every record checked before anything is written
        finished_episodes(run["folder"], run)
        packed_run(run["folder"])
    skipped = sum(1 for run in (grid_dir / "runs").glob("*") if run.is_dir() and not is_finished(run))
    ours = run_folders(grid_dir)  # a pack's own shared runs included
    try:  # what OUT holds and the grid does not stays in it
        before = {n: f for n, f in run_folders(out).items() if n not in ours} if (out / "grid.json").is_file() else {}
        members = {f"{name}.json": packed_run(f) for name, f in before.items() if f.parents[1] == out}
    except ExtlearnError as e:
        raise ExtlearnError(f"{e} (in {out}, which keeps its runs when packed again: delete it to pack afresh)",
                            setting="out") from None
    shared = {name: _relative(f, out) for name, f in before.items() if f.parents[1] != out}
    old_shared = _shared_runs(out)
    packed = 0
    for name, run in ours.items():
        twin = next((f[name] for f in theirs if name in f and _same_run(run, f[name])), None)
        packed += 1
        if twin is not None:
            shared[name] = _relative(twin, out)
        else:
            members[f"{name}.json"] = packed_run(run)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(grid_dir / "grid.json", out / "grid.json")
    # shared.json names both the old and the new shared runs while the archive is replaced (a run
    # a pack holds itself is read there first), so a pack cut short anywhere still reads every run
    if shared or old_shared:
        _write_shared(out, {**old_shared, **shared})
    write_archive(out / PACK_ARCHIVE, members)
    if shared:
        _write_shared(out, shared)
    else:
        (out / SHARED).unlink(missing_ok=True)
    _drop_older_layout(out)
    write_report(out)
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    return {"packed": packed, "unfinished": skipped, "bytes": size}


def _check_share(grid_dir: Path, out: Path, share: tuple) -> None:
    for p in share:
        if Path(p).resolve() == grid_dir.resolve() or grid_dir.resolve() in Path(p).resolve().parents:
            # a pack of 0 runs pointing back into the grid: deleting the grid, the usual next step, loses them
            raise ExtlearnError(f"{p}: is the grid being packed, or inside it ({grid_dir}); --share takes another, "
                                "committed pack", setting="share")
        if not (Path(p) / "grid.json").is_file():
            raise ExtlearnError(f"{p}: not a pack (no grid.json); --share takes a committed pack", setting="share")
        if Path(p).resolve() == out.resolve():  # its runs would be listed as shared with themselves
            raise ExtlearnError(f"{p}: is the pack being written (--out); --share takes another pack", setting="share")


def _same_run(run: Path, twin: Path) -> bool:
    """The same result and episode records (``run`` as a grid holds it, ``twin`` as a pack does)."""
    return packed_run(run) == packed_run(twin)


def _shared_runs(out: Path) -> dict[str, str]:
    f = out / SHARED
    return json.loads(f.read_text())["runs"] if f.is_file() else {}  # checked by run_folders(out) above


def _write_shared(out: Path, runs: dict[str, str]) -> None:
    atomic_write_text(out / SHARED, json.dumps({"runs": runs}, indent=1, sort_keys=True) + "\n")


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
