"""Re-run one finished run of a grid or pack from its own record, and compare.

``rerun(GRID, RUN_ID, OUT)`` trains the run again from its stored arguments (``read_config``) into a new
folder (the same seed, the same arguments; only where it is written, and where the task
files and the reward model are found, may change: the run's identity — which names the reward
model by content — must come out the same), then compares the new ``result.json`` and episode
records with the stored ones. Wall time and steps/s are not compared: they measure the machine.

This is the check behind "a re-run of any one run with its seed reproduces its result.json":
PPO, the emulator and the reward model are deterministic for the same code on one torch
thread, so any other difference means the code (or a library) changed since the run was made.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from extlearn.common.errors import ExtlearnError
from extlearn.experiments.stats import run_folders
from extlearn.rl.records import (
    RUN_NAME,
    args_from_dict,
    check_run_name,
    is_finished,
    read_config,
    read_episodes,
    read_result,
)

MACHINE_FIELDS = ("train_wall_s", "sps")  # how fast, not what happened


def _differences(old: dict, new: dict, prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(old) | set(new)):
        if not prefix and key in MACHINE_FIELDS:
            continue
        a, b = old.get(key), new.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} stored, {b!r} now")
    return out


def rerun(grid_dir: str | Path, run: str, out: str | Path, learn_dir: str | None = None,
          align_model: str | None = None, progress: bool = True) -> dict:
    """Train ``run`` of ``grid_dir`` again into ``out``; returns ``{"differences": [...],
    "episodes": n}`` (an empty list: the same run, figure for figure and episode for episode)."""
    from extlearn.rl.train import train

    if not RUN_NAME.fullmatch(run):  # repr: a control character is never written to the terminal as it is
        raise ExtlearnError(f"{run!r:.80}: expected a run id (letters, digits, '_', '.', '-': a folder name "
                            f"under {Path(grid_dir) / 'runs'})", setting="run")
    out, grid = Path(out), Path(grid_dir).resolve()
    if out.resolve() == grid or grid in out.resolve().parents:  # the grid's report would count it twice
        raise ExtlearnError(f"{out}: inside the grid ({grid_dir}); a re-run goes into a folder outside it",
                            setting="out")
    own = Path(grid_dir) / "runs" / run
    if own.is_symlink():  # a link to a run elsewhere is not this grid's run
        raise ExtlearnError(f"{own}: a symbolic link; expected the grid's own run folder (named for its id)",
                            setting="run")
    folder = run_folders(grid_dir).get(run, own)
    if not is_finished(folder):
        raise ExtlearnError(f"{folder}: no finished run there (no result.json); "
                            f"the runs are in {Path(grid_dir) / 'runs'}", setting="run")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ExtlearnError(f"{out}: exists; a re-run goes into a new folder", setting="out")
    stored = read_result(folder / "result.json")
    check_run_name(stored["identity"], run, folder / "result.json")  # a folder named for another run
    config = read_config(folder)
    args = args_from_dict(config["args"])
    args = replace(args, out=str(out), learn_dir=learn_dir or args.learn_dir,
                   align_model=align_model or args.align_model)
    identity = args.identity()
    if identity != stored["identity"]:
        diff = "; ".join(_differences(stored["identity"], identity))
        hint = "; give --align-model the run's own reward model" if "align_model" in diff else ""
        raise ExtlearnError(f"{folder}: this would be another run ({diff}){hint}")
    new = train(args, progress=progress)
    differences = _differences(stored, new)
    old_eps, new_eps = read_episodes(folder / "episodes.jsonl"), read_episodes(out / "episodes.jsonl")
    # a field records gained since (lethal_touches) is not a difference: what was stored is compared
    new_eps = [{k: b[k] for k in a if k in b} if isinstance(a, dict) else b
               for a, b in zip(old_eps, new_eps, strict=False)] + new_eps[len(old_eps):]
    first = next((i for i, (a, b) in enumerate(zip(old_eps, new_eps, strict=False)) if a != b), None)
    if first is not None:
        differences.append(f"episode {first}: {old_eps[first]} stored, {new_eps[first]} now")
    elif len(old_eps) != len(new_eps):
        differences.append(f"episodes: {len(old_eps)} stored, {len(new_eps)} now")
    return {"differences": differences, "episodes": len(new_eps)}
