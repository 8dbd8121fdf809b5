"""`extlearn tasks …`: LEARN's 15 tasks: list, show, gallery, verify, solve."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from tqdm import tqdm

from extlearn.cli.common import (
    LEARN_DIR_ENV,
    add_learn_args,
    args_ckpt_dir,
    args_instructions,
    args_solutions_dir,
    args_task_ids,
)
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import check_output
from extlearn.game.env import replay_preset
from extlearn.game.render import gallery, save_png, task_picture
from extlearn.game.solutions import load_solution, replay_solution, save_solution, solution_path
from extlearn.game.solver import SolverConfig, solve
from extlearn.game.tasks import MAX_EPISODE_STEPS, TASKS, get_task, start_ram


def cmd_tasks_list(args) -> int:
    instr = args_instructions(args) if (args.instructions or args.learn_dir or os.environ.get(LEARN_DIR_ENV)) else {}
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
    task = get_task(args.task)
    ckpt = args_ckpt_dir(args)
    check_output(args.out, "out")
    if args.solutions and not Path(args.solutions).is_dir():  # a folder asked for by name must be there
        raise ExtlearnError(f"{args.solutions}: no such folder of solutions", setting="solutions")
    # the goal frame is the picture's point: a folder without the task's solution, or a solution
    # that no longer reaches the goal, is one line, not a picture drawn without it
    sol_dir = args_solutions_dir(args)
    rep = replay_solution(task, load_solution(task.id, sol_dir), ckpt, keep_frames=True)
    if not rep.success:
        raise ExtlearnError(f"{solution_path(task.id, sol_dir)}: does not reach task {task.id}'s goal in "
                            f"{rep.steps} steps; no goal frame to draw (`extlearn tasks verify --task {task.id}`)")
    out = save_png(task_picture(task, ckpt, rep.frames[-1]), args.out)
    print(f"wrote {out}")
    return 0


def cmd_tasks_gallery(args) -> int:
    out = save_png(gallery(args_ckpt_dir(args)), args.out)
    print(f"wrote {out}")
    return 0


def cmd_tasks_verify(args) -> int:
    ckpt, sol_dir = args_ckpt_dir(args), args_solutions_dir(args)
    if not sol_dir.is_dir():  # else every task reads "NOT solved", as if the solutions had failed
        raise ExtlearnError(f"{sol_dir}: not a folder of solutions", setting="solutions")
    per_task = []
    for tid in args_task_ids(args.task):
        task = get_task(tid)
        try:
            rep = replay_solution(task, load_solution(tid, sol_dir), ckpt)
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
    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 10**6):
        raise ExtlearnError(f"--seconds {args.seconds}: expected a search time in seconds, above 0")
    if not 0 <= args.seed <= 2**31 - 1:  # ALE's random_seed is a C int: outside it, a traceback from setInt
        raise ExtlearnError(f"{args.seed}: expected an integer in 0..{2**31 - 1}", setting="seed")
    ckpt, out_dir = args_ckpt_dir(args), args_solutions_dir(args)

    if out_dir.exists() and not out_dir.is_dir():
        raise ExtlearnError(f"{out_dir}: a file, not a folder of solutions", setting="solutions")
    check_output(out_dir, "solutions", folder=True)  # found before the search, not after it
    preset = replay_preset()
    failed = []
    for tid in args_task_ids(args.task):
        task = get_task(tid)
        if solution_path(tid, out_dir).is_file() and not args.force:
            print(f"task {tid:>2}: solution exists ({solution_path(tid, out_dir)}); --force to search again")
            continue
        cfg = SolverConfig(max_seconds=args.seconds, seed=args.seed)
        with tqdm(total=int(args.seconds), desc=f"task {tid:>2}", unit="s", leave=False, disable=None) as bar:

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
        print(f"task {tid:>2}: solved in {record['steps']} steps ({sol.searched_steps} searched, "
              f"{sol.seconds:.1f}s) -> {path}")
    return 1 if failed else 0


def add_commands(sub) -> None:
    tasks = sub.add_parser("tasks", help="LEARN's 15 tasks: list, show, solve, verify")
    tsub = tasks.add_subparsers(dest="command", required=True)


    q = tsub.add_parser("list", help="id, room, start, goal and first human instruction of each task")
    add_learn_args(q, instructions=True)
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_tasks_list)

    q = tsub.add_parser("show", help="a task's start frame with the goal marked (and the frame it is reached)")
    q.add_argument("task", help="task id 1..15")
    q.add_argument("--out", required=True, help="PNG file to write")
    q.add_argument("--solutions", help="solution folder (default: the ones shipped with extlearn)")
    add_learn_args(q)
    q.set_defaults(func=cmd_tasks_show)

    q = tsub.add_parser("gallery", help="all 15 start states in one picture")
    q.add_argument("--out", required=True, help="PNG file to write")
    add_learn_args(q)
    q.set_defaults(func=cmd_tasks_gallery)

    q = tsub.add_parser("verify", help="replay every stored solution in a fresh emulator")
    q.add_argument("--task", nargs="*", help="only these task ids")
    q.add_argument("--solutions", help="solution folder (default: the ones shipped with extlearn)")
    q.add_argument("--json", action="store_true", help="print one JSON summary")
    add_learn_args(q)
    q.set_defaults(func=cmd_tasks_verify)

    q = tsub.add_parser("solve", help="search for action sequences that solve tasks")
    q.add_argument("--task", nargs="*", help="only these task ids (default: all)")
    q.add_argument("--seconds", type=float, default=300.0, help="search time per task (default 300)")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--force", action="store_true", help="search again where a solution is stored")
    q.add_argument("--solutions", help="folder to write solutions to (default: extlearn's own)")
    add_learn_args(q)
    q.set_defaults(func=cmd_tasks_solve)
