"""``extlearn demo``: the whole pipeline, small, on a fresh machine.

1. a data set from the human demo (+ a few exploration clips)     -> OUT/data
2. a LEARN alignment model (and, with ``rebuild``, a small         -> OUT/align/{learn,ext-learn}
   Ext-LEARN one; by default the grid reads the Ext-LEARN model
   that ships with extlearn, extlearn/align/shipped)
3. a small grid: a few tasks x the three reward kinds, short PPO  -> OUT/grid
4. the report (tables, Fig. 3-style curves)                        -> OUT/grid/report.html

Every stage is resumable: run the same command again after an interruption and finished
stages are skipped (the data set, finished alignment runs, finished PPO runs).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from extlearn.common.config import option
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import check_output, claim_folder
from extlearn.data.build import BuildConfig, build
from extlearn.data.demo import load_demo
from extlearn.data.sources import STRIDE
from extlearn.experiments.report import write_report
from extlearn.experiments.runner import run_grid
from extlearn.experiments.spec import load_spec
from extlearn.game.tasks import TASKS, get_task, learn_files, load_instructions, start_ram
from extlearn.recipes import default_recipe
from extlearn.rl.presets import PPO_PRESETS


@dataclass(frozen=True)
class DemoConfig:
    """The demo's sizes (``extlearn demo`` has one option per field)."""

    explore: int = option(300, "exploration clips beside the human ones")
    demo_frames: int | None = option(None, "use only the demo's first N frames (default: all 53k)")
    stride: int = option(STRIDE, "emulator frames between human clip starts")
    rebuild: bool = option(False, "train the Ext-LEARN model from the demo too, instead of reading the one that "
                                  "ships with extlearn")
    epochs: int = option(4, "Ext-LEARN epochs with --rebuild (LEARN gets three times as many)")
    pairs_per_epoch: int = option(20_000, "alignment pairs per epoch")
    tasks: tuple[int, ...] = option((4, 6), "tasks of the PPO grid")
    seeds: tuple[int, ...] = option((0,), "seeds of the PPO grid")
    steps: int = option(20_000, "PPO steps per run")
    preset: str = option("fast", "PPO preset (fast: the verification grids')", choices=tuple(PPO_PRESETS))
    eval_steps: int = option(2_000, "final-policy evaluation steps per run")
    workers: int | None = option(None, "parallel PPO runs (default: all cores)")


def check_demo_config(cfg: DemoConfig) -> DemoConfig:
    """Every size in range, before the first stage (not 15 minutes in)."""
    for name, low in (("explore", 0), ("stride", 1), ("epochs", 1), ("pairs_per_epoch", 1), ("steps", 1),
                      ("eval_steps", 0)):
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 10**9:
            raise ExtlearnError(f"{value!r}: expected an integer in {low}..1,000,000,000", setting=name)
    if cfg.demo_frames is not None and cfg.demo_frames < 200:
        raise ExtlearnError(f"{cfg.demo_frames}: expected at least 200 (two demo segments)", setting="demo_frames")
    if cfg.workers is not None and cfg.workers < 1:
        raise ExtlearnError(f"{cfg.workers}: expected at least 1", setting="workers")
    if not cfg.tasks or any(t not in TASKS for t in cfg.tasks) or len(set(cfg.tasks)) != len(cfg.tasks):
        raise ExtlearnError(f"{list(cfg.tasks)}: expected distinct task ids in 1..{len(TASKS)}", setting="tasks")
    if not cfg.seeds or any(s < 0 for s in cfg.seeds) or len(set(cfg.seeds)) != len(cfg.seeds):
        raise ExtlearnError(f"{list(cfg.seeds)}: expected distinct non-negative seeds", setting="seeds")
    return cfg


_OURS = {"data", "align", "grid", "grid.toml", ".data.lock"}  # what a demo writes (a killed one resumes)


def _stage(log, n: int, text: str):
    log(f"[demo {n}/4] {text}")


def run_demo(demo_path: str | Path, learn_dir: str | Path, out: str | Path, cfg: DemoConfig = DemoConfig(),
             log=print) -> Path:
    from extlearn.align.train import TrainConfig
    from extlearn.align.train import train as train_alignment

    check_demo_config(cfg)

    demo_path, learn_dir, out = Path(demo_path), Path(learn_dir), check_output(out, "out", folder=True)
    if not demo_path.is_file():
        raise ExtlearnError(f"{demo_path}: no such file (the atari-demo MontezumaRevenge.demo)", setting="demo")

    ckpt_dir, instructions = learn_files(learn_dir)
    if not ckpt_dir.is_dir() or not instructions.is_file():
        raise ExtlearnError(f"{learn_dir}: expected LEARN's game_state_ckpts/ and test_lang_data.pkl",
                            setting="learn_dir")

    for task in cfg.tasks:  # what stage 3 reads, checked in the first second
        start_ram(get_task(task), ckpt_dir)
    load_instructions(instructions)
    load_demo(demo_path, cfg.demo_frames)  # the demo's own checks, and --demo-frames against its length
    claim_folder(out, "a demo's", leftovers=_OURS)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    data = out / "data"
    _stage(log, 1, f"data set -> {data}")
    if not (data / "dataset.json").is_file():
        build(demo_path, data, BuildConfig(explore=cfg.explore, explore_train=0, demo_frames=cfg.demo_frames,
                                           stride=cfg.stride), log=log)
    recipe = default_recipe("ext-learn")
    runs = {} if cfg.rebuild else {"ext-learn": recipe.model[0]}
    for kind, epochs in (("ext-learn", cfg.epochs), ("learn", 3 * cfg.epochs)):
        if kind in runs:
            _stage(log, 2, f"{kind} alignment model: recipe {recipe.name}'s, which ships with extlearn ({runs[kind]})")
            continue
        runs[kind] = out / "align" / kind
        _stage(log, 2, f"{kind} alignment model -> {runs[kind]} (frame features are computed once and cached)")
        state = train_alignment(data, runs[kind], TrainConfig(model=kind, epochs=epochs,
                                                              pairs_per_epoch=cfg.pairs_per_epoch,
                                                              eval_pairs=min(10_000, cfg.pairs_per_epoch)), log=log)
        log(f"  best select-room pair accuracy (same-room negatives) {state['best_select_accuracy']:.3f}")
    spec_path = out / "grid.toml"
    spec_path.write_text("\n".join([
        'name = "demo"',
        f"tasks = {list(cfg.tasks)}",
        'rewards = ["none", "learn", "ext-learn"]',
        "instructions = [1]",
        f"seeds = {list(cfg.seeds)}",
        f"steps = {cfg.steps}",
        f'preset = "{cfg.preset}"',
        f"eval_steps = {cfg.eval_steps}",
        f"learn_dir = {json.dumps(str(learn_dir.resolve()))}",
        f'recipe = "{recipe.name}"',  # its form, lambda and smoothing for every kind that shapes
        "[align_models]",
        f"learn = {json.dumps(str(runs['learn'].resolve()))}",
        *([f"ext-learn = {json.dumps(str(runs['ext-learn'].resolve()))}"] if cfg.rebuild else []),
    ]) + "\n")
    spec = load_spec(spec_path)
    own = " with the demo's own Ext-LEARN model" if cfg.rebuild else ""
    _stage(log, 3, f"grid of {len(spec.runs())} PPO runs ({cfg.steps:,} steps each), recipe {recipe.name}{own} -> "
                   f"{out / 'grid'}")
    counts = run_grid(spec, out / "grid", workers=cfg.workers)
    if counts["failed"]:
        log(f"  {counts['failed']} run(s) failed: see {out / 'grid' / 'runs'}/*/error.txt")
    _stage(log, 4, "report")
    report = write_report(out / "grid")
    log(f"done in {(time.monotonic() - t0) / 60:.1f} min: {report}")
    return report
