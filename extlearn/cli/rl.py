"""`extlearn rl train` (one PPO run), `extlearn shaping trace` (a language reward, drawn) and
`extlearn shaping diagnose` (what phi does on the agent's kind of play)."""

from __future__ import annotations

import json
import os
import sys

from extlearn.align.shipped import default_run
from extlearn.cli.common import LEARN_DIR_ENV, args_learn_dir, args_task_ids, given_options, one_thread
from extlearn.common.config import add_arguments, from_namespace
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import check_output
from extlearn.game.tasks import get_task, learn_files, task_instruction
from extlearn.kinds import REWARD_KINDS, reward_kind
from extlearn.recipes import RECIPE_SETTINGS, RECIPES, default_recipe, resolve
from extlearn.rl.args import TrainArgs, check_text
from extlearn.shaping.diagnose import EPSILONS, Settings, on_play, settings_record, summarize
from extlearn.shaping.trace import TraceArgs, play, plot, solution_trace


def train_args(args):
    """The run's recipe and arguments: the options given on the command line over the recipe's
    settings (``--recipe``, else the default recipe of ``--reward``), over TrainArgs' defaults."""
    said = given_options(args)
    recipe, settings = resolve({k: getattr(args, k) for k in ("reward", *RECIPE_SETTINGS) if k in said}, args.recipe)
    run = from_namespace(TrainArgs, args, learn_dir=args.learn_dir or os.environ.get(LEARN_DIR_ENV) or "",
                         **settings)
    return recipe, run


def recipe_model(reward: str) -> str | None:
    """The model a command reads for ``reward`` when none is named: its default recipe's (reward
    model 3 for ext-learn), else the one that ships for it (None: none does)."""
    return default_recipe(reward).settings().get("align_model") or default_run(reward)


def recipe_line(recipe, given) -> str:
    """What a run's recipe is, as commands print it (the settings given over it named)."""
    over = sorted(given & set(RECIPE_SETTINGS))
    verified = f", verified by {recipe.verified_by}" if recipe.verified_by else ""
    return f"recipe {recipe.name}{verified}" + (f"; given over it: {', '.join(over)}" if over else "")


def cmd_rl_train(args) -> int:
    from extlearn.rl.train import train

    recipe, run = train_args(args)
    line = recipe_line(recipe, given_options(args))
    r = train(run, progress=not args.json and sys.stderr.isatty(), announce=line)  # a bar on a terminal only
    if args.json:
        print(json.dumps(r))
    else:
        ev = r["eval"] or {}
        print(f"{args.out} ({recipe.name}): {r['steps']:,} steps, {r['episodes']} episodes, {r['successes']} "
              "successful; "
              f"AUC {r['auc']:.3f}; final policy: {ev.get('successes', '-')} successes in "
              f"{ev.get('episodes', '-')} episodes over {ev.get('steps', 0):,} steps")
    return 0


def cmd_shaping_trace(args) -> int:
    from extlearn.align.checkpoint import read_config
    from extlearn.align.metrics import rise
    from extlearn.shaping.potentials import load_potential
    from extlearn.shaping.shaping import ShapingConfig

    task = get_task(args.task)
    if not str(args.out).lower().endswith(".png"):
        raise ExtlearnError(f"--out {args.out}: expected a .png file name")

    check_output(args.out, "out")  # before the trace is computed

    from_namespace(TraceArgs, args).check()
    learn_dir = args_learn_dir(args)
    args.align_model = args.align_model or recipe_model("ext-learn")
    kind = read_config(args.align_model)["model"]
    ckpt, instructions = learn_files(learn_dir)
    text = check_text(args.text, kind, "--text") or task_instruction(instructions, task, args.instruction)
    pot = load_potential(kind, args.align_model, text, 1, args.phi_scale)
    shaping = ShapingConfig(lam=args.lam, shaping=args.shaping)
    sol = solution_trace(task.id, ckpt, pot, shaping=shaping)
    rnd = play(task.id, ckpt, pot, None, seed=args.seed, max_steps=args.random_steps, shaping=shaping,
               title=f"task {task.id}: random actions (seed {args.seed})")
    heading = f'{kind} potential ({args.phi_scale} scale, {args.shaping} shaping) for "{text}"'
    path = plot([sol, rnd], args.out, heading=heading)
    print(f"{path}: phi rise along the solution {rise(sol.phi):+.3f}, along the random episode {rise(rnd.phi):+.3f}")
    return 0


def diagnose_kind(args) -> str:
    """The reward kind a diagnosis reads: the alignment run's model, or --reward (a control)."""
    if args.align_model:
        from extlearn.align.checkpoint import read_config

        kind = read_config(args.align_model)["model"]
        if args.reward and args.reward != kind:
            raise ExtlearnError(f"--reward {args.reward}: {args.align_model} is a {kind} run")
        return kind
    if not args.reward:
        raise ExtlearnError("--align-model or --reward: expected an alignment run, or a reward kind without a model")
    if reward_kind(args.reward).model:
        args.align_model = recipe_model(args.reward)  # the default recipe's model, else the one that ships
        if args.align_model is None:
            raise ExtlearnError(f"--reward {args.reward} needs --align-model (an alignment run of that model)")
    return args.reward


def diagnose_settings(args):
    return from_namespace(Settings, args, epsilons=tuple(float(e) for e in args.epsilon)).check()


def cmd_shaping_diagnose(args) -> int:
    tasks = args_task_ids(args.task)
    kind = diagnose_kind(args)
    settings = diagnose_settings(args)
    text = check_text(args.text, kind, "--text")
    if args.against_tasks and text is not None:
        raise ExtlearnError("--text: --against-tasks scores every task's instruction --instruction K, not your own")
    learn_dir = args_learn_dir(args)
    one_thread()
    if args.against_tasks:
        return against_tasks(args, kind, tasks, settings, learn_dir)

    def show(row):
        if not args.json:
            f = {k: "-" if row[k] is None else f"{row[k]:.3f}"
                 for k in ("mean_phi", "fires", "spearman", "auroc_near_far", "spearman_solution")}
            print(f"task {row['task']:>2}: mean phi {f['mean_phi']}, fires {f['fires']}, Spearman(phi, progress) "
                  f"{f['spearman']}, AUROC near/far {f['auroc_near_far']}, Spearman(phi, solution step) "
                  f"{f['spearman_solution']} ({row['steps']} steps)")

    summary = summarize(on_play(kind, args.align_model, learn_dir, tasks, settings, args.instruction, text, show))
    summary.update(reward=kind, settings=settings_record(settings))
    if args.json:
        print(json.dumps(summary))
    elif len(tasks) > 1:
        print(f"median over {len(tasks)} tasks: AUROC near/far {summary['median_auroc_near_far']}, "
              f"Spearman {summary['median_spearman']}, along the solution {summary['median_spearman_solution']} "
              f"(at least 0.5 on {summary['tasks_spearman_solution_at_least_half']} tasks)")
    return 0


def _f(x, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def words_line(row: dict) -> str:
    """One task's words on play, as `shaping diagnose --against-tasks` prints it."""
    sib = "".join(f"; against sibling {s['task']}'s words {_f(s['win'])} (near the goal {_f(s['win_near'])})"
                  for s in row["siblings"])
    best = row["best_other_near"]
    near = ("" if best is None else f"; near the goal its own words score {_f(row['mean_own_near'])}, the highest "
            f"other (task {best['task']}'s) {_f(best['mean'])}") + (
        ", never firing" if row["never_fires_near_goal"] else "")
    return (f"task {row['task']:>2}: own words win {_f(row['win'])} against the other tasks' (near the goal "
            f"{_f(row['win_near'])}), own rank {_f(row['own_rank'], 1)} of {len(row['against']) + 1}{sib}{near} "
            f"({row['steps']} steps, {row['near_steps']} near the goal)")


def words_summary_line(name: str, s: dict) -> str:
    """A group's words on play summary, as `shaping diagnose --against-tasks` prints it."""
    met = ", ".join(f"{k} {'-' if v is None else 'met' if v else 'missed'}" for k, v in s["targets_met"].items())
    return (f"{name} (tasks {' '.join(map(str, s['tasks']))}): median win {_f(s['median_win'])}, near the goal "
            f"{_f(s['median_win_near'])}; mean own rank {_f(s['mean_own_rank'], 1)}; never firing near the goal: "
            f"{' '.join(map(str, s['never_fire_near_goal'])) or 'none'}; fork siblings near the goal: min "
            f"{_f(s['min_sibling_win_near'])} over {len(s['sibling_directions'])} directions; targets: {met}")


def against_tasks(args, kind, tasks, settings, learn_dir) -> int:
    """`shaping diagnose --against-tasks`: words on play (extlearn.shaping.words)."""
    from extlearn.shaping.words import words_on_play, words_report

    def show(row):
        if not args.json:
            print(words_line(row))

    report = words_report(words_on_play(kind, args.align_model, learn_dir, tasks, settings, args.instruction, show),
                          settings, args.instruction)
    if args.json:
        print(json.dumps({"reward": kind, **report}))
    else:
        groups = [name for name in ("tuning", "report", "other") if name in report]
        if [report[g]["tasks"] for g in groups] != [report["all"]["tasks"]]:  # else "all" repeats its one group
            groups.append("all")
        for name in groups:
            print(words_summary_line(name, report[name]))
    return 0


def add_diagnose_options(q) -> None:
    q.add_argument("--epsilon", type=float, nargs="+", default=list(EPSILONS),
                   help="probabilities of replacing a solution action by a random one (default: 0 0.3 1)")

    add_arguments(q, Settings)  # rollouts, max steps, seed: default, range and help from there


def add_commands(sub) -> None:
    rl = sub.add_parser("rl", help="PPO on a task with language shaping")
    rsub = rl.add_subparsers(dest="command", required=True)
    q = rsub.add_parser("train",
                        help="train (or resume) one PPO run; writes episodes.jsonl, tb/, checkpoint/, result.json")

    add_arguments(q, TrainArgs)  # every field of TrainArgs, its default and help from there
    for action in q._actions:  # what a recipe sets: its default is the recipe's
        if action.dest in RECIPE_SETTINGS:
            action.help = action.help.replace("(default: %(default)s)", "") + " (default: the recipe's; bare: " \
                f"{'the first shipped model' if action.dest == 'align_model' else '%(default)s'})"
    q.add_argument("--recipe", choices=tuple(RECIPES), help="a named recipe (extlearn recipes lists them) whose "
                   f"settings ({', '.join('--' + k.replace('_', '-') for k in RECIPE_SETTINGS)}) are the defaults; "
                   "left out: the default recipe of --reward (ext-learn: ext-learn-v3-kept); bare: none")
    q.add_argument("--learn-dir", help=f"LEARN's data folder (env {LEARN_DIR_ENV})")
    q.add_argument("--json", action="store_true", help="no progress bar; print result.json's object")
    q.set_defaults(func=cmd_rl_train)

    shaping = sub.add_parser("shaping", help="look at a language reward")
    ssub = shaping.add_subparsers(dest="command", required=True)
    q = ssub.add_parser("trace", help="plot phi and the language reward along a task's solution and a random episode")

    add_arguments(q, TraceArgs)  # every field of TraceArgs, its default, range and help from there
    q.add_argument("--learn-dir", help=f"LEARN's data folder (env {LEARN_DIR_ENV})")
    q.set_defaults(func=cmd_shaping_trace)
    q = ssub.add_parser("diagnose", help="phi on the agent's kind of play: the stored solution with random actions "
                                         "mixed in, against progress read from RAM")
    q.add_argument("--task", nargs="+", required=True, help="task id(s) 1..15")
    q.add_argument("--align-model", help="an alignment run (its model is the reward kind)")

    q.add_argument("--reward", choices=REWARD_KINDS,
                   help="a reward kind without a model (random, oracle-progress, ...), or ext-learn for the default "
                        "recipe's model (reward model 3, which ships with extlearn)")
    q.add_argument("--instruction", type=int, default=1, choices=(1, 2, 3), help="which human instruction (1..3)")
    q.add_argument("--text", help="your own instruction, in words (instead of --instruction)")
    q.add_argument("--against-tasks", action="store_true",
                   help="words on play instead: each step's window scored under instruction K of every task, on "
                        "the same frames; per task the own words' win against the others' (all steps, near the "
                        "goal), own rank, fork siblings, never firing; summary by tuning / report task")
    add_diagnose_options(q)
    q.add_argument("--learn-dir", help=f"LEARN's data folder (env {LEARN_DIR_ENV})")
    q.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    q.set_defaults(func=cmd_shaping_diagnose)
