"""The ``extlearn`` command line."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from extlearn.encoders import DEFAULT_IMAGE_FEATURES
from extlearn.errors import ExtlearnError

LEARN_DIR_ENV = "EXTLEARN_LEARN_DIR"


def _learn_dir(args) -> Path:
    """LEARN's data folder: holds ``game_state_ckpts/`` and ``test_lang_data.pkl``."""
    value = args.learn_dir or os.environ.get(LEARN_DIR_ENV)
    if not value:
        raise ExtlearnError(
            f"--learn-dir not given: pass the folder holding LEARN's game_state_ckpts/ and "
            f"test_lang_data.pkl (or set {LEARN_DIR_ENV})"
        )
    path = Path(value)
    if not path.is_dir():
        raise ExtlearnError(f"--learn-dir {path}: not a directory")
    return path


def _ckpt_dir(args) -> Path:
    return Path(args.ckpt_dir) if args.ckpt_dir else _learn_dir(args) / "game_state_ckpts"


def _instructions(args) -> dict[int, list[str]]:
    from extlearn.game.tasks import load_instructions

    path = Path(args.instructions) if args.instructions else _learn_dir(args) / "test_lang_data.pkl"
    if not path.is_file():
        raise ExtlearnError(f"{path}: no such instruction file (LEARN's test_lang_data.pkl)")
    return load_instructions(path)


def _solutions_dir(args) -> Path:
    from extlearn.game.solutions import SOLUTIONS_DIR

    return Path(args.solutions) if args.solutions else SOLUTIONS_DIR


def _task_ids(values: list[str] | None) -> list[int]:
    from extlearn.game.tasks import TASKS, get_task

    return [get_task(v).id for v in values] if values else list(TASKS)


# ---------------------------------------------------------------- tasks
def cmd_tasks_list(args) -> int:
    from extlearn.game.tasks import TASKS

    instr = _instructions(args) if (args.instructions or args.learn_dir or os.environ.get(LEARN_DIR_ENV)) else {}
    rows = []
    for t in TASKS.values():
        rows.append(
            {
                "task": t.id,
                "room": t.start_room,
                "start": list(t.start_xy),
                "goal": t.goal_text,
                "instruction": (instr.get(t.id) or ["-"])[0],
            }
        )
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f"{'task':>4}  {'room':>4}  {'start':<10}  {'goal':<32}  first instruction")
    for r in rows:
        start = f"({r['start'][0]},{r['start'][1]})"
        print(f"{r['task']:>4}  {r['room']:>4}  {start:<10}  {r['goal']:<32}  {r['instruction']}")
    if not instr:
        print(f"(pass --learn-dir or set {LEARN_DIR_ENV} to show the human instructions)")
    return 0


def cmd_tasks_show(args) -> int:
    from extlearn.game.render import save_png, task_picture
    from extlearn.game.solutions import load_solution, replay_solution, solution_path
    from extlearn.game.tasks import get_task

    task = get_task(args.task)
    ckpt = _ckpt_dir(args)
    goal_frame = None
    if solution_path(task.id, _solutions_dir(args)).is_file():
        rep = replay_solution(task, load_solution(task.id, _solutions_dir(args)), ckpt, keep_frames=True)
        goal_frame = rep.frames[-1] if rep.success else None
    out = save_png(task_picture(task, ckpt, goal_frame), args.out)
    print(f"wrote {out}")
    return 0


def cmd_tasks_gallery(args) -> int:
    from extlearn.game.render import gallery, save_png

    out = save_png(gallery(_ckpt_dir(args)), args.out)
    print(f"wrote {out}")
    return 0


def cmd_tasks_verify(args) -> int:
    from extlearn.game.solutions import load_solution, replay_solution
    from extlearn.game.tasks import get_task

    ckpt = _ckpt_dir(args)
    per_task = []
    for tid in _task_ids(args.task):
        task = get_task(tid)
        try:
            rep = replay_solution(task, load_solution(tid, _solutions_dir(args)), ckpt)
            per_task.append({"task": tid, "steps": rep.steps, "success": rep.success})
        except ExtlearnError as e:
            if "no stored solution" not in str(e):
                raise
            per_task.append({"task": tid, "steps": None, "success": False, "error": str(e)})
        if not args.json:
            r = per_task[-1]
            print(f"task {tid:>2}: {'solved' if r['success'] else 'NOT solved'} in {r['steps']} steps", flush=True)
    solved = sum(r["success"] for r in per_task)
    summary = {"tasks": len(per_task), "solved": solved, "per_task": per_task}
    print(json.dumps(summary) if args.json else f"{solved}/{len(per_task)} tasks solved")
    return 0 if solved == len(per_task) else 1


def cmd_tasks_solve(args) -> int:
    from extlearn.game.env import get_preset
    from extlearn.game.solutions import replay_solution, save_solution, solution_path
    from extlearn.game.solver import SolverConfig, solve
    from extlearn.game.tasks import MAX_EPISODE_STEPS, get_task, start_ram

    from tqdm import tqdm

    ckpt, out_dir = _ckpt_dir(args), _solutions_dir(args)
    preset = get_preset("learn", deterministic=True)
    failed = []
    for tid in _task_ids(args.task):
        task = get_task(tid)
        if solution_path(tid, out_dir).is_file() and not args.force:
            print(f"task {tid:>2}: solution exists ({solution_path(tid, out_dir)}); --force to search again")
            continue
        cfg = SolverConfig(max_seconds=args.seconds, seed=args.seed)
        with tqdm(total=int(args.seconds), desc=f"task {tid:>2}", unit="s", leave=False) as bar:

            def progress(elapsed: float, cells: int) -> None:
                bar.n = int(elapsed)
                bar.set_postfix(cells=cells)
                bar.refresh()

            sol = solve(task, start_ram(task, ckpt), preset, MAX_EPISODE_STEPS, cfg, progress)
        if sol is None:
            print(f"task {tid:>2}: no solution within {args.seconds:.0f}s (try --seconds more or another --seed)")
            failed.append(tid)
            continue
        record = sol.to_json()
        replay = replay_solution(task, record, ckpt)
        if not replay.success:  # never store what does not replay
            print(f"task {tid:>2}: found a sequence that does not replay in the environment; not stored")
            failed.append(tid)
            continue
        # The environment may see the goal a step before the solver's survival check accepted it.
        record["actions"] = record["actions"][: replay.steps - record["noops"]]
        record["steps"] = replay.steps
        path = save_solution(record, out_dir)
        print(f"task {tid:>2}: solved in {record['steps']} steps ({sol.searched_steps} searched, {sol.seconds:.1f}s) -> {path}")
    return 1 if failed else 0


# ---------------------------------------------------------------- data
def cmd_data_build(args) -> int:
    from extlearn.data.build import BuildConfig, build

    if args.explore < 0:
        raise ExtlearnError(f"--explore {args.explore}: expected a number of clips >= 0")
    if args.explore_train < 0:
        raise ExtlearnError(f"--explore-train {args.explore_train}: expected a number of clips >= 0")
    if args.demo_frames is not None and args.demo_frames < 200:
        raise ExtlearnError(f"--demo-frames {args.demo_frames}: expected at least 200 (two demo segments)")
    given = {"human_descriptions": args.human_descriptions, "explore_descriptions": args.explore_descriptions}
    cfg = BuildConfig(explore=args.explore, explore_train=args.explore_train, seed=args.seed, demo_frames=args.demo_frames,
                      **{k: v for k, v in given.items() if v is not None})
    card = build(args.demo, args.out, cfg, force=args.force, log=lambda m: print(m, file=sys.stderr))
    c = card["counts"]
    print(f"wrote {args.out}: {c['clips']} clips ({c['human_clips']} human, {c['explore_clips']} exploration), "
          f"{c['descriptions']} descriptions, {c['rooms']} rooms; {card['seconds']['total']:.0f}s")
    return 0


def cmd_data_stats(args) -> int:
    from extlearn.data.build import clip_splits
    from extlearn.data.store import load_dataset

    ds = load_dataset(args.dir)
    c = ds.card["counts"]
    split = ds.card["split"]
    crossing = sum(s is None or s != ds.split[i] for i, s in enumerate(clip_splits(ds.ram_trace)))  # recomputed, not read
    stats = {
        "clips": c["clips"],
        "human_clips": c["human_clips"],
        "explore_clips": c["explore_clips"],
        "descriptions": c["descriptions"],
        "rooms": c["rooms"],
        "train_rooms": split["train_rooms"],
        "select_rooms": split["select_rooms"],
        "test_rooms": split["test_rooms"],
        "val_rooms": split["val_rooms"],
        "train_clips": c["train_clips"],
        "select_clips": c["select_clips"],
        "test_clips": c["test_clips"],
        "val_clips": c["select_clips"] + c["test_clips"],
        "clips_crossing_split": crossing,
        "dropped_crossing_split": split["dropped_crossing"],
        "vocabulary": c["vocabulary"],
        "narrator_version": ds.card["narrator_version"],
        "demo_segments_exact": f"{ds.card['demo_check']['exact']}/{ds.card['demo_check']['segments'] - 1}",
    }
    if args.json:
        print(json.dumps(stats))
    else:
        for k, v in stats.items():
            print(f"{k:>20}: {v}")
    return 0


def cmd_data_sheet(args) -> int:
    from extlearn.data.sheet import contact_sheet, pick_clips
    from extlearn.data.store import load_dataset
    from extlearn.game.render import save_png

    ds = load_dataset(args.dir)
    if args.clip:
        bad = [c for c in args.clip if not 0 <= c < len(ds)]
        if bad:
            raise ExtlearnError(f"--clip {bad[0]}: expected a clip index in 0..{len(ds) - 1}")
        clips = args.clip
    else:
        clips = pick_clips(ds, args.n, args.seed, args.source)
    out = save_png(contact_sheet(ds, clips), args.out)
    print(f"wrote {out} ({len(clips)} clips)")
    return 0


# ---------------------------------------------------------------- align
def _threads() -> None:
    import torch

    torch.set_num_threads(1)  # measured: more threads on a busy 2-core box collapse throughput


def cmd_align_features(args) -> int:
    from extlearn.data.store import load_dataset
    from extlearn.encoders.cache import frame_features, text_features

    _threads()
    ds = load_dataset(args.data)
    _, text_name = text_features(ds, args.text_encoder)
    names = [frame_features(ds, name.strip(), workers=args.workers)[1] for name in args.image_encoder.split(",")]
    print(f"features ready in {ds.path / 'features'}: {', '.join(names)}, {text_name}")
    return 0


def cmd_align_train(args) -> int:
    from extlearn.align.config import TrainConfig
    from extlearn.align.train import train
    from extlearn.config import from_namespace

    _threads()
    cfg = from_namespace(TrainConfig, args)
    overrides = {}
    for item in args.set or []:
        key, _, value = item.partition("=")
        if not value:
            raise ExtlearnError(f"--set {item!r}: expected KEY=VALUE (a field of the model config)")
        try:
            overrides[key] = json.loads(value)  # numbers, true/false
        except ValueError:
            overrides[key] = value  # a plain string such as concat
    state = train(args.data, args.out, cfg, overrides, log=lambda m: print(m, file=sys.stderr))
    print(json.dumps({"best_select_accuracy": state["best_select_accuracy"], "best_epoch": state["best_epoch"],
                      "epochs": state["epoch"]}))
    return 0


def cmd_align_eval(args) -> int:
    from extlearn.align.evaluate import evaluate

    _threads()
    learn_dir = args.learn_dir or os.environ.get(LEARN_DIR_ENV)
    result = evaluate(args.run, learn_dir, args.data)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>26}: {v}")
        if learn_dir is None:
            print(f"(pass --learn-dir or set {LEARN_DIR_ENV} for task retrieval on the 45 human instructions)")
    return 0


def cmd_align_score(args) -> int:
    from extlearn.align.score import score_demo_pairs

    _threads()
    probs = score_demo_pairs(args.run, args.demo, args.pairs)
    print(json.dumps([round(float(p), 6) for p in probs]))
    return 0


# ---------------------------------------------------------------- rl / shaping
def _train_args(args):
    from extlearn.config import from_namespace
    from extlearn.rl.args import TrainArgs

    return from_namespace(TrainArgs, args, learn_dir=args.learn_dir or os.environ.get(LEARN_DIR_ENV) or "")


def cmd_rl_train(args) -> int:
    from extlearn.rl.train import train

    r = train(_train_args(args), progress=not args.json)
    if args.json:
        print(json.dumps(r))
    else:
        ev = r["eval"] or {}
        print(f"{args.out}: {r['steps']:,} steps, {r['episodes']} episodes, {r['successes']} successful; "
              f"AUC {r['auc']:.3f}; final policy: {ev.get('successes', '-')} successes in "
              f"{ev.get('episodes', '-')} episodes over {ev.get('steps', 0):,} steps")
    return 0


def cmd_shaping_trace(args) -> int:
    from extlearn.game.tasks import get_task, task_instruction
    from extlearn.shaping import load_potential
    from extlearn.shaping.trace import play, plot, rise, solution_trace

    task = get_task(args.task)
    learn_dir = _learn_dir(args)
    from extlearn.align.checkpoint import read_config
    from extlearn.rl.args import check_text

    kind = read_config(args.align_model)["model"]
    text = check_text(args.text, kind, "--text") or task_instruction(learn_dir / "test_lang_data.pkl", task, args.instruction)
    pot = load_potential(kind, args.align_model, text, 1, args.form)
    ckpt = learn_dir / "game_state_ckpts"
    sol = solution_trace(task.id, ckpt, pot, lam=args.lam)
    rnd = play(task.id, ckpt, pot, None, seed=args.seed, max_steps=args.random_steps, lam=args.lam,
               title=f"task {task.id}: random actions (seed {args.seed})")
    path = plot([sol, rnd], args.out, heading=f'{kind} potential ({args.form} form) for "{text}"')
    print(f"{path}: phi rise along the solution {rise(sol.phi):+.3f}, along the random episode {rise(rnd.phi):+.3f}")
    return 0


# ---------------------------------------------------------------- experiments
def cmd_experiments_run(args) -> int:
    from extlearn.experiments.runner import run_grid
    from extlearn.experiments.spec import load_spec

    spec = load_spec(args.spec)
    counts = run_grid(spec, args.out, backend=args.backend, workers=args.workers, address=args.address)
    print(f"{args.out}: {counts['done']}/{counts['total']} runs done, {counts['failed']} failed "
          f"(ran {counts['ran']} this time)")
    if not args.no_report and counts["done"]:
        from extlearn.experiments.report import write_report

        print(f"report: {write_report(args.out)}")
    return 1 if counts["failed"] else 0


def cmd_experiments_report(args) -> int:
    from extlearn.experiments.report import write_report
    from extlearn.experiments.stats import summarize

    path = write_report(args.out)
    if args.json:
        print(json.dumps(summarize(args.out)))
    else:
        print(f"report: {path}")
    return 0


# ---------------------------------------------------------------- demo
def cmd_demo(args) -> int:
    from extlearn.demo import DemoConfig, run_demo

    _threads()
    from extlearn.config import from_namespace

    cfg = from_namespace(DemoConfig, args)
    run_demo(args.demo, _learn_dir(args), args.out, cfg, log=lambda m: print(m, file=sys.stderr, flush=True))
    from extlearn.experiments.stats import summarize

    print(json.dumps(summarize(Path(args.out) / "grid")))
    return 0


# ---------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from extlearn import __version__
    from extlearn.align.config import TrainConfig as AlignTrainConfig
    from extlearn.config import add_arguments
    from extlearn.data.build import BuildConfig

    p = argparse.ArgumentParser(prog="extlearn", description="Language-shaped rewards for RL on Montezuma's Revenge.")
    p.add_argument("--version", action="version", version=f"extlearn {__version__}")
    sub = p.add_subparsers(dest="group", required=True)

    tasks = sub.add_parser("tasks", help="LEARN's 15 tasks: list, show, solve, verify")
    tsub = tasks.add_subparsers(dest="command", required=True)

    def data_args(q, instructions=False):
        q.add_argument("--learn-dir", help=f"folder with LEARN's game_state_ckpts/ and test_lang_data.pkl (env {LEARN_DIR_ENV})")
        q.add_argument("--ckpt-dir", help="start-state folder, if not <learn-dir>/game_state_ckpts")
        if instructions:
            q.add_argument("--instructions", help="LEARN's test_lang_data.pkl, if not in <learn-dir>")

    q = tsub.add_parser("list", help="id, room, start, goal and first human instruction of each task")
    data_args(q, instructions=True)
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_tasks_list)

    q = tsub.add_parser("show", help="a task's start frame with the goal marked (and the frame it is reached)")
    q.add_argument("task", help="task id 1..15")
    q.add_argument("--out", required=True, help="PNG file to write")
    q.add_argument("--solutions", help="solution folder (default: the ones shipped with extlearn)")
    data_args(q)
    q.set_defaults(func=cmd_tasks_show)

    q = tsub.add_parser("gallery", help="all 15 start states in one picture")
    q.add_argument("--out", required=True, help="PNG file to write")
    data_args(q)
    q.set_defaults(func=cmd_tasks_gallery)

    q = tsub.add_parser("verify", help="replay every stored solution in a fresh emulator")
    q.add_argument("--task", nargs="*", help="only these task ids")
    q.add_argument("--solutions", help="solution folder (default: the ones shipped with extlearn)")
    q.add_argument("--json", action="store_true", help="print one JSON summary")
    data_args(q)
    q.set_defaults(func=cmd_tasks_verify)

    q = tsub.add_parser("solve", help="search for action sequences that solve tasks")
    q.add_argument("--task", nargs="*", help="only these task ids (default: all)")
    q.add_argument("--seconds", type=float, default=300.0, help="search time per task (default 300)")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--force", action="store_true", help="search again where a solution is stored")
    q.add_argument("--solutions", help="folder to write solutions to (default: extlearn's own)")
    data_args(q)
    q.set_defaults(func=cmd_tasks_solve)

    data = sub.add_parser("data", help="the clip/instruction data set: build, stats, sheet")
    dsub = data.add_subparsers(dest="command", required=True)
    q = dsub.add_parser("build", help="regenerate the human demo, explore, narrate, write a data-set folder")
    q.add_argument("--demo", required=True, help="MontezumaRevenge.demo (openai/atari-reset)")
    q.add_argument("--out", required=True, help="data-set folder to create")
    q.add_argument("--explore", type=int, default=BuildConfig.explore,
                   help="exploration clips over every room (default %(default)s; 0 for the human part only)")
    q.add_argument("--explore-train", type=int, default=BuildConfig.explore_train,
                   help="more exploration clips, wholly in the training rooms (default %(default)s; 0 for the small build)")
    q.add_argument("--human-descriptions", type=int, help="descriptions per human clip (default 8)")
    q.add_argument("--explore-descriptions", type=int, help="descriptions per exploration clip (default 2)")
    q.add_argument("--demo-frames", type=int, help="use only the demo's first N frames (quick builds)")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--force", action="store_true", help="replace an existing folder")
    q.set_defaults(func=cmd_data_build)
    q = dsub.add_parser("stats", help="counts, split and vocabulary of a data set")
    q.add_argument("dir")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_data_stats)
    q = dsub.add_parser("sheet", help="a contact sheet of clips and their descriptions")
    q.add_argument("dir")
    q.add_argument("--out", required=True, help="PNG file to write")
    q.add_argument("-n", type=int, default=8, help="clips to show (default 8)")
    q.add_argument("--clip", type=int, nargs="*", help="these clip indices instead of a random pick")
    q.add_argument("--source", choices=["human", "explore"], help="pick only from this source")
    q.add_argument("--seed", type=int, default=0)
    q.set_defaults(func=cmd_data_sheet)

    align = sub.add_parser("align", help="alignment models: features, train, eval, score")
    asub = align.add_subparsers(dest="command", required=True)
    q = asub.add_parser("features", help="encode a data set's frames and descriptions once (cached beside it)")
    q.add_argument("--data", required=True)
    q.add_argument("--image-encoder", default=DEFAULT_IMAGE_FEATURES, help=f"image encoder(s), comma-separated (default {DEFAULT_IMAGE_FEATURES})")
    q.add_argument("--text-encoder", default="minilm", help="'minilm' (offline default), a Hugging Face name or a local folder")
    q.add_argument("--workers", type=int, help="encoding processes (default: all cores)")
    q.set_defaults(func=cmd_align_features)
    q = asub.add_parser("train", help="train Ext-LEARN or LEARN on a data set")
    q.add_argument("--data", required=True)
    q.add_argument("--out", required=True, help="run folder (resumed if it holds this run)")
    add_arguments(q, AlignTrainConfig)  # every field of TrainConfig, its default and help from there
    q.add_argument("--set", nargs="*", metavar="KEY=VALUE", help="model config fields, e.g. width=256 temporal=false")
    q.set_defaults(func=cmd_align_train)
    q = asub.add_parser("eval", help="test- and select-room pair accuracy/AUROC, text-prior control, task retrieval and phi rise")
    q.add_argument("run")
    q.add_argument("--data", help="the data set (default: the one the run was trained on)")
    q.add_argument("--learn-dir", help=f"LEARN's files, for task retrieval (env {LEARN_DIR_ENV})")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_align_eval)
    q = asub.add_parser("score", help="match probabilities of your own (demo clip, instruction) pairs")
    q.add_argument("run")
    q.add_argument("--demo", required=True)
    q.add_argument("--pairs", required=True, help='JSONL: {"start_frame": S, "text": "..."} per line')
    q.add_argument("--json", action="store_true", help="(the last line is always the JSON list)")
    q.set_defaults(func=cmd_align_score)
    rl = sub.add_parser("rl", help="PPO on a task with language shaping")
    rsub = rl.add_subparsers(dest="command", required=True)
    q = rsub.add_parser("train", help="train (or resume) one PPO run; writes episodes.jsonl, tb/, checkpoint/, result.json")
    from extlearn.rl.args import TrainArgs

    add_arguments(q, TrainArgs)  # every field of TrainArgs, its default and help from there
    q.add_argument("--learn-dir", help=f"LEARN's data folder (env {LEARN_DIR_ENV})")
    q.add_argument("--json", action="store_true", help="no progress bar; print result.json's object")
    q.set_defaults(func=cmd_rl_train)

    shaping = sub.add_parser("shaping", help="look at a language reward")
    ssub = shaping.add_subparsers(dest="command", required=True)
    q = ssub.add_parser("trace", help="plot phi and the language reward along a task's solution and a random episode")
    q.add_argument("--align-model", required=True)
    q.add_argument("--task", type=int, required=True)
    q.add_argument("--instruction", type=int, default=1, help="which of the task's human instructions, 1..3")
    q.add_argument("--text", help="your own instruction, in words (instead of --instruction)")
    q.add_argument("--out", required=True, help="PNG file")
    q.add_argument("--lam", type=float, default=1.0)
    q.add_argument("--form", default="prob", help="prob (p, default) or learn (2p-1)")
    q.add_argument("--seed", type=int, default=0, help="seed of the random episode")
    q.add_argument("--random-steps", type=int, default=200)
    q.add_argument("--learn-dir", help=f"LEARN's data folder (env {LEARN_DIR_ENV})")
    q.set_defaults(func=cmd_shaping_trace)
    ex = sub.add_parser("experiments", help="grids of PPO runs: run (local pool or Ray), report")
    esub = ex.add_subparsers(dest="command", required=True)
    q = esub.add_parser("run", help="run every run of a grid spec not yet finished, then write the report")
    q.add_argument("spec", help="grid spec (TOML; see extlearn/experiments/spec.py)")
    q.add_argument("--out", required=True, help="grid folder (resumed if it holds this grid)")
    q.add_argument("--backend", default="local", help="local (process pool, default) or ray")
    q.add_argument("--workers", type=int, help="parallel runs (default: all cores; one torch thread each)")
    q.add_argument("--address", help="Ray cluster address (e.g. 10.0.0.1:6379 or 'auto'); default: a local Ray")
    q.add_argument("--no-report", action="store_true")
    q.set_defaults(func=cmd_experiments_run)
    q = esub.add_parser("report", help="statistics, plots and report.html from a grid's stored results")
    q.add_argument("out", help="grid folder")
    q.add_argument("--json", action="store_true", help="print the summary as one JSON object (last line)")
    q.set_defaults(func=cmd_experiments_report)
    q = sub.add_parser("demo", help="the whole pipeline, small: data set, alignment models, a PPO grid, the report")
    q.add_argument("--demo", required=True, help="the atari-demo MontezumaRevenge.demo file")
    q.add_argument("--learn-dir", help=f"LEARN's data folder (env {LEARN_DIR_ENV})")
    q.add_argument("--out", required=True, help="output folder (resumed if interrupted)")
    from extlearn.demo import DemoConfig

    add_arguments(q, DemoConfig)
    q.set_defaults(func=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ExtlearnError as e:
        print(f"error: {e.for_command_line()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
