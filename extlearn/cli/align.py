"""`extlearn align …`: alignment models: features, train, eval, score."""

from __future__ import annotations

import json
import os
import sys

from extlearn.align.config import CALIBRATION_METHODS, MAX_CALIBRATION_PAIRS, TrainConfig
from extlearn.align.config import TrainConfig as AlignTrainConfig
from extlearn.cli.common import LEARN_DIR_ENV, MAX_WORKERS, one_thread
from extlearn.cli.rl import add_diagnose_options, diagnose_settings
from extlearn.common.config import add_arguments, from_namespace
from extlearn.common.errors import ExtlearnError
from extlearn.common.fileio import check_output
from extlearn.data.store import load_dataset
from extlearn.encoders.cache import frame_features, text_features
from extlearn.encoders.registry import DEFAULT_IMAGE_FEATURES, IMAGE_ENCODERS
from extlearn.game.tasks import TASKS, TUNING_TASKS, learn_files
from extlearn.shaping.diagnose import by_task_split, on_play, settings_record, summarize


def cmd_align_features(args) -> int:
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise ExtlearnError(f"--workers {args.workers}: expected 1..{MAX_WORKERS} encoding processes")

    unknown = [n.strip() for n in args.image_encoder.split(",") if n.strip() not in IMAGE_ENCODERS]
    if unknown:  # a typo fails here, not after the text features
        raise ExtlearnError(f"--image-encoder {unknown[0]!r}: unknown (available: {', '.join(IMAGE_ENCODERS)})")
    names = [n.strip() for n in args.image_encoder.split(",")]
    if len(set(names)) != len(names):
        raise ExtlearnError(f"--image-encoder {args.image_encoder!r}: names an encoder twice")
    one_thread()
    ds = load_dataset(args.data)
    _, text_name = text_features(ds, args.text_encoder)
    names = [frame_features(ds, name.strip(), workers=args.workers)[1] for name in args.image_encoder.split(",")]
    print(f"features ready in {ds.path / 'features'}: {', '.join(names)}, {text_name}")
    return 0


def cmd_align_train(args) -> int:
    from extlearn.align.train import train

    one_thread()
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
    from extlearn.align.evaluate import evaluate, plot_reliability

    one_thread()
    if args.reliability:
        if not args.reliability.lower().endswith(".png"):
            raise ExtlearnError(f"--reliability {args.reliability}: expected a .png file name")
        check_output(args.reliability, "reliability")  # before the evaluation is computed
    learn_dir = args.learn_dir or os.environ.get(LEARN_DIR_ENV)
    if args.select_only and args.reliability:
        raise ExtlearnError("--reliability draws the test rooms too: not with --select-only")
    splits = ("select",) if args.select_only else ("test", "select")
    # its options and LEARN's files checked before the evaluation, not after it
    plays = args.phi_on_play or args.words_on_play
    play_settings = phi_on_play_settings(args, learn_dir) if plays else None
    # --select-only reads no test room, report task or human instruction of another task: for choices
    result = evaluate(args.run, None if args.select_only else learn_dir, args.data, splits=splits)
    if args.reliability:
        plot_reliability(result, args.reliability)
    tasks = TUNING_TASKS if args.select_only else TASKS
    if args.phi_on_play:
        result["phi_on_play"] = phi_on_play(args, learn_dir, play_settings, tasks)
    if args.words_on_play:
        result["words_on_play"] = words_on_play(args, learn_dir, play_settings, tasks)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            if isinstance(v, dict):  # a split: its calibration bins are in --json and the --reliability figure
                v = {name: x for name, x in v.items() if name != "reliability_same_room"}
            print(f"{k:>26}: {v}")
        if learn_dir is None and not args.select_only:
            print(f"(pass --learn-dir or set {LEARN_DIR_ENV} for task retrieval on the 45 human instructions)")
    return 0


def phi_on_play_settings(args, learn_dir):
    """--phi-on-play's and --words-on-play's settings, and the LEARN folder they play from, checked."""
    if learn_dir is None:
        flag = "--phi-on-play" if args.phi_on_play else "--words-on-play"
        raise ExtlearnError(f"{flag} needs --learn-dir (or {LEARN_DIR_ENV}): it plays LEARN's tasks")
    ckpt_dir, instructions = learn_files(learn_dir)
    if not ckpt_dir.is_dir() or not instructions.is_file():
        raise ExtlearnError(f"{learn_dir}: expected LEARN's game_state_ckpts/ and test_lang_data.pkl",
                            setting="learn_dir")
    return diagnose_settings(args)


def phi_on_play(args, learn_dir, settings, tasks=TASKS) -> dict:
    """`shaping diagnose` of the run over ``tasks`` (default every task), by the RL task split:
    the tuning tasks are for choices, the report tasks are read once."""
    from extlearn.align.checkpoint import read_config

    rows = on_play(read_config(args.run)["model"], args.run, learn_dir, list(tasks), settings)
    return {**by_task_split(rows, summarize), "settings": {**settings_record(settings), "instruction": 1}}


def words_on_play(args, learn_dir, settings, tasks=TASKS) -> dict:
    """`shaping diagnose --against-tasks` of the run over ``tasks`` (instruction 1), by the RL task
    split: the tuning tasks are for choices, the report tasks are read once."""
    from extlearn.align.checkpoint import read_config
    from extlearn.shaping import words

    rows = words.words_on_play(read_config(args.run)["model"], args.run, learn_dir, list(tasks), settings)
    return words.words_report(rows, settings)


def cmd_align_calibrate(args) -> int:
    from extlearn.align.calibrate import calibrate

    one_thread()
    if args.pairs is not None and not 100 <= args.pairs <= MAX_CALIBRATION_PAIRS:  # drawn at once: bounded
        raise ExtlearnError(f"--pairs {args.pairs}: expected 100..{MAX_CALIBRATION_PAIRS:,} pairs per negative scheme")
    print(json.dumps(calibrate(args.run, args.data, args.pairs, args.method)))
    return 0


def cmd_align_score(args) -> int:
    from extlearn.align.score import score_demo_pairs

    one_thread()
    probs = score_demo_pairs(args.run, args.demo, args.pairs)
    print(json.dumps([round(float(p), 6) for p in probs]))
    return 0


def add_commands(sub) -> None:
    align = sub.add_parser("align", help="alignment models: features, train, eval, score")
    asub = align.add_subparsers(dest="command", required=True)
    q = asub.add_parser("features", help="encode a data set's frames and descriptions once (cached beside it)")
    q.add_argument("--data", required=True)
    q.add_argument("--image-encoder", default=DEFAULT_IMAGE_FEATURES,
                   help=f"image encoder(s), comma-separated (default {DEFAULT_IMAGE_FEATURES})")
    q.add_argument("--text-encoder", default="minilm",
                   help="'minilm' (offline default), a Hugging Face name or a local folder")
    q.add_argument("--workers", type=int, help=f"encoding processes, 1..{MAX_WORKERS} (default: all cores)")
    q.set_defaults(func=cmd_align_features)
    q = asub.add_parser("train", help="train Ext-LEARN or LEARN on a data set")
    q.add_argument("--data", required=True)
    q.add_argument("--out", required=True, help="run folder (resumed if it holds this run)")
    add_arguments(q, AlignTrainConfig)  # every field of TrainConfig, its default and help from there
    q.add_argument("--set", nargs="*", metavar="KEY=VALUE", help="model config fields, e.g. width=256 temporal=false")
    q.set_defaults(func=cmd_align_train)
    q = asub.add_parser("eval", help="test- and select-room pair accuracy/AUROC, text-prior control, task retrieval "
                                     "and phi rise")
    q.add_argument("run")
    q.add_argument("--data", help="the data set (default: the one the run was trained on)")
    q.add_argument("--learn-dir", help=f"LEARN's files, for task retrieval (env {LEARN_DIR_ENV})")
    q.add_argument("--phi-on-play", action="store_true",
                   help="also `shaping diagnose` over all 15 tasks (instruction 1), by tuning / report task")
    q.add_argument("--words-on-play", action="store_true",
                   help="also `shaping diagnose --against-tasks` over all 15 tasks: each window scored under every "
                        "task's instruction 1 on the same frames, by tuning / report task")
    q.add_argument("--reliability", metavar="PNG", help="also draw the reliability diagram of the same-room pairs")
    q.add_argument("--select-only", action="store_true",
                   help="for choices: the select rooms only, no task retrieval or phi rise (they read all 45 human "
                        "instructions), and --phi-on-play / --words-on-play on the tuning tasks only")

    add_diagnose_options(q)  # with --seed: of the phi-on-play rollouts
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_align_eval)
    q = asub.add_parser("calibrate", help="fit a monotone map of P(match) on the select rooms (writes "
                                          "calibration.json in the run: its readers and digest change with it)")
    q.add_argument("run")
    q.add_argument("--method", choices=CALIBRATION_METHODS, default="isotonic",
                   help="isotonic: an increasing piecewise-linear map of the logit (bends a reliability curve wrong in "
                        "two directions; chosen on select-room ECE, specs/align-v3-calibration.sh); temperature: one "
                        "number, sigmoid(logit / T) (default: isotonic)")
    q.add_argument("--data", help="the data set (default: the one the run was trained on)")
    q.add_argument("--pairs", type=int, help=f"select-room pairs per negative scheme, 100..{MAX_CALIBRATION_PAIRS:,} "
                                             "(default: the run's eval_pairs)")
    q.set_defaults(func=cmd_align_calibrate)
    q = asub.add_parser("score", help="match probabilities of your own (demo clip, instruction) pairs")
    q.add_argument("run")
    q.add_argument("--demo", required=True)
    q.add_argument("--pairs", required=True, help='JSONL: {"start_frame": S, "text": "..."} per line')
    q.add_argument("--json", action="store_true", help="(the last line is always the JSON list)")
    q.set_defaults(func=cmd_align_score)
