"""`extlearn rl train` (one PPO run) and `extlearn shaping trace` (a language reward, drawn)."""

from __future__ import annotations

import json
import os

from extlearn.cli.common import LEARN_DIR_ENV, args_learn_dir
from extlearn.config import add_arguments
from extlearn.errors import ExtlearnError


def train_args(args):
    from extlearn.config import from_namespace
    from extlearn.rl.args import TrainArgs

    return from_namespace(TrainArgs, args, learn_dir=args.learn_dir or os.environ.get(LEARN_DIR_ENV) or "")


def cmd_rl_train(args) -> int:
    from extlearn.rl.train import train

    r = train(train_args(args), progress=not args.json)
    if args.json:
        print(json.dumps(r))
    else:
        ev = r["eval"] or {}
        print(f"{args.out}: {r['steps']:,} steps, {r['episodes']} episodes, {r['successes']} successful; "
              f"AUC {r['auc']:.3f}; final policy: {ev.get('successes', '-')} successes in "
              f"{ev.get('episodes', '-')} episodes over {ev.get('steps', 0):,} steps")
    return 0


def cmd_shaping_trace(args) -> int:
    from extlearn.game.tasks import get_task, learn_files, task_instruction
    from extlearn.shaping import load_potential
    from extlearn.shaping.trace import play, plot, rise, solution_trace

    task = get_task(args.task)
    if not str(args.out).lower().endswith(".png"):
        raise ExtlearnError(f"--out {args.out}: expected a .png file name")
    if not 1 <= args.random_steps <= 100_000:
        raise ExtlearnError(f"--random-steps {args.random_steps}: expected 1..100,000 agent steps")
    if not 0 <= args.seed <= 2**32 - 1:
        raise ExtlearnError(f"--seed {args.seed}: expected an integer in 0..{2**32 - 1:,}")
    if not 0 <= args.lam <= 1000:  # NaN fails too
        raise ExtlearnError(f"--lam {args.lam!r}: expected a number in 0..1000")
    learn_dir = args_learn_dir(args)
    from extlearn.align.checkpoint import read_config
    from extlearn.rl.args import check_text

    kind = read_config(args.align_model)["model"]
    ckpt, instructions = learn_files(learn_dir)
    text = check_text(args.text, kind, "--text") or task_instruction(instructions, task, args.instruction)
    pot = load_potential(kind, args.align_model, text, 1, args.form)
    sol = solution_trace(task.id, ckpt, pot, lam=args.lam)
    rnd = play(task.id, ckpt, pot, None, seed=args.seed, max_steps=args.random_steps, lam=args.lam,
               title=f"task {task.id}: random actions (seed {args.seed})")
    path = plot([sol, rnd], args.out, heading=f'{kind} potential ({args.form} form) for "{text}"')
    print(f"{path}: phi rise along the solution {rise(sol.phi):+.3f}, along the random episode {rise(rnd.phi):+.3f}")
    return 0


def add_commands(sub) -> None:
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
